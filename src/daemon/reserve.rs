//! The energy reserve: the model energy of what is left to fly (from the
//! drone's position through the remaining waypoints, home, and down) against
//! the battery energy left (capacity minus the logged integral, or the
//! autopilot's remaining share when that is lower and trusted).

use crate::energy::{EnergyModel, exterior_angle_deg};
use serde::Serialize;

/// Model energy, kJ, of flying from `pos` through `waypoints` to `home` and
/// descending `alt_m` at `landing_kj_per_m` (λ in the paper's model, see
/// `vertical`). `behind` is a point behind the drone on its present leg, so
/// the turn at the first waypoint is charged too.
pub fn predict_kj(
    model: &EnergyModel,
    landing_kj_per_m: f64,
    behind: Option<(f64, f64)>,
    pos: (f64, f64),
    waypoints: &[(f64, f64)],
    home: (f64, f64),
    alt_m: f64,
) -> f64 {
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(waypoints.len() + 3);
    fn push(p: (f64, f64), pts: &mut Vec<(f64, f64)>) {
        if pts.last().is_none_or(|q| (q.0 - p.0).hypot(q.1 - p.1) > 0.5) {
            pts.push(p);
        }
    }
    let first_flown = usize::from(behind.is_some_and(|b| (b.0 - pos.0).hypot(b.1 - pos.1) > 0.5));
    if let Some(b) = behind {
        push(b, &mut pts);
    }
    push(pos, &mut pts);
    for &w in waypoints {
        push(w, &mut pts);
    }
    push(home, &mut pts);
    let distance: f64 =
        pts.windows(2).skip(first_flown).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
    let turns: f64 = pts.windows(3).map(|w| exterior_angle_deg(w[0], w[1], w[2])).sum();
    model.distance_kj(distance) + landing_kj_per_m * alt_m.max(0.0) + model.turn_kj(turns)
}

/// Model energy, kJ, of a whole flight from the ground: the climb to
/// `climb_m` at `climb_kj_per_m`, the horizontal path from the take-off
/// point `start` through `waypoints` to `end` at λ and γ (the turn at every
/// waypoint where the path turns; none at the start, which begins from a
/// hover), and the descent from `descent_m` at `landing_kj_per_m`.
pub fn predict_flight_kj(
    model: &EnergyModel,
    terms: &super::vertical::VerticalTerms,
    start: (f64, f64),
    waypoints: &[(f64, f64)],
    end: (f64, f64),
    climb_m: f64,
    descent_m: f64,
) -> f64 {
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(waypoints.len() + 2);
    for &p in std::iter::once(&start).chain(waypoints).chain(std::iter::once(&end)) {
        if pts.last().is_none_or(|q: &(f64, f64)| (q.0 - p.0).hypot(q.1 - p.1) > 0.5) {
            pts.push(p);
        }
    }
    let distance: f64 = pts.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
    let turns: f64 = pts.windows(3).map(|w| exterior_angle_deg(w[0], w[1], w[2])).sum();
    terms.climb_kj_per_m * climb_m.max(0.0)
        + model.distance_kj(distance)
        + model.turn_kj(turns)
        + terms.landing_kj_per_m * descent_m.max(0.0)
}

/// The verdict of one reserve check.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReserveCheck {
    /// Battery energy left, kJ.
    pub left_kj: f64,
    /// Model energy to finish, kJ.
    pub predicted_kj: f64,
    /// Energy that must remain at landing, kJ.
    pub reserve_kj: f64,
    pub ok: bool,
}

/// Compares the prediction plus the reserve with what is left.
pub fn check(
    capacity_wh: f64,
    margin: f64,
    used_kj: f64,
    autopilot_remaining_pct: Option<f64>,
    predicted_kj: f64,
) -> ReserveCheck {
    let capacity_kj = capacity_wh * 3.6;
    let mut left = capacity_kj - used_kj;
    if let Some(p) = autopilot_remaining_pct.filter(|p| (0.0..=100.0).contains(p)) {
        left = left.min(capacity_kj * p / 100.0);
    }
    let reserve = capacity_kj * margin;
    ReserveCheck {
        left_kj: left,
        predicted_kj,
        reserve_kj: reserve,
        ok: predicted_kj + reserve <= left,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_charges_legs_turns_and_descent() {
        let m = EnergyModel::new(0.1, 0.02).unwrap();
        // On the leg (−10,0)→(0,0), at (−5,0): 5 m to the corner, 90° left, 10 m, 90° left, home at (−10,10): 10 m, then 30 m down.
        let e = predict_kj(
            &m,
            0.1,
            Some((-10.0, 0.0)),
            (-5.0, 0.0),
            &[(0.0, 0.0), (0.0, 10.0)],
            (-10.0, 10.0),
            30.0,
        );
        let want = 0.1 * (5.0 + 10.0 + 10.0 + 30.0) + 0.02 * 180.0;
        assert!((e - want).abs() < 1e-9, "{e} vs {want}");
        // Without the point behind, the turn at the first waypoint is unknown and not charged.
        let e2 =
            predict_kj(&m, 0.1, None, (-5.0, 0.0), &[(0.0, 0.0), (0.0, 10.0)], (-10.0, 10.0), 30.0);
        assert!((e2 - want).abs() < 1e-9, "the turn at the first waypoint needs only pos: {e2}");
    }

    #[test]
    fn a_whole_flight_charges_climb_path_turns_and_landing() {
        let m = EnergyModel::new(0.1, 0.02).unwrap();
        let t = crate::daemon::vertical::VerticalTerms {
            climb_kj_per_m: 0.3,
            landing_kj_per_m: 0.9,
            climbs: 1,
            landings: 1,
        };
        // Up 10 m, a 10 m square back home (turns at the three corners), down 10 m.
        let wps = [(0.0, 10.0), (10.0, 10.0), (10.0, 0.0)];
        let e = predict_flight_kj(&m, &t, (0.0, 0.0), &wps, (0.0, 0.0), 10.0, 10.0);
        let want = 0.3 * 10.0 + 0.1 * 40.0 + 0.02 * 270.0 + 0.9 * 10.0;
        assert!((e - want).abs() < 1e-9, "{e} vs {want}");
    }

    #[test]
    fn the_check_keeps_the_margin_and_trusts_the_lower_estimate() {
        let c = check(100.0, 0.2, 200.0, None, 50.0);
        assert!((c.left_kj - 160.0).abs() < 1e-9 && (c.reserve_kj - 72.0).abs() < 1e-9);
        assert!(c.ok);
        assert!(!check(100.0, 0.2, 200.0, None, 100.0).ok);
        let c = check(100.0, 0.2, 200.0, Some(40.0), 50.0);
        assert!((c.left_kj - 144.0).abs() < 1e-9);
    }
}
