//! Splitting an area among drones — the paper's sub-problem 1 (eq. 11) —
//! so that the most expensive drone's tour (eq. 9a, min-max) is as cheap as
//! possible, with every drone's region contiguous.
//!
//! [`Split::Grow`] (ours): two first splits by balanced region growing —
//! around the launch points (`growth`), and from seeds spread over the area
//! that the drones fly out to (`seeds`, transit counted) — each regrown on
//! the cost per cell its tours measured, then tour-aware transfers
//! (`transfers`): the dearest region hands a strip along a shared border to
//! a cheaper neighbour, or passes cells along a chain of regions, and a move
//! is kept when the dearest tour it touched gets cheaper. Judged first on
//! greedy tours, then on short LKH-D runs that the final tours continue
//! from, last on the full tours. Every tour is solved by `tours`, which
//! shares each launch cell's links among them. [`Split::MinMaxDistance`]
//! is the reference's split: eq. 11 solved greedily on distance only,
//! regions not necessarily contiguous — kept for comparison.

use super::{PlanError, Solution, SolveOptions};
use crate::area::{CellId, Dir, Grid};
use crate::energy::EnergyModel;
use serde::Serialize;
use std::time::{Duration, Instant};

mod growth;
mod launch_points;
mod regions;
mod seeds;
mod strips;
mod tours;
mod transfers;

use growth::{Grown, grow, grow_from};
pub use launch_points::{edge_homes, random_homes, spread_homes};
use regions::{check_homes, min_max_distance};
use seeds::spread_seeds;
use tours::TourSolver;
use transfers::Balancer;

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
    /// Further transfers tried on short LKH-D runs (with another `--algo`,
    /// on its own tours).
    pub polish_rounds: usize,
    /// Last transfers, tried on the full tours (with LKH-D), each touched
    /// tour re-planned from its full one: the final judge, since full runs
    /// improve some tours more than others.
    pub final_rounds: usize,
    /// Times the first split is grown again with each drone's measured
    /// cost per cell, the best kept.
    pub regrowths: usize,
    /// Longest chain of neighbouring regions one transfer may pass cells
    /// along (1: between neighbours only), for a dearest region whose
    /// neighbours are all about as dear.
    pub max_chain: usize,
    /// Worker threads for solving tours (results do not depend on it).
    pub threads: usize,
}

impl Default for FleetOptions {
    fn default() -> Self {
        FleetOptions {
            tours: SolveOptions::default(),
            split: Split::Grow,
            max_rounds: 400,
            polish_rounds: 15,
            final_rounds: 12,
            max_chain: 6,
            regrowths: 2,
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
    let k = homes.len();
    if opts.split == Split::Grow && k > 1 {
        return balanced(grid, homes, model, opts, progress, started);
    }
    let owner = match opts.split {
        Split::MinMaxDistance => min_max_distance(grid, homes),
        Split::Grow => grow(grid, homes, &model).owner,
    };
    let regions = regions_of(&owner, k);
    let tours = TourSolver::new(grid, homes, model, opts.threads);
    let solutions = tours.solve_all(&jobs(homes, &regions), &opts.tours, None)?;
    Ok(fleet_plan(homes, regions, solutions, opts.split, started, (0, 0)))
}

/// Our split for several drones. Two first splits — regions grown around
/// the launch points, and regions spread evenly over the area with each
/// drone flying to the nearest it can — are each settled by regrowing on
/// measured costs and balanced by transfers on greedy tours; the one with
/// the cheaper dearest tour goes on to transfers judged on short LKH-D runs
/// (which end within a percent or two of full ones), each tour's search
/// then runs its full budget from where its short run ended, and a last few
/// transfers are judged on the full tours, re-planning each touched tour
/// from its full one: full runs gain more on some tours than on others, so
/// the dearest after them is often not the dearest before.
fn balanced(
    grid: &Grid,
    homes: &[CellId],
    model: EnergyModel,
    opts: &FleetOptions,
    progress: &mut dyn FnMut(&Progress),
    started: Instant,
) -> Result<FleetPlan, PlanError> {
    let k = homes.len();
    let greedy = SolveOptions { algo: super::Algo::Dls, dls_depth: 2, ..opts.tours.clone() };
    let rate = vec![growth::cell_energy(grid, &model); k];
    let mut firsts = vec![grow(grid, homes, &model)];
    if let Some(seeds) = spread_seeds(grid, homes, &model) {
        firsts.push(grow_from(grid, homes, &model, &seeds, rate));
    }
    let tours = TourSolver::new(grid, homes, model, opts.threads);
    let mut best: Option<(Balancer, Vec<Solution>)> = None;
    // Rounds tried by all candidates so far: the progress shown only moves on.
    let mut spent = 0;
    for first in firsts {
        if grid.free_cells().iter().any(|&c| first.owner[c as usize] == NONE) {
            continue; // a seed could not reach part of the area
        }
        let settled = settle(grid, homes, model, &tours, first, &greedy, opts)?;
        let mut b = Balancer {
            grid,
            homes,
            tours: &tours,
            max_chain: opts.max_chain.max(1),
            from_tours: false,
            owner: settled.owner,
            regions: settled.regions,
            rounds: 0,
            transfers: 0,
        };
        let mut sols = settled.sols;
        let before = spent;
        b.rounds_with(&mut sols, &greedy, opts.max_rounds, &mut |p| {
            progress(&shifted(p, before));
        })?;
        spent += b.rounds;
        if best.as_ref().is_none_or(|(_, s)| max_energy(&sols) < max_energy(s)) {
            best = Some((b, sols));
        }
    }
    let Some((mut b, _)) = best else { return Err(PlanError::NoTour) };
    let others = spent - b.rounds;
    let progress = &mut |p: &Progress| progress(&shifted(p, others));
    let solutions = if opts.tours.algo == super::Algo::Lkhd {
        let mut short = opts.tours.clone();
        short.lkhd.kicks = Some(SHORT_KICKS);
        // The split's short runs are many and in parallel already.
        short.lkhd.lp_start = false;
        let mut sols = tours.solve_all(&jobs(homes, &b.regions), &short, None)?;
        let budget = b.rounds + opts.polish_rounds;
        b.rounds_with(&mut sols, &short, budget, progress)?;
        let orders: Vec<Vec<CellId>> = sols.into_iter().map(|s| s.order).collect();
        // Many small tours at once: 6 kicks per cell, not a lone plan's floor.
        let mut full = opts.tours.clone();
        full.lkhd.kick_floor = 0;
        let mut sols = tours.solve_all(&jobs(homes, &b.regions), &full, Some(&orders))?;
        let budget = b.rounds + opts.final_rounds;
        let mut warm = opts.tours.clone();
        warm.lkhd.kicks = Some(WARM_KICKS);
        b.from_tours = true;
        b.rounds_with(&mut sols, &warm, budget, progress)?;
        sols
    } else {
        // Other tour algorithms: transfers judged on their own tours.
        let mut sols = tours.solve_all(&jobs(homes, &b.regions), &opts.tours, None)?;
        let budget = b.rounds + opts.polish_rounds;
        b.rounds_with(&mut sols, &opts.tours, budget, progress)?;
        sols
    };
    let work = (b.rounds, b.transfers);
    Ok(fleet_plan(homes, b.regions, solutions, opts.split, started, work))
}

/// Each drone's (home, region) job.
fn jobs(homes: &[CellId], regions: &[Vec<CellId>]) -> Vec<(CellId, Vec<CellId>)> {
    homes.iter().copied().zip(regions.iter().cloned()).collect()
}

/// The plan from each drone's region and tour; `work` is (rounds, transfers).
fn fleet_plan(
    homes: &[CellId],
    regions: Vec<Vec<CellId>>,
    solutions: Vec<Solution>,
    split: Split,
    started: Instant,
    work: (usize, usize),
) -> FleetPlan {
    let drones = homes
        .iter()
        .zip(regions)
        .zip(solutions)
        .map(|((&home, region), solution)| DronePlan { home, region, solution })
        .collect();
    let (rounds, transfers) = work;
    FleetPlan { drones, split, runtime: started.elapsed(), rounds, transfers }
}

/// Progress `by` rounds further on.
fn shifted(p: &Progress, by: usize) -> Progress {
    Progress { round: p.round + by, max_rounds: p.max_rounds + by, ..*p }
}

/// A first split and its greedy tours.
struct Settled {
    owner: Vec<u32>,
    regions: Vec<Vec<CellId>>,
    sols: Vec<Solution>,
}

/// Greedy tours for a first split, then up to `opts.regrowths` regrowths
/// from the same seeds with each drone's cost per cell corrected halfway
/// towards what its last tour measured; the best split seen is kept.
fn settle(
    grid: &Grid,
    homes: &[CellId],
    model: EnergyModel,
    tours: &TourSolver,
    first: Grown,
    greedy: &SolveOptions,
    opts: &FleetOptions,
) -> Result<Settled, PlanError> {
    let k = homes.len();
    let regions = regions_of(&first.owner, k);
    let sols = tours.solve_all(&jobs(homes, &regions), greedy, None)?;
    let mut best = Settled { owner: first.owner, regions, sols };
    let mut rate = vec![growth::cell_energy(grid, &model); k];
    let (mut last_regions, mut last_sols) = (best.regions.clone(), best.sols.clone());
    for _ in 0..opts.regrowths {
        rate = corrected_rates(&rate, &last_regions, &last_sols, &first.transit);
        let owner = grow_from(grid, homes, &model, &first.seeds, rate.clone()).owner;
        let regions = regions_of(&owner, k);
        let sols = tours.solve_all(&jobs(homes, &regions), greedy, None)?;
        if max_energy(&sols) < max_energy(&best.sols) {
            best = Settled { owner, regions: regions.clone(), sols: sols.clone() };
        }
        (last_regions, last_sols) = (regions, sols);
    }
    Ok(best)
}

/// Each drone's cells by owner.
fn regions_of(owner: &[u32], k: usize) -> Vec<Vec<CellId>> {
    let mut regions: Vec<Vec<CellId>> = vec![Vec::new(); k];
    for (c, &o) in owner.iter().enumerate() {
        if o != NONE {
            regions[o as usize].push(c as CellId);
        }
    }
    regions
}

fn max_energy(sols: &[Solution]) -> f64 {
    sols.iter().map(|s| s.stats.energy_kj).fold(0.0, f64::max)
}

/// Each drone's cost per cell moved halfway (geometrically) towards what
/// its tour measured: its tour energy, launch trip taken off, per cell.
fn corrected_rates(
    rate: &[f64],
    regions: &[Vec<CellId>],
    sols: &[Solution],
    transit: &[f64],
) -> Vec<f64> {
    rate.iter()
        .zip(regions)
        .zip(sols.iter().zip(transit))
        .map(|((&r, cells), (s, t))| {
            let measured = ((s.stats.energy_kj - t) / cells.len().max(1) as f64).max(1e-6);
            (r * measured).sqrt()
        })
        .collect()
}

/// Kicks of the short LKH-D runs the middle transfers are judged on.
const SHORT_KICKS: usize = 30;

/// Kicks of the final transfers' runs, each started from the full tour it
/// changes: on the campus with 20 drones, 12 such transfers end better
/// balanced and sooner than 4 re-solved from scratch at the full budget
/// (max/mean 1.025–1.037 against 1.036–1.050).
const WARM_KICKS: usize = 100;

/// The four orthogonal neighbours of a cell that are free.
fn free_neighbours(grid: &Grid, c: CellId) -> impl Iterator<Item = CellId> + '_ {
    let mask = grid.free_mask();
    [Dir::E, Dir::N, Dir::W, Dir::S].into_iter().filter_map(move |d| grid.step(mask, c, d))
}

const NONE: u32 = u32::MAX;
