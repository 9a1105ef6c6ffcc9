//! Every local-search move is a reconnection: cut the tour into segments and
//! lay them out again in a new order, some reversed. This module evaluates
//! such a move in O(number of segments) — the removed links, the new links
//! (choosing their variants jointly by a small dynamic programme) and the
//! turns at every segment end — and applies it.
//!
//! Reversing a segment keeps its inside cost: a path flown backwards has the
//! same length and the same turn angles.

use super::links::{LinkOracle, MAX_VARIANTS, Variant, Variants};
use super::tour::Tour;
use crate::area::{CellId, Dir};
use smallvec::SmallVec;

/// Positions `lo..=hi` of the current tour, flown backwards when `rev`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seg {
    pub lo: u32,
    pub hi: u32,
    pub rev: bool,
}

impl Seg {
    pub fn fwd(lo: usize, hi: usize) -> Seg {
        Seg {
            lo: lo as u32,
            hi: hi as u32,
            rev: false,
        }
    }
    pub fn rev(lo: usize, hi: usize) -> Seg {
        Seg {
            lo: lo as u32,
            hi: hi as u32,
            rev: true,
        }
    }
    pub fn len(&self) -> usize {
        (self.hi - self.lo + 1) as usize
    }
    fn head(&self) -> usize {
        if self.rev {
            self.hi as usize
        } else {
            self.lo as usize
        }
    }
    fn tail(&self) -> usize {
        if self.rev {
            self.lo as usize
        } else {
            self.hi as usize
        }
    }
}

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

enum Junction {
    Fixed(Variant),
    New(Variants),
}

impl Junction {
    fn options(&self) -> &[Variant] {
        match self {
            Junction::Fixed(v) => std::slice::from_ref(v),
            Junction::New(vs) => vs,
        }
    }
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
        let m = segs.len();
        let old = self.cut_cost(segs);
        if prune {
            let mut fixed = 0.0;
            let mut lb = 0.0;
            for j in 0..m {
                match self.fixed_junction(segs, j) {
                    Some(v) => fixed += v.cost,
                    None => {
                        let (a, b) = self.junction_cells(segs, j);
                        lb += oracle.lower_bound(a, b);
                    }
                }
            }
            if lb + fixed >= old - 1e-9 {
                return None;
            }
        }
        let mut junctions: SmallVec<[Junction; MAX_SEGS]> = SmallVec::new();
        for j in 0..m {
            junctions.push(match self.fixed_junction(segs, j) {
                Some(v) => Junction::Fixed(v),
                None => {
                    let (a, b) = self.junction_cells(segs, j);
                    let vs = oracle.variants(a, b);
                    if vs.is_empty() {
                        return None;
                    }
                    Junction::New(vs)
                }
            });
        }
        let turns = *self.turns();
        let heading = self.heading();
        let mut dp = [[f64::INFINITY; MAX_VARIANTS]; MAX_SEGS];
        let mut back = [[0u8; MAX_VARIANTS]; MAX_SEGS];
        for j in 0..m {
            let seg = segs[j];
            for (k, v) in junctions[j].options().iter().enumerate() {
                let mut base = v.cost;
                if seg.len() >= 2 {
                    base += turns.between(self.inner_in(&seg), v.first);
                } else if j == 0 {
                    base += heading.map_or(0.0, |h| turns.between(h, v.first));
                }
                if let Some(next) = segs.get(j + 1) {
                    if next.len() >= 2 {
                        base += turns.between(v.last, self.inner_out(next));
                    }
                }
                if j == 0 {
                    dp[0][k] = base;
                    continue;
                }
                for (u, pu) in junctions[j - 1].options().iter().enumerate() {
                    let couple = if seg.len() == 1 {
                        turns.between(pu.last, v.first)
                    } else {
                        0.0
                    };
                    let c = dp[j - 1][u] + couple + base;
                    if c < dp[j][k] {
                        dp[j][k] = c;
                        back[j][k] = u as u8;
                    }
                }
            }
        }
        let last = junctions[m - 1].options().len();
        let (mut k, new) =
            dp[m - 1][..last]
                .iter()
                .enumerate()
                .fold((0usize, f64::INFINITY), |acc, (k, &c)| {
                    if c < acc.1 { (k, c) } else { acc }
                });
        let mut choices: SmallVec<[Variant; MAX_SEGS]> =
            SmallVec::from_elem(junctions[0].options()[0], m);
        for j in (0..m).rev() {
            choices[j] = junctions[j].options()[k];
            k = back[j][k] as usize;
        }
        Some(Evaluation {
            delta: new - old,
            choices,
        })
    }

    /// Applies an evaluated move.
    pub fn apply(&mut self, segs: &[Seg], eval: &Evaluation) {
        let n = self.len();
        let mut cells = Vec::with_capacity(n);
        let mut links = Vec::with_capacity(n);
        for (j, s) in segs.iter().enumerate() {
            let (lo, hi) = (s.lo as usize, s.hi as usize);
            if s.rev {
                for p in (lo + 1..=hi).rev() {
                    cells.push(self.cell(p));
                    links.push(self.link(p - 1).reversed());
                }
                cells.push(self.cell(lo));
            } else {
                for p in lo..hi {
                    cells.push(self.cell(p));
                    links.push(self.link(p));
                }
                cells.push(self.cell(hi));
            }
            links.push(eval.choices[j]);
        }
        let total = self.total() + eval.delta;
        self.replace(cells, links, total);
        debug_assert!(
            (self.total() - self.recompute_total()).abs() < 1e-6 * self.total().max(1.0),
            "tour energy drifted: kept {} recomputed {}",
            self.total(),
            self.recompute_total()
        );
    }
}
