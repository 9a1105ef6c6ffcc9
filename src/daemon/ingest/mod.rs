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

mod flight;
mod messages;
mod samples;

pub use messages::{AdcHealth, AdcState, EnergyStatus, FromIngest, ToIngest};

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

    fn publish(&self) {
        self.p.status.send_replace(self.status.clone());
    }
}
