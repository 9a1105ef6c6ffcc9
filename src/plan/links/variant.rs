//! A link's variants: each a (first heading, last heading, cost) way to fly
//! it, kept only when no other is at least as cheap after the end turns.

use crate::area::Dir;
use crate::energy::EnergyModel;

const NO_VARIANT: Variant = Variant { first: Dir::E, last: Dir::E, cost: f64::INFINITY };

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
pub struct TurnCosts(pub(super) [f64; 5]);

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

/// A cheap handle on a link's variants, resolved with [`LinkOracle::get`](super::LinkOracle::get).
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

/// The useful ones among a link's candidate variants: cheapest first (ties
/// by headings, so the choice is deterministic), each kept unless one kept
/// before dominates it, at most [`MAX_VARIANTS`].
pub(super) fn keep_useful(mut found: Vec<Variant>, turns: &TurnCosts) -> Variants {
    found.sort_by(|x, y| {
        x.cost.total_cmp(&y.cost).then(x.first.cmp(&y.first)).then(x.last.cmp(&y.last))
    });
    let mut kept: Vec<Variant> = Vec::new();
    for v in found {
        if !kept.iter().any(|w| dominates(w, &v, turns)) {
            kept.push(v);
        }
    }
    let mut out = Variants::new();
    for v in kept.into_iter().take(MAX_VARIANTS) {
        out.push(v);
    }
    out
}
