//! The campus-like benchmark map (rectangular and L-shaped buildings with
//! streets between them), generated from a seed so the file shipped in
//! `config/examples/` can be checked against its generator.

use super::{Grid, Neighbourhood};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The campus map as ASCII text: buildings placed at random with at least
/// one free cell of street around each, enclosed courtyards filled in, the
/// launch cell `S` in the south-west corner.
pub fn campus_map(seed: u64, rows: u32, cols: u32) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (r, c) = (rows as usize, cols as usize);
    let mut blocked = vec![false; r * c];
    let target = r * c * 27 / 100;
    let mut attempts = 0;
    let mut filled = 0;
    while filled < target && attempts < 20_000 {
        attempts += 1;
        let h = rng.random_range(2..=6usize);
        let w = rng.random_range(2..=8usize);
        let top = rng.random_range(1..r.saturating_sub(h + 1).max(2));
        let left = rng.random_range(1..c.saturating_sub(w + 1).max(2));
        if top + h + 1 > r || left + w + 1 > c {
            continue;
        }
        // Keep a street of one free cell around every building.
        let clear = (top - 1..=top + h).all(|y| (left - 1..=left + w).all(|x| !blocked[y * c + x]));
        if !clear {
            continue;
        }
        let l_shape = rng.random_range(0..4u32) == 0 && h >= 4 && w >= 4;
        for y in top..top + h {
            for x in left..left + w {
                let notch = l_shape && y < top + h / 2 && x >= left + w / 2;
                if !notch {
                    blocked[y * c + x] = true;
                    filled += 1;
                }
            }
        }
    }
    let start = (r - 1) * c;
    blocked[start] = false;
    // Fill any free pocket not connected to the launch cell.
    let free: Vec<bool> = blocked.iter().map(|b| !b).collect();
    let grid = Grid::new(rows, cols, 10.0, free).with_neighbourhood(Neighbourhood::Eight);
    let comps = grid.components(grid.free_mask());
    let mut text = format!(
        "; campus-like benchmark map: eecpp gen-map --seed {seed} --rows {rows} --cols {cols}\n"
    );
    let mut keep = vec![false; r * c];
    if let Some(main) = comps.iter().find(|comp| comp.binary_search(&(start as u32)).is_ok()) {
        for &id in main {
            keep[id as usize] = true;
        }
    }
    for y in 0..r {
        for x in 0..c {
            let id = y * c + x;
            text.push(if id == start {
                'S'
            } else if keep[id] {
                '.'
            } else {
                '#'
            });
        }
        text.push('\n');
    }
    text
}
