//! Energy, distance and turns of a flown polyline, computed from coordinates
//! alone (the law of cosines of the paper's eq. 2–5). The planner's own
//! bookkeeping is checked against this independent evaluation.

use super::EnergyModel;
use serde::Serialize;

/// How many turns of each angle class a path has. Grid paths only turn by
/// multiples of 45°; anything else lands in `other`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TurnCounts {
    #[serde(rename = "45")]
    pub deg45: u32,
    #[serde(rename = "90")]
    pub deg90: u32,
    #[serde(rename = "135")]
    pub deg135: u32,
    #[serde(rename = "180")]
    pub deg180: u32,
    pub other: u32,
}

impl TurnCounts {
    fn add(&mut self, degrees: f64) {
        const TOL: f64 = 1e-6;
        if degrees < TOL {
            return;
        }
        let class = (degrees / 45.0).round();
        if (degrees - class * 45.0).abs() > TOL {
            self.other += 1;
            return;
        }
        match class as u32 {
            1 => self.deg45 += 1,
            2 => self.deg90 += 1,
            3 => self.deg135 += 1,
            4 => self.deg180 += 1,
            _ => self.other += 1,
        }
    }

    /// Total number of non-zero turns.
    pub fn total(&self) -> u32 {
        self.deg45 + self.deg90 + self.deg135 + self.deg180 + self.other
    }
}

/// What a path costs: the numbers every planner output reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PathStats {
    pub energy_kj: f64,
    pub distance_m: f64,
    pub turn_deg: f64,
    pub turns: TurnCounts,
}

/// Exterior angle at `b` of the path `a → b → c`, degrees in [0, 180]:
/// the angle between the two legs' directions, π minus the interior angle of
/// the paper's eq. 5. Computed as atan2(|u × v|, u · v), which is exact for
/// straight lines and U-turns where the law-of-cosines form loses precision.
/// Zero-length legs have no angle.
pub fn exterior_angle_deg(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    let u = (b.0 - a.0, b.1 - a.1);
    let v = (c.0 - b.0, c.1 - b.1);
    if (u.0 == 0.0 && u.1 == 0.0) || (v.0 == 0.0 && v.1 == 0.0) {
        return 0.0;
    }
    let cross = u.0 * v.1 - u.1 * v.0;
    let dot = u.0 * v.0 + u.1 * v.1;
    cross.abs().atan2(dot).to_degrees()
}

/// The paper's eq. 5 (law of cosines over the triangle's squared sides),
/// kept to check [`exterior_angle_deg`] against.
pub fn exterior_angle_eq5_deg(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    let sq = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0).powi(2) + (p.1 - q.1).powi(2);
    let (r, s, t) = (sq(a, b), sq(b, c), sq(c, a));
    if r == 0.0 || s == 0.0 {
        return 0.0;
    }
    let cos_interior = ((r + s - t) / (4.0 * r * s).sqrt()).clamp(-1.0, 1.0);
    (std::f64::consts::PI - cos_interior.acos()).to_degrees()
}

/// Evaluates a polyline of points in metres.
///
/// Turns are charged at every interior vertex. `initial_heading` (a unit
/// vector of the direction the drone is already flying when the path starts)
/// charges the turn at the first vertex too; `None` leaves it free, as the
/// paper leaves the turn at the home cell free (eq. 8, j ≠ v_a). The turn at
/// the last vertex is never charged. Repeated points are skipped.
pub fn evaluate_polyline(
    points: &[(f64, f64)],
    initial_heading: Option<(f64, f64)>,
    model: &EnergyModel,
) -> PathStats {
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(points.len() + 1);
    for &p in points {
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    let mut stats = PathStats::default();
    for w in pts.windows(2) {
        stats.distance_m += ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt();
    }
    let add_turn = |deg: f64, stats: &mut PathStats| {
        stats.turn_deg += deg;
        stats.turns.add(deg);
    };
    if let (Some(h), true) = (initial_heading, pts.len() >= 2) {
        let behind = (pts[0].0 - h.0, pts[0].1 - h.1);
        add_turn(exterior_angle_deg(behind, pts[0], pts[1]), &mut stats);
    }
    for w in pts.windows(3) {
        add_turn(exterior_angle_deg(w[0], w[1], w[2]), &mut stats);
    }
    stats.energy_kj = model.distance_kj(stats.distance_m) + model.turn_kj(stats.turn_deg);
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exterior_angles_of_grid_moves() {
        let o = (0.0, 0.0);
        assert!((exterior_angle_deg((-1.0, 0.0), o, (1.0, 0.0))).abs() < 1e-9);
        assert!((exterior_angle_deg((-1.0, 0.0), o, (1.0, 1.0)) - 45.0).abs() < 1e-9);
        assert!((exterior_angle_deg((-1.0, 0.0), o, (0.0, 1.0)) - 90.0).abs() < 1e-9);
        assert!((exterior_angle_deg((-1.0, 0.0), o, (-1.0, 1.0)) - 135.0).abs() < 1e-9);
        assert!((exterior_angle_deg((-1.0, 0.0), o, (-1.0, 0.0)) - 180.0).abs() < 1e-9);
    }

    #[test]
    fn stable_angle_agrees_with_eq5() {
        let pts = [(0.0, 0.0), (3.0, 1.0), (-2.0, 5.0), (7.5, -1.25), (1.0, 1.0)];
        for a in pts {
            for b in pts {
                for c in pts {
                    if a != b && b != c {
                        let x = exterior_angle_deg(a, b, c);
                        let y = exterior_angle_eq5_deg(a, b, c);
                        assert!((x - y).abs() < 1e-5, "{a:?} {b:?} {c:?}: {x} vs {y}");
                    }
                }
            }
        }
        // Straight on, with legs of very different length: exactly zero.
        assert_eq!(exterior_angle_deg((-1.0, 0.0), (0.0, 0.0), (10.0, 0.0)), 0.0);
        assert_eq!(exterior_angle_deg((0.0, 0.0), (0.7, 0.7), (10.0, 10.0)), 0.0);
    }

    #[test]
    fn square_loop_charges_three_turns_not_home() {
        // home (0,0) → (10,0) → (10,10) → (0,10) → home: turns at the three
        // corners away from home; the turn at home is free.
        let pts = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)];
        let s = evaluate_polyline(&pts, None, &EnergyModel::PAPER);
        assert!((s.distance_m - 40.0).abs() < 1e-12);
        assert!((s.turn_deg - 270.0).abs() < 1e-9);
        assert_eq!(s.turns.deg90, 3);
        let expected = 40.0 * 0.1164 + 270.0 * 0.0173;
        assert!((s.energy_kj - expected).abs() < 1e-9);
    }

    #[test]
    fn initial_heading_charges_first_vertex() {
        let pts = [(0.0, 0.0), (0.0, 10.0)];
        let s = evaluate_polyline(&pts, Some((1.0, 0.0)), &EnergyModel::PAPER);
        assert!((s.turn_deg - 90.0).abs() < 1e-9);
        let straight = evaluate_polyline(&pts, Some((0.0, 1.0)), &EnergyModel::PAPER);
        assert!(straight.turn_deg.abs() < 1e-9);
    }

    #[test]
    fn repeated_points_are_skipped() {
        let pts = [(0.0, 0.0), (10.0, 0.0), (10.0, 0.0), (20.0, 0.0)];
        let s = evaluate_polyline(&pts, None, &EnergyModel::PAPER);
        assert!(s.turn_deg.abs() < 1e-9);
        assert_eq!(s.turns.total(), 0);
    }
}
