//! Links: how the drone gets from one tour cell to the next.
//!
//! Neighbouring cells are joined by the single step between them. Any other
//! pair is joined by the path cheapest in *energy*: an A* search over
//! (cell, heading) states, so a path's own turns are charged. Because the
//! turns at a link's two ends depend on the tour around it, a link keeps a
//! few [`Variant`]s — its cheapest path for each useful (first heading, last
//! heading) pair — and the tour picks among them. A variant is dropped when
//! another is at least as cheap even after paying for the extra end turns
//! (see [`dominates`]), so nothing useful is lost. Links are computed lazily
//! and cached; no n² table is ever built.

mod arrival_turning;
mod cone_turning;
mod scratch;
mod search;
mod shared;
mod source;
mod variant;

pub use shared::SharedLinks;
pub use source::SourceLinks;

pub use variant::{LinkRef, MAX_VARIANTS, TurnCosts, Variant, Variants, dominates};

use crate::area::{CellId, Dir, Grid};
use crate::energy::EnergyModel;
use arrival_turning::ArrivalTurning;
use cone_turning::ConeTurning;
use rustc_hash::FxHashMap;
use scratch::{NO_PARENT, Scratch};

/// Work counters, for benchmarks.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct OracleStats {
    /// Non-adjacent links computed (each cached afterwards).
    pub links: u64,
    /// A* runs (one per first heading of each link, plus path expansions).
    pub searches: u64,
    /// States settled by those runs.
    pub pops: u64,
}

/// Computes and caches links for one drone's passable cells.
pub struct LinkOracle<'a> {
    grid: &'a Grid,
    mask: &'a [bool],
    /// Legal headings out of each cell within the mask, one bit per heading.
    moves: Vec<u8>,
    /// Cell-id offset of a step in each heading.
    offsets: [i64; 8],
    /// (row, col) of each cell.
    rc: Vec<(u32, u32)>,
    /// Heading of a one-step id difference (`diff + diff_base`), 255 for none;
    /// empty for grids too narrow for differences to be unambiguous.
    dir_of_diff: Vec<u8>,
    diff_base: i64,
    diag_extra: f64,
    step_cost: [f64; 8],
    turns: TurnCosts,
    /// The least turning into each last heading (4-neighbourhood only).
    arrival: Option<std::sync::Arc<ArrivalTurning>>,
    /// The least turning between a link's end headings (8-neighbourhood only).
    cone: Option<std::sync::Arc<ConeTurning>>,
    lb_per_cell: f64,
    /// Non-adjacent links: (start, count) of their variants in `arena`, oriented low id → high id.
    cache: FxHashMap<u64, Entry>,
    arena: Vec<Variant>,
    scratch: Scratch,
    /// Links out of one cell, computed beforehand (see [`SourceLinks`]).
    source: Option<std::sync::Arc<SourceLinks>>,
    /// Links searched by other oracles of the same problem (see [`SharedLinks`]).
    shared: Option<std::sync::Arc<SharedLinks>>,
    pub stats: OracleStats,
}

/// What is known about a non-adjacent link.
#[derive(Clone, Copy, Debug)]
enum Entry {
    /// Its variants: (start, count) in the arena.
    Known(u32, u8),
    /// Only that no path costs less than this (from a bounded search).
    AtLeast(f64),
    /// The cheapest path's cost, variants not yet computed.
    Cheapest(f64),
}

fn key(a: CellId, b: CellId) -> u64 {
    (u64::from(a) << 32) | u64::from(b)
}

impl<'a> LinkOracle<'a> {
    pub fn new(grid: &'a Grid, mask: &'a [bool], model: &EnergyModel) -> Self {
        let cell = grid.cell_m();
        let cols = i64::from(grid.cols());
        let offsets = std::array::from_fn(|d| {
            let (dr, dc) = Dir::from_index(d).delta();
            i64::from(dr) * cols + i64::from(dc)
        });
        let moves = (0..grid.len() as CellId)
            .map(|c| {
                if !mask[c as usize] {
                    return 0;
                }
                Dir::ALL
                    .iter()
                    .filter(|&&d| grid.step(mask, c, d).is_some())
                    .fold(0u8, |m, d| m | (1 << d.index()))
            })
            .collect();
        let rc = (0..grid.len() as CellId)
            .map(|c| {
                let x = grid.cell(c);
                (x.row, x.col)
            })
            .collect();
        let diag_extra = match grid.neighbourhood() {
            crate::area::Neighbourhood::Eight => std::f64::consts::SQRT_2 - 1.0,
            crate::area::Neighbourhood::Four => 1.0,
        };
        let diff_base = cols + 1;
        let mut dir_of_diff = Vec::new();
        if cols >= 3 {
            dir_of_diff = vec![255u8; (2 * diff_base + 1) as usize];
            for (d, &o) in offsets.iter().enumerate() {
                dir_of_diff[(o + diff_base) as usize] = d as u8;
            }
        }
        let turns = TurnCosts::new(model);
        LinkOracle {
            grid,
            mask,
            moves,
            offsets,
            rc,
            dir_of_diff,
            diff_base,
            diag_extra,
            step_cost: std::array::from_fn(|d| {
                model.distance_kj(Dir::from_index(d).length_cells() * cell)
            }),
            turns,
            arrival: (grid.neighbourhood() == crate::area::Neighbourhood::Four)
                .then(|| std::sync::Arc::new(ArrivalTurning::new(&turns))),
            cone: (grid.neighbourhood() == crate::area::Neighbourhood::Eight)
                .then(|| std::sync::Arc::new(ConeTurning::new(&turns))),
            lb_per_cell: model.distance_kj(cell),
            cache: FxHashMap::default(),
            arena: Vec::new(),
            scratch: Scratch::new(grid.len() * 8),
            source: None,
            shared: None,
            stats: OracleStats::default(),
        }
    }

    pub fn grid(&self) -> &Grid {
        self.grid
    }
    pub fn mask(&self) -> &[bool] {
        self.mask
    }
    pub fn turns(&self) -> &TurnCosts {
        &self.turns
    }
    /// Number of non-adjacent links computed so far.
    pub fn cached_links(&self) -> usize {
        self.cache.len()
    }

    /// A cost no link from `a` to `b` can beat (straight-line grid distance).
    pub fn lower_bound(&self, a: CellId, b: CellId) -> f64 {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let (dr, dc) = (ra.abs_diff(rb), ca.abs_diff(cb));
        // A path between cells not on one line of the grid's headings turns at least once.
        let aligned = dr == 0 || dc == 0 || (dr == dc && self.diag_extra < 1.0);
        let turn = if aligned {
            0.0
        } else if self.diag_extra < 1.0 {
            self.turns.0[1]
        } else {
            self.turns.0[2]
        };
        self.lb_per_cell * self.octile(a, b) + turn
    }

    /// A cost no way from `a` to `b` can beat with the turns at its ends
    /// counted: into the link from heading `tin` (arriving at `a`) and out
    /// of it into `tout` (leaving `b`), either free. In the 4-neighbourhood
    /// the turning is the arrival table's (every heading the path must
    /// visit, from `tin` round to `tout`; a diagonal end counts as free), in
    /// the 8-neighbourhood the cone table's (the cheapest turn sequence
    /// whose headings can add up to the offset). Never above
    /// `best_between` with the same headings, so moves pruned by it could
    /// not have gained.
    pub fn lower_bound_between(
        &self,
        a: CellId,
        b: CellId,
        tin: Option<Dir>,
        tout: Option<Dir>,
    ) -> f64 {
        if let Some(cone) = &self.cone {
            return self.cone_bound_between(cone, a, b, tin, tout);
        }
        let axis = |d: Option<Dir>| d.filter(|d| !d.is_diagonal());
        let (Some(at), tin, tout) = (&self.arrival, axis(tin), axis(tout)) else {
            return self.lower_bound(a, b);
        };
        let (dr, dc) = self.offset(a, b);
        // Each of these is at least the one turn `lower_bound` charges a
        // pair off a line: such an offset needs steps in two headings.
        let turning = match (tin, tout) {
            (None, None) => return self.lower_bound(a, b),
            (Some(d), None) => at.unavoidable(d.index(), dr, dc),
            // The same path flown back from `b`, entered against `tout`.
            (None, Some(o)) => at.unavoidable(o.opposite().index(), -dr, -dc),
            (Some(d), Some(o)) => at.through(d, o, dr, dc),
        };
        self.lb_per_cell * (dr.unsigned_abs() + dc.unsigned_abs()) as f64 + turning
    }

    /// [`Self::lower_bound_between`] in the 8-neighbourhood: the turning
    /// from [`ConeTurning`], the length the octile distance.
    fn cone_bound_between(
        &self,
        cone: &ConeTurning,
        a: CellId,
        b: CellId,
        tin: Option<Dir>,
        tout: Option<Dir>,
    ) -> f64 {
        let plain = self.lower_bound(a, b);
        let (dr, dc) = self.offset(a, b);
        let turning = match (tin, tout) {
            (None, None) => return plain,
            (Some(d), None) => cone.reach(d, dr, dc),
            (None, Some(o)) => cone.reach(o.opposite(), -dr, -dc),
            (Some(d), Some(o)) => cone.through(d, o, dr, dc),
        };
        (self.lb_per_cell * self.octile(a, b) + turning).max(plain)
    }

    /// Rows and columns from `a` to `b`.
    fn offset(&self, a: CellId, b: CellId) -> (i64, i64) {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        (i64::from(rb) - i64::from(ra), i64::from(cb) - i64::from(ca))
    }

    /// Octile (or Manhattan, for the 4-neighbourhood) distance in cells.
    fn octile(&self, a: CellId, b: CellId) -> f64 {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let dr = f64::from(ra.abs_diff(rb));
        let dc = f64::from(ca.abs_diff(cb));
        dr.max(dc) + self.diag_extra * dr.min(dc)
    }

    /// Whether something computed on `mask` with these step and turn costs
    /// (a [`SourceLinks`] or [`SharedLinks`]) holds for this oracle.
    fn made_like(&self, mask: &[bool], step_cost: &[f64; 8], turns: &[f64; 5]) -> bool {
        mask == self.mask && *step_cost == self.step_cost && *turns == self.turns.0
    }

    /// The cell one legal step from `c` in heading `d`.
    fn step(&self, c: CellId, d: Dir) -> Option<CellId> {
        (self.moves[c as usize] & (1 << d.index()) != 0)
            .then(|| (i64::from(c) + self.offsets[d.index()]) as CellId)
    }

    /// The single-step variant when `a` and `b` are legal neighbours.
    #[inline]
    pub fn direct(&self, a: CellId, b: CellId) -> Option<Variant> {
        let diff = i64::from(b) - i64::from(a);
        let m = self.moves[a as usize];
        let d = if self.dir_of_diff.is_empty() {
            (0..8).find(|&d| m & (1 << d) != 0 && self.offsets[d] == diff)?
        } else {
            let i = diff + self.diff_base;
            if i < 0 || i as usize >= self.dir_of_diff.len() {
                return None;
            }
            let d = self.dir_of_diff[i as usize] as usize;
            if d >= 8 || m & (1 << d) == 0 {
                return None;
            }
            d
        };
        Some(Variant {
            first: Dir::from_index(d),
            last: Dir::from_index(d),
            cost: self.step_cost[d],
        })
    }

    /// The useful ways to fly from `a` to `b`, cheapest first; empty when `b`
    /// cannot be reached.
    pub fn variants(&mut self, a: CellId, b: CellId) -> Variants {
        let r = self.link(a, b);
        let mut out = Variants::new();
        for k in 0..r.len() {
            out.push(self.get(&r, k));
        }
        out
    }

    /// A handle on the variants from `a` to `b` (computed and cached on first use).
    #[inline]
    pub fn link(&mut self, a: CellId, b: CellId) -> LinkRef {
        if let Some(v) = self.direct(a, b) {
            return LinkRef::Direct(v);
        }
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let k = key(lo, hi);
        let (at, len) = match self.cache.get(&k) {
            Some(&Entry::Known(at, len)) => (at, len),
            _ => self.store(k, lo, hi),
        };
        LinkRef::Stored { at, len, rev: a > b }
    }

    fn store(&mut self, k: u64, lo: CellId, hi: CellId) -> (u32, u8) {
        let vs = self.compute(lo, hi);
        let e = (self.arena.len() as u32, vs.len() as u8);
        self.arena.extend_from_slice(&vs);
        self.cache.insert(k, Entry::Known(e.0, e.1));
        e
    }

    /// The cost of the cheapest path from `a` to `b` (its own turns
    /// included) if it is at most `budget`, else `None`. Found by one cheap
    /// bounded search and remembered, so links that cannot pay for a move
    /// are never computed in full.
    pub fn cheapest_within(&mut self, a: CellId, b: CellId, budget: f64) -> Option<f64> {
        if let Some(v) = self.direct(a, b) {
            return (v.cost <= budget).then_some(v.cost);
        }
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let k = key(lo, hi);
        let c = match self.cache.get(&k) {
            Some(&Entry::Known(at, len)) => {
                if len == 0 {
                    return None;
                }
                self.arena[at as usize].cost
            }
            Some(&Entry::Cheapest(c)) => c,
            Some(&Entry::AtLeast(x)) if x >= budget => return None,
            _ if self.in_source_table(lo, hi) => {
                let (at, len) = self.store(k, lo, hi);
                if len == 0 {
                    return None;
                }
                self.arena[at as usize].cost
            }
            _ => match self.cheapest_search(lo, hi, budget) {
                Some(c) => {
                    self.cache.insert(k, Entry::Cheapest(c));
                    c
                }
                None => {
                    self.cache.insert(k, Entry::AtLeast(budget));
                    return None;
                }
            },
        };
        (c <= budget).then_some(c)
    }

    /// The variant of `r` cheapest to fly between an arrival heading `tin`
    /// and a departure heading `tout` (either may be free), and that total.
    #[inline]
    pub fn best_between(&self, r: &LinkRef, tin: Option<Dir>, tout: Option<Dir>) -> (Variant, f64) {
        let mut best = (self.get(r, 0), f64::INFINITY);
        for k in 0..r.len() {
            let v = self.get(r, k);
            let c = tin.map_or(0.0, |d| self.turns.between(d, v.first))
                + v.cost
                + tout.map_or(0.0, |d| self.turns.between(v.last, d));
            if c < best.1 {
                best = (v, c);
            }
        }
        best
    }

    /// Variant `k` of a link handle.
    #[inline]
    pub fn get(&self, r: &LinkRef, k: usize) -> Variant {
        match *r {
            LinkRef::Direct(v) => v,
            LinkRef::Stored { at, rev, .. } => {
                let v = self.arena[at as usize + k];
                if rev { v.reversed() } else { v }
            }
        }
    }

    /// The cheapest variant's cost, or infinity.
    pub fn best_cost(&mut self, a: CellId, b: CellId) -> f64 {
        self.variants(a, b).first().map_or(f64::INFINITY, |v| v.cost)
    }

    /// All non-dominated variants from `a` to `b` (`a < b`).
    fn compute(&mut self, a: CellId, b: CellId) -> Variants {
        self.stats.links += 1;
        if let Some(v) = self.open_ground(a, b) {
            return v;
        }
        if let Some(v) = self.read_source_table(a, b) {
            return v;
        }
        let k = key(a, b);
        if let Some(v) = self.shared_variants(k) {
            return v;
        }
        let v = self.search_variants(a, b);
        self.share(k, v);
        v
    }

    /// The cells flown by variant `v` from `a` to `b`, excluding `a`,
    /// ending with `b`. `None` if the variant does not exist.
    pub fn path(&mut self, a: CellId, b: CellId, v: Variant) -> Option<Vec<CellId>> {
        if let Some(d) = self.direct(a, b)
            && d.first == v.first
            && d.last == v.last
        {
            return Some(vec![b]);
        }
        let mut end: Option<u32> = None;
        let target_state = b * 8 + v.last.index() as u32;
        // Re-run the search for this first heading, stopping at the wanted last heading.
        self.search(a, b, v.first, f64::INFINITY, None, |last, _g| {
            if last == v.last {
                end = Some(target_state);
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            }
        })?;
        let mut s = end?;
        let mut cells = Vec::new();
        loop {
            cells.push(s / 8);
            let p = self.scratch.parent(s);
            if p == NO_PARENT {
                break;
            }
            s = p;
        }
        cells.reverse();
        Some(cells)
    }
}

#[cfg(test)]
mod tests;
