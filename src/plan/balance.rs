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
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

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

const NONE: u32 = u32::MAX;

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

/// The four orthogonal neighbours of a cell that are free.
fn free_neighbours(grid: &Grid, c: CellId) -> impl Iterator<Item = CellId> + '_ {
    let mask = grid.free_mask();
    [Dir::E, Dir::N, Dir::W, Dir::S].into_iter().filter_map(move |d| grid.step(mask, c, d))
}

fn check_homes(grid: &Grid, homes: &[CellId]) -> Result<(), PlanError> {
    if homes.is_empty() {
        return Err(PlanError::Fleet("no drones: give at least one launch cell".into()));
    }
    let free = grid.free_count();
    if homes.len() > free {
        return Err(PlanError::Fleet(format!(
            "{} drones but only {free} free cells; every drone needs at least one cell",
            homes.len()
        )));
    }
    for &h in homes {
        if (h as usize) >= grid.len() || !grid.is_free(h) {
            return Err(PlanError::BadCell {
                cell: grid.cell(h.min(grid.len() as CellId - 1)),
                why: "a launch cell must be a free cell of the area".into(),
            });
        }
    }
    let mut seen = vec![false; grid.len()];
    let mut queue: VecDeque<CellId> = homes.iter().copied().collect();
    for &h in homes {
        seen[h as usize] = true;
    }
    while let Some(c) = queue.pop_front() {
        for n in free_neighbours(grid, c) {
            if !seen[n as usize] {
                seen[n as usize] = true;
                queue.push_back(n);
            }
        }
    }
    let lost: Vec<CellId> = grid.free_cells().into_iter().filter(|&c| !seen[c as usize]).collect();
    if !lost.is_empty() {
        let sample: Vec<String> = lost.iter().take(5).map(|&c| grid.cell(c).to_string()).collect();
        return Err(PlanError::Unreachable { count: lost.len(), sample: sample.join(", ") });
    }
    Ok(())
}

/// Balanced simultaneous region growing: the least-loaded drone claims the
/// unclaimed neighbour of its region nearest its seed, until all is claimed.
///
/// A drone grows from its launch cell. Drones sharing a launch cell (a team
/// launching from one spot) would box each other in there, so each one
/// after the first starts instead from the free cell farthest, in flown
/// steps, from every seed so far, and its load counts the round trip from
/// its launch cell to that seed in cell equivalents: a far region starts
/// "fuller" and ends smaller. The border transfers then balance the real
/// tours.
fn grow(grid: &Grid, homes: &[CellId], model: &EnergyModel) -> Vec<u32> {
    let k = homes.len();
    let mut owner = vec![NONE; grid.len()];
    let mut fronts: Vec<BinaryHeap<Reverse<(u32, CellId)>>> = vec![BinaryHeap::new(); k];
    let mut load = vec![0.0f64; k];
    let mut dist: Vec<Vec<u32>> = Vec::with_capacity(k);
    // Nearest seed so far, in flown steps, for spreading shared launches.
    let mut nearest = vec![u32::MAX; grid.len()];
    let transit_cells = transit_cell_equivalent(grid, model);
    for (i, &h) in homes.iter().enumerate() {
        let seed = if owner[h as usize] == NONE {
            Some(h)
        } else {
            grid.free_cells()
                .into_iter()
                .filter(|&c| owner[c as usize] == NONE && nearest[c as usize] != u32::MAX)
                .max_by_key(|&c| (nearest[c as usize], Reverse(c)))
        };
        let Some(seed) = seed else {
            dist.push(Vec::new());
            continue;
        };
        let d = bfs(grid, seed);
        for (n, &x) in nearest.iter_mut().zip(&d) {
            *n = (*n).min(x);
        }
        let from_home = d[h as usize];
        owner[seed as usize] = i as u32;
        load[i] =
            1.0 + if from_home == u32::MAX { 0.0 } else { transit_cells * f64::from(from_home) };
        fronts[i].extend(free_neighbours(grid, seed).map(|n| Reverse((d[n as usize], n))));
        dist.push(d);
    }
    loop {
        let mut pick: Option<usize> = None;
        for i in 0..k {
            while let Some(&Reverse((_, c))) = fronts[i].peek() {
                if owner[c as usize] == NONE {
                    break;
                }
                fronts[i].pop();
            }
            if !fronts[i].is_empty() && pick.is_none_or(|p| load[i] < load[p]) {
                pick = Some(i);
            }
        }
        let Some(i) = pick else { break };
        let Some(Reverse((_, c))) = fronts[i].pop() else { break };
        owner[c as usize] = i as u32;
        load[i] += 1.0;
        let di = &dist[i];
        for n in free_neighbours(grid, c) {
            if owner[n as usize] == NONE {
                fronts[i].push(Reverse((di[n as usize], n)));
            }
        }
    }
    owner
}

/// How many covered cells one step of the trip out to a region and back is
/// worth: two steps of straight flight against a covered cell's share of
/// flight and turning (about 1.1 cells of path and 15° of turn per cell on
/// grid coverage). An estimate for the first split only.
fn transit_cell_equivalent(grid: &Grid, model: &EnergyModel) -> f64 {
    let step = model.lambda_kj_per_m * grid.cell_m();
    let per_cell = 1.1 * step + 15.0 * model.gamma_kj_per_deg;
    if per_cell > 0.0 { 2.0 * step / per_cell } else { 2.0 }
}

/// Steps from `from` to every free cell (4-neighbour moves).
fn bfs(grid: &Grid, from: CellId) -> Vec<u32> {
    let mut d = vec![u32::MAX; grid.len()];
    d[from as usize] = 0;
    let mut q = VecDeque::from([from]);
    while let Some(c) = q.pop_front() {
        for n in free_neighbours(grid, c) {
            if d[n as usize] == u32::MAX {
                d[n as usize] = d[c as usize] + 1;
                q.push_back(n);
            }
        }
    }
    d
}

/// The paper's eq. 11 greedily: cells in decreasing order of their distance
/// to the nearest drone, each to the drone whose summed distance stays
/// smallest. Distance only; regions may be scattered.
fn min_max_distance(grid: &Grid, homes: &[CellId]) -> Vec<u32> {
    let mut owner = vec![NONE; grid.len()];
    let centre: Vec<(f64, f64)> = homes.iter().map(|&h| grid.centre_m(h)).collect();
    let dist = |a: usize, c: CellId| {
        let (x, y) = grid.centre_m(c);
        (x - centre[a].0).hypot(y - centre[a].1)
    };
    let mut load = vec![0.0; homes.len()];
    for (a, &h) in homes.iter().enumerate() {
        if owner[h as usize] == NONE {
            owner[h as usize] = a as u32;
        }
    }
    let mut cells: Vec<(f64, CellId)> = grid
        .free_cells()
        .into_iter()
        .filter(|&c| owner[c as usize] == NONE)
        .map(|c| ((0..homes.len()).map(|a| dist(a, c)).fold(f64::INFINITY, f64::min), c))
        .collect();
    cells.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    for (_, c) in cells {
        let a = (0..homes.len())
            .min_by(|&p, &q| {
                (load[p] + dist(p, c)).total_cmp(&(load[q] + dist(q, c))).then(p.cmp(&q))
            })
            .unwrap_or(0);
        owner[c as usize] = a as u32;
        load[a] += dist(a, c);
    }
    owner
}

/// Regions sharing a border with region `me`.
fn bordering(grid: &Grid, owner: &[u32], region: &[CellId], me: u32) -> Vec<usize> {
    let mut seen = Vec::new();
    for &c in region {
        for n in free_neighbours(grid, c) {
            let o = owner[n as usize];
            if o != me && o != NONE && !seen.contains(&(o as usize)) {
                seen.push(o as usize);
            }
        }
    }
    seen
}

/// Whether `region` minus `removed` is still 4-connected around `home`.
fn connected_without(
    grid: &Grid,
    owner: &[u32],
    me: u32,
    home: CellId,
    removed: &[bool],
    size: usize,
) -> bool {
    let in_region = |c: CellId| owner[c as usize] == me && !removed[c as usize];
    if !in_region(home) {
        return size == 0;
    }
    let mut seen = vec![false; grid.len()];
    seen[home as usize] = true;
    let mut q = VecDeque::from([home]);
    let mut count = 0;
    while let Some(c) = q.pop_front() {
        count += 1;
        for n in free_neighbours(grid, c) {
            if in_region(n) && !seen[n as usize] {
                seen[n as usize] = true;
                q.push_back(n);
            }
        }
    }
    count == size
}

/// Up to `want` cells of region `m` along its border with region `n`, grown
/// inwards from the border, never the home cell, keeping region `m`
/// connected (and each cell next to region `n` or to a cell already taken).
fn peel(
    grid: &Grid,
    owner: &[u32],
    region: &[CellId],
    home: CellId,
    m: u32,
    n: u32,
    want: usize,
) -> Vec<CellId> {
    let mut removed = vec![false; grid.len()];
    let mut visited = vec![false; grid.len()];
    let mut queue: VecDeque<CellId> = region
        .iter()
        .copied()
        .filter(|&c| free_neighbours(grid, c).any(|x| owner[x as usize] == n))
        .collect();
    // A home that sits inside another's region (shared launch point) is not ours to keep.
    let keep = if owner[home as usize] == m { Some(home) } else { None };
    let mut taken = Vec::new();
    let mut left = region.len();
    while let Some(c) = queue.pop_front() {
        if taken.len() >= want {
            break;
        }
        if visited[c as usize] || Some(c) == keep {
            continue;
        }
        visited[c as usize] = true;
        removed[c as usize] = true;
        let ok = match keep {
            Some(h) => connected_without(grid, owner, m, h, &removed, left - 1),
            None => left > 1 && region_connected(grid, owner, m, &removed, left - 1),
        };
        if ok {
            taken.push(c);
            left -= 1;
            for x in free_neighbours(grid, c) {
                if owner[x as usize] == m && !visited[x as usize] {
                    queue.push_back(x);
                }
            }
        } else {
            removed[c as usize] = false;
        }
    }
    taken
}

/// Connectivity of a region without a home cell of its own.
fn region_connected(grid: &Grid, owner: &[u32], me: u32, removed: &[bool], size: usize) -> bool {
    let first =
        (0..grid.len() as CellId).find(|&c| owner[c as usize] == me && !removed[c as usize]);
    match first {
        Some(f) => connected_without(grid, owner, me, f, removed, size),
        None => size == 0,
    }
}

/// The two regions after moving `strip` from the first to the second.
fn moved(from: &[CellId], to: &[CellId], strip: &[CellId]) -> (Vec<CellId>, Vec<CellId>) {
    let mut gone = strip.to_vec();
    gone.sort_unstable();
    let new_from: Vec<CellId> =
        from.iter().copied().filter(|c| gone.binary_search(c).is_err()).collect();
    let mut new_to: Vec<CellId> = to.iter().copied().chain(strip.iter().copied()).collect();
    new_to.sort_unstable();
    (new_from, new_to)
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

/// `k` launch cells spread over the area: `first`, then repeatedly the free
/// cell farthest (in flown steps) from all chosen so far. For benchmarks and
/// for teams that can launch anywhere.
pub fn spread_homes(grid: &Grid, first: CellId, k: usize) -> Vec<CellId> {
    let mut homes = vec![first];
    let mut nearest = bfs(grid, first);
    while homes.len() < k {
        let far = grid
            .free_cells()
            .into_iter()
            .filter(|&c| nearest[c as usize] != u32::MAX)
            .max_by_key(|&c| (nearest[c as usize], Reverse(c)));
        let Some(c) = far else { break };
        if nearest[c as usize] == 0 {
            break;
        }
        homes.push(c);
        for (i, d) in bfs(grid, c).into_iter().enumerate() {
            nearest[i] = nearest[i].min(d);
        }
    }
    homes
}
