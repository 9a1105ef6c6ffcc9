//! The eight grid headings and the turn angles between them.

use serde::{Deserialize, Serialize};

/// A heading between neighbouring cells, in 45° steps counter-clockwise from
/// east: 0 E, 1 NE, 2 N, 3 NW, 4 W, 5 SW, 6 S, 7 SE. Rows grow southwards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Dir(u8);

const DELTAS: [(i32, i32); 8] =
    [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)];

impl Dir {
    pub const E: Dir = Dir(0);
    pub const N: Dir = Dir(2);
    pub const W: Dir = Dir(4);
    pub const S: Dir = Dir(6);

    /// All eight headings, east first, counter-clockwise.
    pub const ALL: [Dir; 8] = [Dir(0), Dir(1), Dir(2), Dir(3), Dir(4), Dir(5), Dir(6), Dir(7)];

    /// The heading with this index modulo 8.
    pub fn from_index(i: usize) -> Dir {
        Dir((i % 8) as u8)
    }

    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// (row delta, column delta) of one step.
    pub fn delta(self) -> (i32, i32) {
        DELTAS[self.index()]
    }

    /// The heading of a one-cell step `(drow, dcol)`, if it is one.
    pub fn from_delta(drow: i32, dcol: i32) -> Option<Dir> {
        DELTAS.iter().position(|&d| d == (drow, dcol)).map(Dir::from_index)
    }

    pub fn is_diagonal(self) -> bool {
        self.0 & 1 == 1
    }

    /// Step length in cells: 1 or √2.
    pub fn length_cells(self) -> f64 {
        if self.is_diagonal() { std::f64::consts::SQRT_2 } else { 1.0 }
    }

    pub fn opposite(self) -> Dir {
        Dir((self.0 + 4) % 8)
    }

    /// Number of 45° steps between two headings, 0..=4.
    pub fn turn_steps(self, other: Dir) -> u8 {
        let d = (self.0 + 8 - other.0) % 8;
        d.min(8 - d)
    }

    /// Exterior turn angle from `self` to `other`, degrees.
    pub fn turn_deg(self, other: Dir) -> f64 {
        45.0 * f64::from(self.turn_steps(other))
    }

    /// Unit vector (east, north) of this heading.
    pub fn unit_en(self) -> (f64, f64) {
        let (dr, dc) = self.delta();
        let len = self.length_cells();
        (f64::from(dc) / len, f64::from(-dr) / len)
    }

    /// The heading closest to a direction given as (east, north); `None` for a zero vector.
    pub fn nearest(east: f64, north: f64) -> Option<Dir> {
        if !(east.is_finite() && north.is_finite()) || (east == 0.0 && north == 0.0) {
            return None;
        }
        let steps = (north.atan2(east).to_degrees() / 45.0).round() as i64;
        Some(Dir::from_index(steps.rem_euclid(8) as usize))
    }

    /// Compass bearing in degrees (0 = north, clockwise), for autopilots.
    pub fn bearing_deg(self) -> f64 {
        (90.0 - 45.0 * f64::from(self.0)).rem_euclid(360.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turns_are_symmetric_and_bounded() {
        for a in Dir::ALL {
            assert_eq!(a.turn_steps(a), 0);
            assert_eq!(a.turn_steps(a.opposite()), 4);
            for b in Dir::ALL {
                assert_eq!(a.turn_steps(b), b.turn_steps(a));
                assert_eq!(a.turn_steps(b), a.opposite().turn_steps(b.opposite()));
                assert!(a.turn_steps(b) <= 4);
            }
        }
        assert_eq!(Dir::E.turn_deg(Dir::N), 90.0);
        assert_eq!(Dir::from_index(1).turn_deg(Dir::S), 135.0);
    }

    #[test]
    fn deltas_round_trip() {
        for d in Dir::ALL {
            let (dr, dc) = d.delta();
            assert_eq!(Dir::from_delta(dr, dc), Some(d));
        }
        assert_eq!(Dir::from_delta(0, 0), None);
        assert_eq!(Dir::from_delta(2, 0), None);
        assert_eq!(Dir::N.bearing_deg(), 0.0);
        assert_eq!(Dir::E.bearing_deg(), 90.0);
        assert_eq!(Dir::from_index(7).bearing_deg(), 135.0);
        for d in Dir::ALL {
            let (e, n) = d.unit_en();
            assert_eq!(Dir::nearest(e, n), Some(d));
            assert_eq!(Dir::nearest(e * 3.0 + 0.2 * n, n * 3.0 - 0.2 * e), Some(d));
        }
        assert_eq!(Dir::nearest(0.0, 0.0), None);
    }
}
