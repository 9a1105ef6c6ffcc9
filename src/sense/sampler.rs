//! The sampler: a dedicated OS thread (I²C is blocking) that scans the four
//! channels as fast as the ADC allows, stamps each scan with the monotonic
//! clock and hands batches over a bounded channel. It never waits for the
//! consumer — a full queue drops the batch and counts it — and it never
//! gives up: a bus error or a missing device is counted, reported, retried
//! with backoff (10 ms doubling to 1 s, the bus reopened), and the first
//! scan after it carries a gap mark. The first scan after the thread was
//! held up for longer than [`stall_limit`] (a busy or frozen computer)
//! carries a stall mark: the energy is bridged, the legs across not
//! fitted. With a supply ADC configured, the sensors' supply is read on the same bus every few scans and carried on
//! each scan; a supply fault only costs the correction (counted, retried),
//! never the currents.

use super::adc::{AdcError, CurrentAdc};
use super::config::{SUPPLY_PLAUSIBLE_V, SenseConfig, SupplyAdcConfig};
use super::fault_log::{self, FaultLog};
use crate::clock::Clock;
use crate::store::flag;
use embedded_hal::i2c::I2c;
use embedded_hal_bus::i2c::RcDevice;
use serde::Serialize;
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// One scan as read: raw counts of A0–A3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawScan {
    /// Monotonic time of the scan's middle.
    pub t: Duration,
    pub raw: [i16; 4],
    /// The sensors' supply, volts, from the supply ADC's latest good
    /// reading; `None` without one (the configured supply applies).
    pub supply_v: Option<f64>,
    /// Scans were lost just before this one (a fault or a full queue).
    pub gap_before: bool,
    /// The thread was held up past [`stall_limit`] just before this scan.
    pub stalled_before: bool,
}

impl RawScan {
    /// The store flags of what came before this scan (a gap, a stall).
    pub fn marks(&self) -> u8 {
        let mark = |on: bool, f: u8| if on { f } else { 0 };
        mark(self.gap_before, flag::GAP_BEFORE) | mark(self.stalled_before, flag::STALL_BEFORE)
    }
}

/// Counters the sampler keeps; read them any time.
#[derive(Default)]
pub struct SamplerStats {
    pub scans: AtomicU64,
    pub batches: AtomicU64,
    pub dropped_batches: AtomicU64,
    pub dropped_scans: AtomicU64,
    pub faults: AtomicU64,
    pub reconnects: AtomicU64,
    /// Times the thread was held up past [`stall_limit`] between two scans.
    pub stalls: AtomicU64,
    /// Supply ADC readings that failed or were implausible.
    pub supply_faults: AtomicU64,
    /// Latest good supply reading, millivolts (0 = none, or the last read failed).
    supply_mv: AtomicU64,
    last_fault: Mutex<Option<String>>,
    /// What the journal has been told of each device's faults.
    adc_log: DeviceLog,
    supply_log: DeviceLog,
}

/// A device's [`FaultLog`], with a flag the sampling loop can read without a lock.
#[derive(Default)]
struct DeviceLog {
    failing: AtomicBool,
    log: Mutex<FaultLog>,
}

impl DeviceLog {
    fn fault(&self, device: &str, msg: &str) {
        if let Ok(mut log) = self.log.lock() {
            if let Some(line) = log.fault(std::time::Instant::now(), msg) {
                fault_log::emit(device, &line);
            }
            self.failing.store(true, Ordering::Relaxed);
        }
    }

    fn ok(&self, device: &str) {
        if self.failing.load(Ordering::Relaxed)
            && let Ok(mut log) = self.log.lock()
        {
            if let Some(line) = log.ok(std::time::Instant::now()) {
                fault_log::emit(device, &line);
            }
            self.failing.store(false, Ordering::Relaxed);
        }
    }
}

/// A snapshot of [`SamplerStats`].
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct SamplerReport {
    pub scans: u64,
    pub batches: u64,
    pub dropped_batches: u64,
    pub dropped_scans: u64,
    pub faults: u64,
    pub reconnects: u64,
    pub stalls: u64,
    pub supply_faults: u64,
    /// Latest measured sensor supply, volts (with a supply ADC).
    pub supply_v: Option<f64>,
    pub last_fault: Option<String>,
}

impl SamplerStats {
    /// Counts a fault of the current ADC or bus and keeps its message.
    fn fault(&self, msg: String) {
        self.adc_log.fault("ADS1115", &msg);
        self.count_fault(&self.faults, msg);
    }

    /// Counts a fault of the supply ADC and keeps its message.
    fn supply_fault(&self, msg: String) {
        self.supply_log.fault("supply ADC", &msg);
        self.count_fault(&self.supply_faults, msg);
    }

    fn count_fault(&self, counter: &AtomicU64, msg: String) {
        counter.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut m) = self.last_fault.lock() {
            *m = Some(msg);
        }
    }

    /// A snapshot of the counters. The losses are read first (acquiring what the
    /// sampler released with them) so a snapshot never shows more scans dropped
    /// than scanned, however fast the thread runs meanwhile.
    pub fn report(&self) -> SamplerReport {
        let dropped_scans = self.dropped_scans.load(Ordering::Acquire);
        let dropped_batches = self.dropped_batches.load(Ordering::Acquire);
        let batches = self.batches.load(Ordering::Acquire);
        SamplerReport {
            scans: self.scans.load(Ordering::Relaxed),
            batches,
            dropped_batches,
            dropped_scans,
            faults: self.faults.load(Ordering::Relaxed),
            reconnects: self.reconnects.load(Ordering::Relaxed),
            stalls: self.stalls.load(Ordering::Relaxed),
            supply_faults: self.supply_faults.load(Ordering::Relaxed),
            supply_v: match self.supply_mv.load(Ordering::Relaxed) {
                0 => None,
                mv => Some(mv as f64 / 1000.0),
            },
            last_fault: self.last_fault.lock().ok().and_then(|m| m.clone()),
        }
    }
}

/// A running sampler thread.
pub struct Sampler {
    pub rx: Receiver<Vec<RawScan>>,
    pub stats: Arc<SamplerStats>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Sampler {
    /// Starts sampling. `open_bus` opens the I²C bus (again after a fault);
    /// `poll` is slept between conversion-status polls.
    pub fn spawn<I2C, F>(
        mut open_bus: F,
        cfg: SenseConfig,
        clock: Arc<dyn Clock>,
        poll: Duration,
    ) -> std::io::Result<Sampler>
    where
        I2C: I2c + Send + 'static,
        F: FnMut() -> Result<I2C, String> + Send + 'static,
    {
        let (tx, rx) = sync_channel(cfg.queue_batches.max(1));
        let stats = Arc::new(SamplerStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (stats.clone(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("eecpp-sampler".into())
            .spawn(move || run(&mut open_bus, &cfg, clock.as_ref(), poll, &tx, &s, &st))?;
        Ok(Sampler { rx, stats, stop, handle: Some(handle) })
    }

    /// Hands the batch receiver to its consumer (a thread of its own);
    /// this handle keeps control of the sampling thread.
    pub fn take_receiver(&mut self) -> Receiver<Vec<RawScan>> {
        std::mem::replace(&mut self.rx, sync_channel(1).1)
    }

    /// Stops the thread and waits for it.
    pub fn stop(mut self) -> SamplerReport {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        self.stats.report()
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

const BACKOFF_MIN: Duration = Duration::from_millis(10);
const BACKOFF_MAX: Duration = Duration::from_secs(1);

fn pause(stop: &AtomicBool, d: Duration) {
    // Sleep in slices so a stop request is honoured quickly.
    let mut left = d;
    while !left.is_zero() && !stop.load(Ordering::Relaxed) {
        let step = left.min(Duration::from_millis(20));
        std::thread::sleep(step);
        left -= step;
    }
}

/// Reads the supply ADC every `every_scans` scans, on its own handle of the
/// shared bus.
struct SupplyReader<I2C: I2c> {
    cfg: SupplyAdcConfig,
    data_rate_sps: u32,
    adc: Option<CurrentAdc<RcDevice<I2C>>>,
    last: Option<f64>,
    countdown: u32,
    /// Scans to wait after a failure: doubles up to 64 × `every_scans`.
    retry_after: u32,
}

impl<I2C: I2c> SupplyReader<I2C> {
    fn new(cfg: SupplyAdcConfig, data_rate_sps: u32) -> Self {
        let retry_after = cfg.every_scans;
        SupplyReader { cfg, data_rate_sps, adc: None, last: None, countdown: 0, retry_after }
    }

    fn failed(&mut self, stats: &SamplerStats, msg: String) -> Option<f64> {
        stats.supply_fault(msg);
        // Until it reads again, nothing is being measured.
        stats.supply_mv.store(0, Ordering::Relaxed);
        self.countdown = self.retry_after;
        self.retry_after = (self.retry_after.saturating_mul(2)).min(self.cfg.every_scans * 64);
        self.last = None;
        None
    }

    /// The supply to stamp on the next scan, reading it when due.
    fn next(
        &mut self,
        bus: &Rc<RefCell<I2C>>,
        wait: &mut dyn FnMut(),
        stats: &SamplerStats,
    ) -> Option<f64> {
        if self.countdown > 0 {
            self.countdown -= 1;
            return self.last;
        }
        self.countdown = self.cfg.every_scans.saturating_sub(1);
        let at = self.cfg.address;
        if self.adc.is_none() {
            match CurrentAdc::open(
                RcDevice::new(bus.clone()),
                at,
                self.data_rate_sps,
                self.cfg.full_scale_v,
            ) {
                Ok(a) => self.adc = Some(a),
                Err((e, _)) => {
                    return self.failed(stats, format!("supply ADS1115 at {at:#04x}: {e}"));
                }
            }
        }
        let read = self.adc.as_mut().map(|a| a.read(usize::from(self.cfg.channel), wait));
        match read {
            Some(Ok(raw)) => {
                let v = self.cfg.volts(raw);
                if !(SUPPLY_PLAUSIBLE_V.0..=SUPPLY_PLAUSIBLE_V.1).contains(&v) {
                    return self.failed(stats, format!(
                        "supply ADS1115 at {at:#04x} input {} reads {v:.3} V, outside {}–{} V: check the wiring and supply_adc.divider",
                        self.cfg.channel, SUPPLY_PLAUSIBLE_V.0, SUPPLY_PLAUSIBLE_V.1
                    ));
                }
                stats.supply_mv.store((v * 1000.0).round() as u64, Ordering::Relaxed);
                stats.supply_log.ok("supply ADC");
                self.retry_after = self.cfg.every_scans;
                self.last = Some(v);
                self.last
            }
            Some(Err(e)) => {
                self.adc = None;
                self.failed(stats, format!("reading the supply ADS1115 at {at:#04x}: {e}"))
            }
            None => None,
        }
    }
}

/// The longest hold-up before or during a scan that still leaves one
/// unbroken record: 20 scans' conversion time, and at least half a second (a turn's
/// extra power lasts about a second; a longer hole is a gap, not a straight
/// line between its ends).
pub fn stall_limit(data_rate_sps: u32) -> Duration {
    let scan = Duration::from_secs_f64(4.0 / f64::from(data_rate_sps.max(1)));
    (scan * 20).max(STALL_MIN)
}

const STALL_MIN: Duration = Duration::from_millis(500);

/// Tells when the thread was held up past [`stall_limit`] before or during a scan.
struct StallWatch {
    limit: Duration,
    last_end: Option<Duration>,
}

impl StallWatch {
    fn new(data_rate_sps: u32) -> Self {
        StallWatch { limit: stall_limit(data_rate_sps), last_end: None }
    }

    /// A scan ran from `t0` to `t1`: whether a stall came before its end.
    fn held_up(&mut self, t0: Duration, t1: Duration) -> bool {
        let before = t0.saturating_sub(self.last_end.unwrap_or(t0));
        self.last_end = Some(t1);
        before.max(t1.saturating_sub(t0)) > self.limit
    }
}

fn run<I2C: I2c, F: FnMut() -> Result<I2C, String>>(
    open_bus: &mut F,
    cfg: &SenseConfig,
    clock: &dyn Clock,
    poll: Duration,
    tx: &SyncSender<Vec<RawScan>>,
    stats: &SamplerStats,
    stop: &AtomicBool,
) {
    let mut backoff = Backoff(BACKOFF_MIN);
    let mut gap = false;
    let mut first_connect = true;
    let mut wait = || {
        if !poll.is_zero() {
            std::thread::sleep(poll);
        }
    };
    while !stop.load(Ordering::Relaxed) {
        if !first_connect {
            stats.reconnects.fetch_add(1, Ordering::Relaxed);
        }
        first_connect = false;
        let bus = match open_bus() {
            Ok(b) => b,
            Err(m) => {
                stats.fault(format!("cannot open {}: {m}", cfg.bus));
                gap = true;
                backoff.wait(stop);
                continue;
            }
        };
        // Both ADCs talk through handles of one bus, in this thread only.
        let bus = Rc::new(RefCell::new(bus));
        let mut supply = cfg.supply_adc.clone().map(|c| SupplyReader::new(c, cfg.data_rate_sps));
        let mut adc = match CurrentAdc::new(RcDevice::new(bus.clone()), cfg) {
            Ok(a) => a,
            Err((e, _bus)) => {
                stats.fault(format!("ADS1115 at {:#04x} on {}: {e}", cfg.address, cfg.bus));
                gap = true;
                backoff.wait(stop);
                continue;
            }
        };
        let mut batch = Vec::with_capacity(cfg.batch_scans);
        let mut stalls = StallWatch::new(cfg.data_rate_sps);
        while !stop.load(Ordering::Relaxed) {
            let t0 = clock.now();
            match adc.scan(&mut wait) {
                Ok(raw) => {
                    backoff.reset();
                    let t1 = clock.now();
                    let supply_v = supply.as_mut().and_then(|s| s.next(&bus, &mut wait, stats));
                    let t = t0 + (t1.saturating_sub(t0)) / 2;
                    let stalled_before = stalls.held_up(t0, t1);
                    if stalled_before {
                        stats.stalls.fetch_add(1, Ordering::Relaxed);
                    }
                    batch.push(RawScan { t, raw, supply_v, gap_before: gap, stalled_before });
                    gap = false;
                    stats.scans.fetch_add(1, Ordering::Relaxed);
                    stats.adc_log.ok("ADS1115");
                    if batch.len() >= cfg.batch_scans {
                        let full =
                            std::mem::replace(&mut batch, Vec::with_capacity(cfg.batch_scans));
                        match hand_over(tx, full, stats) {
                            Handed::Sent => {}
                            Handed::Dropped => gap = true,
                            Handed::Closed => return,
                        }
                    }
                }
                Err(e) => {
                    stats.fault(format!("reading the ADS1115: {e}"));
                    gap = true;
                    backoff.wait(stop);
                    if matches!(e, AdcError::NoAcknowledge | AdcError::Timeout(_)) {
                        // The device went away: reopen the bus from scratch.
                        drop(adc.release());
                        break;
                    }
                }
            }
        }
    }
}

/// The wait after a fault, doubling up to [`BACKOFF_MAX`] while faults go on.
struct Backoff(Duration);

impl Backoff {
    fn wait(&mut self, stop: &AtomicBool) {
        pause(stop, self.0);
        self.0 = (self.0 * 2).min(BACKOFF_MAX);
    }

    fn reset(&mut self) {
        self.0 = BACKOFF_MIN;
    }
}

enum Handed {
    Sent,
    /// The queue was full: the batch is lost (counted) and the next scan marks the gap.
    Dropped,
    /// Nobody reads any more.
    Closed,
}

/// Hands a full batch to the ingest thread without blocking.
fn hand_over(tx: &SyncSender<Vec<RawScan>>, full: Vec<RawScan>, stats: &SamplerStats) -> Handed {
    match tx.try_send(full) {
        Ok(()) => {
            stats.batches.fetch_add(1, Ordering::Release);
            Handed::Sent
        }
        Err(TrySendError::Full(lost)) => {
            stats.dropped_batches.fetch_add(1, Ordering::Release);
            stats.dropped_scans.fetch_add(lost.len() as u64, Ordering::Release);
            Handed::Dropped
        }
        Err(TrySendError::Disconnected(_)) => Handed::Closed,
    }
}
