//! Candidate lists: for every tour cell, the few other tour cells worth
//! linking it to — its nearest by flown distance around obstacles, within a
//! small radius. Moves only try links to candidates, which keeps each local
//! search step O(1) in the size of the map.

use super::Problem;
use crate::area::{CellId, Dir};
use smallvec::SmallVec;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// How many candidates a cell keeps.
pub const DEFAULT_COUNT: usize = 6;
/// How far (in cells of flown distance) candidates are searched for.
pub const DEFAULT_RADIUS: f64 = 3.0;

pub type CandidateList = SmallVec<[CellId; DEFAULT_COUNT]>;

pub struct Candidates {
    lists: Vec<CandidateList>,
    index: Vec<u32>,
}

impl Candidates {
    pub fn build(problem: &Problem, count: usize, radius: f64) -> Candidates {
        let grid = problem.grid;
        let nodes = problem.nodes();
        let mut index = vec![u32::MAX; grid.len()];
        for (i, &c) in nodes.iter().enumerate() {
            index[c as usize] = i as u32;
        }
        let mut dist: Vec<f64> = vec![f64::INFINITY; grid.len()];
        let mut touched: Vec<CellId> = Vec::new();
        let mut heap = BinaryHeap::new();
        let mut lists = Vec::with_capacity(nodes.len());
        for &a in &nodes {
            let mut found: Vec<(u64, CellId)> = Vec::new();
            dist[a as usize] = 0.0;
            touched.push(a);
            heap.push(Reverse((0u64, a)));
            while let Some(Reverse((db, c))) = heap.pop() {
                let d = f64::from_bits(db);
                if d > dist[c as usize] {
                    continue;
                }
                if c != a && index[c as usize] != u32::MAX {
                    found.push((db, c));
                }
                for dir in Dir::ALL {
                    if let Some(n) = grid.step(&problem.passable, c, dir) {
                        let nd = d + dir.length_cells();
                        if nd <= radius + 1e-9 && nd < dist[n as usize] {
                            if dist[n as usize].is_infinite() {
                                touched.push(n);
                            }
                            dist[n as usize] = nd;
                            heap.push(Reverse((nd.to_bits(), n)));
                        }
                    }
                }
            }
            for &t in &touched {
                dist[t as usize] = f64::INFINITY;
            }
            touched.clear();
            found.sort_unstable();
            lists.push(found.iter().take(count).map(|&(_, c)| c).collect());
        }
        Candidates { lists, index }
    }

    /// Candidates of a tour cell (empty for cells outside the tour).
    pub fn of(&self, c: CellId) -> &[CellId] {
        match self.index.get(c as usize) {
            Some(&i) if i != u32::MAX => &self.lists[i as usize],
            _ => &[],
        }
    }
}
