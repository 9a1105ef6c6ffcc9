//! Splitting an area among drones — the paper's sub-problem 1 (eq. 11) —
//! so that the most expensive drone's tour (eq. 9a, min-max) is as cheap as
//! possible, with every drone's region contiguous.
//!
//! [`Split::Grow`] (ours): all drones grow regions from their homes at once,
//! the least-loaded one claiming its nearest free neighbour each step, which
//! gives compact, 4-connected regions of equal size. Then tour-aware
//! transfers: the region with the dearest tour hands a strip of cells along
//! a shared border to its cheapest neighbour (keeping both connected and the
//! home where it is), both tours are re-solved, and the transfer is kept
//! when the pair's maximum drops. [`Split::MinMaxDistance`] is the
//! reference's split: eq. 11 solved greedily on distance only, regions not
//! necessarily contiguous — kept for comparison.

use super::{PlanError, Problem, Solution, SolveOptions, solve};
use crate::area::{CellId, Dir, Grid};
use crate::energy::EnergyModel;
use serde::Serialize;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

mod regions;
mod strips;

pub use regions::spread_homes;
use regions::{check_homes, grow, min_max_distance};
use strips::{bordering, moved, peel};

/// How cells are divided among drones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// Balanced region growing plus tour-aware border transfers (contiguous).
    Grow,
    /// The paper's eq. 11 on distance only (greedy), as the reference does.
    MinMaxDistance,
}

#[derive(Clone, Debug)]
pub struct FleetOptions {
    /// How each drone's final tour is planned.
    pub tours: SolveOptions,
    pub split: Split,
    /// Most border transfers tried on greedy tour estimates.
    pub max_rounds: usize,
    /// Further transfers tried on the final tours.
    pub polish_rounds: usize,
    /// Worker threads for solving tours (results do not depend on it).
    pub threads: usize,
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions {
            tours: SolveOptions::default(),
            split: Split::Grow,
            max_rounds: 400,
            polish_rounds: 8,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()).min(8),
        }
    }
}

/// One drone's share.
#[derive(Clone, Debug)]
pub struct DronePlan {
    pub home: CellId,
    /// The cells this drone covers, sorted.
    pub region: Vec<CellId>,
    pub solution: Solution,
}

/// The whole fleet's plan.
#[derive(Clone, Debug)]
pub struct FleetPlan {
    pub drones: Vec<DronePlan>,
    pub split: Split,
    pub runtime: Duration,
    /// Border transfers tried and kept.
    pub rounds: usize,
    pub transfers: usize,
}

impl FleetPlan {
    pub fn energies(&self) -> Vec<f64> {
        self.drones.iter().map(|d| d.solution.stats.energy_kj).collect()
    }
    pub fn max_kj(&self) -> f64 {
        self.energies().into_iter().fold(0.0, f64::max)
    }
    pub fn mean_kj(&self) -> f64 {
        let e = self.energies();
        e.iter().sum::<f64>() / e.len().max(1) as f64
    }
    /// max / mean: 1.0 is a perfectly fair split.
    pub fn imbalance(&self) -> f64 {
        self.max_kj() / self.mean_kj()
    }
}

/// Reported while balancing.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub round: usize,
    pub max_rounds: usize,
    pub max_kj: f64,
    pub mean_kj: f64,
}

/// Plans coverage of every free cell reachable from `homes` by `homes.len()` drones.
pub fn plan_fleet(
    grid: &Grid,
    homes: &[CellId],
    model: EnergyModel,
    opts: &FleetOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<FleetPlan, PlanError> {
    let started = Instant::now();
    check_homes(grid, homes)?;
    let owner = match opts.split {
        Split::Grow => grow(grid, homes, &model),
        Split::MinMaxDistance => min_max_distance(grid, homes),
    };
    let k = homes.len();
    let mut regions: Vec<Vec<CellId>> = vec![Vec::new(); k];
    for (c, &o) in owner.iter().enumerate() {
        if o != NONE {
            regions[o as usize].push(c as CellId);
        }
    }
    let jobs = |regions: &[Vec<CellId>]| -> Vec<(CellId, Vec<CellId>)> {
        homes.iter().copied().zip(regions.iter().cloned()).collect()
    };
    let mut b = Balancer {
        grid,
        homes,
        model,
        threads: opts.threads,
        owner,
        regions,
        rounds: 0,
        transfers: 0,
    };
    if opts.split == Split::Grow && k > 1 {
        // Balance on cheap greedy tours first (their energies track the
        // optimised ones closely), then finish on the real tours.
        let greedy = SolveOptions { algo: super::Algo::Dls, dls_depth: 2, ..opts.tours.clone() };
        let mut sols = solve_all(grid, &jobs(&b.regions), model, &greedy, opts.threads)?;
        b.rounds_with(&mut sols, &greedy, opts.max_rounds, progress)?;
    }
    let mut solutions = solve_all(grid, &jobs(&b.regions), model, &opts.tours, opts.threads)?;
    if opts.split == Split::Grow && k > 1 && opts.polish_rounds > 0 {
        // A few more transfers judged on the real tours.
        let budget = b.rounds + opts.polish_rounds;
        b.rounds_with(&mut solutions, &opts.tours, budget, progress)?;
    }
    let drones = jobs(&b.regions)
        .into_iter()
        .zip(solutions)
        .map(|((home, region), solution)| DronePlan { home, region, solution })
        .collect();
    let (rounds, transfers) = (b.rounds, b.transfers);
    Ok(FleetPlan { drones, split: opts.split, runtime: started.elapsed(), rounds, transfers })
}

/// The regions being balanced and the work done so far.
struct Balancer<'a> {
    grid: &'a Grid,
    homes: &'a [CellId],
    model: EnergyModel,
    threads: usize,
    owner: Vec<u32>,
    regions: Vec<Vec<CellId>>,
    rounds: usize,
    transfers: usize,
}

impl Balancer<'_> {
    /// Border transfers from the dearest region until none helps or
    /// `max_rounds` tries are spent; `sols` holds each region's current tour
    /// (planned with `opts`) and is kept up to date.
    fn rounds_with(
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
            let mut neighbours = bordering(self.grid, &self.owner, &self.regions[m], m as u32);
            neighbours.sort_by(|&a, &b| energy[a].total_cmp(&energy[b]).then(a.cmp(&b)));
            let mut kept = false;
            'neighbours: for n in neighbours {
                if energy[n] >= energy[m] {
                    continue;
                }
                // Move about the share that would even the pair out if energy
                // were proportional to cells; halve it while that overshoots.
                let per_cell = energy[m] / self.regions[m].len().max(1) as f64;
                let mut want =
                    (((energy[m] - energy[n]) / (2.0 * per_cell)).round() as usize).max(1);
                while want >= 1 {
                    self.rounds += 1;
                    let strip = peel(
                        self.grid,
                        &self.owner,
                        &self.regions[m],
                        self.homes[m],
                        m as u32,
                        n as u32,
                        want,
                    );
                    if strip.is_empty() {
                        break;
                    }
                    let (new_m, new_n) = moved(&self.regions[m], &self.regions[n], &strip);
                    let jobs = vec![(self.homes[m], new_m.clone()), (self.homes[n], new_n.clone())];
                    let mut pair = solve_all(self.grid, &jobs, self.model, opts, self.threads)?;
                    let (em, en) = (pair[0].stats.energy_kj, pair[1].stats.energy_kj);
                    if em.max(en) < energy[m] - 1e-6 {
                        for &c in &strip {
                            self.owner[c as usize] = n as u32;
                        }
                        self.regions[m] = new_m;
                        self.regions[n] = new_n;
                        sols[n] = pair.pop().ok_or(PlanError::NoTour)?;
                        sols[m] = pair.pop().ok_or(PlanError::NoTour)?;
                        self.transfers += 1;
                        kept = true;
                        break 'neighbours;
                    }
                    if self.rounds >= max_rounds {
                        break 'neighbours;
                    }
                    want /= 2;
                }
            }
            if !kept {
                break;
            }
        }
        Ok(())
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

/// Solves every (home, region) job, on up to `threads` threads. The results
/// are the same whatever the thread count: each job is seeded on its own.
fn solve_all(
    grid: &Grid,
    jobs: &[(CellId, Vec<CellId>)],
    model: EnergyModel,
    opts: &SolveOptions,
    threads: usize,
) -> Result<Vec<Solution>, PlanError> {
    let results: Mutex<Vec<Option<Result<Solution, PlanError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    let work = || loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        let Some((home, region)) = jobs.get(i) else { break };
        let r = Problem::region_tour(grid, region, *home, model).and_then(|p| solve(&p, opts));
        if let Ok(mut slots) = results.lock() {
            slots[i] = Some(r);
        }
    };
    let workers = threads.clamp(1, jobs.len().max(1));
    if workers == 1 {
        work();
    } else {
        std::thread::scope(|s| {
            for _ in 0..workers {
                s.spawn(work);
            }
        });
    }
    let slots =
        results.into_inner().map_err(|_| PlanError::Fleet("a planning thread failed".into()))?;
    slots
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(PlanError::Fleet("a tour was not planned".into()))))
        .collect()
}

/// The four orthogonal neighbours of a cell that are free.
fn free_neighbours(grid: &Grid, c: CellId) -> impl Iterator<Item = CellId> + '_ {
    let mask = grid.free_mask();
    [Dir::E, Dir::N, Dir::W, Dir::S].into_iter().filter_map(move |d| grid.step(mask, c, d))
}

const NONE: u32 = u32::MAX;
