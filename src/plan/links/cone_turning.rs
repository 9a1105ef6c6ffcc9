//! The least turning an 8-neighbourhood path must do between the heading
//! it starts from and the heading it leaves its target in. A path whose
//! steps use the headings of a set `m` ends at a non-negative combination
//! of their unit steps, so its offset lies in the cone `m` spans; it turns
//! from its first heading through every heading of `m`. The cheapest such
//! turn sequence whose cone holds the offset, then on to the heading after
//! the target, bounds the path's turning with both end turns. Every cone of
//! grid headings is bounded by rays at 45° multiples, so whether it holds
//! an offset depends only on the offset's direction class: on one of the
//! eight rays, or strictly between two neighbouring ones. The 4-neighbourhood
//! has the sharper [`ArrivalTurning`](super::arrival_turning::ArrivalTurning).

use super::variant::TurnCosts;
use crate::area::Dir;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Direction classes: `2k` on heading `k`'s ray, `2k + 1` strictly between
/// rays `k` and `k + 1`; `ZERO` for no offset.
const CLASSES: usize = 17;
const ZERO: usize = 16;

/// `through[d][o][class]`, `into[d][l][class]` and `reach[d][class]`: see
/// [`ConeTurning::through`], [`ConeTurning::arriving`] and [`ConeTurning::reach`].
#[derive(Debug)]
pub(super) struct ConeTurning {
    through: [[[f64; CLASSES]; 8]; 8],
    into: [[[f64; CLASSES]; 8]; 8],
    reach: [[f64; CLASSES]; 8],
}

/// (east, north) of heading `k`'s step, in whole cells.
fn en(k: usize) -> (i64, i64) {
    let (dr, dc) = Dir::from_index(k).delta();
    (i64::from(dc), -i64::from(dr))
}

/// The direction class of an offset of `dr` rows (southwards) and `dc`
/// columns (eastwards).
#[inline]
pub(super) fn class(dr: i64, dc: i64) -> usize {
    let (x, y) = (dc, -dr);
    if x == 0 && y == 0 {
        return ZERO;
    }
    // Rotate by quarter turns into x > 0, y ≥ 0, then place in 0°..90°.
    let (mut x, mut y, mut quarter) = (x, y, 0);
    while !(x > 0 && y >= 0) {
        (x, y) = (y, -x);
        quarter += 1;
    }
    let within = match y.cmp(&x) {
        _ if y == 0 => 0,
        std::cmp::Ordering::Less => 1,
        std::cmp::Ordering::Equal => 2,
        std::cmp::Ordering::Greater => 3,
    };
    (4 * quarter + within) % 16
}

/// A whole-cell offset of each direction class: the ray's step, or the sum
/// of the two steps either side of the sector.
fn representative(c: usize) -> (i64, i64) {
    let k = c / 2;
    if c.is_multiple_of(2) {
        en(k)
    } else {
        let ((x1, y1), (x2, y2)) = (en(k), en((k + 1) % 8));
        (x1 + x2, y1 + y2)
    }
}

/// Whether `v` is a non-negative combination of the headings in mask `m`
/// (in two dimensions one or two generators suffice).
fn in_cone(m: usize, (vx, vy): (i64, i64)) -> bool {
    let hs: Vec<(i64, i64)> = (0..8).filter(|h| m & (1 << h) != 0).map(en).collect();
    let along = |&(x, y): &(i64, i64)| x * vy - y * vx == 0 && x * vx + y * vy > 0;
    if hs.iter().any(along) {
        return true;
    }
    hs.iter().enumerate().any(|(i, &(x1, y1))| {
        hs[i + 1..].iter().any(|&(x2, y2)| {
            let det = x1 * y2 - x2 * y1;
            if det == 0 {
                return false;
            }
            let (a, b) = (vx * y2 - x2 * vy, x1 * vy - vx * y1);
            a * det.signum() >= 0 && b * det.signum() >= 0
        })
    })
}

/// Which direction classes each set of headings' cone holds; the same for
/// every turn cost, so worked out once per process.
fn holds() -> &'static [[bool; CLASSES]; 256] {
    static HOLDS: std::sync::OnceLock<Box<[[bool; CLASSES]; 256]>> = std::sync::OnceLock::new();
    HOLDS.get_or_init(|| {
        Box::new(std::array::from_fn(|m| {
            std::array::from_fn(|c| c != ZERO && in_cone(m, representative(c)))
        }))
    })
}

/// Class `c` seen from a heading `k` steps counter-clockwise of east.
fn rotated(c: usize, k: usize) -> usize {
    if c == ZERO { ZERO } else { (c + 16 - 2 * k) % 16 }
}

impl ConeTurning {
    /// Turn costs depend on the angle only, so the tables from east are
    /// worked out and turned to every other first heading.
    pub(super) fn new(turns: &TurnCosts) -> Self {
        let holds = holds();
        let best = least_turning_from(0, turns);
        // From east, per last heading l and class: the cheapest set holding l and the class.
        let mut from_east = [[f64::INFINITY; CLASSES]; 8];
        for (l, row) in from_east.iter_mut().enumerate() {
            for (m, &c) in best[l].iter().enumerate() {
                if !c.is_finite() {
                    continue;
                }
                for (x, _) in row.iter_mut().zip(holds[m]).filter(|(_, h)| *h) {
                    *x = x.min(c);
                }
            }
        }
        let into: [[[f64; CLASSES]; 8]; 8] = std::array::from_fn(|d| {
            std::array::from_fn(|l| {
                std::array::from_fn(|c| from_east[(l + 8 - d) % 8][rotated(c, d)])
            })
        });
        let reach = std::array::from_fn(|d| {
            std::array::from_fn(|c| (0..8).map(|l| into[d][l][c]).fold(f64::INFINITY, f64::min))
        });
        let through = std::array::from_fn(|d| {
            std::array::from_fn(|o| {
                std::array::from_fn(|c| {
                    (0..8)
                        .map(|l| {
                            into[d][l][c] + turns.between(Dir::from_index(l), Dir::from_index(o))
                        })
                        .fold(f64::INFINITY, f64::min)
                })
            })
        });
        ConeTurning { through, into, reach }
    }

    /// The least turning of a path from a cell entered in heading `d` to a
    /// target `(dr, dc)` away and on into heading `o` after it.
    #[inline]
    pub(super) fn through(&self, d: Dir, o: Dir, dr: i64, dc: i64) -> f64 {
        let c = class(dr, dc);
        if c == ZERO { 0.0 } else { self.through[d.index()][o.index()][c] }
    }

    /// The least turning of a path from a cell entered in heading `d` to a
    /// target `(dr, dc)` away whose last step is in heading `l`.
    #[inline]
    pub(super) fn arriving(&self, d: Dir, l: Dir, dr: i64, dc: i64) -> f64 {
        let c = class(dr, dc);
        if c == ZERO { 0.0 } else { self.into[d.index()][l.index()][c] }
    }

    /// The least turning of a path from a cell entered in heading `d` to a
    /// target `(dr, dc)` away, in whatever last heading.
    #[inline]
    pub(super) fn reach(&self, d: Dir, dr: i64, dc: i64) -> f64 {
        let c = class(dr, dc);
        if c == ZERO { 0.0 } else { self.reach[d.index()][c] }
    }
}

/// `best[h][m]`: the least turning from heading `d` to stand in heading
/// `h` having used every heading in mask `m` (`d` itself used for free):
/// Dijkstra over (heading, mask).
fn least_turning_from(d: usize, turns: &TurnCosts) -> [[f64; 256]; 8] {
    let mut best = [[f64::INFINITY; 256]; 8];
    best[d][1 << d] = 0.0;
    let mut heap = BinaryHeap::new();
    heap.push(Reverse((0u64, d, 1usize << d)));
    while let Some(Reverse((bits, h, m))) = heap.pop() {
        let c = f64::from_bits(bits);
        if c > best[h][m] {
            continue;
        }
        for n in (0..8).filter(|&n| n != h) {
            let nc = c + turns.between(Dir::from_index(h), Dir::from_index(n));
            let nm = m | (1 << n);
            if nc < best[n][nm] {
                best[n][nm] = nc;
                heap.push(Reverse((nc.to_bits(), n, nm)));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::EnergyModel;

    #[test]
    fn offsets_fall_in_their_direction_classes() {
        assert_eq!(class(0, 3), 0); // east
        assert_eq!(class(-1, 3), 1); // between E and NE
        assert_eq!(class(-2, 2), 2); // north-east
        assert_eq!(class(-3, 1), 3);
        assert_eq!(class(-3, 0), 4); // north
        assert_eq!(class(0, -1), 8); // west
        assert_eq!(class(2, 0), 12); // south
        assert_eq!(class(1, 3), 15); // between SE and E
        assert_eq!(class(0, 0), ZERO);
        for c in 0..16 {
            let (x, y) = representative(c);
            assert_eq!(class(-y, x), c, "representative of class {c}");
        }
    }

    /// The tables turned from east agree with a search from each heading.
    #[test]
    fn turned_tables_match_a_search_from_every_heading() {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, 0.3).expect("a model");
        let turns = TurnCosts::new(&model);
        let t = ConeTurning::new(&turns);
        for d in 0..8 {
            let best = least_turning_from(d, &turns);
            for (l, from_l) in best.iter().enumerate() {
                for c in 0..CLASSES {
                    let want = (0..256)
                        .filter(|&m| holds()[m][c])
                        .map(|m| from_l[m])
                        .fold(f64::INFINITY, f64::min);
                    let got = t.into[d][l][c];
                    assert!(
                        got == want || (got - want).abs() < 1e-12,
                        "d {d} l {l} class {c}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_lane_end_u_turn_costs_two_quarter_turns() {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, 0.5).expect("a model");
        let turns = TurnCosts::new(&model);
        let t = ConeTurning::new(&turns);
        let q = turns.between(Dir::E, Dir::N);
        // Leaving a lane eastwards, entering the next one row south westwards.
        assert!((t.through(Dir::E, Dir::W, 1, 0) - 2.0 * q).abs() < 1e-12);
        // Straight on to a target ahead, and on in the same heading: none.
        assert_eq!(t.through(Dir::E, Dir::E, 0, 4), 0.0);
        // A target north-east-by-east, heading east: at least the 45° turn.
        assert!((t.reach(Dir::E, -1, 3) - turns.between(Dir::E, Dir::from_index(1))).abs() < 1e-12);
    }
}
