//! The paper's calibration patterns (§III, Fig. 2) and their geometry:
//! straight lines of 20/40/60 m at the cruise speed, 40 m at 5 and 10 m/s,
//! and 20 m + turn + 20 m for turns of 0/45/90/135/180°.
//!
//! Every pattern is flown between a lead-in and a run-out on the same line,
//! so the pattern's first leg starts at speed with no turn and its last leg
//! ends at speed: the legs between the pattern's own waypoints are exactly
//! the pattern. The lead-in starts with a hover (the pause between
//! patterns), long enough to reach the pattern's speed.

use serde::{Deserialize, Serialize};

/// What a pattern measures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum PatternKind {
    /// A straight line of `distance_m` at the cruise speed.
    Distance { distance_m: f64 },
    /// A straight 40 m line at `speed_m_s`.
    Speed { speed_m_s: f64 },
    /// 20 m, a turn of `turn_deg`, 20 m, at the cruise speed.
    Turn { turn_deg: f64 },
}

/// One calibration pattern.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pattern {
    pub name: String,
    #[serde(flatten)]
    pub kind: PatternKind,
}

impl Pattern {
    /// The pattern's nominal length, m.
    pub fn length_m(&self) -> f64 {
        match self.kind {
            PatternKind::Distance { distance_m } => distance_m,
            PatternKind::Speed { .. } | PatternKind::Turn { .. } => 40.0,
        }
    }

    /// The pattern's nominal turn, degrees.
    pub fn turn_deg(&self) -> f64 {
        match self.kind {
            PatternKind::Turn { turn_deg } => turn_deg,
            _ => 0.0,
        }
    }

    /// The speed the pattern is flown at, given the cruise speed.
    pub fn speed_m_s(&self, cruise: f64) -> f64 {
        match self.kind {
            PatternKind::Speed { speed_m_s } => speed_m_s,
            _ => cruise,
        }
    }

    /// The pattern's waypoints in a local frame (m east, m north), first
    /// leg heading east from (−length/2, 0): the pattern's own points only.
    pub fn points(&self) -> Vec<(f64, f64)> {
        match self.kind {
            PatternKind::Distance { distance_m } => {
                vec![(-distance_m / 2.0, 0.0), (distance_m / 2.0, 0.0)]
            }
            PatternKind::Speed { .. } => vec![(-20.0, 0.0), (20.0, 0.0)],
            PatternKind::Turn { turn_deg } => {
                // Turn left by the exterior angle at the origin.
                let a = turn_deg.to_radians();
                vec![(-20.0, 0.0), (0.0, 0.0), (20.0 * a.cos(), 20.0 * a.sin())]
            }
        }
    }
}

/// The standard set, in flying order.
pub fn standard() -> Vec<Pattern> {
    let mut v = Vec::new();
    for d in [20.0, 40.0, 60.0] {
        v.push(Pattern {
            name: format!("dist-{d:.0}"),
            kind: PatternKind::Distance { distance_m: d },
        });
    }
    for s in [5.0, 10.0] {
        v.push(Pattern {
            name: format!("speed-{s:.0}"),
            kind: PatternKind::Speed { speed_m_s: s },
        });
    }
    for t in [0.0, 45.0, 90.0, 135.0, 180.0] {
        v.push(Pattern { name: format!("turn-{t:.0}"), kind: PatternKind::Turn { turn_deg: t } });
    }
    v
}

/// Lead-in length so that a drone accelerating at 2 m/s² reaches `speed` (≥ 10 m).
pub fn lead_in_m(speed: f64) -> f64 {
    (speed * speed / 4.0).max(10.0).ceil()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::exterior_angle_deg;

    #[test]
    fn turn_patterns_turn_by_their_angle() {
        for p in standard() {
            let pts = p.points();
            let len: f64 = pts.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
            assert!((len - p.length_m()).abs() < 1e-9, "{}", p.name);
            if pts.len() == 3 {
                let t = exterior_angle_deg(pts[0], pts[1], pts[2]);
                assert!((t - p.turn_deg()).abs() < 1e-6, "{}: {t}", p.name);
            }
        }
    }
}
