//! Launch-point layouts for benchmarks and tests, and for teams that can
//! launch anywhere: spread over the area, along two opposite edges, or at
//! seeded random free cells.

use super::regions::bfs;
use crate::area::{CellId, Grid};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Reverse;

/// `k` launch cells spread over the area: `first`, then repeatedly the free
/// cell farthest (in flown steps) from all chosen so far.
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

/// `k` launch cells along the west and east edges (half each, the west
/// taking the odd one): on rows spaced evenly from top to bottom, the free
/// cell nearest the edge. Rows with no free cell are skipped, so fewer may
/// come back on a sparse grid.
pub fn edge_homes(grid: &Grid, k: usize) -> Vec<CellId> {
    let west = k.div_ceil(2);
    let mut homes = edge_side(grid, west, true);
    homes.extend(edge_side(grid, k - west, false));
    homes
}

fn edge_side(grid: &Grid, n: usize, west: bool) -> Vec<CellId> {
    let (rows, cols) = (grid.rows(), grid.cols());
    (0..n)
        .filter_map(|i| {
            // Row centres of n equal bands.
            let row = ((2 * i + 1) as u64 * u64::from(rows) / (2 * n as u64)) as u32;
            let scan: Box<dyn Iterator<Item = u32>> =
                if west { Box::new(0..cols) } else { Box::new((0..cols).rev()) };
            scan.map(|col| row * cols + col).find(|&c| grid.is_free(c))
        })
        .collect()
}

/// `k` distinct free cells drawn with a seeded generator (fewer if the grid
/// has fewer free cells).
pub fn random_homes(grid: &Grid, k: usize, seed: u64) -> Vec<CellId> {
    let mut free = grid.free_cells();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut homes = Vec::with_capacity(k.min(free.len()));
    while homes.len() < k && !free.is_empty() {
        let i = rng.random_range(0..free.len());
        homes.push(free.swap_remove(i));
    }
    homes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn edge_homes_sit_on_the_first_free_cell_from_each_side() {
        let a = parse_ascii("t", "#...\n....\n...#\n#..#\n", 10.0, Neighbourhood::Four).unwrap();
        let g = &a.grid;
        let h: Vec<_> = edge_homes(g, 4)
            .into_iter()
            .map(|c| {
                let c = g.cell(c);
                (c.row, c.col)
            })
            .collect();
        assert_eq!(h, [(1, 0), (3, 1), (1, 3), (3, 2)]);
    }

    #[test]
    fn random_homes_are_distinct_free_and_repeatable() {
        let a = parse_ascii("t", "..#..\n.....\n#...#\n", 10.0, Neighbourhood::Four).unwrap();
        let g = &a.grid;
        let h = random_homes(g, 20, 7);
        assert_eq!(h.len(), g.free_count());
        let mut sorted = h.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), h.len());
        assert!(h.iter().all(|&c| g.is_free(c)));
        assert_eq!(random_homes(g, 5, 7), random_homes(g, 5, 7));
        assert_ne!(random_homes(g, 5, 7), random_homes(g, 5, 8));
    }
}
