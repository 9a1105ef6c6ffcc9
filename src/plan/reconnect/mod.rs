//! Every local-search move is a reconnection: cut the tour into segments and
//! lay them out again in a new order, some reversed. This module evaluates
//! such a move in O(number of segments) — the removed links, the new links
//! (choosing their variants jointly by a small dynamic programme) and the
//! turns at every segment end — and applies it.
//!
//! Reversing a segment keeps its inside cost: a path flown backwards has the
//! same length and the same turn angles.

use super::links::{LinkOracle, LinkRef, MAX_VARIANTS, Variant};
use super::tour::Tour;
use crate::area::{CellId, Dir};
use smallvec::SmallVec;

mod fast_moves;

/// Positions `lo..=hi` of the current tour, flown backwards when `rev`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seg {
    pub lo: u32,
    pub hi: u32,
    pub rev: bool,
}

impl Seg {
    pub fn fwd(lo: usize, hi: usize) -> Seg {
        Seg { lo: lo as u32, hi: hi as u32, rev: false }
    }
    pub fn rev(lo: usize, hi: usize) -> Seg {
        Seg { lo: lo as u32, hi: hi as u32, rev: true }
    }
    pub fn len(&self) -> usize {
        (self.hi - self.lo + 1) as usize
    }
    /// Segments always hold at least one position.
    pub fn is_empty(&self) -> bool {
        false
    }
    fn head(&self) -> usize {
        if self.rev { self.hi as usize } else { self.lo as usize }
    }
    fn tail(&self) -> usize {
        if self.rev { self.lo as usize } else { self.hi as usize }
    }
}

const NONE: Variant = Variant { first: Dir::E, last: Dir::E, cost: 0.0 };

/// Most segments a move may have.
pub const MAX_SEGS: usize = 6;

pub type Segs = SmallVec<[Seg; MAX_SEGS]>;

/// The outcome of evaluating a move: its energy change and the chosen
/// variant of every junction (link out of each segment's tail).
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub delta: f64,
    choices: SmallVec<[Variant; MAX_SEGS]>,
}

impl Tour {
    /// Heading leaving a segment's head from inside it (segment of ≥ 2 cells).
    fn inner_out(&self, s: &Seg) -> Dir {
        if s.rev {
            self.link(s.hi as usize - 1).last.opposite()
        } else {
            self.link(s.lo as usize).first
        }
    }

    /// Heading arriving at a segment's tail from inside it (segment of ≥ 2 cells).
    fn inner_in(&self, s: &Seg) -> Dir {
        if s.rev {
            self.link(s.lo as usize).first.opposite()
        } else {
            self.link(s.hi as usize - 1).last
        }
    }

    fn junction_cells(&self, segs: &[Seg], j: usize) -> (CellId, CellId) {
        let from = self.cell(segs[j].tail());
        let to = match segs.get(j + 1) {
            Some(t) => self.cell(t.head()),
            None => self.terminal(),
        };
        (from, to)
    }

    /// The headings [`Self::best_variants`] charges junction `j`'s turns
    /// against on their own: into it from inside a segment of two or more
    /// cells (or the tour's heading at the start), out of it into the next
    /// such segment. A one-cell segment's turn couples two junctions and
    /// leaves both ends free.
    fn junction_headings(&self, segs: &[Seg], j: usize) -> (Option<Dir>, Option<Dir>) {
        let tin = if segs[j].len() >= 2 {
            Some(self.inner_in(&segs[j]))
        } else if j == 0 {
            self.heading()
        } else {
            None
        };
        let tout = segs.get(j + 1).filter(|t| t.len() >= 2).map(|t| self.inner_out(t));
        (tin, tout)
    }

    fn fixed_junction(&self, segs: &[Seg], j: usize) -> Option<Variant> {
        let s = segs[j];
        match segs.get(j + 1) {
            Some(t) => {
                if !s.rev && !t.rev && t.lo == s.hi + 1 {
                    Some(self.link(s.hi as usize))
                } else if s.rev && t.rev && t.hi + 1 == s.lo {
                    Some(self.link(t.hi as usize).reversed())
                } else {
                    None
                }
            }
            None => (!s.rev && s.hi as usize + 1 == self.len()).then(|| self.link(s.hi as usize)),
        }
    }

    /// Energy of the links a move cuts plus the turns at every segment end,
    /// in the current tour.
    fn cut_cost(&self, segs: &[Seg]) -> f64 {
        let mut cost = 0.0;
        for s in segs {
            cost += self.link(s.hi as usize).cost;
            if s.lo != 0 {
                cost += self.turn_at(s.lo as usize);
            } else if s.hi == 0 {
                cost += self.turn_at(0);
            }
            if s.hi != s.lo {
                cost += self.turn_at(s.hi as usize);
            }
        }
        cost
    }

    /// Evaluates laying out `segs` (a partition of all positions, the first
    /// starting at 0 forwards). With `prune`, returns `None` early when a
    /// lower bound already shows the move cannot gain, which avoids computing
    /// long links. `None` also when a link is impossible.
    pub fn evaluate(
        &self,
        oracle: &mut LinkOracle,
        segs: &[Seg],
        prune: bool,
    ) -> Option<Evaluation> {
        debug_assert!(segs[0].lo == 0 && !segs[0].rev);
        let old = self.cut_cost(segs);
        let options = self.junction_options(oracle, segs, old, prune)?;
        let (new, choices) = self.best_variants(oracle, segs, &options);
        Some(Evaluation { delta: new - old, choices })
    }

    /// The links each junction of `segs` may take: a fixed one where the
    /// tour keeps its link, else the oracle's variants. `None` when `prune`
    /// and a lower bound shows the move cannot beat `old`, or when a link
    /// is impossible.
    #[inline]
    fn junction_options(
        &self,
        oracle: &mut LinkOracle,
        segs: &[Seg],
        old: f64,
        prune: bool,
    ) -> Option<[LinkRef; MAX_SEGS]> {
        let m = segs.len();
        let mut ends: [NewLink; MAX_SEGS] = [(0, 0, None, None); MAX_SEGS];
        let mut fixed: [Option<Variant>; MAX_SEGS] = [None; MAX_SEGS];
        for j in 0..m {
            fixed[j] = self.fixed_junction(segs, j);
            if fixed[j].is_none() {
                let (a, b) = self.junction_cells(segs, j);
                let (tin, tout) = self.junction_headings(segs, j);
                ends[j] = (a, b, tin, tout);
            }
        }
        if prune {
            // `could_gain` first compares the new links' bounds with what they replace.
            let fixed_cost: f64 = fixed[..m].iter().flatten().map(|v| v.cost).sum();
            let new_links: SmallVec<[NewLink; MAX_SEGS]> =
                (0..m).filter(|&j| fixed[j].is_none()).map(|j| ends[j]).collect();
            if !could_gain(oracle, old - fixed_cost, &new_links) {
                return None;
            }
        }
        let mut options = [LinkRef::Direct(NONE); MAX_SEGS];
        for j in 0..m {
            options[j] = match fixed[j] {
                Some(v) => LinkRef::Direct(v),
                None => {
                    let r = oracle.link(ends[j].0, ends[j].1);
                    if r.is_empty() {
                        return None;
                    }
                    r
                }
            };
        }
        Some(options)
    }

    /// The cheapest choice of one variant per junction, turns between them
    /// and at the segment ends included (a dynamic programme along the
    /// junctions); its energy and the choices.
    #[inline]
    fn best_variants(
        &self,
        oracle: &LinkOracle,
        segs: &[Seg],
        options: &[LinkRef; MAX_SEGS],
    ) -> (f64, SmallVec<[Variant; MAX_SEGS]>) {
        let m = segs.len();
        let turns = *self.turns();
        let mut back = [[0u8; MAX_VARIANTS]; MAX_SEGS];
        let mut prev = [f64::INFINITY; MAX_VARIANTS];
        let mut cur = [f64::INFINITY; MAX_VARIANTS];
        for j in 0..m {
            let seg = &segs[j];
            let long = seg.len() >= 2;
            let inner_in = long.then(|| self.inner_in(seg));
            let next_out = segs.get(j + 1).filter(|t| t.len() >= 2).map(|t| self.inner_out(t));
            for k in 0..options[j].len() {
                let v = oracle.get(&options[j], k);
                let mut base = v.cost;
                if let Some(d) = inner_in {
                    base += turns.between(d, v.first);
                } else if j == 0 {
                    base += self.heading().map_or(0.0, |h| turns.between(h, v.first));
                }
                if let Some(d) = next_out {
                    base += turns.between(v.last, d);
                }
                if j == 0 {
                    cur[k] = base;
                    continue;
                }
                let mut best = f64::INFINITY;
                for (u, &pc) in prev.iter().enumerate().take(options[j - 1].len()) {
                    let pu = oracle.get(&options[j - 1], u);
                    let couple = if long { 0.0 } else { turns.between(pu.last, v.first) };
                    let c = pc + couple;
                    if c < best {
                        best = c;
                        back[j][k] = u as u8;
                    }
                }
                cur[k] = best + base;
            }
            prev = cur;
        }
        let last = options[m - 1].len();
        let (mut k, new) = prev[..last]
            .iter()
            .enumerate()
            .fold((0usize, f64::INFINITY), |acc, (k, &c)| if c < acc.1 { (k, c) } else { acc });
        let mut choices: SmallVec<[Variant; MAX_SEGS]> = SmallVec::from_elem(NONE, m);
        for j in (0..m).rev() {
            choices[j] = oracle.get(&options[j], k);
            k = back[j][k] as usize;
        }
        (new, choices)
    }

    /// Applies an evaluated move, rewriting only the positions between its
    /// first and last cut. Returns that range of positions (inclusive).
    pub fn apply(&mut self, segs: &[Seg], eval: &Evaluation) -> (usize, usize) {
        let n = self.len();
        let m = segs.len();
        let first = segs[0].hi as usize;
        let last = &segs[m - 1];
        // A trailing forward segment that still ends the tour stays where it is.
        let keep_tail = m > 1 && !last.rev && last.hi as usize == n - 1;
        let (moved_segs, end) = if keep_tail { (m - 1, last.lo as usize) } else { (m, n) };
        let mut cells = std::mem::take(&mut self.buf_cells);
        let mut links = std::mem::take(&mut self.buf_links);
        cells.clear();
        links.clear();
        for (j, s) in segs.iter().enumerate().take(moved_segs).skip(1) {
            let (lo, hi) = (s.lo as usize, s.hi as usize);
            if s.rev {
                for p in (lo + 1..=hi).rev() {
                    cells.push(self.cells[p]);
                    links.push(self.links[p - 1].reversed());
                }
                cells.push(self.cells[lo]);
            } else {
                cells.extend_from_slice(&self.cells[lo..=hi]);
                links.extend_from_slice(&self.links[lo..hi]);
            }
            links.push(eval.choices[j]);
        }
        self.links[first] = eval.choices[0];
        self.cells[first + 1..end].copy_from_slice(&cells);
        self.links[first + 1..end].copy_from_slice(&links);
        for p in first + 1..end {
            self.pos[self.cells[p] as usize] = p as u32;
        }
        let hi = end.min(self.links.len() - 1);
        for p in first..=hi {
            self.turn[p] = self.turn_from_links(p);
        }
        self.buf_cells = cells;
        self.buf_links = links;
        self.total += eval.delta;
        debug_assert!(
            (self.total - self.recompute_total()).abs() < 1e-6 * self.total.max(1.0),
            "tour energy drifted: kept {} recomputed {}",
            self.total,
            self.recompute_total()
        );
        (first, hi)
    }
}

/// A new link a move would make: its two cells and, where the move fixes
/// them, the headings into its first cell and out of its last.
pub type NewLink = (CellId, CellId, Option<Dir>, Option<Dir>);

/// Whether new links between these cell pairs could cost less than `old`
/// in total: first by lower bounds with the turns at their ends
/// ([`LinkOracle::lower_bound_between`]), then by the cheapest path of each
/// link under what the others leave it (bounded searches, cached), so that
/// full link variants are only ever computed for moves that may gain.
pub fn could_gain(oracle: &mut LinkOracle, old: f64, links: &[NewLink]) -> bool {
    could_gain_given(oracle, old, links, None)
}

/// [`could_gain`] with the first link's bound already known (`first`, as
/// [`LinkOracle::lower_bound_between`] gives it). The bounds are summed in
/// order and the test stops at the first partial sum that reaches `old`:
/// they are never negative, so the answer is the same.
pub fn could_gain_given(
    oracle: &mut LinkOracle,
    old: f64,
    links: &[NewLink],
    first: Option<f64>,
) -> bool {
    let mut low: SmallVec<[f64; MAX_SEGS]> = SmallVec::new();
    let mut sum = 0.0;
    for (j, &(a, b, tin, tout)) in links.iter().enumerate() {
        let l = match first {
            Some(f) if j == 0 => f,
            _ => oracle.lower_bound_between(a, b, tin, tout),
        };
        sum += l;
        if sum >= old - 1e-9 {
            return false;
        }
        low.push(l);
    }
    for (j, &(a, b, _, _)) in links.iter().enumerate() {
        let budget = old - (sum - low[j]);
        match oracle.cheapest_within(a, b, budget) {
            Some(c) => {
                // The cheapest path leaves out the end turns the bound may hold.
                let c = c.max(low[j]);
                sum += c - low[j];
                low[j] = c;
            }
            None => return false,
        }
    }
    sum < old - 1e-9
}
