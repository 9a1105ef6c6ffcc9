//! Links shared between oracles of one problem. The two searches of a plan
//! (`plan::two_starts`) run on two threads, each with its own oracle, and
//! ask for many of the same links. Whichever computes a link first leaves
//! its variants here; the other reads them instead of searching again. A
//! link's variants depend only on the passable cells and the energy model,
//! not on which oracle computed them, so results do not change. On the
//! 20×20 seed 1 map with holes at 50 moves per 90° both searches together
//! ran 9 % fewer instructions (callgrind: 15.45 G → 14.03 G, same tour).

use super::{LinkOracle, Variants};
use rustc_hash::FxHashMap;
use std::sync::{Arc, RwLock};

/// Searched links' variants by link key, for oracles on the same passable
/// cells and energy model.
pub struct SharedLinks {
    mask: Vec<bool>,
    step_cost: [f64; 8],
    turns: [f64; 5],
    links: RwLock<FxHashMap<u64, Variants>>,
}

impl std::fmt::Debug for SharedLinks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.links.read().map_or(0, |m| m.len());
        write!(f, "SharedLinks {{ links: {n} }}")
    }
}

impl SharedLinks {
    /// An empty store for oracles like `oracle`.
    pub fn like(oracle: &LinkOracle) -> Arc<SharedLinks> {
        Arc::new(SharedLinks {
            mask: oracle.mask.to_vec(),
            step_cost: oracle.step_cost,
            turns: oracle.turns.0,
            links: RwLock::new(FxHashMap::default()),
        })
    }

    /// Number of links stored.
    pub fn len(&self) -> usize {
        self.links.read().map_or(0, |m| m.len())
    }

    /// Whether no link is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn get(&self, k: u64) -> Option<Variants> {
        self.links.read().ok()?.get(&k).copied()
    }

    fn put(&self, k: u64, v: Variants) {
        if let Ok(mut m) = self.links.write() {
            m.entry(k).or_insert(v);
        }
    }
}

impl LinkOracle<'_> {
    /// Shares searched links through `store` from now on, when it was made
    /// for this oracle's passable cells and energy model; otherwise it is
    /// not used. Returns whether it is.
    pub fn share_links(&mut self, store: Arc<SharedLinks>) -> bool {
        let fits = self.made_like(&store.mask, &store.step_cost, &store.turns);
        if fits {
            self.shared = Some(store);
        }
        fits
    }

    /// The variants of link `k` another oracle has searched already.
    pub(super) fn shared_variants(&self, k: u64) -> Option<Variants> {
        self.shared.as_ref()?.get(k)
    }

    /// Leaves the searched variants of link `k` for the other oracles.
    pub(super) fn share(&self, k: u64, v: Variants) {
        if let Some(s) = &self.shared {
            s.put(k, v);
        }
    }
}
