//! The first split (ours): balanced simultaneous region growing from the
//! drones' seeds, the least-loaded drone claiming the unclaimed neighbour of
//! its region nearest its seed, until every cell is claimed.
//!
//! A drone's seed is its launch cell, except where that cannot give it a
//! fair region: drones sharing a launch cell (a team launching from one
//! spot) would box each other in there, so each one after the first starts
//! instead from the free cell farthest, in flown steps, from every seed so
//! far; and a drone whose region is closed in by obstacles and its
//! neighbours while it holds less than half a fair share lets its cells go
//! and starts again from the unclaimed cell deepest in unclaimed ground
//! (once). A seed away from the launch cell counts the round trip to it in
//! cell equivalents, so a far region starts "fuller" and ends smaller. The
//! border transfers then balance the real tours.

use super::regions::bfs;
use super::{NONE, free_neighbours};
use crate::area::{CellId, Grid};
use crate::energy::EnergyModel;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

/// The first split: each cell's owning drone (or [`NONE`] where no seed
/// reaches) and each drone's seed.
pub(super) fn grow(grid: &Grid, homes: &[CellId], model: &EnergyModel) -> Grown {
    let k = homes.len();
    let mut g = Growth::new(grid, homes, model, vec![cell_energy(grid, model); k]);
    for (i, &h) in homes.iter().enumerate() {
        let seed = if g.owner[h as usize] == NONE { Some(h) } else { g.farthest_from_seeds() };
        if let Some(seed) = seed {
            g.plant(i, seed);
        }
    }
    let fair = grid.free_count() as f64 / k as f64;
    let mut restarted = vec![false; k];
    g.run(&mut |g, i| {
        if !restarted[i] && (g.cells[i] as f64) < fair / 2.0 {
            restarted[i] = true;
            g.restart(i);
        }
    });
    Grown { owner: g.owner, seeds: g.seeds, transit: g.transit }
}

/// Grows from given seeds with each drone's own cost per cell (`rate`,
/// kJ; as measured on its tour, so that drones whose cells come dear —
/// turns, obstacles, transit — end with fewer).
pub(super) fn grow_from(
    grid: &Grid,
    homes: &[CellId],
    model: &EnergyModel,
    seeds: &[Option<CellId>],
    rate: Vec<f64>,
) -> Grown {
    let mut g = Growth::new(grid, homes, model, rate);
    for (i, s) in seeds.iter().enumerate() {
        if let Some(seed) = *s
            && g.owner[seed as usize] == NONE
        {
            g.plant(i, seed);
        }
    }
    g.run(&mut |_, _| {});
    Grown { owner: g.owner, seeds: g.seeds, transit: g.transit }
}

pub(super) struct Grown {
    pub owner: Vec<u32>,
    pub seeds: Vec<Option<CellId>>,
    /// Each drone's predicted trip from its launch cell to its seed and back (kJ).
    pub transit: Vec<f64>,
}

struct Growth<'a> {
    grid: &'a Grid,
    homes: &'a [CellId],
    owner: Vec<u32>,
    /// Unclaimed cells next to each region, nearest its seed first.
    fronts: Vec<BinaryHeap<Reverse<(u32, CellId)>>>,
    /// Predicted energy (kJ): the trip out to the seed and back plus `rate`
    /// per cell claimed.
    load: Vec<f64>,
    rate: Vec<f64>,
    seeds: Vec<Option<CellId>>,
    transit: Vec<f64>,
    /// Cells claimed.
    cells: Vec<usize>,
    /// Flown steps from each drone's seed.
    dist: Vec<Vec<u32>>,
    /// Flown steps to the nearest seed so far.
    nearest: Vec<u32>,
    /// kJ of one straight step.
    step_kj: f64,
}

impl<'a> Growth<'a> {
    fn new(grid: &'a Grid, homes: &'a [CellId], model: &EnergyModel, rate: Vec<f64>) -> Self {
        let k = homes.len();
        Growth {
            grid,
            homes,
            owner: vec![NONE; grid.len()],
            fronts: vec![BinaryHeap::new(); k],
            load: vec![0.0; k],
            rate,
            seeds: vec![None; k],
            transit: vec![0.0; k],
            cells: vec![0; k],
            dist: vec![Vec::new(); k],
            nearest: vec![u32::MAX; grid.len()],
            step_kj: model.lambda_kj_per_m * grid.cell_m(),
        }
    }

    /// Claims cells, the least-loaded drone first, until no front has any;
    /// `stalled` is called for a drone whose front has run dry.
    fn run(&mut self, stalled: &mut dyn FnMut(&mut Self, usize)) {
        let k = self.homes.len();
        loop {
            let mut pick: Option<usize> = None;
            for i in 0..k {
                self.drop_claimed(i);
                if self.fronts[i].is_empty() {
                    stalled(self, i);
                }
                if !self.fronts[i].is_empty() && pick.is_none_or(|p| self.load[i] < self.load[p]) {
                    pick = Some(i);
                }
            }
            let Some(i) = pick else { break };
            let Some(Reverse((_, c))) = self.fronts[i].pop() else { break };
            self.claim(i, c);
        }
    }

    fn plant(&mut self, i: usize, seed: CellId) {
        let d = bfs(self.grid, seed);
        for (n, &x) in self.nearest.iter_mut().zip(&d) {
            *n = (*n).min(x);
        }
        let from_home = d[self.homes[i] as usize];
        let transit =
            if from_home == u32::MAX { 0.0 } else { 2.0 * self.step_kj * f64::from(from_home) };
        self.dist[i] = d;
        self.seeds[i] = Some(seed);
        self.transit[i] = transit;
        self.load[i] = transit;
        self.fronts[i].clear();
        self.claim(i, seed);
    }

    fn claim(&mut self, i: usize, c: CellId) {
        self.owner[c as usize] = i as u32;
        self.load[i] += self.rate[i];
        self.cells[i] += 1;
        for n in free_neighbours(self.grid, c) {
            if self.owner[n as usize] == NONE {
                self.fronts[i].push(Reverse((self.dist[i][n as usize], n)));
            }
        }
    }

    /// Drops the front's cells others have claimed meanwhile.
    fn drop_claimed(&mut self, i: usize) {
        while let Some(&Reverse((_, c))) = self.fronts[i].peek() {
            if self.owner[c as usize] == NONE {
                break;
            }
            self.fronts[i].pop();
        }
    }

    /// Releases drone `i`'s cells to its neighbours and plants it again
    /// deepest in unclaimed ground, if any is left.
    fn restart(&mut self, i: usize) {
        let Some(seed) = self.deepest_unclaimed() else { return };
        let mine = i as u32;
        let released: Vec<CellId> =
            (0..self.grid.len() as CellId).filter(|&c| self.owner[c as usize] == mine).collect();
        for &c in &released {
            self.owner[c as usize] = NONE;
        }
        self.cells[i] = 0;
        // Every released cell next to a region goes back on that region's front.
        for &c in &released {
            for n in free_neighbours(self.grid, c) {
                let o = self.owner[n as usize];
                if o != NONE {
                    let o = o as usize;
                    self.fronts[o].push(Reverse((self.dist[o][c as usize], c)));
                }
            }
        }
        self.plant(i, seed);
    }

    /// The unclaimed cell farthest in flown steps from every claimed cell,
    /// where a new region has the most room.
    fn deepest_unclaimed(&self) -> Option<CellId> {
        let mut d = vec![u32::MAX; self.grid.len()];
        let mut q = VecDeque::new();
        for c in 0..self.grid.len() as CellId {
            if self.owner[c as usize] != NONE {
                d[c as usize] = 0;
                q.push_back(c);
            }
        }
        while let Some(c) = q.pop_front() {
            for n in free_neighbours(self.grid, c) {
                if d[n as usize] == u32::MAX {
                    d[n as usize] = d[c as usize] + 1;
                    q.push_back(n);
                }
            }
        }
        (0..self.grid.len() as CellId)
            .filter(|&c| self.owner[c as usize] == NONE && d[c as usize] != u32::MAX)
            .max_by_key(|&c| (d[c as usize], Reverse(c)))
    }

    fn farthest_from_seeds(&self) -> Option<CellId> {
        self.grid
            .free_cells()
            .into_iter()
            .filter(|&c| self.owner[c as usize] == NONE && self.nearest[c as usize] != u32::MAX)
            .max_by_key(|&c| (self.nearest[c as usize], Reverse(c)))
    }
}

/// A covered cell's share of flight and turning on grid coverage (about
/// 1.1 cells of path and 15° of turn per cell), in kJ: the first split's
/// estimate before any tour is known.
pub(super) fn cell_energy(grid: &Grid, model: &EnergyModel) -> f64 {
    let step = model.lambda_kj_per_m * grid.cell_m();
    (1.1 * step + 15.0 * model.gamma_kj_per_deg).max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn a_drone_boxed_in_at_home_starts_again_away_from_it() {
        // A launches in a three-cell pocket whose only way out is B's launch cell.
        let a = parse_ascii("t", ".#.......\n.........\n.#.......\n", 10.0, Neighbourhood::Four)
            .unwrap();
        let g = &a.grid;
        let (home_a, home_b) = (9, 10);
        let grown = grow(g, &[home_a, home_b], &EnergyModel::PAPER);
        let cells = |d: u32| grown.owner.iter().filter(|&&o| o == d).count();
        assert_ne!(grown.owner[home_a as usize], 0, "A kept its pocket");
        assert!(cells(0) >= 4 && cells(1) >= 6, "A {} cells, B {}", cells(0), cells(1));
        assert!(g.free_cells().iter().all(|&c| grown.owner[c as usize] != NONE));
        assert!(grown.transit[0] > 0.0 && grown.transit[1] == 0.0);
        assert_ne!(grown.seeds[0], Some(home_a));
    }
}
