//! A tour under construction: the order of the cells, the variant chosen for
//! each link, and its energy, kept exact under every change.
//!
//! Position 0 is the start. Link `i` runs from position `i` to position
//! `i + 1`, and the last link to the terminal (the start again for a closed
//! tour). The turn at position `i ≥ 1` is between link `i − 1`'s last heading
//! and link `i`'s first; at position 0 it is charged only against an initial
//! heading (open paths), and the turn at the terminal is never charged.

use super::Problem;
use super::links::{LinkOracle, TurnCosts, Variant};
use crate::area::{CellId, Dir};

const ABSENT: u32 = u32::MAX;
/// Smallest saving (kJ) for which [`Tour::polish`] replaces the tour.
const POLISH_MIN_SAVING_KJ: f64 = 1e-7;

#[derive(Clone, Debug)]
pub struct Tour {
    pub(super) cells: Vec<CellId>,
    pub(super) links: Vec<Variant>,
    pub(super) pos: Vec<u32>,
    terminal: CellId,
    heading: Option<Dir>,
    turns: TurnCosts,
    /// Turn charged at each position (cached; rebuilt whenever links change).
    pub(super) turn: Vec<f64>,
    pub(super) total: f64,
    /// Scratch space for applying moves.
    pub(super) buf_cells: Vec<CellId>,
    pub(super) buf_links: Vec<Variant>,
}

impl Tour {
    /// Builds the tour visiting `order` (which must start with the problem's
    /// start and hold every target once), choosing the best variant for every
    /// link by dynamic programming along the tour. `None` if some link is
    /// impossible.
    pub fn from_order(
        problem: &Problem,
        oracle: &mut LinkOracle,
        order: Vec<CellId>,
    ) -> Option<Tour> {
        let turns = *oracle.turns();
        let n = order.len();
        let mut pos = vec![ABSENT; problem.grid.len()];
        for (i, &c) in order.iter().enumerate() {
            pos[c as usize] = i as u32;
        }
        let link_count = if n == 1 && problem.terminal == order[0] { 0 } else { n };
        let to = |i: usize| {
            if i + 1 < n { order[i + 1] } else { problem.terminal }
        };
        let options: Vec<_> = (0..link_count).map(|i| oracle.variants(order[i], to(i))).collect();
        if options.iter().any(|o| o.is_empty()) {
            return None;
        }
        // dp[i][v]: cheapest cost of links 0..=i with link i flown as variant v.
        let mut dp: Vec<[f64; super::links::MAX_VARIANTS]> = Vec::with_capacity(link_count);
        let mut back: Vec<[u8; super::links::MAX_VARIANTS]> = Vec::with_capacity(link_count);
        for (i, opts) in options.iter().enumerate() {
            let mut row = [f64::INFINITY; super::links::MAX_VARIANTS];
            let mut arg = [0u8; super::links::MAX_VARIANTS];
            for (k, v) in opts.iter().enumerate() {
                if i == 0 {
                    row[k] =
                        v.cost + problem.initial_heading.map_or(0.0, |h| turns.between(h, v.first));
                } else {
                    for (u, pu) in options[i - 1].iter().enumerate() {
                        let c = dp[i - 1][u] + turns.between(pu.last, v.first) + v.cost;
                        if c < row[k] {
                            row[k] = c;
                            arg[k] = u as u8;
                        }
                    }
                }
            }
            dp.push(row);
            back.push(arg);
        }
        let mut links = vec![Variant { first: Dir::E, last: Dir::E, cost: 0.0 }; link_count];
        let mut total = 0.0;
        if link_count > 0 {
            let last = link_count - 1;
            let (mut k, best) = dp[last][..options[last].len()]
                .iter()
                .enumerate()
                .fold((0, f64::INFINITY), |acc, (k, &c)| if c < acc.1 { (k, c) } else { acc });
            total = best;
            for i in (0..link_count).rev() {
                links[i] = options[i][k];
                k = back[i][k] as usize;
            }
        }
        let mut t = Tour {
            cells: order,
            links,
            pos,
            terminal: problem.terminal,
            heading: problem.initial_heading,
            turns,
            turn: Vec::new(),
            total,
            buf_cells: Vec::new(),
            buf_links: Vec::new(),
        };
        t.rebuild_turns();
        Some(t)
    }

    /// Re-chooses every link's variant optimally for the current order.
    /// Returns the energy saved (≥ 0).
    pub fn polish(&mut self, problem: &Problem, oracle: &mut LinkOracle) -> f64 {
        let before = self.total;
        // Re-summing the same links in another order moves the total by
        // rounding noise (~1e-14 kJ): only a real saving counts.
        if let Some(t) = Tour::from_order(problem, oracle, self.cells.clone())
            && t.total < before - POLISH_MIN_SAVING_KJ.max(before.abs() * 1e-12)
        {
            *self = t;
            return before - self.total;
        }
        0.0
    }

    pub fn len(&self) -> usize {
        self.cells.len()
    }
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
    pub fn cells(&self) -> &[CellId] {
        &self.cells
    }
    pub fn links(&self) -> &[Variant] {
        &self.links
    }
    pub fn link(&self, i: usize) -> Variant {
        self.links[i]
    }
    pub fn link_count(&self) -> usize {
        self.links.len()
    }
    pub fn cell(&self, i: usize) -> CellId {
        self.cells[i]
    }
    pub fn terminal(&self) -> CellId {
        self.terminal
    }
    pub fn turns(&self) -> &TurnCosts {
        &self.turns
    }
    pub fn heading(&self) -> Option<Dir> {
        self.heading
    }
    /// Energy of the tour, kJ.
    pub fn total(&self) -> f64 {
        self.total
    }
    /// Position of a cell, if it is in the tour.
    pub fn pos(&self, c: CellId) -> Option<usize> {
        match self.pos.get(c as usize) {
            Some(&p) if p != ABSENT => Some(p as usize),
            _ => None,
        }
    }
    /// The cell link `i` leads to.
    pub fn link_target(&self, i: usize) -> CellId {
        if i + 1 < self.cells.len() { self.cells[i + 1] } else { self.terminal }
    }

    /// Turn charged at position `i` (zero at the terminal).
    #[inline]
    pub fn turn_at(&self, i: usize) -> f64 {
        self.turn.get(i).copied().unwrap_or(0.0)
    }

    pub(super) fn turn_from_links(&self, i: usize) -> f64 {
        if i == 0 {
            self.heading.map_or(0.0, |h| self.turns.between(h, self.links[0].first))
        } else {
            self.turns.between(self.links[i - 1].last, self.links[i].first)
        }
    }

    fn rebuild_turns(&mut self) {
        let turn: Vec<f64> = (0..self.links.len()).map(|i| self.turn_from_links(i)).collect();
        self.turn = turn;
    }

    /// The energy summed afresh from the links and turns.
    pub fn recompute_total(&self) -> f64 {
        let links: f64 = self.links.iter().map(|v| v.cost).sum();
        let turns: f64 = (0..self.links.len()).map(|i| self.turn_from_links(i)).sum();
        links + turns
    }

    /// Copies another tour of the same problem into this one without reallocating `pos`.
    pub fn copy_from(&mut self, other: &Tour) {
        for &c in &self.cells {
            self.pos[c as usize] = ABSENT;
        }
        self.cells.clone_from(&other.cells);
        self.links.clone_from(&other.links);
        self.turn.clone_from(&other.turn);
        for (i, &c) in self.cells.iter().enumerate() {
            self.pos[c as usize] = i as u32;
        }
        self.total = other.total;
    }

    /// Copies positions `lo..=hi` from another tour of the same cells that
    /// differs from this one only there.
    pub fn copy_range_from(&mut self, other: &Tour, lo: usize, hi: usize) {
        self.cells[lo..=hi].copy_from_slice(&other.cells[lo..=hi]);
        self.links[lo..=hi].copy_from_slice(&other.links[lo..=hi]);
        self.turn[lo..=hi].copy_from_slice(&other.turn[lo..=hi]);
        for p in lo..=hi {
            self.pos[self.cells[p] as usize] = p as u32;
        }
        self.total = other.total;
    }

    /// The flown path: every cell from the start to the terminal, link paths expanded.
    pub fn expand(&self, oracle: &mut LinkOracle) -> Option<Vec<CellId>> {
        let mut path = vec![self.cells[0]];
        for i in 0..self.links.len() {
            let seg = oracle.path(self.cells[i], self.link_target(i), self.links[i])?;
            path.extend(seg);
        }
        Some(path)
    }
}
