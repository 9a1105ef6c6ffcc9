//! Home checks, flown-step distances, and the reference's first split:
//! greedy min-max distance (eq. 11).

use super::{NONE, free_neighbours};
use crate::area::{CellId, Grid};
use crate::plan::PlanError;
use std::collections::VecDeque;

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

/// Steps from `from` to every free cell (4-neighbour moves).
pub(super) fn bfs(grid: &Grid, from: CellId) -> Vec<u32> {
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
