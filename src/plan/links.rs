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

use crate::area::{CellId, Dir, Grid};
use crate::energy::EnergyModel;
use rustc_hash::FxHashMap;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Most variants kept per link (the cheapest non-dominated ones).
pub const MAX_VARIANTS: usize = 6;

/// One way to fly a link: its first and last step headings and its cost
/// (length and internal turns, kJ; the end turns belong to the tour).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variant {
    pub first: Dir,
    pub last: Dir,
    pub cost: f64,
}

impl Variant {
    /// The same path flown backwards.
    pub fn reversed(self) -> Variant {
        Variant { first: self.last.opposite(), last: self.first.opposite(), cost: self.cost }
    }
}

/// A link's variants, cheapest first: a small copyable array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variants {
    len: u8,
    items: [Variant; MAX_VARIANTS],
}

const NO_VARIANT: Variant = Variant { first: Dir::E, last: Dir::E, cost: f64::INFINITY };

impl Variants {
    pub const fn new() -> Self {
        Variants { len: 0, items: [NO_VARIANT; MAX_VARIANTS] }
    }
    pub fn one(v: Variant) -> Self {
        let mut s = Self::new();
        s.push(v);
        s
    }
    /// Adds a variant; ignored beyond `MAX_VARIANTS`.
    pub fn push(&mut self, v: Variant) {
        if (self.len as usize) < MAX_VARIANTS {
            self.items[self.len as usize] = v;
            self.len += 1;
        }
    }
    /// The same variants for the link flown the other way.
    pub fn reversed(mut self) -> Self {
        for v in &mut self.items[..self.len as usize] {
            *v = v.reversed();
        }
        self
    }
}

impl Default for Variants {
    fn default() -> Self {
        Self::new()
    }
}

impl<'a> IntoIterator for &'a Variants {
    type Item = &'a Variant;
    type IntoIter = std::slice::Iter<'a, Variant>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl std::ops::Deref for Variants {
    type Target = [Variant];
    fn deref(&self) -> &[Variant] {
        &self.items[..self.len as usize]
    }
}

/// Energy per turn of 0, 45, 90, 135, 180 degrees.
#[derive(Clone, Copy, Debug)]
pub struct TurnCosts([f64; 5]);

impl TurnCosts {
    pub fn new(model: &EnergyModel) -> Self {
        TurnCosts(std::array::from_fn(|k| model.turn_kj(45.0 * k as f64)))
    }
    pub fn between(&self, a: Dir, b: Dir) -> f64 {
        self.0[a.turn_steps(b) as usize]
    }
    pub fn max(&self) -> f64 {
        self.0[4]
    }
}

/// A cheap handle on a link's variants, resolved with [`LinkOracle::get`].
#[derive(Clone, Copy, Debug)]
pub enum LinkRef {
    /// Neighbouring cells: the single step.
    Direct(Variant),
    /// A computed link, flown from its lower cell id to its higher one unless `rev`.
    Stored { at: u32, len: u8, rev: bool },
}

impl LinkRef {
    pub fn len(&self) -> usize {
        match self {
            LinkRef::Direct(_) => 1,
            LinkRef::Stored { len, .. } => *len as usize,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// `w` makes `v` useless: whatever headings surround the link, flying `w`
/// and turning onto/off it costs no more than flying `v` (the turn angle
/// obeys the triangle inequality on the circle).
pub fn dominates(w: &Variant, v: &Variant, turns: &TurnCosts) -> bool {
    // A tie counts as domination (the variant could never be strictly
    // better); the tolerance keeps rounding from deciding ties.
    w.cost + turns.between(v.first, w.first) + turns.between(v.last, w.last) <= v.cost + 1e-9
}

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
    lb_per_cell: f64,
    /// Non-adjacent links: (start, count) of their variants in `arena`, oriented low id → high id.
    cache: FxHashMap<u64, Entry>,
    arena: Vec<Variant>,
    scratch: Scratch,
    pub stats: OracleStats,
}

#[derive(Clone, Copy)]
struct Node {
    stamp: u32,
    parent: u32,
    g: f64,
}

/// Search state reused across searches: a generation stamp marks which
/// entries belong to the current search, so nothing is cleared between runs.
/// A node is closed when its stamp is `current | CLOSED`.
struct Scratch {
    nodes: Vec<Node>,
    current: u32,
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

const NO_PARENT: u32 = u32::MAX;
const CLOSED: u32 = 1 << 31;

impl Scratch {
    fn new(states: usize) -> Self {
        Scratch {
            nodes: vec![Node { stamp: 0, parent: NO_PARENT, g: 0.0 }; states],
            current: 0,
            heap: BinaryHeap::new(),
        }
    }

    fn reset(&mut self) {
        self.current += 1;
        if self.current >= CLOSED {
            self.nodes.iter_mut().for_each(|n| n.stamp = 0);
            self.current = 1;
        }
        self.heap.clear();
    }

    fn is_closed(&self, s: u32) -> bool {
        self.nodes[s as usize].stamp == self.current | CLOSED
    }

    fn close(&mut self, s: u32) -> f64 {
        let n = &mut self.nodes[s as usize];
        n.stamp = self.current | CLOSED;
        n.g
    }

    fn parent(&self, s: u32) -> u32 {
        self.nodes[s as usize].parent
    }

    /// Relaxes a state; returns true when it improved.
    #[inline]
    fn relax(&mut self, s: u32, g: f64, parent: u32) -> bool {
        let cur = self.current;
        let n = &mut self.nodes[s as usize];
        if n.stamp != cur {
            if n.stamp == cur | CLOSED {
                return false;
            }
            *n = Node { stamp: cur, parent, g };
            return true;
        }
        if g < n.g {
            n.g = g;
            n.parent = parent;
            return true;
        }
        false
    }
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

/// Orders non-negative f64 by their bits.
fn fbits(x: f64) -> u64 {
    x.max(0.0).to_bits()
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
            turns: TurnCosts::new(model),
            lb_per_cell: model.distance_kj(cell),
            cache: FxHashMap::default(),
            arena: Vec::new(),
            scratch: Scratch::new(grid.len() * 8),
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

    /// Octile (or Manhattan, for the 4-neighbourhood) distance in cells.
    fn octile(&self, a: CellId, b: CellId) -> f64 {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let dr = f64::from(ra.abs_diff(rb));
        let dc = f64::from(ca.abs_diff(cb));
        dr.max(dc) + self.diag_extra * dr.min(dc)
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

    /// The cheapest path cost from `a` to `b` if at most `budget`: A* from
    /// all first steps at once, stopping at the first arrival.
    fn cheapest_search(&mut self, a: CellId, b: CellId, budget: f64) -> Option<f64> {
        self.stats.searches += 1;
        self.scratch.reset();
        let (tr, tc) = self.rc[b as usize];
        let (lb_cell, diag_extra) = (self.lb_per_cell, self.diag_extra);
        let h = |rc: (u32, u32)| {
            let dr = f64::from(rc.0.abs_diff(tr));
            let dc = f64::from(rc.1.abs_diff(tc));
            lb_cell * (dr.max(dc) + diag_extra * dr.min(dc))
        };
        let moves = self.moves[a as usize];
        for k in 0..8usize {
            if moves & (1 << k) != 0 {
                let nc = (i64::from(a) + self.offsets[k]) as CellId;
                let g = self.step_cost[k];
                let f = g + h(self.rc[nc as usize]);
                let st = nc * 8 + k as u32;
                if f <= budget && self.scratch.relax(st, g, NO_PARENT) {
                    self.scratch.heap.push(Reverse((fbits(f), st)));
                }
            }
        }
        while let Some(Reverse((_, s))) = self.scratch.heap.pop() {
            if self.scratch.is_closed(s) {
                continue;
            }
            let g = self.scratch.close(s);
            self.stats.pops += 1;
            let cell = s / 8;
            if cell == b {
                return Some(g);
            }
            let d = Dir::from_index((s % 8) as usize);
            let moves = self.moves[cell as usize];
            for k in 0..8usize {
                if moves & (1 << k) == 0 {
                    continue;
                }
                let nc = (i64::from(cell) + self.offsets[k]) as CellId;
                let ng = g + self.step_cost[k] + self.turns.between(d, Dir::from_index(k));
                let nf = ng + h(self.rc[nc as usize]);
                if nf > budget {
                    continue;
                }
                let ns = nc * 8 + k as u32;
                if self.scratch.relax(ns, ng, s) {
                    self.scratch.heap.push(Reverse((fbits(nf), ns)));
                }
            }
        }
        None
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

    fn heuristic(&self, c: CellId, target: CellId) -> f64 {
        self.lb_per_cell * self.octile(c, target)
    }

    fn first_dirs_toward(&self, a: CellId, b: CellId) -> [Dir; 8] {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let dy = f64::from(ra) - f64::from(rb);
        let dx = f64::from(cb) - f64::from(ca);
        let octant = ((dy.atan2(dx).to_degrees() / 45.0).round() as i64).rem_euclid(8) as usize;
        let toward = Dir::from_index(octant);
        let mut dirs = Dir::ALL;
        dirs.sort_by_key(|d| (d.turn_steps(toward), d.index()));
        dirs
    }

    /// Runs A* from the state after the first step `f` out of `a`; calls
    /// `on_target(last, g)` for each heading in which `b` is first reached,
    /// and stops once every open state costs more than `bound(found)`.
    fn search<F>(
        &mut self,
        a: CellId,
        b: CellId,
        f: Dir,
        initial_bound: f64,
        mut on_target: F,
    ) -> Option<()>
    where
        F: FnMut(Dir, f64) -> f64,
    {
        let n0 = self.step(a, f)?;
        self.stats.searches += 1;
        self.scratch.reset();
        let s0 = n0 * 8 + f.index() as u32;
        let g0 = self.step_cost[f.index()];
        self.scratch.relax(s0, g0, NO_PARENT);
        let h0 = self.heuristic(n0, b);
        self.scratch.heap.push(Reverse((fbits(g0 + h0), s0)));
        let mut bound = initial_bound;
        let mut found = [false; 8];
        let (tr, tc) = self.rc[b as usize];
        let lb_cell = self.lb_per_cell;
        let diag_extra = self.diag_extra;
        let h = |rc: (u32, u32)| {
            let dr = f64::from(rc.0.abs_diff(tr));
            let dc = f64::from(rc.1.abs_diff(tc));
            lb_cell * (dr.max(dc) + diag_extra * dr.min(dc))
        };
        while let Some(Reverse((fb, s))) = self.scratch.heap.pop() {
            if self.scratch.is_closed(s) {
                continue;
            }
            if f64::from_bits(fb) > bound {
                break;
            }
            let g = self.scratch.close(s);
            self.stats.pops += 1;
            let cell = s / 8;
            let d = Dir::from_index((s % 8) as usize);
            if cell == b && !found[d.index()] {
                found[d.index()] = true;
                bound = bound.min(on_target(d, g));
                if found.iter().all(|&x| x) {
                    break;
                }
            }
            let moves = self.moves[cell as usize];
            for k in 0..8usize {
                if moves & (1 << k) == 0 {
                    continue;
                }
                let nd = Dir::from_index(k);
                let nc = (i64::from(cell) + self.offsets[k]) as CellId;
                let ng = g + self.step_cost[k] + self.turns.between(d, nd);
                let nf = ng + h(self.rc[nc as usize]);
                if nf > bound {
                    continue;
                }
                let ns = nc * 8 + k as u32;
                if self.scratch.relax(ns, ng, s) {
                    self.scratch.heap.push(Reverse((fbits(nf), ns)));
                }
            }
        }
        Some(())
    }

    /// All non-dominated variants from `a` to `b` (`a < b`).
    fn compute(&mut self, a: CellId, b: CellId) -> Variants {
        self.stats.links += 1;
        if let Some(v) = self.open_ground(a, b) {
            return v;
        }
        self.search_variants(a, b)
    }

    /// Walks `k` steps in heading `d` from `c`; the end cell if every step is legal.
    fn walk(&self, mut c: CellId, d: Dir, k: u32) -> Option<CellId> {
        for _ in 0..k {
            c = self.step(c, d)?;
        }
        Some(c)
    }

    /// Links across open ground, without a search. When the straight line
    /// between the cells is clear, it is the only useful variant; when the
    /// cells are not on one line and both two-leg paths (straight then
    /// diagonal, diagonal then straight — or the two L-shapes in the
    /// 4-neighbourhood) are clear, those two are. Any other path is longer or
    /// turns more by at least what it could save at its ends, so it is
    /// dominated. `None` sends the pair to the full search.
    fn open_ground(&self, a: CellId, b: CellId) -> Option<Variants> {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let (dr, dc) = (i64::from(rb) - i64::from(ra), i64::from(cb) - i64::from(ca));
        let (adr, adc) = (dr.unsigned_abs() as u32, dc.unsigned_abs() as u32);
        let sign = |x: i64| x.signum() as i32;
        let eight = self.diag_extra < 1.0;
        let straight = |v: i32, h: i32| Dir::from_delta(v, h).expect("unit step");
        if adr == 0 || adc == 0 || (eight && adr == adc) {
            let d = straight(sign(dr), sign(dc));
            let k = adr.max(adc);
            return (self.walk(a, d, k)? == b).then(|| {
                Variants::one(Variant {
                    first: d,
                    last: d,
                    cost: self.step_cost[d.index()] * f64::from(k),
                })
            });
        }
        let (d1, k1, d2, k2) = if eight {
            // Straight along the major axis, diagonal for the minor one.
            let diag = straight(sign(dr), sign(dc));
            if adr > adc {
                (straight(sign(dr), 0), adr - adc, diag, adc)
            } else {
                (straight(0, sign(dc)), adc - adr, diag, adr)
            }
        } else {
            (straight(sign(dr), 0), adr, straight(0, sign(dc)), adc)
        };
        let cost = self.step_cost[d1.index()] * f64::from(k1)
            + self.step_cost[d2.index()] * f64::from(k2)
            + self.turns.between(d1, d2);
        let first_leg = self.walk(a, d1, k1).and_then(|m| self.walk(m, d2, k2))? == b;
        let second_leg = self.walk(a, d2, k2).and_then(|m| self.walk(m, d1, k1))? == b;
        if !(first_leg && second_leg) {
            return None;
        }
        let mut v = Variants::one(Variant { first: d1, last: d2, cost });
        v.push(Variant { first: d2, last: d1, cost });
        Some(v)
    }

    /// All non-dominated variants from `a` to `b` by A* (`a < b`).
    fn search_variants(&mut self, a: CellId, b: CellId) -> Variants {
        let mut found: Vec<Variant> = Vec::new();
        let turns = self.turns;
        for f in self.first_dirs_toward(a, b) {
            // Anything dearer than this is dominated by a variant already found.
            let start_bound = found
                .iter()
                .map(|w| w.cost + turns.between(f, w.first) + turns.max())
                .fold(f64::INFINITY, f64::min);
            let mut local: Vec<Variant> = Vec::new();
            self.search(a, b, f, start_bound, |last, g| {
                local.push(Variant { first: f, last, cost: g });
                // A variant of this same first heading dominates everything
                // dearer than it by more than the largest end turn.
                start_bound.min(g + turns.max())
            });
            found.extend(local);
        }
        let mut kept: Vec<Variant> = Vec::new();
        found.sort_by(|x, y| {
            x.cost.total_cmp(&y.cost).then(x.first.cmp(&y.first)).then(x.last.cmp(&y.last))
        });
        for v in found {
            if !kept.iter().any(|w| dominates(w, &v, &turns)) {
                kept.push(v);
            }
        }
        let mut out = Variants::new();
        for v in kept.into_iter().take(MAX_VARIANTS) {
            out.push(v);
        }
        out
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
        self.search(a, b, v.first, f64::INFINITY, |last, _g| {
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
mod tests {
    use super::*;
    use crate::area::Neighbourhood;
    use crate::area::parse_ascii;

    fn grid(text: &str) -> Grid {
        parse_ascii("t", text, 10.0, Neighbourhood::Eight).unwrap().grid
    }

    #[test]
    fn adjacent_cells_have_one_direct_variant() {
        let g = grid("...\n...\n");
        let mask = g.free_mask().to_vec();
        let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
        let v = o.variants(0, 1);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].first, Dir::E);
        assert!((v[0].cost - 1.164).abs() < 1e-12);
        let d = o.variants(0, 4);
        assert!((d[0].cost - 1.164 * std::f64::consts::SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn knight_link_has_two_mirror_variants() {
        let g = grid("....\n....\n....\n");
        let mask = g.free_mask().to_vec();
        let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
        // (0,0) → (1,2): E then SE, or SE then E; both cost λ(10+14.14)+45γ.
        let v = o.variants(0, 6);
        assert_eq!(v.len(), 2, "{v:?}");
        let want = 0.1164 * (10.0 + 10.0 * std::f64::consts::SQRT_2) + 45.0 * 0.0173;
        for x in &v {
            assert!((x.cost - want).abs() < 1e-9);
        }
        let back = o.variants(6, 0);
        assert_eq!(back.len(), 2);
        assert_eq!(back[0], v[0].reversed());
    }

    #[test]
    fn detour_around_a_wall_is_charged_its_turns() {
        let g = grid(".#.\n.#.\n...\n");
        let mask = g.free_mask().to_vec();
        let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
        let v = o.variants(0, 2);
        assert!(!v.is_empty());
        // Cheapest: S, S(or SE...), E, E, N, N with corner turns; length ≥ 6 cells
        // minus the diagonals the wall permits at the bottom corners.
        let best = v[0];
        let path = o.path(0, 2, best).unwrap();
        assert_eq!(*path.last().unwrap(), 2);
        assert!(path.iter().all(|&c| g.is_free(c)));
        assert!(best.cost > o.lower_bound(0, 2) * 2.0);
    }

    #[test]
    fn open_ground_shortcut_matches_the_search() {
        // Every pair on maps with scattered obstacles: whenever the shortcut
        // answers, the full search must find exactly the same variants.
        let maps = [
            "......\n.#....\n......\n...#..\n......\n",
            "........\n..#.....\n........\n.....#..\n........\n",
            "#.....\n......\n..##..\n......\n",
        ];
        for (k, text) in maps.iter().enumerate() {
            for nb in [Neighbourhood::Eight, Neighbourhood::Four] {
                let g = parse_ascii("t", text, 10.0, nb).unwrap().grid;
                let mask = g.free_mask().to_vec();
                let o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
                let mut full = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
                let mut shortcuts = 0;
                for a in g.free_cells() {
                    for b in g.free_cells() {
                        if a >= b || o.direct(a, b).is_some() {
                            continue;
                        }
                        if let Some(quick) = o.open_ground(a, b) {
                            shortcuts += 1;
                            let slow = full.search_variants(a, b);
                            let key = |v: &Variant| (v.first, v.last);
                            let mut q: Vec<_> = quick.iter().copied().collect();
                            let mut s: Vec<_> = slow.iter().copied().collect();
                            q.sort_by_key(key);
                            s.sort_by_key(key);
                            assert_eq!(q.len(), s.len(), "map {k} {nb:?} {a}->{b}: {q:?} vs {s:?}");
                            for (x, y) in q.iter().zip(&s) {
                                assert_eq!(key(x), key(y), "map {k} {a}->{b}");
                                assert!((x.cost - y.cost).abs() < 1e-9);
                            }
                        }
                    }
                }
                assert!(shortcuts > 20, "map {k}: only {shortcuts} shortcuts exercised");
            }
        }
    }

    #[test]
    fn unreachable_pairs_have_no_variant() {
        let g = grid(".#.\n.#.\n");
        let mask = g.free_mask().to_vec();
        let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
        assert!(o.variants(0, 2).is_empty());
        assert!(o.best_cost(0, 2).is_infinite());
    }

    #[test]
    fn kept_variants_do_not_dominate_each_other() {
        let g = grid(".....\n..#..\n.....\n.....\n");
        let mask = g.free_mask().to_vec();
        let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
        let turns = *o.turns();
        for a in g.free_cells() {
            for b in g.free_cells() {
                if a == b {
                    continue;
                }
                let v = o.variants(a, b);
                for (i, x) in v.iter().enumerate() {
                    for (j, y) in v.iter().enumerate() {
                        assert!(
                            i == j || !dominates(x, y, &turns),
                            "{a}->{b}: {x:?} dominates {y:?}"
                        );
                    }
                    let p = o.path(a, b, *x).unwrap();
                    assert_eq!(*p.last().unwrap(), b);
                }
            }
        }
    }
}
