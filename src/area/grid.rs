//! The cell grid: square cells of side `cell_m`, free or obstacle, and the
//! moves a drone may make between them.

use super::{Dir, LocalFrame};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Index of a cell in its grid: `row * cols + col`.
pub type CellId = u32;

/// A cell by row (0 = northmost) and column (0 = westmost). Serialises as `[row, col]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(from = "[u32; 2]", into = "[u32; 2]")]
pub struct Cell {
    pub row: u32,
    pub col: u32,
}

impl From<[u32; 2]> for Cell {
    fn from(v: [u32; 2]) -> Self {
        Cell { row: v[0], col: v[1] }
    }
}

impl From<Cell> for [u32; 2] {
    fn from(c: Cell) -> Self {
        [c.row, c.col]
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "(row {}, col {})", self.row, self.col)
    }
}

/// Which moves are allowed between cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Neighbourhood {
    /// The four orthogonal neighbours only.
    Four,
    /// All eight neighbours; a diagonal step needs both orthogonal cells it
    /// passes between to be free (no cutting a corner past an obstacle).
    #[default]
    Eight,
}

impl Neighbourhood {
    /// Parses the command-line / config spelling `8` or `4`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.trim() {
            "8" => Ok(Neighbourhood::Eight),
            "4" => Ok(Neighbourhood::Four),
            other => Err(format!("neighbourhood '{other}' is not valid: use 8 or 4")),
        }
    }

    pub fn allows(self, d: Dir) -> bool {
        self == Neighbourhood::Eight || !d.is_diagonal()
    }
}

/// A rectangular grid of cells laid on a local east/north plane.
#[derive(Clone, Debug)]
pub struct Grid {
    rows: u32,
    cols: u32,
    cell_m: f64,
    free: Vec<bool>,
    neighbourhood: Neighbourhood,
    /// Local east coordinate of the grid's west edge, metres.
    west_m: f64,
    /// Local north coordinate of the grid's north edge, metres.
    north_m: f64,
    frame: Option<LocalFrame>,
    /// Cells outside the surveyed area (geo areas); all other non-free cells are obstacles.
    outside: Vec<bool>,
}

impl Grid {
    /// A grid with its north-west corner at local (0, rows·cell_m).
    ///
    /// # Panics
    /// When `free.len() != rows * cols`; importers construct `free` from the
    /// same dimensions, so this is a programming error, not bad input.
    pub fn new(rows: u32, cols: u32, cell_m: f64, free: Vec<bool>) -> Self {
        assert_eq!(free.len(), rows as usize * cols as usize, "grid mask size");
        Grid {
            rows,
            cols,
            cell_m,
            free,
            neighbourhood: Neighbourhood::Eight,
            west_m: 0.0,
            north_m: f64::from(rows) * cell_m,
            frame: None,
            outside: Vec::new(),
        }
    }

    /// Marks which non-free cells lie outside the area rather than on an obstacle.
    pub fn with_outside(mut self, outside: Vec<bool>) -> Self {
        if outside.len() == self.free.len() {
            self.outside = outside;
        }
        self
    }

    /// Whether a cell lies outside the surveyed area (as opposed to on an obstacle).
    pub fn is_outside(&self, id: CellId) -> bool {
        self.outside.get(id as usize).copied().unwrap_or(false)
    }

    pub fn with_neighbourhood(mut self, n: Neighbourhood) -> Self {
        self.neighbourhood = n;
        self
    }

    /// Places the grid's north-west corner at local (`west_m`, `north_m`) of `frame`.
    pub fn georeferenced(mut self, west_m: f64, north_m: f64, frame: Option<LocalFrame>) -> Self {
        self.west_m = west_m;
        self.north_m = north_m;
        self.frame = frame;
        self
    }

    pub fn rows(&self) -> u32 {
        self.rows
    }
    pub fn cols(&self) -> u32 {
        self.cols
    }
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }
    /// The grid's north-west corner in local metres (west, north).
    pub fn corner_m(&self) -> (f64, f64) {
        (self.west_m, self.north_m)
    }
    pub fn neighbourhood(&self) -> Neighbourhood {
        self.neighbourhood
    }
    pub fn frame(&self) -> Option<&LocalFrame> {
        self.frame.as_ref()
    }
    pub fn len(&self) -> usize {
        self.free.len()
    }
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }
    /// The free/obstacle mask, indexed by [`CellId`].
    pub fn free_mask(&self) -> &[bool] {
        &self.free
    }
    pub fn is_free(&self, id: CellId) -> bool {
        self.free.get(id as usize).copied().unwrap_or(false)
    }
    pub fn free_count(&self) -> usize {
        self.free.iter().filter(|&&f| f).count()
    }
    /// All free cells in row-major order.
    pub fn free_cells(&self) -> Vec<CellId> {
        (0..self.free.len() as CellId).filter(|&i| self.free[i as usize]).collect()
    }

    pub fn id(&self, c: Cell) -> Option<CellId> {
        (c.row < self.rows && c.col < self.cols).then(|| c.row * self.cols + c.col)
    }
    pub fn cell(&self, id: CellId) -> Cell {
        Cell { row: id / self.cols, col: id % self.cols }
    }

    /// Centre of a cell in local metres (east, north).
    pub fn centre_m(&self, id: CellId) -> (f64, f64) {
        let c = self.cell(id);
        (
            self.west_m + (f64::from(c.col) + 0.5) * self.cell_m,
            self.north_m - (f64::from(c.row) + 0.5) * self.cell_m,
        )
    }

    /// The cell containing a local point, if inside the grid.
    pub fn cell_at_m(&self, east: f64, north: f64) -> Option<CellId> {
        let col = ((east - self.west_m) / self.cell_m).floor();
        let row = ((self.north_m - north) / self.cell_m).floor();
        if col < 0.0 || row < 0.0 || col >= f64::from(self.cols) || row >= f64::from(self.rows) {
            return None;
        }
        self.id(Cell { row: row as u32, col: col as u32 })
    }

    /// The cell one step from `from` in heading `d`, in bounds or not.
    fn offset(&self, from: CellId, d: Dir) -> Option<CellId> {
        let c = self.cell(from);
        let (dr, dc) = d.delta();
        let r = i64::from(c.row) + i64::from(dr);
        let k = i64::from(c.col) + i64::from(dc);
        if r < 0 || k < 0 || r >= i64::from(self.rows) || k >= i64::from(self.cols) {
            return None;
        }
        Some(r as CellId * self.cols + k as CellId)
    }

    /// The cell reached by a legal step from `from` in heading `d` within
    /// `mask` (a subset of the free cells): the target is in the mask, the
    /// neighbourhood allows the heading, and a diagonal step has both
    /// orthogonal cells it squeezes between in the mask.
    pub fn step(&self, mask: &[bool], from: CellId, d: Dir) -> Option<CellId> {
        if !self.neighbourhood.allows(d) {
            return None;
        }
        let to = self.offset(from, d)?;
        if !mask[to as usize] {
            return None;
        }
        if d.is_diagonal() {
            let left = self.offset(from, Dir::from_index(d.index() + 7))?;
            let right = self.offset(from, Dir::from_index(d.index() + 1))?;
            if !mask[left as usize] || !mask[right as usize] {
                return None;
            }
        }
        Some(to)
    }

    /// The heading of a legal single step from `a` to `b` within `mask`, if any.
    pub fn step_dir(&self, mask: &[bool], a: CellId, b: CellId) -> Option<Dir> {
        let ca = self.cell(a);
        let cb = self.cell(b);
        let d = Dir::from_delta(cb.row as i32 - ca.row as i32, cb.col as i32 - ca.col as i32)?;
        (self.step(mask, a, d) == Some(b)).then_some(d)
    }

    /// Octile distance in cells: the length of the shortest 8-neighbour path
    /// ignoring obstacles (Manhattan for the 4-neighbourhood), a lower bound
    /// on any legal path.
    pub fn octile_cells(&self, a: CellId, b: CellId) -> f64 {
        let ca = self.cell(a);
        let cb = self.cell(b);
        let dr = f64::from(ca.row.abs_diff(cb.row));
        let dc = f64::from(ca.col.abs_diff(cb.col));
        match self.neighbourhood {
            Neighbourhood::Eight => dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc),
            Neighbourhood::Four => dr + dc,
        }
    }

    /// Connected components of `mask` under the legal moves, each sorted,
    /// largest first (ties by smallest cell).
    pub fn components(&self, mask: &[bool]) -> Vec<Vec<CellId>> {
        let mut seen = vec![false; mask.len()];
        let mut comps = Vec::new();
        let mut queue = VecDeque::new();
        for s in 0..mask.len() {
            if !mask[s] || seen[s] {
                continue;
            }
            let mut comp = Vec::new();
            seen[s] = true;
            queue.push_back(s as CellId);
            while let Some(c) = queue.pop_front() {
                comp.push(c);
                for d in Dir::ALL {
                    if let Some(n) = self.step(mask, c, d)
                        && !seen[n as usize]
                    {
                        seen[n as usize] = true;
                        queue.push_back(n);
                    }
                }
            }
            comp.sort_unstable();
            comps.push(comp);
        }
        comps.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
        comps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: &[&str]) -> Grid {
        let cols = rows[0].len() as u32;
        let free = rows.iter().flat_map(|r| r.chars().map(|c| c != '#')).collect();
        Grid::new(rows.len() as u32, cols, 10.0, free)
    }

    #[test]
    fn no_corner_cutting() {
        let g = grid(&[".#", ".."]);
        let mask = g.free_mask().to_vec();
        // (1,0) → (0,1) is an obstacle anyway; (0,0) → (1,1) squeezes past (0,1).
        assert_eq!(g.step(&mask, 0, Dir::from_index(7)), None);
        assert_eq!(g.step(&mask, 0, Dir::S), Some(2));
        let open = grid(&["..", ".."]);
        let m = open.free_mask().to_vec();
        assert_eq!(open.step(&m, 0, Dir::from_index(7)), Some(3));
    }

    #[test]
    fn four_neighbourhood_has_no_diagonals() {
        let g = grid(&["..", ".."]).with_neighbourhood(Neighbourhood::Four);
        let m = g.free_mask().to_vec();
        assert_eq!(g.step(&m, 0, Dir::from_index(7)), None);
        assert_eq!(g.octile_cells(0, 3), 2.0);
    }

    #[test]
    fn components_split_by_a_wall() {
        let g = grid(&["..#..", "..#..", "..#.."]);
        let comps = g.components(g.free_mask());
        assert_eq!(comps.len(), 2);
        assert_eq!(comps[0].len(), 6);
    }

    #[test]
    fn diagonal_gap_does_not_connect() {
        // Two free cells touching only at a corner between obstacles.
        let g = grid(&[".#", "#."]);
        assert_eq!(g.components(g.free_mask()).len(), 2);
    }

    #[test]
    fn centres_and_lookup_agree() {
        let g = grid(&["...", "..."]);
        for id in 0..6 {
            let (e, n) = g.centre_m(id);
            assert_eq!(g.cell_at_m(e, n), Some(id));
        }
        assert_eq!(g.centre_m(0), (5.0, 15.0));
        assert_eq!(g.cell_at_m(-1.0, 5.0), None);
    }
}
