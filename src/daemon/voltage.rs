//! The battery voltage over the last seconds, as the autopilot reported it
//! (SYS_STATUS), so each current sample is turned into power with the
//! voltage of its own moment. A 6S pack sags by about a volt between cruise
//! and a hard turn; a single "latest voltage" read once per batch of
//! samples would price a turn at the cruise voltage.

use std::collections::VecDeque;
use std::sync::Mutex;

const KEEP: usize = 512;

/// (time µs on the daemon clock, volts), oldest first.
#[derive(Debug, Default)]
pub struct VoltageTrack {
    inner: Mutex<VecDeque<(u64, f64)>>,
}

impl VoltageTrack {
    pub fn new() -> Self {
        Self::default()
    }

    /// A report of `volts` received at `t_us`; non-physical values are ignored.
    pub fn push(&self, t_us: u64, volts: f64) {
        if !(volts.is_finite() && volts > 1.0) {
            return;
        }
        if let Ok(mut q) = self.inner.lock() {
            if q.back().is_some_and(|&(t, _)| t_us < t) {
                return;
            }
            q.push_back((t_us, volts));
            if q.len() > KEEP {
                q.pop_front();
            }
        }
    }

    /// The voltage in force at `t_us`: the last report at or before it (the
    /// oldest one kept for earlier times), or `None` before any report.
    pub fn at(&self, t_us: u64) -> Option<f64> {
        let q = self.inner.lock().ok()?;
        let after = q.partition_point(|&(t, _)| t <= t_us);
        match after {
            0 => q.front().map(|&(_, v)| v),
            k => Some(q[k - 1].1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_moment_gets_its_own_voltage() {
        let v = VoltageTrack::new();
        assert_eq!(v.at(5), None);
        v.push(100, 22.0);
        v.push(200, 21.2);
        v.push(150, 30.0); // out of order: ignored
        v.push(300, f64::NAN);
        assert_eq!(v.at(50), Some(22.0));
        assert_eq!(v.at(100), Some(22.0));
        assert_eq!(v.at(199), Some(22.0));
        assert_eq!(v.at(250), Some(21.2));
        assert_eq!(v.at(10_000), Some(21.2));
    }
}
