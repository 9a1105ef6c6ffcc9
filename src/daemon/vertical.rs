//! The energy of a flight's take-off and landing, which the paper's model
//! (λ per metre, γ per degree of horizontal flight) leaves out. By default
//! (`[model] vertical = "lambda"`) they are charged at λ per metre climbed
//! or descended, as the paper's model would. With `"measured"` they are
//! learned from the `climb` and `landing` records of recent flights — kJ per
//! metre of take-off height and per metre of height lost from the last
//! waypoint to touchdown (an RTL with its climb to RTL_ALT, its hover and
//! its slow final descent included) — the median of the last few flights.
//! Plans never depend on it (every tour climbs and lands once); whole-flight
//! predictions and the reserve do.

use crate::energy::EnergyModel;
use crate::store::SegmentRecord;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How take-off and landing are charged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VerticalMode {
    /// λ per metre, as the paper's model would.
    #[default]
    Lambda,
    /// Learned from recent flights' take-offs and landings (λ until there are any).
    Measured,
}

/// Heights below this (m) teach nothing about the vertical cost.
const MIN_HEIGHT_M: f64 = 2.0;
/// Flights remembered.
const KEEP: usize = 5;

/// kJ per metre for take-off and landing.
#[derive(Clone, Debug, Default, Serialize)]
pub struct VerticalModel {
    pub mode: VerticalMode,
    climb: VecDeque<f64>,
    landing: VecDeque<f64>,
}

/// What the vertical terms are now, as shown in the status.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct VerticalTerms {
    pub climb_kj_per_m: f64,
    pub landing_kj_per_m: f64,
    /// How many take-offs and landings they rest on (0: λ).
    pub climbs: usize,
    pub landings: usize,
}

fn median(v: &VecDeque<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().copied().collect();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) })
}

impl VerticalModel {
    pub fn new(mode: VerticalMode) -> Self {
        VerticalModel { mode, ..Default::default() }
    }

    /// Learns from a record (only `climb` and `landing` ones count); the
    /// horizontal flight in it (an RTL's way home) is charged at λ of `m`
    /// and taken out.
    pub fn learn(&mut self, s: &SegmentRecord, m: &EnergyModel) {
        let Some(h) = s.climb_m else { return };
        let (queue, height) = match s.tag.as_deref() {
            Some("climb") => (&mut self.climb, h),
            Some("landing") => (&mut self.landing, -h),
            _ => return,
        };
        let vertical_kj = s.energy_kj - m.distance_kj(s.distance_m);
        if !(height >= MIN_HEIGHT_M && vertical_kj.is_finite() && vertical_kj > 0.0) {
            return;
        }
        queue.push_back(vertical_kj / height);
        while queue.len() > KEEP {
            queue.pop_front();
        }
    }

    /// The terms in force with planning model `m`.
    pub fn terms(&self, m: &EnergyModel) -> VerticalTerms {
        let (up, down) = match self.mode {
            VerticalMode::Lambda => (None, None),
            VerticalMode::Measured => (median(&self.climb), median(&self.landing)),
        };
        VerticalTerms {
            climb_kj_per_m: up.unwrap_or(m.lambda_kj_per_m),
            landing_kj_per_m: down.unwrap_or(m.lambda_kj_per_m),
            climbs: if up.is_some() { self.climb.len() } else { 0 },
            landings: if down.is_some() { self.landing.len() } else { 0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(tag: &str, kj: f64, climb: f64) -> SegmentRecord {
        SegmentRecord {
            seq: 0,
            t_start_us: 0,
            t_end_us: 1,
            energy_kj: kj,
            distance_m: 0.0,
            turn_deg: 0.0,
            speed_m_s: 0.0,
            tag: Some(tag.into()),
            source: None,
            climb_m: Some(climb),
        }
    }

    #[test]
    fn measured_terms_come_from_takeoffs_and_landings_lambda_otherwise() {
        let m = EnergyModel::new(0.08, 0.004).unwrap();
        let mut v = VerticalModel::new(VerticalMode::Measured);
        assert_eq!(v.terms(&m).climb_kj_per_m, 0.08, "λ until something was measured");
        v.learn(&rec("climb", 3.0, 10.0), &m);
        v.learn(&rec("climb", 4.0, 10.0), &m);
        v.learn(&rec("climb", 100.0, 0.5), &m); // too low to teach anything
        let mut home = rec("landing", 9.8, -10.0);
        home.distance_m = 10.0; // the way home, at λ, is not the landing's
        v.learn(&home, &m);
        v.learn(&rec("turn", 9.0, -10.0), &m); // not a vertical record
        let t = v.terms(&m);
        assert!((t.climb_kj_per_m - 0.35).abs() < 1e-12);
        assert!((t.landing_kj_per_m - 0.9).abs() < 1e-12);
        assert_eq!((t.climbs, t.landings), (2, 1));
        let paper = VerticalModel { mode: VerticalMode::Lambda, ..v };
        assert_eq!(paper.terms(&m).landing_kj_per_m, 0.08);
    }
}
