//! Tour-aware border transfers: the region with the dearest tour hands a
//! strip of cells to a cheaper neighbour, or — when every neighbour is about
//! as dear — passes cells along a chain of neighbouring regions to a cheap
//! one further away (each link hands a strip to the next), and a move is kept
//! when the dearest tour among the regions it touched is cheaper than before.

use super::Progress;
use super::strips::{bordering, moved, peel};
use super::tours::{TourSolver, warm_order};
use crate::area::{CellId, Grid};
use crate::plan::{PlanError, Solution, SolveOptions};
use std::collections::VecDeque;

/// The regions being balanced and the work done so far.
pub(super) struct Balancer<'a> {
    pub grid: &'a Grid,
    pub homes: &'a [CellId],
    pub tours: &'a TourSolver<'a>,
    pub max_chain: usize,
    /// Re-solve touched regions from their current tours (kept cells in
    /// order, new ones next to their nearest) instead of from scratch.
    pub from_tours: bool,
    pub owner: Vec<u32>,
    pub regions: Vec<Vec<CellId>>,
    pub rounds: usize,
    pub transfers: usize,
}

/// How many cheapest far regions a stuck dearest region tries to reach.
const CHAIN_TARGETS: usize = 3;

impl Balancer<'_> {
    /// Transfers from the dearest region until none helps or `max_rounds`
    /// tries are spent; `sols` holds each region's current tour (planned
    /// with `opts`) and is kept up to date.
    pub fn rounds_with(
        &mut self,
        sols: &mut [Solution],
        opts: &SolveOptions,
        max_rounds: usize,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(), PlanError> {
        let k = self.regions.len();
        while self.rounds < max_rounds {
            let energy: Vec<f64> = sols.iter().map(|s| s.stats.energy_kj).collect();
            progress(&Progress {
                round: self.rounds,
                max_rounds,
                max_kj: energy.iter().copied().fold(0.0, f64::max),
                mean_kj: energy.iter().sum::<f64>() / k as f64,
            });
            let m = argmax(&energy);
            let mut kept = false;
            for path in self.paths_from(m, &energy) {
                if self.try_path(&path, &energy, sols, opts, max_rounds)? {
                    kept = true;
                    break;
                }
                if self.rounds >= max_rounds {
                    break;
                }
            }
            if !kept {
                break;
            }
        }
        Ok(())
    }

    /// Where region `m` may send cells: each cheaper neighbour (cheapest
    /// first), then chains of up to `max_chain` links to the cheapest
    /// regions further away, by the fewest links.
    fn paths_from(&self, m: usize, energy: &[f64]) -> Vec<Vec<usize>> {
        let k = self.regions.len();
        let adjacent: Vec<Vec<usize>> =
            (0..k).map(|r| bordering(self.grid, &self.owner, &self.regions[r], r as u32)).collect();
        let mut direct: Vec<usize> =
            adjacent[m].iter().copied().filter(|&n| energy[n] < energy[m]).collect();
        direct.sort_by(|&a, &b| energy[a].total_cmp(&energy[b]).then(a.cmp(&b)));
        let mut paths: Vec<Vec<usize>> = direct.into_iter().map(|n| vec![m, n]).collect();
        if self.max_chain < 2 {
            return paths;
        }
        // Breadth-first over the region graph: the fewest links to each region.
        let mut from = vec![usize::MAX; k];
        let mut links = vec![usize::MAX; k];
        links[m] = 0;
        let mut queue = VecDeque::from([m]);
        while let Some(r) = queue.pop_front() {
            if links[r] >= self.max_chain {
                continue;
            }
            for &n in &adjacent[r] {
                if links[n] == usize::MAX {
                    links[n] = links[r] + 1;
                    from[n] = r;
                    queue.push_back(n);
                }
            }
        }
        let mut far: Vec<usize> = (0..k)
            .filter(|&t| links[t] != usize::MAX && links[t] >= 2 && energy[t] < energy[m])
            .collect();
        far.sort_by(|&a, &b| energy[a].total_cmp(&energy[b]).then(a.cmp(&b)));
        for t in far.into_iter().take(CHAIN_TARGETS) {
            let mut path = vec![t];
            while let Some(&r) = path.last() {
                if r == m {
                    break;
                }
                path.push(from[r]);
            }
            path.reverse();
            paths.push(path);
        }
        paths
    }

    /// Passes cells along `path` (its first region the dearest): about the
    /// share that would even the ends out if energy were proportional to
    /// cells, halved while that does not lower the dearest touched tour.
    fn try_path(
        &mut self,
        path: &[usize],
        energy: &[f64],
        sols: &mut [Solution],
        opts: &SolveOptions,
        max_rounds: usize,
    ) -> Result<bool, PlanError> {
        let (m, t) = (path[0], path[path.len() - 1]);
        let per_cell = energy[m] / self.regions[m].len().max(1) as f64;
        let mut want = (((energy[m] - energy[t]) / (2.0 * per_cell)).round() as usize).max(1);
        while want >= 1 && self.rounds < max_rounds {
            self.rounds += 1;
            let Some((owner, regions)) = self.passed_along(path, want) else { return Ok(false) };
            let jobs: Vec<(CellId, Vec<CellId>)> = path
                .iter()
                .zip(&regions)
                .map(|(&r, cells)| (self.homes[r], cells.clone()))
                .collect();
            let orders: Option<Vec<Vec<CellId>>> = self.from_tours.then(|| {
                path.iter()
                    .zip(&regions)
                    .map(|(&r, cells)| warm_order(self.grid, &sols[r].order, cells, self.homes[r]))
                    .collect()
            });
            let new = self.tours.solve_all(&jobs, opts, orders.as_deref())?;
            let worst = new.iter().map(|s| s.stats.energy_kj).fold(0.0, f64::max);
            if worst < energy[m] - 1e-6 {
                self.owner = owner;
                for ((&r, cells), sol) in path.iter().zip(regions).zip(new) {
                    self.regions[r] = cells;
                    sols[r] = sol;
                }
                self.transfers += 1;
                return Ok(true);
            }
            want /= 2;
        }
        Ok(false)
    }

    /// The owners and the path's regions after each link hands up to `want`
    /// cells along its border to the next; `None` when a link has none to give.
    fn passed_along(&self, path: &[usize], want: usize) -> Option<(Vec<u32>, Vec<Vec<CellId>>)> {
        let mut owner = self.owner.clone();
        let mut regions: Vec<Vec<CellId>> = path.iter().map(|&r| self.regions[r].clone()).collect();
        for i in 0..path.len() - 1 {
            let (a, b) = (path[i], path[i + 1]);
            let strip =
                peel(self.grid, &owner, &regions[i], self.homes[a], a as u32, b as u32, want);
            if strip.is_empty() {
                return None;
            }
            for &c in &strip {
                owner[c as usize] = b as u32;
            }
            let (new_a, new_b) = moved(&regions[i], &regions[i + 1], &strip);
            regions[i] = new_a;
            regions[i + 1] = new_b;
        }
        Some((owner, regions))
    }
}

fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}
