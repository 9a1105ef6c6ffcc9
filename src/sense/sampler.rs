//! The sampler: a dedicated OS thread (I²C is blocking) that scans the four
//! channels as fast as the ADC allows, stamps each scan with the monotonic
//! clock and hands batches over a bounded channel. It never waits for the
//! consumer — a full queue drops the batch and counts it — and it never
//! gives up: a bus error or a missing device is counted, reported, retried
//! with backoff (10 ms doubling to 1 s, the bus reopened), and the first
//! scan after it carries a gap mark.

use super::adc::{AdcError, CurrentAdc};
use super::config::SenseConfig;
use crate::clock::Clock;
use embedded_hal::i2c::I2c;
use serde::Serialize;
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
    /// Scans were lost just before this one (fault or full queue).
    pub gap_before: bool,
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
    last_fault: Mutex<Option<String>>,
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
    pub last_fault: Option<String>,
}

impl SamplerStats {
    fn fault(&self, msg: String) {
        self.faults.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut m) = self.last_fault.lock() {
            *m = Some(msg);
        }
    }

    pub fn report(&self) -> SamplerReport {
        SamplerReport {
            scans: self.scans.load(Ordering::Relaxed),
            batches: self.batches.load(Ordering::Relaxed),
            dropped_batches: self.dropped_batches.load(Ordering::Relaxed),
            dropped_scans: self.dropped_scans.load(Ordering::Relaxed),
            faults: self.faults.load(Ordering::Relaxed),
            reconnects: self.reconnects.load(Ordering::Relaxed),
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

fn run<I2C: I2c, F: FnMut() -> Result<I2C, String>>(
    open_bus: &mut F,
    cfg: &SenseConfig,
    clock: &dyn Clock,
    poll: Duration,
    tx: &SyncSender<Vec<RawScan>>,
    stats: &SamplerStats,
    stop: &AtomicBool,
) {
    let mut backoff = BACKOFF_MIN;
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
                pause(stop, backoff);
                backoff = (backoff * 2).min(BACKOFF_MAX);
                continue;
            }
        };
        let mut adc = match CurrentAdc::new(bus, cfg) {
            Ok(a) => a,
            Err((e, _bus)) => {
                stats.fault(format!("ADS1115 at {:#04x} on {}: {e}", cfg.address, cfg.bus));
                gap = true;
                pause(stop, backoff);
                backoff = (backoff * 2).min(BACKOFF_MAX);
                continue;
            }
        };
        let mut batch = Vec::with_capacity(cfg.batch_scans);
        while !stop.load(Ordering::Relaxed) {
            let t0 = clock.now();
            match adc.scan(&mut wait) {
                Ok(raw) => {
                    backoff = BACKOFF_MIN;
                    let t1 = clock.now();
                    batch.push(RawScan {
                        t: t0 + (t1.saturating_sub(t0)) / 2,
                        raw,
                        gap_before: gap,
                    });
                    gap = false;
                    stats.scans.fetch_add(1, Ordering::Relaxed);
                    if batch.len() >= cfg.batch_scans {
                        let full =
                            std::mem::replace(&mut batch, Vec::with_capacity(cfg.batch_scans));
                        match tx.try_send(full) {
                            Ok(()) => {
                                stats.batches.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(TrySendError::Full(lost)) => {
                                stats.dropped_batches.fetch_add(1, Ordering::Relaxed);
                                stats.dropped_scans.fetch_add(lost.len() as u64, Ordering::Relaxed);
                                gap = true;
                            }
                            Err(TrySendError::Disconnected(_)) => return,
                        }
                    }
                }
                Err(e) => {
                    stats.fault(format!("reading the ADS1115: {e}"));
                    gap = true;
                    pause(stop, backoff);
                    backoff = (backoff * 2).min(BACKOFF_MAX);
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
