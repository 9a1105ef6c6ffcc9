//! Which energy source feeds the flight: the ADS1115 (four motor currents)
//! or the autopilot's battery monitor (BATTERY_STATUS / SYS_STATUS), per
//! `[sense] source`. With `auto` the ADC is used while it delivers, the
//! autopilot takes over as soon as the ADC fails (the sampler counts a
//! failed read, or delivers nothing for a second), and the ADC takes back
//! once it has delivered for [`RECOVER_US`] without a break.
//!
//! A pure state machine over timestamped samples (no threads, no clock of
//! its own): the ingest thread hands it every sample of both sources and
//! writes what it returns. The series it returns is time-ordered; the first
//! sample after a change of source carries a gap mark and a reason, so the
//! energy between the sources is never bridged silently. Samples of a
//! source not in use are kept for a few seconds, so a switch starts from
//! where the old source stopped, not from when the switch was noticed.

use crate::sense::SourceMode;
use crate::store::{EnergySource, SampleRecord, flag};
use std::collections::VecDeque;

/// The ADC is back once it has delivered this long without a break (µs).
pub const RECOVER_US: u64 = 1_000_000;
/// The autopilot's battery monitor counts as present while its newest
/// sample is younger than this (µs); it is asked for at 10 Hz.
pub const AUTOPILOT_STALE_US: u64 = 1_500_000;
/// Samples of each source kept for a switch (µs).
const KEEP_US: u64 = 5_000_000;
/// With `auto`, how long after the first sample of either source the ADC
/// may take to deliver its first batch before the autopilot is used (µs).
pub const START_GRACE_US: u64 = 3_000_000;

/// A sample to log, and the reason when it starts a new stretch.
#[derive(Clone, Debug, PartialEq)]
pub struct Used {
    pub sample: SampleRecord,
    pub gap: Option<String>,
}

/// A change of the source in use.
#[derive(Clone, Debug, PartialEq)]
pub struct Switch {
    pub from: Option<EnergySource>,
    pub to: Option<EnergySource>,
    pub why: String,
}

/// The state of the source choice.
#[derive(Debug)]
pub struct SourceSwitch {
    mode: SourceMode,
    active: Option<EnergySource>,
    /// The ADC failed (a read error, or silence) after its newest sample.
    adc_failed: bool,
    adc: VecDeque<SampleRecord>,
    autopilot: VecDeque<SampleRecord>,
    /// Start of the present unbroken run of ADC samples.
    adc_run_from: Option<u64>,
    adc_seen: bool,
    last_used_us: Option<u64>,
    /// The reason the next sample logged starts a new stretch.
    pending_gap: Option<String>,
    /// The first sample of either source (for the start grace).
    first_us: Option<u64>,
}

impl SourceSwitch {
    pub fn new(mode: SourceMode) -> Self {
        SourceSwitch {
            mode,
            adc_failed: false,
            active: None,
            adc: VecDeque::new(),
            autopilot: VecDeque::new(),
            adc_run_from: None,
            adc_seen: false,
            last_used_us: None,
            pending_gap: None,
            first_us: None,
        }
    }

    /// The source in use.
    pub fn active(&self) -> Option<EnergySource> {
        self.active
    }

    /// Whether the ADC has ever delivered.
    pub fn adc_seen(&self) -> bool {
        self.adc_seen
    }

    fn note_first(&mut self, t_us: u64) {
        if self.first_us.is_none() {
            self.first_us = Some(t_us);
        }
    }

    fn keep(q: &mut VecDeque<SampleRecord>, s: SampleRecord) {
        if q.back().is_some_and(|l| s.t_us <= l.t_us) {
            return;
        }
        q.push_back(s);
        while q.front().is_some_and(|f| f.t_us + KEEP_US < s.t_us) {
            q.pop_front();
        }
    }

    fn pass(&mut self, s: SampleRecord, source: EnergySource) -> Vec<Used> {
        if self.active != Some(source) {
            return Vec::new();
        }
        self.emit(s).into_iter().collect()
    }

    /// Logs one sample of the source in use (after the last one logged).
    fn emit(&mut self, mut sample: SampleRecord) -> Option<Used> {
        if self.last_used_us.is_some_and(|t| sample.t_us <= t) {
            return None;
        }
        self.last_used_us = Some(sample.t_us);
        let gap = self.pending_gap.take();
        if gap.is_some() {
            sample.flags |= flag::GAP_BEFORE;
        }
        Some(Used { sample, gap })
    }

    /// A converted ADC scan.
    pub fn adc(&mut self, s: SampleRecord) -> Vec<Used> {
        if s.gap_before() || self.adc_failed || self.adc_run_from.is_none() {
            self.adc_run_from = Some(s.t_us);
        }
        self.adc_failed = false;
        self.adc_seen = true;
        self.note_first(s.t_us);
        Self::keep(&mut self.adc, s);
        self.pass(s, EnergySource::Ads1115)
    }

    /// A sample of the autopilot's battery monitor.
    pub fn autopilot(&mut self, s: SampleRecord) -> Vec<Used> {
        self.note_first(s.t_us);
        Self::keep(&mut self.autopilot, s);
        self.pass(s, EnergySource::Autopilot)
    }

    /// The ADC failed: a read error, or nothing delivered for too long. It
    /// counts as failed until its next sample.
    pub fn adc_fault(&mut self) {
        self.adc_failed = true;
    }

    /// Whether the ADC is delivering.
    pub fn adc_ok(&self) -> bool {
        self.adc_seen && !self.adc_failed
    }

    fn adc_recovered(&self) -> bool {
        self.adc_ok()
            && match (self.adc_run_from, self.adc.back()) {
                (Some(from), Some(last)) => last.t_us.saturating_sub(from) >= RECOVER_US,
                _ => false,
            }
    }

    fn autopilot_fresh(&self, now_us: u64) -> bool {
        self.autopilot.back().is_some_and(|l| now_us.saturating_sub(l.t_us) <= AUTOPILOT_STALE_US)
    }

    /// Looks at the time: switches when a source stopped or came back.
    /// Returns the samples to log from the new source and the switch.
    pub fn tick(&mut self, now_us: u64) -> (Vec<Used>, Option<Switch>) {
        let adc_ok = self.adc_ok();
        let ap_ok = self.autopilot_fresh(now_us);
        let want = match self.mode {
            SourceMode::Ads1115 => adc_ok.then_some(EnergySource::Ads1115),
            SourceMode::Autopilot => ap_ok.then_some(EnergySource::Autopilot),
            SourceMode::Auto => match self.active {
                Some(EnergySource::Ads1115) if adc_ok => Some(EnergySource::Ads1115),
                Some(EnergySource::Autopilot) if self.adc_recovered() => {
                    Some(EnergySource::Ads1115)
                }
                Some(EnergySource::Autopilot) if ap_ok => Some(EnergySource::Autopilot),
                _ if adc_ok && (self.active.is_none() || !ap_ok) => Some(EnergySource::Ads1115),
                // At start the ADC's first batch may come after the autopilot's first report.
                None if !self.adc_seen
                    && self.first_us.is_some_and(|f| now_us < f + START_GRACE_US) =>
                {
                    None
                }
                _ if ap_ok => Some(EnergySource::Autopilot),
                _ => None,
            },
        };
        if want == self.active {
            return (Vec::new(), None);
        }
        let why = match (self.active, want) {
            (Some(EnergySource::Ads1115), _) => "the ADC failed".to_string(),
            (_, Some(EnergySource::Ads1115)) if self.active.is_some() => {
                format!("the ADC is back ({} s without a break)", RECOVER_US as f64 / 1e6)
            }
            (Some(EnergySource::Autopilot), None) => {
                "the autopilot's battery monitor stopped reporting".to_string()
            }
            (None, Some(s)) => format!("{} delivering", s.name()),
            _ => "source changed".to_string(),
        };
        let switch = Switch { from: self.active, to: want, why: why.clone() };
        self.active = want;
        if self.last_used_us.is_some() {
            self.pending_gap =
                Some(format!("energy source {}: {why}", want.map_or("none", EnergySource::name)));
        }
        let queue: Vec<SampleRecord> = match want {
            Some(EnergySource::Ads1115) => self.adc.iter().copied().collect(),
            Some(EnergySource::Autopilot) => self.autopilot.iter().copied().collect(),
            None => return (Vec::new(), Some(switch)),
        };
        let out = queue.into_iter().filter_map(|s| self.emit(s)).collect();
        (out, Some(switch))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adc(t_ms: u64, w: f64) -> SampleRecord {
        SampleRecord::new(t_ms * 1000, [w / 20.0 / 4.0; 4], 20.0, flag::VOLTS_MEASURED)
    }
    fn ap(t_ms: u64, w: f64) -> SampleRecord {
        SampleRecord::autopilot(t_ms * 1000, w / 20.0, 20.0, 0)
    }

    /// Runs both sources: ADC every 5 ms except in `adc_off` (ms), where
    /// the sampler reports a failed read every 10 ms; autopilot every 100 ms.
    fn run(
        mode: SourceMode,
        adc_off: std::ops::Range<u64>,
        until_ms: u64,
    ) -> (Vec<Used>, Vec<Switch>) {
        let mut s = SourceSwitch::new(mode);
        let (mut used, mut switches) = (Vec::new(), Vec::new());
        for t in (0..until_ms).step_by(5) {
            if !adc_off.contains(&t) {
                let mut sample = adc(t, 400.0);
                if t == adc_off.end && t > 0 {
                    sample.flags |= flag::GAP_BEFORE;
                }
                used.extend(s.adc(sample));
            } else if t % 10 == 0 {
                s.adc_fault();
            }
            if t % 100 == 0 {
                used.extend(s.autopilot(ap(t, 412.0)));
            }
            if t % 10 == 0 {
                let (u, sw) = s.tick(t * 1000);
                used.extend(u);
                switches.extend(sw);
            }
        }
        (used, switches)
    }

    #[test]
    fn auto_falls_back_within_a_second_marks_the_gap_and_returns() {
        let (used, switches) = run(SourceMode::Auto, 3000..6000, 9000);
        assert!(used.windows(2).all(|w| w[0].sample.t_us < w[1].sample.t_us), "time-ordered");
        let to: Vec<_> = switches.iter().map(|s| s.to).collect();
        assert_eq!(
            to,
            vec![
                Some(EnergySource::Ads1115),
                Some(EnergySource::Autopilot),
                Some(EnergySource::Ads1115)
            ]
        );
        // The autopilot's samples take over right after the last ADC scan...
        let first_ap =
            used.iter().position(|u| u.sample.source() == EnergySource::Autopilot).unwrap();
        let last_adc = &used[first_ap - 1].sample;
        assert_eq!(last_adc.t_us, 2_995_000);
        assert_eq!(used[first_ap].sample.t_us, 3_000_000);
        // ...as soon as the failure is counted (a tick later), not after a timeout.
        assert!(switches[1].why.contains("failed"), "{:?}", switches[1]);
        assert!(used[first_ap].sample.gap_before() && used[first_ap].gap.is_some());
        // ...and the ADC back after a second of unbroken scans.
        let back =
            used.iter().rposition(|u| u.sample.source() == EnergySource::Autopilot).unwrap() + 1;
        assert!(used[back].sample.gap_before());
        let t = used[back].sample.t_us;
        assert!((7_000_000..=7_020_000).contains(&t), "ADC again from {t} µs");
        // The whole time is covered but for the two switch gaps.
        let gaps = used.iter().filter(|u| u.sample.gap_before()).count();
        assert_eq!(gaps, 2);
    }

    #[test]
    fn fixed_sources_never_switch() {
        let (used, switches) = run(SourceMode::Ads1115, 3000..6000, 9000);
        assert!(used.iter().all(|u| u.sample.source() == EnergySource::Ads1115));
        assert_eq!(switches.iter().filter(|s| s.to.is_none()).count(), 1, "the ADC stopped");
        let (used, _) = run(SourceMode::Autopilot, 0..0, 3000);
        assert!(used.iter().all(|u| u.sample.source() == EnergySource::Autopilot));
        assert_eq!(used.len(), 30);
    }

    #[test]
    fn without_an_adc_auto_uses_the_autopilot_after_the_start_grace() {
        let (used, switches) = run(SourceMode::Auto, 0..10_000, 5000);
        assert_eq!(switches.len(), 1);
        assert_eq!(switches[0].to, Some(EnergySource::Autopilot));
        // From its first sample on (kept while the ADC was awaited), no gap.
        assert_eq!(used.first().map(|u| u.sample.t_us), Some(0));
        assert!(
            used.iter().all(|u| u.sample.source() == EnergySource::Autopilot && u.gap.is_none())
        );
    }

    #[test]
    fn at_start_a_late_adc_is_waited_for() {
        // The autopilot reports from 0 ms, the ADC's first batch lands at 200 ms.
        let mut s = SourceSwitch::new(SourceMode::Auto);
        let mut switches = Vec::new();
        for t in (0..2000).step_by(5) {
            if t >= 200 {
                s.adc(adc(t, 400.0));
            }
            if t % 100 == 0 {
                s.autopilot(ap(t, 412.0));
            }
            switches.extend(s.tick(t * 1000).1);
        }
        assert_eq!(switches.len(), 1, "{switches:?}");
        assert_eq!(switches[0].to, Some(EnergySource::Ads1115));
    }
}
