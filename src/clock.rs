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
