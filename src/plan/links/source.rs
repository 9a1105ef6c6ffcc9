//! Every link out of one cell at once. A drone launching away from its
//! region flies long links out of its launch cell to many region cells, and
//! each such A* search wanders far when obstacles stand between; a fleet
//! plan asks for them again in every tour it tries. One Dijkstra per first
//! heading over the whole passable area gives the cost of every (first
//! heading, last heading) way to every cell, so those links are read off a
//! table that the fleet computes once per launch cell and shares.

use super::scratch::NO_PARENT;
use super::variant::keep_useful;
use super::{LinkOracle, Variant, Variants};
use crate::area::{CellId, Dir};

/// The cheapest cost from one source cell to every (cell, last heading),
/// for each first heading. Built by [`LinkOracle::source_links`]; only
/// used by an oracle on the same passable cells and energy model.
pub struct SourceLinks {
    source: CellId,
    /// What the table was computed on, to refuse it elsewhere.
    mask: Vec<bool>,
    step_cost: [f64; 8],
    turns: [f64; 5],
    /// `costs[cell * 64 + first * 8 + last]`; infinity where unreachable.
    costs: Vec<f64>,
}

impl std::fmt::Debug for SourceLinks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SourceLinks {{ source: {} }}", self.source)
    }
}

impl SourceLinks {
    pub fn source(&self) -> CellId {
        self.source
    }

    /// The useful variants between the source and `other` — out of the
    /// source, or into it when `inward` — exactly as the per-link search
    /// keeps them: non-dominated, cheapest first, at most [`MAX_VARIANTS`](super::MAX_VARIANTS).
    fn variants(&self, other: CellId, inward: bool, oracle: &LinkOracle) -> Variants {
        let at = other as usize * 64;
        let all: Vec<Variant> = (0..64)
            .filter_map(|k| {
                let cost = self.costs[at + k];
                let out =
                    Variant { first: Dir::from_index(k / 8), last: Dir::from_index(k % 8), cost };
                cost.is_finite().then(|| if inward { out.reversed() } else { out })
            })
            .collect();
        keep_useful(all, &oracle.turns)
    }
}

impl LinkOracle<'_> {
    /// Every link out of `source` on this oracle's passable cells: one
    /// Dijkstra over (cell, heading) states per first heading.
    pub fn source_links(&mut self, source: CellId) -> SourceLinks {
        let n = self.grid.len();
        let mut costs = vec![f64::INFINITY; n * 64];
        for f in Dir::ALL {
            let Some(n0) = self.step(source, f) else { continue };
            self.stats.searches += 1;
            self.scratch.reset();
            let s0 = n0 * 8 + f.index() as u32;
            let g0 = self.step_cost[f.index()];
            self.scratch.relax(s0, g0, NO_PARENT);
            self.scratch.push(g0, g0, s0);
            while let Some((_, s)) = self.scratch.pop() {
                if self.scratch.is_closed(s) {
                    continue;
                }
                let g = self.scratch.close(s);
                self.stats.pops += 1;
                let (cell, d) = (s / 8, (s % 8) as usize);
                costs[cell as usize * 64 + f.index() * 8 + d] = g;
                let moves = self.moves[cell as usize];
                for k in 0..8usize {
                    if moves & (1 << k) == 0 {
                        continue;
                    }
                    let nc = (i64::from(cell) + self.offsets[k]) as CellId;
                    let ng = g
                        + self.step_cost[k]
                        + self.turns.between(Dir::from_index(d), Dir::from_index(k));
                    let ns = nc * 8 + k as u32;
                    if self.scratch.relax(ns, ng, s) {
                        self.scratch.push(ng, ng, ns);
                    }
                }
            }
        }
        SourceLinks {
            source,
            mask: self.mask.to_vec(),
            step_cost: self.step_cost,
            turns: self.turns.0,
            costs,
        }
    }

    /// Reads links out of `table`'s source from it from now on, when it
    /// was computed on this oracle's passable cells and energy model;
    /// otherwise the table is not used. Returns whether it is.
    pub fn use_source_links(&mut self, table: std::sync::Arc<SourceLinks>) -> bool {
        let fits = self.made_like(&table.mask, &table.step_cost, &table.turns);
        if fits {
            self.source = Some(table);
        }
        fits
    }

    /// Whether one of `a`, `b` is the source table's source.
    pub(super) fn in_source_table(&self, a: CellId, b: CellId) -> bool {
        self.source.as_ref().is_some_and(|t| a == t.source || b == t.source)
    }

    /// The variants from `a` to `b` (`a < b`) off the source table, when
    /// one end is its source.
    pub(super) fn read_source_table(&self, a: CellId, b: CellId) -> Option<Variants> {
        let t = self.source.as_ref()?;
        if a == t.source {
            Some(t.variants(b, false, self))
        } else if b == t.source {
            Some(t.variants(a, true, self))
        } else {
            None
        }
    }
}
