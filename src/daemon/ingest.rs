//! The ingest thread: the only writer of the energy log. It turns sampler
//! scans into amps and samples, opens a flight at arming and closes it at
//! disarm (or shutdown), runs zero calibration while disarmed, feeds the
//! segmenter and stores its legs, and publishes a live [`EnergyStatus`].
//! Blocking disk I/O (fdatasync every flush interval) stays on this thread,
//! away from the async tasks.

use super::segmenter::Segmenter;
use crate::energy::EnergyModel;
use crate::mav::Telemetry;
use crate::sense::{Converter, RawScan, SenseConfig, ZeroCalibrator, ZeroOffsets};
use crate::store::{FlightMeta, SegmentRecord, Store};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// What the async side tells the ingest thread (times on the daemon clock).
#[derive(Debug)]
pub enum ToIngest {
    Armed {
        t: Duration,
        model: EnergyModel,
        note: String,
    },
    Disarmed {
        t: Duration,
    },
    Position {
        t: Duration,
        pos: (f64, f64),
    },
    Reached {
        t: Duration,
        seq: u16,
        pos: (f64, f64),
        takeoff: bool,
    },
    /// The vehicle left the mission (not AUTO): legs start again at the next waypoint.
    LeftMission,
    MissionChanged {
        t: Duration,
    },
    /// Label the legs that follow (calibration patterns); `None` clears it.
    Tag(Option<String>),
    /// Tags of particular legs by (from seq, to seq); `None` clears them.
    LegTags(Option<Arc<std::collections::HashMap<(u16, u16), String>>>),
    Shutdown {
        reply: std::sync::mpsc::Sender<Option<FlightMeta>>,
    },
}

/// What the ingest thread reports.
#[derive(Debug, Clone)]
pub enum FromIngest {
    FlightOpened { id: u64 },
    Segment { flight: u64, segment: SegmentRecord },
    FlightClosed { meta: FlightMeta },
}

/// The live energy picture.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EnergyStatus {
    pub flight: Option<u64>,
    /// Energy of the open flight so far, kJ.
    pub flight_kj: f64,
    pub power_w: f64,
    pub current_a: f64,
    pub battery_v: f64,
    pub samples: u64,
    /// Clock time of the newest sample, µs.
    pub last_sample_us: u64,
    pub segments: u64,
    pub zero: Option<ZeroOffsets>,
    pub zero_error: Option<String>,
    pub store_errors: u64,
    pub last_store_error: Option<String>,
    pub dropped_samples: u64,
}

/// Everything the thread needs.
pub struct IngestParts {
    pub store: Arc<Store>,
    pub sense: SenseConfig,
    pub zero_path: PathBuf,
    pub scans: Receiver<Vec<RawScan>>,
    pub control: Receiver<ToIngest>,
    pub out: mpsc::UnboundedSender<FromIngest>,
    pub status: watch::Sender<EnergyStatus>,
    pub telemetry: watch::Receiver<Telemetry>,
    /// The battery voltage over time, for turning currents into power.
    pub volts: Arc<super::voltage::VoltageTrack>,
    /// Counts loop turns (the watchdog's proof of life).
    pub pulse: Arc<AtomicU64>,
}

struct Ingest {
    p: IngestParts,
    converter: Converter,
    zero: ZeroCalibrator,
    flight: Option<crate::store::FlightWriter>,
    segmenter: Segmenter,
    status: EnergyStatus,
    last_publish_us: u64,
    /// The last seconds of scans while disarmed: arming is seen up to a
    /// heartbeat late, so a new flight starts with these.
    prearm: std::collections::VecDeque<RawScan>,
}

/// How much before the arming heartbeat a flight's samples begin.
const PREARM: Duration = Duration::from_millis(1500);

/// Runs until told to shut down (or the control channel closes).
pub fn run(p: IngestParts) {
    let previous = match ZeroOffsets::load(&p.zero_path) {
        Ok(z) => z,
        Err(m) => {
            tracing::warn!("ignoring saved zero offsets: {m}");
            None
        }
    };
    let converter = Converter::new(&p.sense, previous.clone());
    let zero = ZeroCalibrator::new(p.sense.zero.clone(), p.sense.sensor(), previous.as_ref());
    let status = EnergyStatus { zero: previous, ..Default::default() };
    let mut ing = Ingest {
        p,
        converter,
        zero,
        flight: None,
        segmenter: Segmenter::new(),
        status,
        last_publish_us: 0,
        prearm: std::collections::VecDeque::new(),
    };
    ing.main_loop();
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

impl Ingest {
    fn main_loop(&mut self) {
        let mut scans_open = true;
        loop {
            self.p.pulse.fetch_add(1, Ordering::Relaxed);
            if scans_open {
                match self.p.scans.recv_timeout(Duration::from_millis(10)) {
                    Ok(batch) => self.on_scans(&batch),
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => {
                        tracing::error!("the sampler thread ended; no more samples");
                        scans_open = false;
                    }
                }
            }
            loop {
                let msg = if scans_open {
                    match self.p.control.try_recv() {
                        Ok(m) => m,
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return self.shutdown(None),
                    }
                } else {
                    match self.p.control.recv_timeout(Duration::from_millis(50)) {
                        Ok(m) => m,
                        Err(RecvTimeoutError::Timeout) => break,
                        Err(RecvTimeoutError::Disconnected) => return self.shutdown(None),
                    }
                };
                if let ToIngest::Shutdown { reply } = msg {
                    return self.shutdown(Some(reply));
                }
                self.on_control(msg);
            }
            self.emit_segments();
        }
    }

    fn store_error(&mut self, what: &str, e: impl std::fmt::Display) {
        self.status.store_errors += 1;
        let m = format!("{what}: {e}");
        if self.status.store_errors <= 5 || self.status.store_errors.is_power_of_two() {
            tracing::error!("{m}");
        }
        self.status.last_store_error = Some(m);
    }

    fn on_scans(&mut self, batch: &[RawScan]) {
        let latest = self.p.telemetry.borrow().battery_v.filter(|v| *v > 1.0);
        for s in batch {
            let t_us = s.t.as_micros() as u64;
            let volts = self.p.volts.at(t_us).or(latest);
            if self.flight.is_none() {
                self.calibrate(s);
                self.prearm.push_back(*s);
                while self.prearm.front().is_some_and(|f| f.t + PREARM * 2 < s.t) {
                    self.prearm.pop_front();
                }
                continue;
            }
            let rec = self.converter.record(t_us, s.raw, s.supply_v, volts, s.gap_before);
            if s.gap_before {
                self.segmenter.gap(t_us);
            }
            let (id, result, kj, dropped) = {
                let Some(w) = self.flight.as_mut() else { continue };
                let r = w.push(rec);
                (w.id(), r, w.totals().energy_kj, w.dropped())
            };
            self.status.flight_kj = kj;
            self.status.dropped_samples = dropped;
            if let Err(e) = result {
                self.store_error(&format!("logging flight {id}"), e);
            }
            self.segmenter.energy(t_us, self.status.flight_kj);
            self.status.samples += 1;
            self.status.last_sample_us = t_us;
            self.status.current_a = rec.total_amps();
            self.status.battery_v = rec.volts();
            self.status.power_w = rec.power_w();
        }
        if let Some(last) = batch.last() {
            let t_us = last.t.as_micros() as u64;
            if t_us.saturating_sub(self.last_publish_us) >= 50_000 || self.last_publish_us > t_us {
                self.last_publish_us = t_us;
                self.publish();
            }
        }
    }

    fn publish(&self) {
        self.p.status.send_replace(self.status.clone());
    }

    fn calibrate(&mut self, s: &RawScan) {
        let v: [f64; 4] = std::array::from_fn(|k| self.converter.sensor_volts(s.raw[k]));
        let Some(verdict) = self.zero.push(s.t, v, s.supply_v, unix_ms()) else { return };
        match verdict {
            Ok(z) => {
                if let Err(m) = z.save(&self.p.zero_path) {
                    tracing::warn!("cannot save zero offsets: {m}");
                }
                if self.status.zero.as_ref().is_none_or(|old| old.scans == 0) {
                    tracing::info!("zero calibration: offsets {:?} V", z.volts);
                }
                self.converter.set_zero(z.clone());
                self.status.zero = Some(z.clone());
                self.status.zero_error = None;
                self.zero =
                    ZeroCalibrator::new(self.p.sense.zero.clone(), self.p.sense.sensor(), Some(&z));
            }
            Err(e) => {
                if self.status.zero_error.as_deref() != Some(&e.to_string()) {
                    tracing::warn!("zero calibration refused: {e}");
                }
                self.status.zero_error = Some(e.to_string());
                self.zero = ZeroCalibrator::new(
                    self.p.sense.zero.clone(),
                    self.p.sense.sensor(),
                    self.status.zero.as_ref(),
                );
            }
        }
        self.publish();
    }

    fn on_control(&mut self, msg: ToIngest) {
        match msg {
            ToIngest::Armed { t, model, note } => {
                if self.flight.is_some() {
                    return;
                }
                match self.p.store.begin_flight(model, &note) {
                    Ok(w) => {
                        tracing::info!("flight {} opened at arming", w.id());
                        let _ = self.p.out.send(FromIngest::FlightOpened { id: w.id() });
                        self.status.flight = Some(w.id());
                        self.flight = Some(w);
                    }
                    Err(e) => self.store_error("cannot open a flight", e),
                }
                self.status.flight_kj = 0.0;
                self.status.segments = 0;
                // A new flight starts a new segmenter; labels set on the ground carry over.
                let mut fresh = Segmenter::new();
                fresh.tag = self.segmenter.tag.take();
                fresh.leg_tags = self.segmenter.leg_tags.take();
                self.segmenter = fresh;
                let start = t.saturating_sub(PREARM);
                let early: Vec<RawScan> = self.prearm.drain(..).filter(|s| s.t >= start).collect();
                if self.flight.is_some() && !early.is_empty() {
                    self.on_scans(&early);
                }
                // The window that was filling may hold the arming moment.
                self.zero = ZeroCalibrator::new(
                    self.p.sense.zero.clone(),
                    self.p.sense.sensor(),
                    self.status.zero.as_ref(),
                );
                self.publish();
            }
            ToIngest::Disarmed { t: _ } => {
                self.emit_segments();
                self.close_flight("disarmed");
            }
            ToIngest::Position { t, pos } => self.segmenter.position(t.as_micros() as u64, pos),
            ToIngest::Reached { t, seq, pos, takeoff } => {
                self.segmenter.reached_item(t.as_micros() as u64, Some(seq), pos, takeoff);
            }
            ToIngest::LeftMission => self.segmenter.break_chain(),
            ToIngest::MissionChanged { t } => self.segmenter.mission_changed(t.as_micros() as u64),
            ToIngest::Tag(tag) => self.segmenter.tag = tag,
            ToIngest::LegTags(tags) => self.segmenter.leg_tags = tags,
            ToIngest::Shutdown { .. } => {}
        }
    }

    fn emit_segments(&mut self) {
        let segs = self.segmenter.poll();
        if segs.is_empty() {
            return;
        }
        let Some(w) = self.flight.as_mut() else { return };
        let id = w.id();
        let mut failed = None;
        for s in segs {
            if let Err(e) = w.push_segment(&s) {
                failed = Some(e);
            }
            self.status.segments += 1;
            let _ = self.p.out.send(FromIngest::Segment { flight: id, segment: s });
        }
        if let Some(e) = failed {
            self.store_error(&format!("storing segments of flight {id}"), e);
        }
    }

    fn close_flight(&mut self, why: &str) -> Option<FlightMeta> {
        let w = self.flight.take()?;
        let id = w.id();
        let out = match w.close(&self.p.store) {
            Ok(meta) => {
                tracing::info!(
                    "flight {id} closed ({why}): {:.2} kJ over {:.1} s, {} samples",
                    meta.totals.map_or(0.0, |t| t.energy_kj),
                    meta.totals.map_or(0.0, |t| t.duration_s),
                    meta.totals.map_or(0, |t| t.samples)
                );
                let _ = self.p.out.send(FromIngest::FlightClosed { meta: meta.clone() });
                Some(meta)
            }
            Err(e) => {
                // The file holds every whole frame written; the next open closes it.
                self.store_error(&format!("closing flight {id}"), e);
                None
            }
        };
        self.status.flight = None;
        self.publish();
        out
    }

    fn shutdown(&mut self, reply: Option<std::sync::mpsc::Sender<Option<FlightMeta>>>) {
        // Take what the sampler still holds, then close.
        while let Ok(batch) = self.p.scans.try_recv() {
            self.on_scans(&batch);
        }
        self.emit_segments();
        let meta = self.close_flight("daemon stopping");
        if let Err(e) = self.p.store.flush_index() {
            self.store_error("flushing the index", e);
        }
        if let Some(r) = reply {
            let _ = r.send(meta);
        }
    }
}
