//! Maps the autopilot's timestamps (`time_boot_ms`) onto the daemon's clock,
//! so a position is placed in time by when the autopilot measured it, not by
//! when a busy companion computer got round to reading it.
//!
//! Each message gives `receipt − boot`, the true offset plus that message's
//! latency; the smallest recent value is the best estimate of the offset.
//! The estimate follows new minima at once and may rise by at most
//! [`DRIFT`] of the elapsed autopilot time (crystals drift apart by tens of
//! ppm), and starts again when the autopilot reboots (its clock goes back)
//! or the estimate is more than [`MAX_LATENCY`] behind.
//!
//! Messages without a timestamp (MISSION_ITEM_REACHED, MISSION_CURRENT) are
//! placed by the timed position read before them: see [`untimed_event_at`].

use std::time::Duration;

/// How fast the offset may rise, as a share of elapsed autopilot time (1000 ppm).
pub const DRIFT: f64 = 1e-3;
/// A message later than this after its estimated send time restarts the estimate.
pub const MAX_LATENCY: Duration = Duration::from_secs(1);

/// The running offset estimate.
#[derive(Clone, Copy, Debug, Default)]
pub struct BootClock {
    state: Option<(i64, u32)>,
}

impl BootClock {
    pub fn new() -> Self {
        Self::default()
    }

    /// The daemon-clock time at which the autopilot stamped `boot_ms`,
    /// given that the message arrived at `receipt`. Never later than `receipt`.
    pub fn map(&mut self, boot_ms: u32, receipt: Duration) -> Duration {
        let receipt_us = receipt.as_micros() as i64;
        let sample = receipt_us - i64::from(boot_ms) * 1000;
        let offset = match self.state {
            Some((o, last_ms)) if boot_ms >= last_ms => {
                let creep = (f64::from(boot_ms - last_ms) * 1000.0 * DRIFT) as i64;
                let o = (o + creep).min(sample);
                if sample - o > MAX_LATENCY.as_micros() as i64 { sample } else { o }
            }
            _ => sample,
        };
        self.state = Some((offset, boot_ms));
        let t = (i64::from(boot_ms) * 1000 + offset).clamp(0, receipt_us);
        Duration::from_micros(t as u64)
    }
}

/// An untimed message was sent after the position read before it and
/// before the next (10 Hz); read later than this after that position, the
/// daemon was busy, and it is placed this long after the position.
pub const EVENT_AFTER_POSITION: Duration = Duration::from_millis(250);

/// When an untimed message read at `receipt` happened, given when the
/// position read just before it was measured: its receipt, unless that came
/// more than [`EVENT_AFTER_POSITION`] after the position (a backlog read
/// late) — then that long after the position. Positions that stopped for
/// over [`MAX_LATENCY`] bound nothing: the receipt it is.
pub fn untimed_event_at(receipt: Duration, last_position: Option<Duration>) -> Duration {
    match last_position {
        Some(p) if receipt > p + EVENT_AFTER_POSITION && receipt - p <= MAX_LATENCY => {
            p + EVENT_AFTER_POSITION
        }
        _ => receipt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_least_delayed_message_sets_the_offset() {
        let mut c = BootClock::new();
        // The autopilot booted 5 s before the daemon's zero; latencies vary 1..40 ms.
        let lat = [40, 3, 25, 1, 30, 12, 35, 2];
        let mut worst = 0i64;
        for (k, l) in lat.iter().cycle().take(40).enumerate() {
            let boot_ms = 5_000 + 200 * k as u32;
            let sent_us = i64::from(boot_ms - 5_000) * 1000;
            let receipt = Duration::from_micros((sent_us + l * 1000) as u64);
            let t = c.map(boot_ms, receipt).as_micros() as i64;
            if k >= 4 {
                worst = worst.max((t - sent_us).abs());
            }
        }
        // Once the 1 ms message has been seen, every stamp is within its 1 ms
        // plus the drift allowance accrued until the next one (8 × 200 µs),
        // whereas receipt times are up to 40 ms off.
        assert!(worst <= 2_600, "worst error {worst} µs");
    }

    #[test]
    fn a_reboot_or_a_stale_estimate_starts_again() {
        let mut c = BootClock::new();
        assert_eq!(c.map(10_000, Duration::from_secs(20)), Duration::from_secs(20));
        // Reboot: the autopilot's clock restarts.
        assert_eq!(c.map(500, Duration::from_secs(30)), Duration::from_secs(30));
        // Messages stop for a minute and come back 2 s late: re-estimated, never in the future.
        let t = c.map(600, Duration::from_secs(32));
        assert!(t <= Duration::from_secs(32));
        assert_eq!(t, Duration::from_secs(32));
    }

    #[test]
    fn an_event_read_late_is_placed_after_the_position_before_it() {
        let ms = Duration::from_millis;
        // Read promptly: its receipt.
        assert_eq!(untimed_event_at(ms(1_080), Some(ms(1_000))), ms(1_080));
        assert_eq!(untimed_event_at(ms(1_250), Some(ms(1_000))), ms(1_250));
        // Read 0.7 s late behind a backlog: just after the position before it.
        assert_eq!(untimed_event_at(ms(1_700), Some(ms(1_000))), ms(1_250));
        // Positions stopped long ago, or never came: nothing to go by.
        assert_eq!(untimed_event_at(ms(2_500), Some(ms(1_000))), ms(2_500));
        assert_eq!(untimed_event_at(ms(700), None), ms(700));
    }
}
