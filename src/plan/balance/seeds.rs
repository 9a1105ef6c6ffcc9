//! Seeds for regions away from the launch points: `k` points spread evenly
//! over the area (farthest-point, then two rounds of moving each to the
//! middle of the region grown around it), and which drone flies to which —
//! the assignment whose longest trip out is shortest. A team whose launch
//! points crowd one corner of the area then splits the whole area evenly
//! and pays its transit, instead of boxing most drones in around home.

use super::growth::{cell_energy, grow_from};
use super::regions::bfs;
use super::regions_of;
use crate::area::{CellId, Grid};
use crate::energy::EnergyModel;
use std::cmp::Reverse;

/// A point no drone holds yet.
const FREE: usize = usize::MAX;

/// Each drone's seed (in `homes`' order), or `None` when some drone can
/// reach none of the points (an area in parts with too few points in one).
pub(super) fn spread_seeds(
    grid: &Grid,
    homes: &[CellId],
    model: &EnergyModel,
) -> Option<Vec<Option<CellId>>> {
    let k = homes.len();
    let mut points = farthest_points(grid, k);
    for _ in 0..2 {
        let seeds: Vec<Option<CellId>> = points.iter().copied().map(Some).collect();
        let grown = grow_from(grid, &points, model, &seeds, vec![cell_energy(grid, model); k]);
        points = regions_of(&grown.owner, points.len())
            .iter()
            .zip(&points)
            .map(|(cells, &p)| middle(grid, cells).unwrap_or(p))
            .collect();
    }
    assign(grid, homes, &points)
}

/// `k` free cells, each the farthest (in flown steps) from all chosen so
/// far; a cell no chosen one reaches counts as farthest, so every part of
/// a split area gets one before any gets a second.
fn farthest_points(grid: &Grid, k: usize) -> Vec<CellId> {
    let mut nearest = vec![u32::MAX; grid.len()];
    let mut points = Vec::with_capacity(k);
    while points.len() < k {
        let far = grid
            .free_cells()
            .into_iter()
            .filter(|&c| nearest[c as usize] != 0)
            .max_by_key(|&c| (nearest[c as usize], Reverse(c)));
        let Some(c) = far else { break };
        points.push(c);
        for (n, d) in nearest.iter_mut().zip(bfs(grid, c)) {
            *n = (*n).min(d);
        }
    }
    points
}

/// The region's cell nearest its centroid.
fn middle(grid: &Grid, cells: &[CellId]) -> Option<CellId> {
    let n = cells.len() as f64;
    let (sx, sy) = cells.iter().fold((0.0, 0.0), |(x, y), &c| {
        let p = grid.centre_m(c);
        (x + p.0, y + p.1)
    });
    let (cx, cy) = (sx / n, sy / n);
    cells.iter().copied().min_by(|&a, &b| {
        let (pa, pb) = (grid.centre_m(a), grid.centre_m(b));
        let da = (pa.0 - cx).hypot(pa.1 - cy);
        let db = (pb.0 - cx).hypot(pb.1 - cy);
        da.total_cmp(&db).then(a.cmp(&b))
    })
}

/// Drone `i` gets `points[j]` so that the longest flown trip from a launch
/// cell to its seed is as short as it can be (the smallest threshold that
/// still matches every drone; nearer points tried first within it); `None`
/// when no threshold matches every drone.
fn assign(grid: &Grid, homes: &[CellId], points: &[CellId]) -> Option<Vec<Option<CellId>>> {
    let k = homes.len();
    let from_point: Vec<Vec<u32>> = points.iter().map(|&p| bfs(grid, p)).collect();
    let dist: Vec<Vec<u32>> =
        homes.iter().map(|&h| from_point.iter().map(|d| d[h as usize]).collect()).collect();
    let mut limits: Vec<u32> = dist.iter().flatten().copied().filter(|&d| d != u32::MAX).collect();
    limits.sort_unstable();
    limits.dedup();
    let (mut lo, mut hi) = (0, limits.len());
    let mut best = None;
    while lo < hi {
        let mid = (lo + hi) / 2;
        match matching(&dist, limits[mid], points.len()) {
            m if m.iter().filter(|x| x.is_some()).count() == k.min(points.len()) => {
                best = Some(m);
                hi = mid;
            }
            _ => lo = mid + 1,
        }
    }
    best.map(|m| m.into_iter().map(|j| j.map(|j| points[j])).collect())
}

/// A maximum matching of drones to points over trips of at most `limit`
/// steps (augmenting paths; each drone tries its nearer points first).
fn matching(dist: &[Vec<u32>], limit: u32, points: usize) -> Vec<Option<usize>> {
    let k = dist.len();
    let order: Vec<Vec<usize>> = dist
        .iter()
        .map(|row| {
            let mut js: Vec<usize> = (0..points).filter(|&j| row[j] <= limit).collect();
            js.sort_by_key(|&j| (row[j], j));
            js
        })
        .collect();
    let mut taken_by = vec![FREE; points];
    let mut of = vec![None; k];
    for i in 0..k {
        let mut seen = vec![false; points];
        augment(i, &order, &mut seen, &mut taken_by, &mut of);
    }
    of
}

fn augment(
    i: usize,
    order: &[Vec<usize>],
    seen: &mut [bool],
    taken_by: &mut [usize],
    of: &mut [Option<usize>],
) -> bool {
    for &j in &order[i] {
        if seen[j] {
            continue;
        }
        seen[j] = true;
        let holder = taken_by[j];
        if holder == FREE || augment(holder, order, seen, taken_by, of) {
            taken_by[j] = i;
            of[i] = Some(j);
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn the_longest_trip_out_is_as_short_as_it_can_be() {
        let a = parse_ascii("t", "..........\n", 10.0, Neighbourhood::Four).unwrap();
        // Nearest-first would send drone 1 to 2 (1 step) and drone 0 to 9
        // (9 steps); the bottleneck answer sends drone 0 to 2, drone 1 to 9 (8).
        assert_eq!(assign(&a.grid, &[0, 1], &[2, 9]), Some(vec![Some(2), Some(9)]));
    }

    #[test]
    fn every_part_of_a_split_area_gets_a_point() {
        let a = parse_ascii("t", ".....#.\n.....#.\n", 10.0, Neighbourhood::Four).unwrap();
        let points = farthest_points(&a.grid, 2);
        assert!(points.iter().any(|&p| a.grid.cell(p).col == 6), "{points:?}");
        // A drone on the small side cannot reach both points, but a matching exists.
        assert!(spread_seeds(&a.grid, &[0, 6], &EnergyModel::PAPER).is_some());
        // Two drones on the big side: the small side's point is out of reach.
        assert!(spread_seeds(&a.grid, &[0, 1], &EnergyModel::PAPER).is_none());
    }
}
