//! LKH-D: Lin–Kernighan-style local search with the turn-aware energy inside
//! every move evaluation (the paper's §IV-D, done properly: the reference
//! scored moves by distance and only checked energy on acceptance).
//!
//! Moves: 2-opt, Or-opt (segments of 1 to `or_opt_max` cells, 8 by
//! default, the whole straight run through a cell when it is longer, and
//! on large tours segments reaching up to 60 cells further and ending
//! where the tour turns; both orientations) and a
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

mod moves;

/// Smallest energy change (kJ) counted as an improvement: `EPS`, or for
/// tours of very large energies `EPS_REL` of the tour (rounding noise grows
/// with the numbers summed; an absolute threshold alone lets a search
/// chase noise forever).
const EPS: f64 = 1e-7;
const EPS_REL: f64 = 1e-12;

/// The improvement threshold for a tour of `total` kJ.
pub fn threshold(total: f64) -> f64 {
    EPS.max(total.abs() * EPS_REL)
}

/// How hard LKH-D searches.
#[derive(Clone, Debug)]
pub struct LkhdOptions {
    pub seed: u64,
    /// Number of kicks; `None` picks a budget from the tour size.
    pub kicks: Option<usize>,
    /// Stop kicking after this long (makes the result depend on machine speed).
    pub time_limit: Option<Duration>,
    /// Candidates per cell and the flown radius (cells) they are drawn from.
    pub candidates: usize,
    pub radius: f64,
    /// Longest segment Or-opt moves (the classic 3 is too short to move a
    /// lane of a coverage pattern).
    pub or_opt_max: usize,
    /// Keep a kicked tour that is exactly as good as the best: lets the
    /// search drift across the many equal-energy tours of grid coverage.
    pub accept_equal: bool,
    /// Also build the lane start where it fits (see `solve`'s `construct`)
    /// and begin from the cheaper of it and the look-ahead start.
    pub lane_start: bool,
    /// With `kicks` unset, at least this many (`PLAN_MIN_KICKS`, 3,000); a
    /// fleet's many small tours set it to 0.
    pub kick_floor: usize,
    /// Also search from the LP-guided start (`lanes::lp_start`) on a
    /// second thread and keep the cheaper end (in both neighbourhoods).
    pub lp_start: bool,
    /// On tours of `LONG_SEGMENT_MIN_TOUR` (800) cells or more, Or-opt also
    /// moves segments longer than `or_opt_max` that end where the tour turns.
    pub long_segments: bool,
    /// On tours of `LONG_SEGMENT_MIN_TOUR` (800) cells or more where turns
    /// dominate ([`Problem::turn_dominated`]), Or-opt's first gain test
    /// bounds the link that closes a segment's gap with the turns at its
    /// ends, not by its length alone: a segment whose removal cannot pay
    /// for those turns is not tried, which is most of them. With the same
    /// kicks, on 8 maps with holes of 38×38 (4-neighbourhood): 5 moves per
    /// 90° 18,292 → 18,278 kJ in 0.43 → 0.29 s, 50 moves 84,523 → 84,537
    /// kJ in 0.81 → 0.52 s. The 3,251-cell campus map (seeds 1–3, with
    /// the 8,000 kicks it had already): 5 moves the same mean, 50 moves
    /// +0.3 % on average (−0.3 to +1.0 %), in 2.0–2.4 → 1.3–1.6 s. At the
    /// paper's ratio it cost 0.2 % for 10–15 % less time, and on 20×20 at
    /// 50 moves 0.8 % (0.4 % even with twice the kicks), so it stays off
    /// there.
    pub turn_aware_gap: bool,
}

impl Default for LkhdOptions {
    fn default() -> Self {
        LkhdOptions {
            seed: 1,
            kicks: None,
            time_limit: None,
            candidates: DEFAULT_COUNT,
            radius: DEFAULT_RADIUS,
            or_opt_max: 8,
            accept_equal: true,
            lane_start: true,
            lp_start: true,
            long_segments: true,
            turn_aware_gap: true,
            kick_floor: PLAN_MIN_KICKS,
        }
    }
}

/// Tours of at least this many cells get Or-opt's long segments
/// ([`LkhdOptions::long_segments`]). Below it the search already ends
/// within about 1 % of the proved optima (bound benchmark, 100–600 cells)
/// and the long segments only cost time: on 8 maps with holes of 20×20 at
/// 50 moves per 90°, mean tour / LP 1.0737 → 1.0782 (one seed; 1.0739 →
/// 1.0779 and 1.0734 → 1.0729 with two others) at 1.7× the time. On 8 of
/// 38×38 (about 1,050 cells), 1.0725 → 1.0676, 1.0869 → 1.0824 and
/// 1.0984 → 1.0797 at the paper's ratio, 5 and 50 moves per 90°.
pub const LONG_SEGMENT_MIN_TOUR: usize = 800;

/// Long segments tried each way from a cell (the nearest ends at a turn).
/// Of 3, 4, 6, 8 and 12 (with the longest 40–120 cells), 6 and 60 gave
/// the lowest tours at 38×38 for the time.
pub const LONG_SEGMENT_ENDS: usize = 6;

/// How far a long segment reaches past the cell it is tried from, cells
/// (so it is at most 61 cells long).
pub const LONG_SEGMENT_MAX: usize = 60;

/// The default kick budget for a tour of `n` cells: 6 per cell, 300 to
/// 8,000 — on a 2-core machine the 3,251-cell campus map then plans in about
/// a second (4,000 kicks: 0.78 s, 4,950 kJ; 8,000: 1.07 s, −0.8 %; 10,000:
/// 1.19 s, −1.1 %; 19,500: 1.8 s, −1.6 %), a 1,044-cell one in 0.5 s. The
/// onboard replan sets its own budget (`replan.kicks_per_cell`).
pub fn default_kicks(n: usize) -> usize {
    (6 * n).clamp(300, 8_000)
}

/// At least this many kicks by default where tours are made of lanes
/// ([`Problem::lane_shaped`]: the 4-neighbourhood, or turns that dominate),
/// for each of the two starts (see `two_starts`). Maps of 100–600 cells
/// there keep improving long after 6 kicks per cell. On the bound
/// benchmark's maps with holes (4 seeds each, 2 cores), against 6 per cell
/// with a floor of 1,500 where turns dominate: 20×20 −1.4 %, −1.2 % and
/// −1.1 % at the paper's ratio, 5 and 50 moves per 90° (0.11 → 0.26 s,
/// 0.21 → 0.51 s, 0.67 → 1.39 s), 28×28 −0.6 %, −0.2 %, −1.0 %; 12×12
/// −0.2 % at the paper's ratio, unchanged at 5 and 50 (at their proved
/// optima already).
pub const LANE_SHAPED_MIN_KICKS: usize = 6_000;

/// At least this many kicks by default for a plan of its own (not one of
/// a fleet's tours: [`LkhdOptions::kick_floor`]). At 6 per cell a
/// 100-cell map stops after 50–90 ms, far inside the ground's second,
/// and some have more to give: at the paper's ratio in the
/// 8-neighbourhood, 3,000 kicks take area2 from 160.74 kJ to 157.22 kJ,
/// its proved optimum, and 20×20 maps with holes 3.1 %, 0, 0.5 % and
/// 0.4 % lower (seeds 1–4), in 0.14–0.32 s.
pub const PLAN_MIN_KICKS: usize = 3_000;

/// The default kicks where Or-opt's gap test is turn-aware
/// ([`LkhdOptions::turn_aware_gap`]): the test makes each kick about a
/// third cheaper, and the time saved buys more of them. On 8 maps with
/// holes of 38×38 (seeds 1–8, about 1,050 cells): 5 moves per 90° 18,292
/// kJ in 0.43 s at 6 kicks per cell without the test, 18,278 kJ in 0.29 s
/// with it, 18,250 kJ in 0.32 s with it and these kicks; 50 moves 84,523
/// kJ in 0.81 s, 84,537 in 0.52 s, 84,341 in 0.64 s. The 3,251-cell
/// campus map had 8,000 already.
pub const TURN_AWARE_KICKS: usize = 8_000;

/// The default kick budget for this problem's tour of `n` cells, at least
/// `floor`; [`TURN_AWARE_KICKS`] at least where the gap test is turn-aware.
fn default_kicks_for(problem: &Problem, n: usize, floor: usize, turn_aware: bool) -> usize {
    let k = default_kicks(n).max(floor);
    let k = if problem.lane_shaped() { k.max(LANE_SHAPED_MIN_KICKS) } else { k };
    if turn_aware { k.max(TURN_AWARE_KICKS) } else { k }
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
    /// The tour kept came from the LP-guided lane start (`lp_start`).
    pub lp_start_kept: bool,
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
    or_opt_max: usize,
    /// How many long segments Or-opt tries each way from a cell (0: none;
    /// see [`LONG_SEGMENT_MIN_TOUR`]).
    long_ends: usize,
    /// Or-opt's first gain test charges the closing link's end turns (see
    /// [`LkhdOptions::turn_aware_gap`]).
    turn_aware_gap: bool,
    /// Positions changed since the tour last matched the best tour.
    dirty: Option<(usize, usize)>,
    /// Smallest change counted as an improvement (see [`threshold`]).
    eps: f64,
    /// The search stops here, wherever it is.
    deadline: Option<Instant>,
}

#[derive(Clone, Copy, PartialEq)]
enum MoveKind {
    Two,
    Or,
    Three,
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

    /// The cell at position `i`, or the terminal for `i == len`.
    fn at(&self, i: usize) -> CellId {
        if i < self.tour.len() { self.tour.cell(i) } else { self.tour.terminal() }
    }

    fn apply(&mut self, kind: MoveKind, segs: &Segs, eval: &Evaluation) {
        let mut touched: Vec<CellId> = Vec::with_capacity(2 * segs.len());
        for s in segs {
            touched.push(self.tour.cell(s.lo as usize));
            touched.push(self.tour.cell(s.hi as usize));
        }
        let r = self.tour.apply(segs, eval);
        self.mark(r);
        match kind {
            MoveKind::Two => self.stats.two_opt_moves += 1,
            MoveKind::Or => self.stats.or_opt_moves += 1,
            MoveKind::Three => self.stats.three_opt_moves += 1,
        }
        for c in touched {
            self.push(c);
        }
    }

    /// Local search until no candidate move improves.
    fn descend(&mut self) {
        let mut steps = 0u32;
        while let Some(a) = self.queue.pop_front() {
            self.queued[a as usize] = false;
            steps = steps.wrapping_add(1);
            if steps.is_multiple_of(64) && self.deadline.is_some_and(|d| Instant::now() >= d) {
                for c in self.queue.drain(..) {
                    self.queued[c as usize] = false;
                }
                return;
            }
            let found = self
                .two_opt(a)
                .map(|m| (MoveKind::Two, m))
                .or_else(|| self.or_opt(a).map(|m| (MoveKind::Or, m)))
                .or_else(|| self.three_opt(a).map(|m| (MoveKind::Three, m)));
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
        let r = self.tour.apply(&segs, &eval);
        self.mark(r);
        for c in touched {
            self.push(c);
        }
        true
    }

    fn mark(&mut self, (lo, hi): (usize, usize)) {
        self.dirty = Some(match self.dirty {
            None => (lo, hi),
            Some((a, b)) => (a.min(lo), b.max(hi)),
        });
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
    let tour_len = tour.len();
    let grid_len = problem.grid.len();
    let mut s = Search {
        problem,
        oracle,
        cand,
        tour,
        queue: VecDeque::new(),
        queued: vec![false; grid_len],
        stats: SearchStats::default(),
        or_opt_max: opts.or_opt_max.max(1),
        long_ends: if opts.long_segments && tour_len >= LONG_SEGMENT_MIN_TOUR {
            LONG_SEGMENT_ENDS
        } else {
            0
        },
        turn_aware_gap: opts.turn_aware_gap
            && tour_len >= LONG_SEGMENT_MIN_TOUR
            && problem.turn_dominated(),
        dirty: None,
        eps: 0.0,
        deadline: opts.time_limit.map(|t| started + t),
    };
    s.eps = threshold(s.tour.total());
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
    s.dirty = None;
    s.stats.time_to_best = started.elapsed();
    let kicks = opts.kicks.unwrap_or_else(|| {
        default_kicks_for(s.problem, s.tour.len(), opts.kick_floor, s.turn_aware_gap)
    });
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
        let Some((lo, hi)) = s.dirty.take() else { continue };
        if s.tour.total() < best.total() - s.eps {
            best.copy_range_from(&s.tour, lo, hi);
            s.stats.improving_kicks += 1;
            s.stats.time_to_best = started.elapsed();
        } else if opts.accept_equal && s.tour.total() <= best.total() + s.eps {
            best.copy_range_from(&s.tour, lo, hi);
        } else {
            s.tour.copy_range_from(&best, lo, hi);
        }
    }
    let saved = best.polish(s.problem, s.oracle);
    if saved > 0.0 {
        s.stats.time_to_best = started.elapsed();
    }
    s.stats.polish_kj = p + saved;
    (best, s.stats)
}

#[cfg(test)]
mod tests;
