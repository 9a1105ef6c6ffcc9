//! The first split: regions grown from the drones' homes at once (ours), or
//! the reference's greedy min-max-distance assignment; home checks and
//! home spreading for benchmarks.

use super::{NONE, free_neighbours};
use crate::area::{CellId, Grid};
use crate::energy::EnergyModel;
use crate::plan::PlanError;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

pub(super) fn check_homes(grid: &Grid, homes: &[CellId]) -> Result<(), PlanError> {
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
pub(super) fn grow(grid: &Grid, homes: &[CellId], model: &EnergyModel) -> Vec<u32> {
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
pub(super) fn min_max_distance(grid: &Grid, homes: &[CellId]) -> Vec<u32> {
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
