//! What the journal hears of a failing ADC: the onset at once, then at
//! most one "still failing" line per [`REPEAT`] (with how many faults were
//! not logged), and the recovery with the outage's length and fault count.
//! A loose connector that fails 100 times a second must not flood the
//! journal, nor stay silent. Pure: the caller passes the time.

use std::time::{Duration, Instant};

/// The shortest time between two "still failing" lines.
pub const REPEAT: Duration = Duration::from_secs(30);

/// A line to log.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultLine {
    /// The first fault after healthy readings.
    Onset { message: String },
    /// Still failing: faults since the onset, the latest message.
    Ongoing { faults: u64, for_s: f64, message: String },
    /// Readings good again.
    Recovered { faults: u64, for_s: f64 },
}

/// The state of one device's fault reporting.
#[derive(Debug, Default)]
pub struct FaultLog {
    onset: Option<Instant>,
    faults: u64,
    last_line: Option<Instant>,
}

impl FaultLog {
    /// A fault at `now`: the line to log, if any.
    pub fn fault(&mut self, now: Instant, message: &str) -> Option<FaultLine> {
        self.faults += 1;
        let Some(onset) = self.onset else {
            self.onset = Some(now);
            self.faults = 1;
            self.last_line = Some(now);
            return Some(FaultLine::Onset { message: message.to_string() });
        };
        if self.last_line.is_some_and(|t| now.duration_since(t) < REPEAT) {
            return None;
        }
        self.last_line = Some(now);
        Some(FaultLine::Ongoing {
            faults: self.faults,
            for_s: now.duration_since(onset).as_secs_f64(),
            message: message.to_string(),
        })
    }

    /// A good reading at `now`: the recovery line after an outage.
    pub fn ok(&mut self, now: Instant) -> Option<FaultLine> {
        let onset = self.onset.take()?;
        self.last_line = None;
        Some(FaultLine::Recovered {
            faults: std::mem::take(&mut self.faults),
            for_s: now.duration_since(onset).as_secs_f64(),
        })
    }

    /// Whether a fault is in progress (a good reading would end it).
    pub fn failing(&self) -> bool {
        self.onset.is_some()
    }
}

/// Writes `line` to the log for `device` ("ADS1115", "supply ADC").
pub fn emit(device: &str, line: &FaultLine) {
    match line {
        FaultLine::Onset { message } => {
            tracing::warn!(device, error = %message, "ADC fault: samples are missing from now on")
        }
        FaultLine::Ongoing { faults, for_s, message } => tracing::warn!(
            device,
            faults,
            for_s = format_args!("{for_s:.0}"),
            error = %message,
            "ADC still failing"
        ),
        FaultLine::Recovered { faults, for_s } => tracing::info!(
            device,
            faults,
            for_s = format_args!("{for_s:.1}"),
            "ADC answering again; the outage is a gap in the log"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn onset_then_one_line_per_period_then_recovery() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut log = FaultLog::default();
        assert_eq!(log.ok(at(0)), None, "healthy readings say nothing");
        assert_eq!(log.fault(at(10), "NACK"), Some(FaultLine::Onset { message: "NACK".into() }));
        // A fault every 10 ms for a minute: two more lines, not 6,000.
        let lines: Vec<_> = (2..=6000).filter_map(|i| log.fault(at(10 * i), "NACK")).collect();
        assert_eq!(lines.len(), 1, "{lines:?}");
        match &lines[0] {
            FaultLine::Ongoing { faults, for_s, .. } => {
                assert_eq!(*faults, 3001);
                assert!((for_s - 30.0).abs() < 0.02, "{for_s}");
            }
            other => panic!("{other:?}"),
        }
        assert!(log.failing());
        match log.ok(at(60_010)) {
            Some(FaultLine::Recovered { faults, for_s }) => {
                assert_eq!(faults, 6000);
                assert!((for_s - 60.0).abs() < 0.01);
            }
            other => panic!("{other:?}"),
        }
        assert!(!log.failing());
        assert_eq!(log.ok(at(60_020)), None);
        assert!(matches!(log.fault(at(60_030), "again"), Some(FaultLine::Onset { .. })));
    }
}
