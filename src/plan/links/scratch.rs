//! Reusable A* search state over (cell, heading) states.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

#[derive(Clone, Copy)]
pub(super) struct Node {
    pub(super) stamp: u32,
    pub(super) parent: u32,
    pub(super) g: f64,
}

/// Search state reused across searches: a generation stamp marks which
/// entries belong to the current search, so nothing is cleared between runs.
/// A node is closed when its stamp is `current | CLOSED`.
pub(super) struct Scratch {
    pub(super) nodes: Vec<Node>,
    pub(super) current: u32,
    /// Open states by (estimate, ties to the deeper state, state).
    heap: BinaryHeap<Reverse<(u64, u32, u32)>>,
}

pub(super) const NO_PARENT: u32 = u32::MAX;
pub(super) const CLOSED: u32 = 1 << 31;

impl Scratch {
    pub(super) fn new(states: usize) -> Self {
        Scratch {
            nodes: vec![Node { stamp: 0, parent: NO_PARENT, g: 0.0 }; states],
            current: 0,
            heap: BinaryHeap::new(),
        }
    }

    pub(super) fn reset(&mut self) {
        self.current += 1;
        if self.current >= CLOSED {
            self.nodes.iter_mut().for_each(|n| n.stamp = 0);
            self.current = 1;
        }
        self.heap.clear();
    }

    /// Opens state `s` at estimate `f` and cost so far `g`. Among equal
    /// estimates the deeper state (larger `g`) comes first: on a grid many
    /// paths tie, and going deep first reaches the target without settling
    /// the whole tied region.
    #[inline]
    pub(super) fn push(&mut self, f: f64, g: f64, s: u32) {
        // The top half of g's bits orders depth to a millionth: enough to
        // break ties, and the entry stays 16 bytes.
        self.heap.push(Reverse((fbits(f), !((fbits(g) >> 32) as u32), s)));
    }

    /// The open state of least estimate: (the estimate's bits, state).
    #[inline]
    pub(super) fn pop(&mut self) -> Option<(u64, u32)> {
        self.heap.pop().map(|Reverse((f, _, s))| (f, s))
    }

    pub(super) fn is_closed(&self, s: u32) -> bool {
        self.nodes[s as usize].stamp == self.current | CLOSED
    }

    pub(super) fn close(&mut self, s: u32) -> f64 {
        let n = &mut self.nodes[s as usize];
        n.stamp = self.current | CLOSED;
        n.g
    }

    pub(super) fn parent(&self, s: u32) -> u32 {
        self.nodes[s as usize].parent
    }

    /// Relaxes a state; returns true when it improved.
    #[inline]
    pub(super) fn relax(&mut self, s: u32, g: f64, parent: u32) -> bool {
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

/// Orders non-negative f64 by their bits.
pub(super) fn fbits(x: f64) -> u64 {
    x.max(0.0).to_bits()
}
