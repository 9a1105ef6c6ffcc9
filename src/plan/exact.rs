//! The exact solver: Held–Karp dynamic programming over (visited set, last
//! cell, arrival heading), using every non-dominated link variant, so it is
//! optimal for the same energy model LKH-D optimises. Exponential: for
//! checking the heuristics on small areas (at most [`MAX_EXACT_CELLS`]).

use super::links::{LinkOracle, Variants};
use super::tour::Tour;
use super::{PlanError, Problem};
use crate::area::Dir;

/// Largest tour (start included) the exact solver accepts; 18 cells need
/// about 140 MB and a few seconds.
pub const MAX_EXACT_CELLS: usize = 18;

pub fn exact(problem: &Problem, oracle: &mut LinkOracle) -> Result<Tour, PlanError> {
    let t = &problem.targets;
    let m = t.len();
    if m + 1 > MAX_EXACT_CELLS {
        return Err(PlanError::TooLargeForExact { cells: m + 1, max: MAX_EXACT_CELLS });
    }
    let turns = *oracle.turns();
    if m == 0 {
        return Tour::from_order(problem, oracle, vec![problem.start]).ok_or(PlanError::NoTour);
    }
    let from_start: Vec<Variants> = t.iter().map(|&c| oracle.variants(problem.start, c)).collect();
    let to_end: Vec<Variants> = t.iter().map(|&c| oracle.variants(c, problem.terminal)).collect();
    let pair: Vec<Variants> = (0..m * m)
        .map(|k| {
            let (i, j) = (k / m, k % m);
            if i == j { Variants::new() } else { oracle.variants(t[i], t[j]) }
        })
        .collect();
    let full = (1usize << m) - 1;
    let idx = |set: usize, i: usize, d: usize| (set * m + i) * 8 + d;
    let mut dp = vec![f64::INFINITY; (full + 1) * m * 8];
    for (i, vs) in from_start.iter().enumerate() {
        for v in vs {
            let c = v.cost + problem.initial_heading.map_or(0.0, |h| turns.between(h, v.first));
            let k = idx(1 << i, i, v.last.index());
            if c < dp[k] {
                dp[k] = c;
            }
        }
    }
    for set in 1..=full {
        for i in 0..m {
            if set & (1 << i) == 0 {
                continue;
            }
            for d in 0..8 {
                let val = dp[idx(set, i, d)];
                if !val.is_finite() {
                    continue;
                }
                let din = Dir::from_index(d);
                for j in 0..m {
                    if set & (1 << j) != 0 {
                        continue;
                    }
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
    // Close to the terminal.
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for i in 0..m {
        for d in 0..8 {
            let val = dp[idx(full, i, d)];
            if !val.is_finite() {
                continue;
            }
            for w in &to_end[i] {
                let c = val + turns.between(Dir::from_index(d), w.first) + w.cost;
                if c < best.0 {
                    best = (c, i, d);
                }
            }
        }
    }
    if !best.0.is_finite() {
        return Err(PlanError::NoTour);
    }
    // Walk the table back.
    let (_, mut i, mut d) = best;
    let mut set = full;
    let mut rev_order = vec![t[i]];
    while set != (1 << i) {
        let here = dp[idx(set, i, d)];
        let prev_set = set & !(1 << i);
        let mut step = None;
        'search: for k in 0..m {
            if prev_set & (1 << k) == 0 {
                continue;
            }
            for w in pair[k * m + i].iter().filter(|w| w.last.index() == d) {
                for pd in 0..8 {
                    let pv = dp[idx(prev_set, k, pd)];
                    if pv.is_finite()
                        && pv + turns.between(Dir::from_index(pd), w.first) + w.cost == here
                    {
                        step = Some((k, pd));
                        break 'search;
                    }
                }
            }
        }
        let (k, pd) = step.ok_or(PlanError::NoTour)?;
        set = prev_set;
        i = k;
        d = pd;
        rev_order.push(t[i]);
    }
    let mut order = vec![problem.start];
    order.extend(rev_order.into_iter().rev());
    Tour::from_order(problem, oracle, order).ok_or(PlanError::NoTour)
}
