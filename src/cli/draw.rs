//! A terminal picture of a flown path: each cell shows the heading the drone
//! leaves it with on its first visit.

use eecpp::area::{CellId, Grid};

const ARROWS: [char; 8] = ['→', '↗', '↑', '↖', '←', '↙', '↓', '↘'];

/// Draws the grid with `#` obstacles, `H` home and arrows along the path.
pub fn draw_path(grid: &Grid, path: &[CellId]) -> String {
    let mut marks: Vec<Option<char>> = vec![None; grid.len()];
    for w in path.windows(2) {
        if marks[w[0] as usize].is_none()
            && let Some(d) = grid.step_dir(grid.free_mask(), w[0], w[1])
        {
            marks[w[0] as usize] = Some(ARROWS[d.index()]);
        }
    }
    if let Some(&h) = path.first() {
        marks[h as usize] = Some('H');
    }
    let mut out = String::new();
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            let id = r * grid.cols() + c;
            let ch = if !grid.is_free(id) { '#' } else { marks[id as usize].unwrap_or('·') };
            out.push(ch);
        }
        out.push('\n');
    }
    out
}
