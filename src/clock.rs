//! One notion of time for everything that samples or schedules: a
//! monotonic clock that tests and the simulator can replace.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A monotonic clock.
pub trait Clock: Send + Sync {
    /// Time since the clock's own epoch.
    fn now(&self) -> Duration;
}

/// The real monotonic clock.
pub struct MonotonicClock {
    epoch: Instant,
}

impl MonotonicClock {
    pub fn new() -> Arc<Self> {
        Arc::new(MonotonicClock { epoch: Instant::now() })
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }
}

/// A clock that only moves when told to.
#[derive(Default)]
pub struct ManualClock {
    us: AtomicU64,
}

impl ManualClock {
    pub fn new() -> Arc<Self> {
        Arc::new(ManualClock::default())
    }
    pub fn advance(&self, d: Duration) {
        self.us.fetch_add(d.as_micros() as u64, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_micros(self.us.load(Ordering::SeqCst))
    }
}

/// Real time sped up (or slowed down) by a factor: the simulator's clock.
pub struct ScaledClock {
    epoch: Instant,
    scale: f64,
}

impl ScaledClock {
    pub fn new(scale: f64) -> Arc<Self> {
        Arc::new(ScaledClock {
            epoch: Instant::now(),
            scale: if scale > 0.0 { scale } else { 1.0 },
        })
    }
    pub fn scale(&self) -> f64 {
        self.scale
    }
}

impl Clock for ScaledClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed().mul_f64(self.scale)
    }
}

/// The autopilot's own clock (its `time_boot_ms`), followed from the
/// messages that carry it: the daemon's time base when the autopilot runs
/// faster than real time (ArduPilot SITL with `--speedup`), where energy
/// integrated over the companion's clock would be off by the speed-up. On
/// a real vehicle both clocks agree to a few ppm.
///
/// Between messages the clock runs on at the measured rate of the
/// autopilot's clock against the local one; it never goes backwards, and an
/// autopilot reboot (its clock restarting) continues from where it was.
/// Before the first message it runs at real time.
#[derive(Debug)]
pub struct AutopilotClock {
    epoch: Instant,
    state: std::sync::Mutex<FollowState>,
}

#[derive(Clone, Copy, Debug)]
struct FollowState {
    /// Our time (µs) at the last observation, and the local instant of it.
    at_us: f64,
    at: Option<Instant>,
    /// The last `time_boot_ms` seen and the offset from it to our time (µs).
    boot_ms: Option<u32>,
    offset_us: f64,
    /// Autopilot seconds per local second.
    rate: f64,
    /// Start of the present rate window: (local instant, boot ms).
    window: Option<(Instant, u32)>,
    /// The largest time handed out (µs), so time never goes back.
    issued_us: f64,
}

/// A reboot is a boot clock this much behind the last one (ms).
const REBOOT_MS: u32 = 3_000;

impl AutopilotClock {
    pub fn new() -> Arc<Self> {
        Arc::new(AutopilotClock {
            epoch: Instant::now(),
            state: std::sync::Mutex::new(FollowState {
                at_us: 0.0,
                at: None,
                boot_ms: None,
                offset_us: 0.0,
                rate: 1.0,
                window: None,
                issued_us: 0.0,
            }),
        })
    }

    /// Autopilot seconds per local second, as last measured.
    pub fn rate(&self) -> f64 {
        self.state.lock().map_or(1.0, |s| s.rate)
    }

    /// A message stamped `boot_ms` by the autopilot has just arrived.
    pub fn observe(&self, boot_ms: u32) {
        let now = Instant::now();
        let Ok(mut s) = self.state.lock() else { return };
        let projected = s.project(now, self.epoch).max(s.issued_us);
        match s.boot_ms {
            None => {
                s.offset_us = projected - f64::from(boot_ms) * 1e3;
                s.window = Some((now, boot_ms));
            }
            Some(last) if boot_ms.saturating_add(REBOOT_MS) < last => {
                // The autopilot restarted: carry on from here.
                s.offset_us = projected - f64::from(boot_ms) * 1e3;
                s.window = Some((now, boot_ms));
            }
            Some(last) if boot_ms <= last => return,
            Some(_) => {}
        }
        if let Some((t0, b0)) = s.window {
            let local = now.duration_since(t0).as_secs_f64();
            if local >= 2.0 && boot_ms > b0 {
                let measured = f64::from(boot_ms - b0) / 1e3 / local;
                s.rate = measured.clamp(0.01, 1000.0);
                s.window = Some((now, boot_ms));
            }
        }
        s.boot_ms = Some(boot_ms);
        // The offset stays fixed between reboots, so our time tracks the
        // autopilot's without drifting; `now` holds rather than go back when
        // an extrapolation ran ahead of the next stamp.
        s.at_us = f64::from(boot_ms) * 1e3 + s.offset_us;
        s.at = Some(now);
    }
}

impl FollowState {
    /// Our time at local instant `now`, extrapolated from the last observation.
    fn project(&self, now: Instant, epoch: Instant) -> f64 {
        match self.at {
            Some(at) => {
                // Extrapolate at most a second of local time past the last stamp.
                let local = now.saturating_duration_since(at).as_secs_f64().min(1.0);
                self.at_us + local * 1e6 * self.rate
            }
            None => now.duration_since(epoch).as_secs_f64() * 1e6,
        }
    }
}

impl Clock for AutopilotClock {
    fn now(&self) -> Duration {
        let now = Instant::now();
        let Ok(mut s) = self.state.lock() else { return self.epoch.elapsed() };
        let t = s.project(now, self.epoch).max(s.issued_us);
        s.issued_us = t;
        Duration::from_micros(t as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_autopilot_clock_follows_boot_time_and_survives_a_reboot() {
        let c = AutopilotClock::new();
        c.observe(10_000);
        let t0 = c.now();
        // Five autopilot seconds pass in a few milliseconds of ours (a fast SITL).
        std::thread::sleep(Duration::from_millis(5));
        c.observe(15_000);
        let t1 = c.now();
        let d = (t1 - t0).as_secs_f64();
        assert!((d - 5.0).abs() < 0.05, "followed the boot clock: {d} s");
        // A reboot: the boot clock restarts near zero; our time goes on.
        c.observe(200);
        let t2 = c.now();
        assert!(t2 >= t1);
        c.observe(1_200);
        let t3 = c.now();
        assert!(((t3 - t2).as_secs_f64() - 1.0).abs() < 0.05, "{:?}", t3 - t2);
        // Late, out-of-order stamps are ignored; time never goes back.
        c.observe(1_100);
        assert!(c.now() >= t3);
    }
}
