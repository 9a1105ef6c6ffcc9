//! The least turning a 4-neighbourhood path must do to reach a target in a
//! given last heading. A path from a cell entered in heading `d` to a
//! target `v` cells away that ends with a step in heading `l` flies some
//! number of steps in each heading it visits, at least one in `l`; so
//! `v − l` is a sum of steps in the headings it visits, which in the
//! 4-neighbourhood means it visits the heading of each non-zero component
//! of `v − l`. The cheapest turn sequence from `d` to `l` through all of
//! those is a lower bound on the path's own turning. The link search uses
//! it to drop states that could only end in dominated variants: arriving
//! "from the wrong side" costs two more turns than the plain angle to the
//! target says, and at 50 moves per 90° that is a large ball of states.
//! The same table bounds a new link with the turns at both its ends
//! (`LinkOracle::lower_bound_between`), which lets a move or a lane join
//! that cannot gain be refused before any search.

use super::variant::TurnCosts;
use crate::area::Dir;

/// `table[d][l][m]`: the least turning from axis heading `d` to axis
/// heading `l` (indices 0 E, 1 N, 2 W, 3 S) visiting every heading in mask `m`.
#[derive(Debug)]
pub(super) struct ArrivalTurning {
    table: [[[f64; 16]; 4]; 4],
    /// `reach[d][m]`: the least turning from `d` visiting every heading in `m`, ending anywhere.
    reach: [[f64; 16]; 4],
    /// `through[d][o][r][c]`: the least turning from `d` to a target whose
    /// offset is in row class `r` and column class `c` (see [`class`]),
    /// then on into heading `o` after it.
    through: [[[[f64; 5]; 5]; 4]; 4],
}

/// An offset's class along one axis: ≤ −2, −1, 0, 1, ≥ 2 as 0..=4. The
/// signs of the offset less one step, in any heading, depend on no more.
#[inline]
fn class(x: i64) -> usize {
    (x.clamp(-2, 2) + 2) as usize
}

/// The axis headings a displacement `(dr, dc)` needs steps in, as a mask
/// of axis heading indices (0 E, 1 N, 2 W, 3 S).
#[inline]
fn needed(dr: i64, dc: i64) -> usize {
    usize::from(dc > 0)
        | usize::from(dr < 0) << 1
        | usize::from(dc < 0) << 2
        | usize::from(dr > 0) << 3
}

impl ArrivalTurning {
    pub(super) fn new(turns: &TurnCosts) -> Self {
        let axis = |i: usize| Dir::from_index(2 * i);
        let mut table = [[[f64::INFINITY; 16]; 4]; 4];
        let mut reach = [[f64::INFINITY; 16]; 4];
        for (d, row) in table.iter_mut().enumerate() {
            // Least turning to stand in heading h having visited mask m.
            let mut best = [[f64::INFINITY; 16]; 4];
            best[d][1 << d] = 0.0;
            // Every useful sequence turns at most 4 times; relax that often.
            for _ in 0..6 {
                for h in 0..4 {
                    for m in 0..16 {
                        let c = best[h][m];
                        if !c.is_finite() {
                            continue;
                        }
                        for n in (0..4).filter(|&n| n != h) {
                            let nc = c + turns.between(axis(h), axis(n));
                            let nm = m | (1 << n);
                            if nc < best[n][nm] {
                                best[n][nm] = nc;
                            }
                        }
                    }
                }
            }
            for (l, out) in row.iter_mut().enumerate() {
                for (need, x) in out.iter_mut().enumerate() {
                    *x = (0..16)
                        .filter(|m| m & need == need)
                        .map(|m| best[l][m])
                        .fold(f64::INFINITY, f64::min);
                }
            }
            for (need, x) in reach[d].iter_mut().enumerate() {
                *x = (0..4).map(|l| row[l][need]).fold(f64::INFINITY, f64::min);
            }
        }
        let t = ArrivalTurning { table, reach, through: [[[[f64::INFINITY; 5]; 5]; 4]; 4] };
        let through = std::array::from_fn(|d| {
            std::array::from_fn(|o| {
                std::array::from_fn(|r| {
                    std::array::from_fn(|c| {
                        let (dr, dc) = (r as i64 - 2, c as i64 - 2);
                        (0..4)
                            .map(|l| {
                                t.at_least(axis(d), axis(l), dr, dc)
                                    + turns.between(axis(l), axis(o))
                            })
                            .fold(f64::INFINITY, f64::min)
                    })
                })
            })
        });
        ArrivalTurning { through, ..t }
    }

    /// The least turning of a path from a cell entered in axis heading `d`
    /// to a target `(dr, dc)` away and on into axis heading `o` after it:
    /// [`Self::at_least`] into each last heading plus the turn from it to
    /// `o`, the least of those.
    #[inline]
    pub(super) fn through(&self, d: Dir, o: Dir, dr: i64, dc: i64) -> f64 {
        self.through[d.index() / 2][o.index() / 2][class(dr)][class(dc)]
    }

    /// The least turning of a path from a cell entered in heading `d` to a
    /// target `(dr, dc)` (rows, columns) away whose last step is in heading
    /// `l`; infinity for a diagonal `l` or `d`.
    #[inline]
    pub(super) fn at_least(&self, d: Dir, l: Dir, dr: i64, dc: i64) -> f64 {
        if d.is_diagonal() || l.is_diagonal() {
            return f64::INFINITY;
        }
        if dr == 0 && dc == 0 && d == l {
            return 0.0;
        }
        let (lr, lc) = l.delta();
        let (wr, wc) = (dr - i64::from(lr), dc - i64::from(lc));
        self.table[d.index() / 2][l.index() / 2][needed(wr, wc)]
    }

    /// The least turning of a path from a cell entered in (axis) heading
    /// `d` to a target `(dr, dc)` away, in whatever last heading: the
    /// turning no path can avoid, for the A* estimate.
    #[inline]
    pub(super) fn unavoidable(&self, d: usize, dr: i64, dc: i64) -> f64 {
        self.reach[d / 2][needed(dr, dc)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::EnergyModel;

    fn table() -> (ArrivalTurning, f64) {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, 0.5).expect("a model");
        let turns = TurnCosts::new(&model);
        (ArrivalTurning::new(&turns), turns.between(Dir::E, Dir::N))
    }

    #[test]
    fn arriving_from_the_far_side_needs_the_turns_around() {
        let (t, q) = table();
        // Target north-east, heading east: arriving northwards needs one turn.
        assert!((t.at_least(Dir::E, Dir::N, -3, 3) - q).abs() < 1e-12);
        // Arriving southwards (from the north side) needs N then S: 270°.
        assert!((t.at_least(Dir::E, Dir::S, -3, 3) - 3.0 * q).abs() < 1e-12);
        // Straight ahead, arriving straight: none.
        assert_eq!(t.at_least(Dir::E, Dir::E, 0, 5), 0.0);
        // Straight ahead but arriving westwards: overshoot and reverse, 180°.
        assert!((t.at_least(Dir::E, Dir::W, 0, 5) - 2.0 * q).abs() < 1e-12);
        // Already there in the wrong heading: leave and come back, 270°.
        assert!((t.at_least(Dir::E, Dir::N, 0, 0) - 3.0 * q).abs() < 1e-12);
        assert_eq!(t.at_least(Dir::E, Dir::from_index(1), 2, 2), f64::INFINITY);
    }

    /// The table through a target into a heading after it agrees with its
    /// definition (each last heading, then the turn on) at offsets near
    /// and far, where the offset classes stop telling offsets apart.
    #[test]
    fn turning_through_a_target_is_the_least_over_last_headings() {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, 0.5).expect("a model");
        let turns = TurnCosts::new(&model);
        let t = ArrivalTurning::new(&turns);
        for d in (0..8).step_by(2).map(Dir::from_index) {
            for o in (0..8).step_by(2).map(Dir::from_index) {
                for dr in -5i64..=5 {
                    for dc in -5i64..=5 {
                        let want = (0..8)
                            .step_by(2)
                            .map(|l| {
                                let l = Dir::from_index(l);
                                t.at_least(d, l, dr, dc) + turns.between(l, o)
                            })
                            .fold(f64::INFINITY, f64::min);
                        let got = t.through(d, o, dr, dc);
                        assert!(
                            (got - want).abs() < 1e-12,
                            "{d:?}→{o:?} ({dr},{dc}): {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    /// Checked against a Dijkstra over (cell, heading) on open ground that
    /// charges turns only: the least turning that really reaches each
    /// nearby target in each last heading.
    #[test]
    fn agrees_with_a_search_on_open_ground() {
        let (t, q) = table();
        const R: i64 = 6;
        let side = (2 * R + 1) as usize;
        let index =
            |r: i64, c: i64, h: usize| (((r + R) as usize) * side + (c + R) as usize) * 4 + h;
        for d in 0..4 {
            let mut dist = vec![f64::INFINITY; side * side * 4];
            dist[index(0, 0, d)] = 0.0;
            // Bellman–Ford: costs are small multiples of q, few rounds settle them.
            for _ in 0..side * 2 {
                for r in -R..=R {
                    for c in -R..=R {
                        for h in 0..4 {
                            let g = dist[index(r, c, h)];
                            if !g.is_finite() {
                                continue;
                            }
                            for k in 0..4 {
                                let (sr, sc) = Dir::from_index(2 * k).delta();
                                let (nr, nc) = (r + i64::from(sr), c + i64::from(sc));
                                if nr.abs() > R || nc.abs() > R {
                                    continue;
                                }
                                let turn = match (h + 4 - k) % 4 {
                                    0 => 0.0,
                                    2 => 2.0 * q,
                                    _ => q,
                                };
                                let x = &mut dist[index(nr, nc, k)];
                                *x = x.min(g + turn);
                            }
                        }
                    }
                }
            }
            for l in 0..4 {
                for dr in -2i64..=2 {
                    for dc in -2i64..=2 {
                        let truth = dist[index(dr, dc, l)];
                        let got =
                            t.at_least(Dir::from_index(2 * d), Dir::from_index(2 * l), dr, dc);
                        assert!(
                            (got - truth).abs() < 1e-9,
                            "d {d} l {l} ({dr},{dc}): table {got}, search {truth}"
                        );
                    }
                }
            }
        }
    }
}
