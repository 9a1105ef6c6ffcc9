//! The ingest thread: the only writer of the energy log. It turns sampler
//! scans into amps and samples, takes the autopilot's battery samples from
//! the flight monitor, lets [`SourceSwitch`] choose which of the two the
//! flight's energy is integrated from (the autopilot's series is logged
//! beside it either way), opens a flight at arming and closes it at disarm
//! (or shutdown), runs zero calibration while disarmed, feeds the segmenter
//! and stores its legs, and publishes a live [`EnergyStatus`] — the source
//! in use and the ADC's health included, with each change in the journal.
//! Blocking disk I/O (fdatasync every flush interval) stays on this thread,
//! away from the async tasks.

use super::energy_source::{SourceSwitch, Switch, Used};
use super::segmenter::Segmenter;
use crate::clock::Clock;
use crate::energy::EnergyModel;
use crate::mav::Telemetry;
use crate::sense::{
    Converter, RawScan, SamplerStats, SenseConfig, SourceMode, ZeroCalibrator, ZeroOffsets,
};
use crate::store::{EnergySource, FlightMeta, SampleRecord, SegmentRecord, Store};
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
        /// How the flight ended (e.g. "disarmed", "autopilot rebooted").
        ended: String,
    },
    /// A sample of the autopilot's battery monitor: pack current and voltage.
    Battery {
        t: Duration,
        amps: f64,
        volts: f64,
    },
    Position {
        t: Duration,
        pos: (f64, f64),
        /// Height above home, m.
        alt_m: f64,
    },
    Reached {
        t: Duration,
        seq: u16,
        pos: (f64, f64),
        takeoff: bool,
    },
    /// The vehicle left the mission (not AUTO): legs start again at the next waypoint.
    LeftMission,
    /// The mission's RTL or LAND was passed: the legs end, the landing begins.
    MissionEnd {
        t: Duration,
    },
    MissionChanged {
        t: Duration,
    },
    /// Label the legs that follow (calibration patterns); `None` clears it.
    Tag(Option<String>),
    /// Tags of particular legs by (from seq, to seq); `None` clears them.
    LegTags(Option<Arc<std::collections::HashMap<(u16, u16), String>>>),
    /// Carry on with flight `id`, left open by the daemon before this one;
    /// `gap_us` of flight time passed without samples.
    Resume {
        id: u64,
        gap_us: u64,
    },
    /// Close flight `id`, left open, from its samples: it will not be carried on.
    CloseInterrupted {
        id: u64,
        why: String,
    },
    /// Stop; with `keep_open` the open flight is flushed but left open for
    /// the next daemon to carry on (the vehicle is flying).
    Shutdown {
        reply: std::sync::mpsc::Sender<Option<FlightMeta>>,
        keep_open: bool,
    },
}

/// What the ingest thread reports.
#[derive(Debug, Clone)]
pub enum FromIngest {
    /// A flight opened at arming, or (`resumed`) carried on after a restart.
    FlightOpened {
        id: u64,
        resumed: bool,
    },
    Segment {
        flight: u64,
        segment: SegmentRecord,
    },
    FlightClosed {
        meta: Box<FlightMeta>,
    },
}

/// How the ADC is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AdcState {
    /// Not used (`source = "autopilot"`).
    #[default]
    Off,
    /// Delivering.
    Ok,
    /// Never delivered since the daemon started.
    Missing,
    /// Delivered, then stopped.
    Failed,
}

/// The ADC's health as shown by the status, the API and the ground station.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AdcHealth {
    pub state: AdcState,
    /// Daemon-clock seconds when this state began.
    pub since_s: f64,
    /// The sampler's last fault, when not delivering.
    pub reason: Option<String>,
    /// Times the source in use changed.
    pub switches: u64,
}

/// The live energy picture.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EnergyStatus {
    /// The source the flight's energy is integrated from now.
    pub source: Option<EnergySource>,
    pub adc: AdcHealth,
    /// The autopilot battery monitor's energy over the open flight, kJ.
    pub autopilot_flight_kj: Option<f64>,
    /// Autopilot battery samples received.
    pub autopilot_samples: u64,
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
    /// The ADC's scans (none without a sampler: `source = "autopilot"`).
    pub scans: Option<Receiver<Vec<RawScan>>>,
    /// The sampler's counters, for the ADC's fault message.
    pub sampler: Option<Arc<SamplerStats>>,
    /// The daemon clock (times the switch between sources).
    pub clock: Arc<dyn Clock>,
    /// The mode the sources are chosen by (after `missing_adc` was applied).
    pub mode: SourceMode,
    pub control: Receiver<ToIngest>,
    pub out: mpsc::UnboundedSender<FromIngest>,
    pub status: watch::Sender<EnergyStatus>,
    pub telemetry: watch::Receiver<Telemetry>,
    /// The battery voltage over time, for turning currents into power.
    pub volts: Arc<super::voltage::VoltageTrack>,
    /// Counts loop turns (the watchdog's proof of life).
    pub pulse: Arc<AtomicU64>,
    /// Counts samples of the source in use (the watchdog's proof that
    /// energy is being measured), and whether a source is in use.
    pub energy_pulse: Arc<AtomicU64>,
    pub energy_active: Arc<std::sync::atomic::AtomicBool>,
}

struct Ingest {
    p: IngestParts,
    converter: Converter,
    zero: ZeroCalibrator,
    flight: Option<crate::store::FlightWriter>,
    segmenter: Segmenter,
    status: EnergyStatus,
    last_publish_us: u64,
    switch: SourceSwitch,
    /// The last seconds of samples while disarmed (of the source in use,
    /// and of the autopilot's series): arming is seen up to a heartbeat
    /// late, so a new flight starts with these.
    prearm: std::collections::VecDeque<SampleRecord>,
    prearm_autopilot: std::collections::VecDeque<SampleRecord>,
    /// When the journal last heard of a source change (rate limit), and how
    /// many it did not hear of since.
    last_switch_log: Option<Duration>,
    unlogged_switches: u64,
    /// The sampler's fault count as last seen, and when the last batch came (real time).
    faults_seen: u64,
    last_batch: std::time::Instant,
    adc_silence: Duration,
    /// The first sample after carrying on with a flight starts a new stretch.
    pending_gap_after_resume: bool,
}

/// How much before the arming heartbeat a flight's samples begin.
const PREARM: Duration = Duration::from_millis(1500);
const PREARM_US: u64 = 1_500_000;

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
    let adc_state = if p.scans.is_some() { AdcState::Missing } else { AdcState::Off };
    let status = EnergyStatus {
        zero: previous,
        adc: AdcHealth { state: adc_state, ..Default::default() },
        ..Default::default()
    };
    let switch = SourceSwitch::new(p.mode);
    let mut ing = Ingest {
        p,
        converter,
        zero,
        flight: None,
        segmenter: Segmenter::new(),
        status,
        last_publish_us: 0,
        switch,
        prearm: std::collections::VecDeque::new(),
        prearm_autopilot: std::collections::VecDeque::new(),
        last_switch_log: None,
        unlogged_switches: 0,
        faults_seen: 0,
        last_batch: std::time::Instant::now(),
        adc_silence: Duration::ZERO,
        pending_gap_after_resume: false,
    };
    ing.adc_silence = adc_silence(&ing.p.sense);
    ing.main_loop();
}

/// How long the ADC may deliver nothing (real time) before it counts as
/// failed, in batch periods (four conversions per scan at the data rate,
/// `batch_scans` scans per batch), and at least [`ADC_SILENCE_MIN`]. A read
/// error counts at once.
fn adc_silence(s: &SenseConfig) -> Duration {
    let scans_per_s = f64::from(s.data_rate_sps) / 4.0;
    Duration::from_secs_f64(3.0 * s.batch_scans as f64 / scans_per_s).max(ADC_SILENCE_MIN)
}
const ADC_SILENCE_MIN: Duration = Duration::from_secs(1);

/// Journal lines about the energy source: at most one per this long.
const SWITCH_LOG_EVERY: Duration = Duration::from_secs(10);

fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

impl Ingest {
    fn main_loop(&mut self) {
        let mut scans_open = self.p.scans.is_some();
        loop {
            self.p.pulse.fetch_add(1, Ordering::Relaxed);
            if scans_open {
                let got = match &self.p.scans {
                    Some(rx) => rx.recv_timeout(Duration::from_millis(10)),
                    None => Err(RecvTimeoutError::Disconnected),
                };
                match got {
                    Ok(batch) => {
                        self.last_batch = std::time::Instant::now();
                        self.on_scans(&batch);
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => {
                        tracing::error!("the sampler thread ended; no more ADC samples");
                        scans_open = false;
                    }
                }
            }
            self.watch_adc_faults();
            let now_us = self.p.clock.now().as_micros() as u64;
            let (used, switch) = self.switch.tick(now_us);
            if let Some(sw) = switch {
                self.on_switch(&sw, now_us);
            }
            self.use_samples(used);
            // Without an ADC the control channel paces the loop: wait for the
            // first message, take what else is queued, then look at the time.
            let mut wait = (!scans_open).then_some(Duration::from_millis(10));
            loop {
                let msg = match wait.take() {
                    None => match self.p.control.try_recv() {
                        Ok(m) => m,
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return self.shutdown(None, false),
                    },
                    Some(d) => match self.p.control.recv_timeout(d) {
                        Ok(m) => m,
                        Err(RecvTimeoutError::Timeout) => break,
                        Err(RecvTimeoutError::Disconnected) => return self.shutdown(None, false),
                    },
                };
                if let ToIngest::Shutdown { reply, keep_open } = msg {
                    return self.shutdown(Some(reply), keep_open);
                }
                self.on_control(msg);
            }
            self.adc_health();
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
            }
            let rec = self.converter.record(t_us, s.raw, s.supply_v, volts, s.gap_before);
            let used = self.switch.adc(rec);
            self.use_samples(used);
        }
        self.adc_health();
        if let Some(last) = batch.last() {
            self.maybe_publish(last.t.as_micros() as u64);
        }
    }

    fn maybe_publish(&mut self, t_us: u64) {
        if t_us.saturating_sub(self.last_publish_us) >= 50_000 || self.last_publish_us > t_us {
            self.last_publish_us = t_us;
            self.publish();
        }
    }

    /// A sample of the autopilot's battery monitor.
    fn on_battery(&mut self, t: Duration, amps: f64, volts: f64) {
        let rec = SampleRecord::autopilot(t.as_micros() as u64, amps, volts, 0);
        self.status.autopilot_samples += 1;
        match self.flight.as_mut() {
            Some(w) => w.push_autopilot(rec),
            None => {
                self.prearm_autopilot.push_back(rec);
                while self
                    .prearm_autopilot
                    .front()
                    .is_some_and(|f| f.t_us + 2 * PREARM_US < rec.t_us)
                {
                    self.prearm_autopilot.pop_front();
                }
            }
        }
        let used = self.switch.autopilot(rec);
        self.use_samples(used);
        self.maybe_publish(rec.t_us);
    }

    /// Logs samples of the source in use (or keeps them for a flight about to open).
    fn use_samples(&mut self, used: Vec<Used>) {
        for u in used {
            self.use_sample(u);
        }
    }

    fn use_sample(&mut self, u: Used) {
        let rec = u.sample;
        let t_us = rec.t_us;
        self.p.energy_pulse.fetch_add(1, Ordering::Relaxed);
        if self.flight.is_none() {
            self.prearm.push_back(rec);
            while self.prearm.front().is_some_and(|f| f.t_us + 2 * PREARM_US < t_us) {
                self.prearm.pop_front();
            }
            self.note_sample(&rec);
            return;
        }
        let mut rec = rec;
        if std::mem::take(&mut self.pending_gap_after_resume) {
            rec.flags |= crate::store::flag::GAP_BEFORE;
        }
        if rec.gap_before() {
            self.segmenter.gap(t_us);
        }
        self.segmenter.source(t_us, rec.source());
        let (id, result, kj, dropped) = {
            let Some(w) = self.flight.as_mut() else { return };
            let mut r = Ok(());
            if let Some(why) = &u.gap {
                r = w.mark_gap(t_us, why);
            }
            let r = r.and(w.push(rec));
            (w.id(), r, w.totals().energy_kj, w.dropped())
        };
        self.status.flight_kj = kj;
        self.status.dropped_samples = dropped;
        if let Err(e) = result {
            self.store_error(&format!("logging flight {id}"), e);
        }
        self.segmenter.energy(t_us, self.status.flight_kj);
        self.status.samples += 1;
        self.note_sample(&rec);
    }

    fn note_sample(&mut self, rec: &SampleRecord) {
        self.status.last_sample_us = rec.t_us;
        self.status.current_a = rec.total_amps();
        self.status.battery_v = rec.volts();
        self.status.power_w = rec.power_w();
    }

    /// The source in use changed: the journal hears of it (at most once per
    /// [`SWITCH_LOG_EVERY`], counting what it missed), the status shows it.
    fn on_switch(&mut self, sw: &Switch, now_us: u64) {
        self.status.source = sw.to;
        self.status.adc.switches += 1;
        self.p.energy_active.store(sw.to.is_some(), Ordering::Relaxed);
        let now = Duration::from_micros(now_us);
        let due = self.last_switch_log.is_none_or(|t| now.saturating_sub(t) >= SWITCH_LOG_EVERY);
        if due {
            let missed = std::mem::take(&mut self.unlogged_switches);
            let more = if missed > 0 {
                format!(" ({missed} more changes since the last note)")
            } else {
                String::new()
            };
            let fault = self.sampler_fault();
            match sw.to {
                Some(EnergySource::Autopilot) if sw.from.is_some() => tracing::warn!(
                    "energy from the autopilot's battery monitor: {}{}{more}",
                    sw.why,
                    fault.map(|f| format!(": {f}")).unwrap_or_default()
                ),
                Some(s) => tracing::info!("energy from {}: {}{more}", s.name(), sw.why),
                None => tracing::warn!(
                    "no energy source: {}{}{more}",
                    sw.why,
                    fault.map(|f| format!(" ({f})")).unwrap_or_default()
                ),
            }
            self.last_switch_log = Some(now);
        } else {
            self.unlogged_switches += 1;
        }
        self.adc_health();
        self.publish();
    }

    /// A read error the sampler counted, or a silent ADC, fails it for the switch.
    fn watch_adc_faults(&mut self) {
        let Some(stats) = &self.p.sampler else { return };
        let faults =
            stats.faults.load(Ordering::Relaxed) + stats.reconnects.load(Ordering::Relaxed);
        if faults != self.faults_seen {
            self.faults_seen = faults;
            self.switch.adc_fault();
        } else if self.switch.adc_ok() && self.last_batch.elapsed() > self.adc_silence {
            self.switch.adc_fault();
        }
    }

    fn sampler_fault(&self) -> Option<String> {
        self.p.sampler.as_ref().and_then(|s| s.report().last_fault)
    }

    /// Keeps the ADC's health up to date; the first report of a missing ADC goes to the journal.
    fn adc_health(&mut self) {
        if self.p.scans.is_none() {
            return;
        }
        let now_s = self.p.clock.now().as_secs_f64();
        let state = match (self.switch.adc_ok(), self.switch.adc_seen()) {
            (true, _) => AdcState::Ok,
            (false, true) => AdcState::Failed,
            (false, false) => AdcState::Missing,
        };
        if state != self.status.adc.state
            || (state != AdcState::Ok && self.status.adc.reason.is_none())
        {
            if state != self.status.adc.state {
                self.status.adc.since_s = now_s;
            }
            self.status.adc.state = state;
            self.status.adc.reason =
                if state == AdcState::Ok { None } else { self.sampler_fault() };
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
                    let offsets_v: Vec<String> =
                        z.volts.iter().map(|v| format!("{v:.4}")).collect();
                    tracing::info!(offsets_v = %offsets_v.join(" "), "zero calibration adopted");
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
                        tracing::info!(flight = w.id(), note = %note, "flight opened at arming");
                        let _ = self
                            .p
                            .out
                            .send(FromIngest::FlightOpened { id: w.id(), resumed: false });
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
                let start = t.saturating_sub(PREARM).as_micros() as u64;
                let early: Vec<SampleRecord> =
                    self.prearm.drain(..).filter(|s| s.t_us >= start).collect();
                let early_ap: Vec<SampleRecord> =
                    self.prearm_autopilot.drain(..).filter(|s| s.t_us >= start).collect();
                if let Some(w) = self.flight.as_mut() {
                    for s in early_ap {
                        w.push_autopilot(s);
                    }
                }
                for s in early {
                    self.use_sample(Used { sample: s, gap: None });
                }
                // The window that was filling may hold the arming moment.
                self.zero = ZeroCalibrator::new(
                    self.p.sense.zero.clone(),
                    self.p.sense.sensor(),
                    self.status.zero.as_ref(),
                );
                self.publish();
            }
            ToIngest::Disarmed { t: _, ended } => {
                self.emit_segments();
                let last = self.segmenter.finish();
                self.store_segments(last);
                self.close_flight(&ended);
            }
            ToIngest::Battery { t, amps, volts } => self.on_battery(t, amps, volts),
            ToIngest::Resume { id, gap_us } => self.resume(id, gap_us),
            ToIngest::CloseInterrupted { id, why } => {
                match self.p.store.close_interrupted(id, &why) {
                    Ok(meta) => {
                        tracing::info!(flight = id, why = %why, "flight closed");
                        let _ = self.p.out.send(FromIngest::FlightClosed { meta: Box::new(meta) });
                    }
                    Err(e) => self.store_error(&format!("closing flight {id}"), e),
                }
            }
            ToIngest::Position { t, pos, alt_m } => {
                self.segmenter.position_alt(t.as_micros() as u64, pos, alt_m)
            }
            ToIngest::MissionEnd { t } => self.segmenter.end_of_mission(t.as_micros() as u64),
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
        self.store_segments(segs);
    }

    fn store_segments(&mut self, segs: Vec<SegmentRecord>) {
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
        let out = match w.close_as(&self.p.store, Some(why)) {
            Ok(meta) => {
                let autopilot_kj = meta.autopilot_totals.map(|a| format!("{:.2}", a.energy_kj));
                let autopilot_vs_adc = meta
                    .comparison
                    .map(|c| format!("{:+.1}%", (c.ratio().unwrap_or(1.0) - 1.0) * 100.0));
                tracing::info!(
                    flight = id,
                    why,
                    energy_kj = format_args!("{:.2}", meta.totals.map_or(0.0, |t| t.energy_kj)),
                    duration_s = format_args!("{:.1}", meta.totals.map_or(0.0, |t| t.duration_s)),
                    samples = meta.totals.map_or(0, |t| t.samples),
                    autopilot_kj = autopilot_kj.as_deref().unwrap_or("-"),
                    autopilot_vs_adc = autopilot_vs_adc.as_deref().unwrap_or("-"),
                    "flight closed"
                );
                let _ = self.p.out.send(FromIngest::FlightClosed { meta: Box::new(meta.clone()) });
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

    /// Carries on with a flight the previous daemon left open.
    fn resume(&mut self, id: u64, gap_us: u64) {
        if self.flight.is_some() {
            return;
        }
        let now_us = self.p.clock.now().as_micros() as u64;
        let last = match self.p.store.last_sample_us(id) {
            Ok(l) => l.unwrap_or(0),
            Err(e) => return self.store_error(&format!("carrying on with flight {id}"), e),
        };
        // The flight's time goes on: its last sample, the gap, then ours.
        let shift = (last + gap_us) as i64 - now_us as i64;
        match self.p.store.resume_flight(id, shift) {
            Ok(mut w) => {
                let why = format!(
                    "the daemon restarted during the flight: {:.1} s without samples",
                    gap_us as f64 / 1e6
                );
                if let Err(e) = w.mark_gap(now_us, &why) {
                    self.store_error(&format!("flight {id}"), e);
                }
                tracing::info!(flight = id, why = %why, "flight resumed");
                self.status.flight_kj = w.totals().energy_kj;
                self.status.flight = Some(id);
                self.status.segments = 0;
                let mut fresh = Segmenter::new();
                fresh.tag = self.segmenter.tag.take();
                fresh.leg_tags = self.segmenter.leg_tags.take();
                // Nothing is integrated across the restart.
                fresh.gap(now_us);
                self.segmenter = fresh;
                self.flight = Some(w);
                self.pending_gap_after_resume = true;
                let _ = self.p.out.send(FromIngest::FlightOpened { id, resumed: true });
                self.publish();
            }
            Err(e) => self.store_error(&format!("carrying on with flight {id}"), e),
        }
    }

    fn shutdown(
        &mut self,
        reply: Option<std::sync::mpsc::Sender<Option<FlightMeta>>>,
        keep_open: bool,
    ) {
        // Take what the sampler still holds, then close.
        let mut left = Vec::new();
        if let Some(rx) = &self.p.scans {
            while let Ok(batch) = rx.try_recv() {
                left.push(batch);
            }
        }
        for batch in left {
            self.on_scans(&batch);
        }
        self.emit_segments();
        let meta = if keep_open {
            if let Some(w) = self.flight.as_mut() {
                let id = w.id();
                match w.flush() {
                    Ok(()) => tracing::info!(
                        "flight {id} left open: the vehicle is flying, the next daemon carries on with it"
                    ),
                    Err(e) => self.store_error(&format!("flushing flight {id}"), e),
                }
            }
            self.flight = None;
            None
        } else {
            self.close_flight("daemon stopping")
        };
        if let Err(e) = self.p.store.flush_index() {
            self.store_error("flushing the index", e);
        }
        if let Some(r) = reply {
            let _ = r.send(meta);
        }
    }
}
