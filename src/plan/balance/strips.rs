//! Strip transfers between neighbouring regions: which regions border a
//! region, peeling a strip along the shared border while both stay
//! connected, and the two regions after the move.

use super::{NONE, free_neighbours};
use crate::area::{CellId, Grid};
use std::collections::VecDeque;

/// Regions sharing a border with region `me`.
pub(super) fn bordering(grid: &Grid, owner: &[u32], region: &[CellId], me: u32) -> Vec<usize> {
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
pub(super) fn peel(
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
pub(super) fn moved(
    from: &[CellId],
    to: &[CellId],
    strip: &[CellId],
) -> (Vec<CellId>, Vec<CellId>) {
    let mut gone = strip.to_vec();
    gone.sort_unstable();
    let new_from: Vec<CellId> =
        from.iter().copied().filter(|c| gone.binary_search(c).is_err()).collect();
    let mut new_to: Vec<CellId> = to.iter().copied().chain(strip.iter().copied()).collect();
    new_to.sort_unstable();
    (new_from, new_to)
}
