//! LKH-D: Lin–Kernighan-style local search with the turn-aware energy inside
//! every move evaluation (the paper's §IV-D, done properly: the reference
//! scored moves by distance and only checked energy on acceptance).
//!
//! Moves: 2-opt, Or-opt (segments of 1–3 cells, both orientations) and a
//! sequential 3-opt (segment exchange with and without reversals), all tried
//! against candidate lists with don't-look bits, all evaluated in O(1) by
//! [`Tour::evaluate`]. Between descents a seeded, local double-bridge kick
//! perturbs the tour; the kick is kept only if the descent after it finds a
//! cheaper tour. Same seed, same kick budget ⇒ same tour.

use super::Problem;
use super::candidates::{Candidates, DEFAULT_COUNT, DEFAULT_RADIUS};
use super::links::LinkOracle;
use super::reconnect::{Evaluation, Seg, Segs};
use super::tour::Tour;
use crate::area::CellId;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use smallvec::smallvec;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Smallest energy change (kJ) counted as an improvement.
const EPS: f64 = 1e-7;

/// How hard LKH-D searches.
#[derive(Clone, Debug)]
pub struct LkhdOptions {
    pub seed: u64,
    /// Number of kicks; `None` picks a budget from the tour size.
    pub kicks: Option<usize>,
    /// Stop kicking after this long (makes the result depend on machine speed).
    pub time_limit: Option<Duration>,
    pub candidates: usize,
    pub radius: f64,
}

impl Default for LkhdOptions {
    fn default() -> Self {
        LkhdOptions {
            seed: 1,
            kicks: None,
            time_limit: None,
            candidates: DEFAULT_COUNT,
            radius: DEFAULT_RADIUS,
        }
    }
}

/// The default kick budget for a tour of `n` cells.
pub fn default_kicks(n: usize) -> usize {
    (10 * n).clamp(300, 30_000)
}

/// What the search did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SearchStats {
    pub kicks: usize,
    pub improving_kicks: usize,
    pub two_opt_moves: usize,
    pub or_opt_moves: usize,
    pub three_opt_moves: usize,
    pub evaluations: u64,
    /// Energy saved by re-choosing link variants along the final order, kJ.
    pub polish_kj: f64,
    #[serde(skip)]
    pub time_to_best: Duration,
}

struct Search<'p, 'g, 'o, 'a> {
    problem: &'p Problem<'g>,
    oracle: &'o mut LinkOracle<'a>,
    cand: Candidates,
    tour: Tour,
    queue: VecDeque<CellId>,
    queued: Vec<bool>,
    stats: SearchStats,
}

#[derive(Clone, Copy, PartialEq)]
enum MoveKind {
    TwoOpt,
    OrOpt,
    ThreeOpt,
}

impl<'p, 'g, 'o, 'a> Search<'p, 'g, 'o, 'a> {
    fn push(&mut self, c: CellId) {
        if self.tour.pos(c).is_some() && !self.queued[c as usize] {
            self.queued[c as usize] = true;
            self.queue.push_back(c);
        }
    }

    fn queue_all(&mut self) {
        for i in 0..self.tour.len() {
            let c = self.tour.cell(i);
            self.push(c);
        }
    }

    fn consider(&mut self, segs: Segs, best: &mut Option<(Segs, Evaluation)>) {
        self.stats.evaluations += 1;
        if let Some(e) = self.tour.evaluate(self.oracle, &segs, true) {
            let bar = best.as_ref().map_or(-EPS, |(_, b)| b.delta);
            if e.delta < bar {
                *best = Some((segs, e));
            }
        }
    }

    fn two_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let n = self.tour.len();
        let i = self.tour.pos(a)?;
        let mut best = None;
        let cands: Vec<CellId> = self.cand.of(a).to_vec();
        for c in cands {
            let Some(j) = self.tour.pos(c) else { continue };
            let (p, q) = (i.min(j), i.max(j));
            if q < p + 2 {
                continue;
            }
            let mut succ: Segs = smallvec![Seg::fwd(0, p), Seg::rev(p + 1, q)];
            if q + 1 < n {
                succ.push(Seg::fwd(q + 1, n - 1));
            }
            self.consider(succ, &mut best);
            if p >= 1 {
                self.consider(
                    smallvec![Seg::fwd(0, p - 1), Seg::rev(p, q - 1), Seg::fwd(q, n - 1)],
                    &mut best,
                );
            }
        }
        best
    }

    fn or_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let n = self.tour.len();
        let i = self.tour.pos(a)?;
        if i == 0 {
            return None;
        }
        let mut best = None;
        for len in 1..=3usize {
            let mut spans = vec![(i, i + len - 1)];
            if len > 1 && i + 1 >= len {
                spans.push((i + 1 - len, i));
            }
            for (s, e) in spans {
                if s < 1 || e > n - 1 {
                    continue;
                }
                let mut ends = vec![self.tour.cell(s)];
                if e != s {
                    ends.push(self.tour.cell(e));
                }
                for x in ends {
                    let cands: Vec<CellId> = self.cand.of(x).to_vec();
                    for c in cands {
                        let Some(j) = self.tour.pos(c) else { continue };
                        if (s..=e).contains(&j) {
                            continue;
                        }
                        for p in [Some(j), j.checked_sub(1)].into_iter().flatten() {
                            if p + 1 >= s && p <= e {
                                continue;
                            }
                            for rev in [false, true] {
                                let moved = Seg {
                                    lo: s as u32,
                                    hi: e as u32,
                                    rev,
                                };
                                let mut segs: Segs = smallvec![];
                                if p + 1 < s {
                                    segs.push(Seg::fwd(0, p));
                                    segs.push(moved);
                                    segs.push(Seg::fwd(p + 1, s - 1));
                                    if e + 1 < n {
                                        segs.push(Seg::fwd(e + 1, n - 1));
                                    }
                                } else {
                                    segs.push(Seg::fwd(0, s - 1));
                                    segs.push(Seg::fwd(e + 1, p));
                                    segs.push(moved);
                                    if p + 1 < n {
                                        segs.push(Seg::fwd(p + 1, n - 1));
                                    }
                                }
                                self.consider(segs, &mut best);
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// Sequential 3-opt from the link out of `a`: A=[0..x] B=[x+1..y]
    /// C=[y+1..z] D=[z+1..], reconnected as A C B D, A C B' D, A C' B D or
    /// A B' C' D, with the first new link from `a` to one of its candidates.
    fn three_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let n = self.tour.len();
        let x = self.tour.pos(a)?;
        if x + 2 >= n {
            return None;
        }
        let t2 = self.tour.cell(x + 1);
        let removed = self.tour.link(x).cost + self.tour.turn_at(x) + self.tour.turn_at(x + 1);
        let mut best = None;
        let cand_a: Vec<CellId> = self.cand.of(a).to_vec();
        let cand_t2: Vec<CellId> = self.cand.of(t2).to_vec();
        let tail = |z: usize| (z + 1 < n).then(|| Seg::fwd(z + 1, n - 1));
        for c in cand_a {
            let Some(y1) = self.tour.pos(c) else { continue };
            if y1 <= x + 1 || self.oracle.lower_bound(a, c) >= removed {
                continue;
            }
            // a → head of C (C starts at y1): A C B D and A C B' D.
            let y = y1 - 1;
            let cand_y: Vec<CellId> = self.cand.of(self.tour.cell(y)).to_vec();
            for (d, reverse_b) in cand_t2
                .iter()
                .map(|&d| (d, false))
                .chain(cand_y.iter().map(|&d| (d, true)))
            {
                let Some(z) = self.tour.pos(d) else { continue };
                if z < y1 {
                    continue;
                }
                let b = if reverse_b {
                    Seg::rev(x + 1, y)
                } else {
                    Seg::fwd(x + 1, y)
                };
                let mut segs: Segs = smallvec![Seg::fwd(0, x), Seg::fwd(y1, z), b];
                segs.extend(tail(z));
                self.consider(segs, &mut best);
            }
            // a → C' head (C ends at z = y1): A C' B D.
            let z = y1;
            for &d in &cand_t2 {
                let Some(p) = self.tour.pos(d) else { continue };
                if p < x + 2 || p > z {
                    continue;
                }
                let y = p - 1;
                let mut segs: Segs =
                    smallvec![Seg::fwd(0, x), Seg::rev(y + 1, z), Seg::fwd(x + 1, y)];
                segs.extend(tail(z));
                self.consider(segs, &mut best);
            }
            // a → B' head (B ends at y = y1): A B' C' D.
            let y = y1;
            for &d in &cand_t2 {
                let Some(z) = self.tour.pos(d) else { continue };
                if z <= y {
                    continue;
                }
                let mut segs: Segs =
                    smallvec![Seg::fwd(0, x), Seg::rev(x + 1, y), Seg::rev(y + 1, z)];
                segs.extend(tail(z));
                self.consider(segs, &mut best);
            }
        }
        best
    }

    fn apply(&mut self, kind: MoveKind, segs: &Segs, eval: &Evaluation) {
        let mut touched: Vec<CellId> = Vec::with_capacity(2 * segs.len());
        for s in segs {
            touched.push(self.tour.cell(s.lo as usize));
            touched.push(self.tour.cell(s.hi as usize));
        }
        self.tour.apply(segs, eval);
        match kind {
            MoveKind::TwoOpt => self.stats.two_opt_moves += 1,
            MoveKind::OrOpt => self.stats.or_opt_moves += 1,
            MoveKind::ThreeOpt => self.stats.three_opt_moves += 1,
        }
        for c in touched {
            self.push(c);
        }
    }

    /// Local search until no candidate move improves.
    fn descend(&mut self) {
        while let Some(a) = self.queue.pop_front() {
            self.queued[a as usize] = false;
            let found = self
                .two_opt(a)
                .map(|m| (MoveKind::TwoOpt, m))
                .or_else(|| self.or_opt(a).map(|m| (MoveKind::OrOpt, m)))
                .or_else(|| self.three_opt(a).map(|m| (MoveKind::ThreeOpt, m)));
            if let Some((kind, (segs, eval))) = found {
                self.apply(kind, &segs, &eval);
                self.push(a);
            }
        }
    }

    /// A spatially local double bridge: three cuts next to a random cell
    /// and two of its candidates, the segments between them swapped
    /// (A C B D). The new links join cells that are near each other, so the
    /// kick is cheap to evaluate and easy for the descent to build on.
    fn kick(&mut self, rng: &mut ChaCha8Rng) -> bool {
        let n = self.tour.len();
        if n < 5 {
            return false;
        }
        let a = self.tour.cell(rng.random_range(0..n));
        let ca = self.cand.of(a);
        if ca.len() < 2 {
            return false;
        }
        let b = ca[rng.random_range(0..ca.len())];
        let cb = self.cand.of(b);
        let c = if rng.random_range(0..2) == 0 || cb.is_empty() {
            ca[rng.random_range(0..ca.len())]
        } else {
            cb[rng.random_range(0..cb.len())]
        };
        let (Some(pa), Some(pb), Some(pc)) = (self.tour.pos(a), self.tour.pos(b), self.tour.pos(c))
        else {
            return false;
        };
        let mut cuts = [pa, pb, pc];
        cuts.sort_unstable();
        let [x, y, z] = cuts;
        if x == y || y == z {
            return false;
        }
        let mut segs: Segs = smallvec![Seg::fwd(0, x), Seg::fwd(y + 1, z), Seg::fwd(x + 1, y)];
        if z + 1 < n {
            segs.push(Seg::fwd(z + 1, n - 1));
        }
        let Some(eval) = self.tour.evaluate(self.oracle, &segs, false) else {
            return false;
        };
        let mut touched = Vec::new();
        for s in &segs {
            touched.push(self.tour.cell(s.lo as usize));
            touched.push(self.tour.cell(s.hi as usize));
        }
        self.tour.apply(&segs, &eval);
        for c in touched {
            self.push(c);
        }
        true
    }
}

/// Improves `tour` with LKH-D. `started` is when planning began (for the
/// time-to-best figure and the time limit).
pub fn improve(
    problem: &Problem,
    oracle: &mut LinkOracle,
    tour: Tour,
    opts: &LkhdOptions,
    started: Instant,
) -> (Tour, SearchStats) {
    let cand = Candidates::build(problem, opts.candidates, opts.radius);
    let grid_len = problem.grid.len();
    let mut s = Search {
        problem,
        oracle,
        cand,
        tour,
        queue: VecDeque::new(),
        queued: vec![false; grid_len],
        stats: SearchStats::default(),
    };
    if s.tour.len() < 4 {
        s.stats.time_to_best = started.elapsed();
        return (s.tour, s.stats);
    }
    s.queue_all();
    s.descend();
    let p = s.tour.polish(s.problem, s.oracle);
    if p > 0.0 {
        s.queue_all();
        s.descend();
    }
    let mut best = s.tour.clone();
    s.stats.time_to_best = started.elapsed();
    let kicks = opts.kicks.unwrap_or_else(|| default_kicks(s.tour.len()));
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    for _ in 0..kicks {
        if opts.time_limit.is_some_and(|t| started.elapsed() >= t) {
            break;
        }
        s.stats.kicks += 1;
        if !s.kick(&mut rng) {
            continue;
        }
        s.descend();
        let eq: bool = std::env::var("EECPP_EQ").is_ok();
        if s.tour.total() < best.total() - EPS || (eq && s.tour.total() <= best.total() + EPS) {
            best.copy_from(&s.tour);
            s.stats.improving_kicks += 1;
            s.stats.time_to_best = started.elapsed();
        } else {
            s.tour.copy_from(&best);
        }
    }
    let saved = best.polish(s.problem, s.oracle);
    if saved > 0.0 {
        s.stats.time_to_best = started.elapsed();
    }
    s.stats.polish_kj = p + saved;
    (best, s.stats)
}
