//! The exact solver: Held–Karp dynamic programming over (visited set, last
//! cell, arrival heading), using every non-dominated link variant, so it is
//! optimal for the same energy model LKH-D optimises. Exponential: for
//! checking the heuristics on small areas (at most [`MAX_EXACT_CELLS`]).

use super::links::{LinkOracle, TurnCosts, Variants};
use super::tour::Tour;
use super::{PlanError, Problem};
use crate::area::Dir;

/// Largest tour (start included) the exact solver accepts; 18 cells need
/// about 140 MB and a few seconds.
pub const MAX_EXACT_CELLS: usize = 18;

pub fn exact(problem: &Problem, oracle: &mut LinkOracle) -> Result<Tour, PlanError> {
    let m = problem.targets.len();
    if m + 1 > MAX_EXACT_CELLS {
        return Err(PlanError::TooLargeForExact { cells: m + 1, max: MAX_EXACT_CELLS });
    }
    if m == 0 {
        return Tour::from_order(problem, oracle, vec![problem.start]).ok_or(PlanError::NoTour);
    }
    let mut table = Table::new(problem, oracle);
    table.fill();
    let (i, d) = table.best_end().ok_or(PlanError::NoTour)?;
    let targets = table.walk_back(i, d).ok_or(PlanError::NoTour)?;
    let mut order = vec![problem.start];
    order.extend(targets.into_iter().rev().map(|k| problem.targets[k]));
    Tour::from_order(problem, oracle, order).ok_or(PlanError::NoTour)
}

/// The Held–Karp table: the cheapest energy of each (visited set, last
/// target, arrival heading), with the link variants it is built from.
struct Table {
    m: usize,
    turns: TurnCosts,
    initial_heading: Option<Dir>,
    from_start: Vec<Variants>,
    to_end: Vec<Variants>,
    /// Variants from target i to target j at `i * m + j`.
    pair: Vec<Variants>,
    dp: Vec<f64>,
}

impl Table {
    fn new(problem: &Problem, oracle: &mut LinkOracle) -> Self {
        let t = &problem.targets;
        let m = t.len();
        let from_start = t.iter().map(|&c| oracle.variants(problem.start, c)).collect();
        let to_end = t.iter().map(|&c| oracle.variants(c, problem.terminal)).collect();
        let pair = (0..m * m)
            .map(|k| {
                let (i, j) = (k / m, k % m);
                if i == j { Variants::new() } else { oracle.variants(t[i], t[j]) }
            })
            .collect();
        let full = (1usize << m) - 1;
        Table {
            m,
            turns: *oracle.turns(),
            initial_heading: problem.initial_heading,
            from_start,
            to_end,
            pair,
            dp: vec![f64::INFINITY; (full + 1) * m * 8],
        }
    }

    fn full(&self) -> usize {
        (1usize << self.m) - 1
    }

    fn idx(&self, set: usize, i: usize, d: usize) -> usize {
        (set * self.m + i) * 8 + d
    }

    /// Fills the table: first links from the start, then every extension
    /// by one unvisited target, sets in increasing order.
    fn fill(&mut self) {
        let (m, full) = (self.m, self.full());
        let Table { turns, initial_heading, from_start, pair, dp, .. } = self;
        let idx = |set: usize, i: usize, d: usize| (set * m + i) * 8 + d;
        for (i, vs) in from_start.iter().enumerate() {
            for v in vs {
                let c = v.cost + initial_heading.map_or(0.0, |h| turns.between(h, v.first));
                let k = idx(1 << i, i, v.last.index());
                if c < dp[k] {
                    dp[k] = c;
                }
            }
        }
        for set in 1..=full {
            for i in (0..m).filter(|i| set & (1 << i) != 0) {
                for d in 0..8 {
                    let val = dp[idx(set, i, d)];
                    if !val.is_finite() {
                        continue;
                    }
                    let din = Dir::from_index(d);
                    for j in (0..m).filter(|j| set & (1 << j) == 0) {
                        let next = set | (1 << j);
                        for w in &pair[i * m + j] {
                            let c = val + turns.between(din, w.first) + w.cost;
                            let k = idx(next, j, w.last.index());
                            if c < dp[k] {
                                dp[k] = c;
                            }
                        }
                    }
                }
            }
        }
    }

    /// The last target and heading of the cheapest tour once closed to the
    /// terminal; `None` when no tour exists.
    fn best_end(&self) -> Option<(usize, usize)> {
        let mut best = (f64::INFINITY, 0usize, 0usize);
        for i in 0..self.m {
            for d in 0..8 {
                let val = self.dp[self.idx(self.full(), i, d)];
                if !val.is_finite() {
                    continue;
                }
                for w in &self.to_end[i] {
                    let c = val + self.turns.between(Dir::from_index(d), w.first) + w.cost;
                    if c < best.0 {
                        best = (c, i, d);
                    }
                }
            }
        }
        best.0.is_finite().then_some((best.1, best.2))
    }

    /// The targets from the last back to the first, walking the table back
    /// from (all visited, `i`, `d`).
    fn walk_back(&self, mut i: usize, mut d: usize) -> Option<Vec<usize>> {
        let m = self.m;
        let mut set = self.full();
        let mut rev_order = vec![i];
        while set != (1 << i) {
            let here = self.dp[self.idx(set, i, d)];
            let prev_set = set & !(1 << i);
            let mut step = None;
            'search: for k in (0..m).filter(|k| prev_set & (1 << k) != 0) {
                for w in self.pair[k * m + i].iter().filter(|w| w.last.index() == d) {
                    for pd in 0..8 {
                        let pv = self.dp[self.idx(prev_set, k, pd)];
                        if pv.is_finite()
                            && pv + self.turns.between(Dir::from_index(pd), w.first) + w.cost
                                == here
                        {
                            step = Some((k, pd));
                            break 'search;
                        }
                    }
                }
            }
            (i, d) = step?;
            set = prev_set;
            rev_order.push(i);
        }
        Some(rev_order)
    }
}
