//! Chaining lanes into one flight: greedy from the start (the lane end
//! cheapest to reach and enter, turns included, among the nearest few), then
//! whole-lane moves — move a lane elsewhere (either way round) and reverse a
//! run of lanes — while they save energy. Joins are priced by the link
//! oracle with both end turns, and remembered.

use super::Lane;
use crate::area::{CellId, Dir};
use crate::plan::Problem;
use crate::plan::links::LinkOracle;
use rustc_hash::FxHashMap;

/// Lanes looked at from each lane end, nearest first.
const NEAREST: usize = 10;
/// Passes of whole-lane moves at most.
const MAX_PASSES: usize = 50;
/// Margin (kJ) by which a straight-line bound must exceed the best so far
/// before a join is left unpriced: more than the bound's rounding, so that
/// pricing fewer joins never changes the chain.
const TIE: f64 = 1e-9;

/// One lane of the chain and whether it is flown against its heading.
type Flown = (usize, bool);

/// Where a flight enters or leaves a lane: the cell and the heading there.
type End = (CellId, Option<Dir>);

struct Joins<'l, 'o, 'a> {
    lanes: &'l [Lane],
    oracle: &'o mut LinkOracle<'a>,
    start: End,
    terminal: End,
    cache: FxHashMap<(u32, u32), f64>,
}

/// Index of the start and terminal pseudo-lanes in a chain.
const START: usize = usize::MAX - 1;
const TERMINAL: usize = usize::MAX;

impl Joins<'_, '_, '_> {
    fn entry(&self, (lane, back): Flown) -> End {
        if lane == TERMINAL {
            return self.terminal;
        }
        let l = &self.lanes[lane];
        if back {
            (l.cells[l.cells.len() - 1], Some(l.last.opposite()))
        } else {
            (l.cells[0], Some(l.heading))
        }
    }

    fn exit(&self, (lane, back): Flown) -> End {
        if lane == START {
            return self.start;
        }
        let l = &self.lanes[lane];
        if back {
            (l.cells[0], Some(l.heading.opposite()))
        } else {
            (l.cells[l.cells.len() - 1], Some(l.last))
        }
    }

    fn code(f: Flown) -> u32 {
        match f.0 {
            START | TERMINAL => u32::MAX,
            l => (l as u32) * 2 + u32::from(f.1),
        }
    }

    /// A cost no join from `a` into `b` can beat (without a search): the
    /// straight-line bound with the turns out of `a` and into `b`.
    fn at_least(&self, a: Flown, b: Flown) -> f64 {
        let ((from, tin), (to, tout)) = (self.exit(a), self.entry(b));
        if from == to { 0.0 } else { self.oracle.lower_bound_between(from, to, tin, tout) }
    }

    /// Energy from leaving `a` to flying into `b` along its heading.
    fn cost(&mut self, a: Flown, b: Flown) -> f64 {
        let key = (Self::code(a), Self::code(b));
        if key.0 != u32::MAX
            && key.1 != u32::MAX
            && let Some(&c) = self.cache.get(&key)
        {
            return c;
        }
        let ((from, tin), (to, tout)) = (self.exit(a), self.entry(b));
        let c = if from == to {
            match (tin, tout) {
                (Some(x), Some(y)) => self.oracle.turns().between(x, y),
                _ => 0.0,
            }
        } else {
            let r = self.oracle.link(from, to);
            if r.is_empty() { f64::INFINITY } else { self.oracle.best_between(&r, tin, tout).1 }
        };
        if key.0 != u32::MAX && key.1 != u32::MAX {
            self.cache.insert(key, c);
        }
        c
    }
}

/// Manhattan distance in cells.
fn manhattan(problem: &Problem, a: CellId, b: CellId) -> u32 {
    let (ca, cb) = (problem.grid.cell(a), problem.grid.cell(b));
    ca.row.abs_diff(cb.row) + ca.col.abs_diff(cb.col)
}

/// The lanes nearest to each lane (by their closest ends).
fn nearest(problem: &Problem, lanes: &[Lane]) -> Vec<Vec<usize>> {
    let ends: Vec<[CellId; 2]> =
        lanes.iter().map(|l| [l.cells[0], l.cells[l.cells.len() - 1]]).collect();
    (0..lanes.len())
        .map(|i| {
            let mut others: Vec<(u32, usize)> = (0..lanes.len())
                .filter(|&j| j != i)
                .map(|j| {
                    let d = ends[i]
                        .iter()
                        .flat_map(|&a| ends[j].iter().map(move |&b| (a, b)))
                        .map(|(a, b)| manhattan(problem, a, b))
                        .min()
                        .unwrap_or(u32::MAX);
                    (d, j)
                })
                .collect();
            others.sort_unstable();
            others.into_iter().take(NEAREST).map(|(_, j)| j).collect()
        })
        .collect()
}

/// The lanes in flying order, each with its direction.
pub(super) fn chain(problem: &Problem, oracle: &mut LinkOracle, lanes: &[Lane]) -> Vec<Flown> {
    let mut joins = Joins {
        lanes,
        oracle,
        start: (problem.start, problem.initial_heading),
        terminal: (problem.terminal, None),
        cache: FxHashMap::default(),
    };
    let near = nearest(problem, lanes);
    let mut seq = greedy(problem, &mut joins, lanes);
    improve(&mut joins, &near, &mut seq);
    seq.into_iter().filter(|f| f.0 != START && f.0 != TERMINAL).collect()
}

/// From the start, always the unflown lane cheapest to join next among the
/// `NEAREST` closest (by Manhattan distance to either end).
fn greedy(problem: &Problem, joins: &mut Joins, lanes: &[Lane]) -> Vec<Flown> {
    let mut left: Vec<usize> = (0..lanes.len()).collect();
    let mut seq = vec![(START, false)];
    while !left.is_empty() {
        let last = seq[seq.len() - 1];
        let here = joins.exit(last).0;
        left.sort_by_key(|&j| {
            let l = &lanes[j].cells;
            (manhattan(problem, here, l[0]).min(manhattan(problem, here, l[l.len() - 1])), j)
        });
        // Nearest first by what no join can beat, so that far joins (long
        // searches around obstacles) are only priced when they might win.
        let mut tries: Vec<(f64, usize, bool)> = left
            .iter()
            .take(NEAREST)
            .enumerate()
            .flat_map(|(k, &j)| {
                [false, true].map(|back| (joins.at_least(last, (j, back)), k, back))
            })
            .collect();
        tries.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        let mut best = (f64::INFINITY, 0usize, false);
        for (low, k, back) in tries {
            // Clearly dearer joins are left unpriced (the margin covers the
            // bound's rounding); ties go to the nearer lane, as when every
            // join was priced.
            if low > best.0 + TIE {
                break;
            }
            let c = joins.cost(last, (left[k], back));
            if c < best.0 || (c == best.0 && (k, back) < (best.1, best.2)) {
                best = (c, k, back);
            }
        }
        let j = left.swap_remove(best.1);
        seq.push((j, best.2));
    }
    seq.push((TERMINAL, false));
    seq
}

/// Or-opt of single lanes and 2-opt of lane runs against neighbour lists,
/// first improvement, until a pass finds nothing.
fn improve(joins: &mut Joins, near: &[Vec<usize>], seq: &mut Vec<Flown>) {
    for _ in 0..MAX_PASSES {
        let mut improved = false;
        for lane in 0..near.len() {
            improved |= move_lane(joins, near, seq, lane);
            improved |= reverse_run(joins, near, seq, lane);
        }
        if !improved {
            break;
        }
    }
}

fn position(seq: &[Flown], lane: usize) -> usize {
    seq.iter().position(|f| f.0 == lane).unwrap_or(0)
}

/// Moves `lane` next to one of its near lanes (either way round) when that
/// saves energy.
fn move_lane(joins: &mut Joins, near: &[Vec<usize>], seq: &mut Vec<Flown>, lane: usize) -> bool {
    let i = position(seq, lane);
    let (p, me, n) = (seq[i - 1], seq[i], seq[i + 1]);
    let kept = joins.cost(p, me) + joins.cost(me, n);
    // The join p → n may be long; it is priced only once a move might pay.
    let mut removed: Option<f64> = None;
    let removed_at_most = kept - joins.at_least(p, n);
    let mut best = (1e-9, usize::MAX, false);
    for &other in &near[lane] {
        let j = position(seq, other);
        // Insert between j−1 and j, or between j and j+1.
        for at in [j, j + 1] {
            if at == i || at == i + 1 || at == 0 || at >= seq.len() {
                continue;
            }
            let (a, b) = (seq[at - 1], seq[at]);
            for back in [false, true] {
                let m = (lane, back);
                let old = joins.cost(a, b);
                let low = joins.at_least(a, m) + joins.at_least(m, b) - old;
                if removed_at_most - low < best.0 - TIE {
                    continue;
                }
                let r = *removed.get_or_insert_with(|| kept - joins.cost(p, n));
                let saving = r - (joins.cost(a, m) + joins.cost(m, b) - old);
                if saving > best.0 {
                    best = (saving, at, back);
                }
            }
        }
    }
    if best.1 == usize::MAX {
        return false;
    }
    let at = best.1;
    seq.remove(i);
    let at = if at > i { at - 1 } else { at };
    seq.insert(at, (lane, best.2));
    true
}

/// Reverses the run of lanes between `lane` and one of its near lanes when
/// that saves energy (2-opt: joins are the same flown backwards).
fn reverse_run(joins: &mut Joins, near: &[Vec<usize>], seq: &mut [Flown], lane: usize) -> bool {
    let flip = |f: Flown| (f.0, !f.1);
    for &other in &near[lane] {
        let (a, b) = (position(seq, lane), position(seq, other));
        let (i, j) = if a < b { (a, b) } else { (b, a) };
        // Reverse seq[i..=j] (i ≥ 1, j ≤ len − 2): new joins i−1→j′ and i′→j+1.
        if i == 0 || j + 1 >= seq.len() || i == j {
            continue;
        }
        let before = joins.cost(seq[i - 1], seq[i]) + joins.cost(seq[j], seq[j + 1]);
        let low =
            joins.at_least(seq[i - 1], flip(seq[j])) + joins.at_least(flip(seq[i]), seq[j + 1]);
        if low > before + TIE {
            continue;
        }
        let after = joins.cost(seq[i - 1], flip(seq[j])) + joins.cost(flip(seq[i]), seq[j + 1]);
        if after < before - 1e-9 {
            seq[i..=j].reverse();
            seq[i..=j].iter_mut().for_each(|f| f.1 = !f.1);
            return true;
        }
    }
    false
}
