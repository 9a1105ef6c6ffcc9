//! Flight time, energy and battery estimates of a planned tour.
//!
//! Time: the climb to altitude at the climb speed, the tour's distance at
//! the cruise speed, a slow-down at every turn — a copter that stops at a
//! corner loses `v / a` seconds against flying through it (braking and
//! speeding up again at acceleration `a`), so a turn of θ is charged
//! `min(θ / 90°, 1) · v / a` — and the landing: descent at the descent speed
//! to 10 m, then ArduCopter's final-descent speed to the ground. The
//! defaults are ArduCopter 4.5's (WPNAV_SPEED_UP 2.5 m/s, WPNAV_SPEED_DN
//! 1.5 m/s, LAND_SPEED 0.5 m/s below 10 m, WPNAV_ACCEL 2.5 m/s²).
//!
//! Energy: the paper's model for the tour (λ per metre, γ per degree) plus
//! λ per metre climbed and descended, as the daemon charges take-off and
//! landing by default. Battery share: that energy over the battery's
//! capacity; the batteries needed keep the reserve unused.

use crate::energy::{EnergyModel, PathStats};
use serde::Serialize;

/// Height below which ArduCopter lands at LAND_SPEED, m.
const FINAL_DESCENT_M: f64 = 10.0;

/// How the drone flies the mission, and its battery.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FlightProfile {
    pub alt_m: f64,
    pub speed_m_s: f64,
    pub climb_m_s: f64,
    pub descent_m_s: f64,
    pub land_m_s: f64,
    pub accel_m_s2: f64,
    /// Battery capacity, Wh (None: no battery figures).
    pub battery_wh: Option<f64>,
    /// Fraction of the capacity kept unused, 0..1.
    pub reserve: f64,
}

impl FlightProfile {
    /// ArduCopter's default speeds at `alt_m` and `speed_m_s`, no battery.
    pub fn arducopter(alt_m: f64, speed_m_s: f64) -> Self {
        FlightProfile {
            alt_m,
            speed_m_s,
            climb_m_s: 2.5,
            descent_m_s: 1.5,
            land_m_s: 0.5,
            accel_m_s2: 2.5,
            battery_wh: None,
            reserve: 0.2,
        }
    }
}

/// One drone's estimate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Whole flight, take-off to touchdown, s.
    pub time_s: f64,
    pub climb_s: f64,
    pub cruise_s: f64,
    pub turns_s: f64,
    pub landing_s: f64,
    /// Tour plus climb and descent, kJ.
    pub energy_kj: f64,
    /// Energy over battery capacity (1 = one whole battery).
    pub battery_share: Option<f64>,
    /// Batteries needed with the reserve kept.
    pub batteries: Option<u32>,
    pub photos: usize,
}

impl Estimate {
    /// The estimate of a tour with `stats`, flown as `p`, with `photos` images.
    pub fn new(stats: &PathStats, model: &EnergyModel, p: &FlightProfile, photos: usize) -> Self {
        let climb_s = p.alt_m / p.climb_m_s;
        let cruise_s = stats.distance_m / p.speed_m_s;
        let t = &stats.turns;
        let stop_s = p.speed_m_s / p.accel_m_s2;
        let turns_s = stop_s * (0.5 * f64::from(t.deg45) + f64::from(t.total() - t.deg45));
        let high = (p.alt_m - FINAL_DESCENT_M).max(0.0);
        let landing_s = high / p.descent_m_s + p.alt_m.min(FINAL_DESCENT_M) / p.land_m_s;
        let energy_kj = stats.energy_kj + model.lambda_kj_per_m * 2.0 * p.alt_m;
        let capacity_kj = p.battery_wh.map(|wh| wh * 3.6);
        let battery_share = capacity_kj.map(|c| energy_kj / c);
        let batteries = capacity_kj.map(|c| {
            let usable = c * (1.0 - p.reserve);
            // A count of batteries: small, positive.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let n = (energy_kj / usable).ceil().max(1.0) as u32;
            n
        });
        Estimate {
            time_s: climb_s + cruise_s + turns_s + landing_s,
            climb_s,
            cruise_s,
            turns_s,
            landing_s,
            energy_kj,
            battery_share,
            batteries,
            photos,
        }
    }

    /// "12 min 05 s".
    pub fn time_text(&self) -> String {
        // Whole seconds of a flight: small and positive.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let s = self.time_s.round().max(0.0) as u64;
        format!("{} min {:02} s", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::TurnCounts;

    #[test]
    fn a_worked_flight() {
        let stats = PathStats {
            energy_kj: 100.0,
            distance_m: 600.0,
            turn_deg: 405.0,
            turns: TurnCounts { deg45: 1, deg90: 4, ..TurnCounts::default() },
        };
        let model = EnergyModel::new(0.1, 0.01).unwrap();
        let mut p = FlightProfile::arducopter(30.0, 5.0);
        p.battery_wh = Some(50.0);
        let e = Estimate::new(&stats, &model, &p, 7);
        assert!((e.climb_s - 12.0).abs() < 1e-9);
        assert!((e.cruise_s - 120.0).abs() < 1e-9);
        assert!((e.turns_s - 2.0 * 4.5).abs() < 1e-9); // v/a = 2 s per full stop
        assert!((e.landing_s - (20.0 / 1.5 + 20.0)).abs() < 1e-9);
        assert!((e.energy_kj - 106.0).abs() < 1e-9);
        assert!((e.battery_share.unwrap() - 106.0 / 180.0).abs() < 1e-12);
        assert_eq!(e.batteries, Some(1)); // 106 kJ ≤ 0.8 × 180 kJ
        p.battery_wh = Some(30.0); // 108 kJ, 86.4 usable
        assert_eq!(Estimate::new(&stats, &model, &p, 7).batteries, Some(2));
        assert_eq!(e.time_text(), "2 min 54 s");
    }
}
