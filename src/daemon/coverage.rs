//! Which of the assignment's cells have been covered: a cell counts once the
//! drone, at survey height, passed within half a cell of its centre. Between
//! two position reports the drone is taken to have flown straight, unless
//! they are too far apart to believe that.

use crate::area::{CellId, Grid};

/// The covered mask of one flight.
#[derive(Clone, Debug)]
pub struct Coverage {
    covered: Vec<bool>,
    region: Vec<bool>,
    last: Option<(f64, f64)>,
    count: usize,
}

impl Coverage {
    pub fn new(grid: &Grid, region: &[CellId]) -> Self {
        let mut r = vec![false; grid.len()];
        for &c in region {
            r[c as usize] = true;
        }
        Coverage { covered: vec![false; grid.len()], region: r, last: None, count: 0 }
    }

    pub fn mask(&self) -> &[bool] {
        &self.covered
    }

    /// Covered cells of the region.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Marks cells covered already (by an earlier process in the same flight).
    pub fn mark(&mut self, cells: &[CellId]) {
        for &c in cells {
            let i = c as usize;
            if i < self.covered.len() && self.region[i] && !self.covered[i] {
                self.covered[i] = true;
                self.count += 1;
            }
        }
    }

    /// Forgets the last position (the drone left survey height): the next
    /// report does not draw a line from it.
    pub fn lift(&mut self) {
        self.last = None;
    }

    /// A position at survey height (local metres); returns how many cells it newly covered.
    pub fn observe(&mut self, grid: &Grid, p: (f64, f64)) -> usize {
        let from = match self.last {
            // Believe straight flight between reports up to three cells apart.
            Some(q) if (q.0 - p.0).hypot(q.1 - p.1) <= 3.0 * grid.cell_m() => q,
            _ => p,
        };
        self.last = Some(p);
        self.sweep(grid, from, p)
    }

    /// Marks the cells within half a cell of the segment `a`–`b` (e.g. the
    /// rest of a leg the drone is committed to).
    pub fn sweep(&mut self, grid: &Grid, a: (f64, f64), b: (f64, f64)) -> usize {
        let half = grid.cell_m() / 2.0 + 1e-6;
        let lo = (a.0.min(b.0) - half, a.1.min(b.1) - half);
        let hi = (a.0.max(b.0) + half, a.1.max(b.1) + half);
        let mut newly = 0;
        let (Some(c1), Some(c2)) = (clamp_cell(grid, lo), clamp_cell(grid, hi)) else {
            return 0;
        };
        let (r_lo, r_hi) =
            (grid.cell(c1).row.min(grid.cell(c2).row), grid.cell(c1).row.max(grid.cell(c2).row));
        let (k_lo, k_hi) =
            (grid.cell(c1).col.min(grid.cell(c2).col), grid.cell(c1).col.max(grid.cell(c2).col));
        for r in r_lo..=r_hi {
            for k in k_lo..=k_hi {
                let id = r * grid.cols() + k;
                if !self.region[id as usize] || self.covered[id as usize] {
                    continue;
                }
                if distance_to_segment(grid.centre_m(id), a, b) <= half {
                    self.covered[id as usize] = true;
                    self.count += 1;
                    newly += 1;
                }
            }
        }
        newly
    }
}

/// The grid cell nearest a point (clamped to the grid).
fn clamp_cell(grid: &Grid, p: (f64, f64)) -> Option<CellId> {
    let (w, n) = grid.centre_m(0);
    let s = grid.cell_m();
    let col = ((p.0 - (w - s / 2.0)) / s).floor().clamp(0.0, f64::from(grid.cols()) - 1.0);
    let row = (((n + s / 2.0) - p.1) / s).floor().clamp(0.0, f64::from(grid.rows()) - 1.0);
    if !(col.is_finite() && row.is_finite()) {
        return None;
    }
    Some(row as u32 * grid.cols() + col as u32)
}

fn distance_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - (a.0 + t * dx)).hypot(p.1 - (a.1 + t * dy))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn a_pass_along_a_row_covers_that_row_only() {
        let g = parse_ascii("t", "....\n....\n....\n", 10.0, Neighbourhood::Eight).unwrap().grid;
        let mut c = Coverage::new(&g, &g.free_cells());
        // Along the middle row's centres (north = 15 m), in reports 4 m apart.
        let mut x = 5.0;
        while x <= 35.0 {
            c.observe(&g, (x, 15.0));
            x += 4.0;
        }
        c.observe(&g, (35.0, 15.0));
        let covered: Vec<u32> = (0..12).filter(|&i| c.mask()[i as usize]).collect();
        assert_eq!(covered, vec![4, 5, 6, 7]);
        assert_eq!(c.count(), 4);
    }

    #[test]
    fn reports_far_apart_are_not_joined() {
        let g = parse_ascii("t", "........\n", 10.0, Neighbourhood::Eight).unwrap().grid;
        let mut c = Coverage::new(&g, &g.free_cells());
        c.observe(&g, (5.0, 5.0));
        c.observe(&g, (75.0, 5.0));
        assert_eq!(c.count(), 2);
        // Passing beside a centre, more than half a cell off, covers nothing.
        let mut d = Coverage::new(&g, &g.free_cells());
        d.lift();
        assert_eq!(d.sweep(&g, (0.0, 10.5), (80.0, 10.5)), 0);
    }

    #[test]
    fn only_region_cells_count() {
        let g = parse_ascii("t", "....\n", 10.0, Neighbourhood::Eight).unwrap().grid;
        let mut c = Coverage::new(&g, &[0, 1]);
        c.sweep(&g, (0.0, 5.0), (40.0, 5.0));
        assert_eq!(c.count(), 2);
    }
}
