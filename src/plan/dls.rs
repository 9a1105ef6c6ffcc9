//! The depth-limited-search baseline after Barrientos et al. (2011), the
//! paper's comparison: from the current cell and heading, look ahead over
//! every path of up to `depth` unvisited neighbouring cells, take the first
//! step of the one with the least energy per newly covered cell (ties: the
//! longer path, then the one ending farther from home on the wavefront, so
//! the sweep closes near home), and when no unvisited neighbour is left,
//! backtrack to the nearest unvisited cell by the cheapest link.

use super::Problem;
use super::links::{LinkOracle, TurnCosts};
use super::tour::Tour;
use crate::area::{CellId, Dir};
use std::collections::VecDeque;
use std::time::Instant;

struct Lookahead<'a> {
    problem: &'a Problem<'a>,
    unvisited: Vec<bool>,
    wave: Vec<u32>,
    turns: TurnCosts,
    step_cost: [f64; 8],
    nodes: u64,
    deadline: Option<Instant>,
    out_of_time: bool,
}

/// (energy per cell, cells, end wavefront, first cell, first heading)
type Choice = (f64, usize, u32, CellId, Dir);

fn better(a: &Choice, b: &Choice) -> bool {
    const TOL: f64 = 1e-12;
    if a.0 < b.0 - TOL {
        return true;
    }
    if a.0 > b.0 + TOL {
        return false;
    }
    (a.1, a.2, std::cmp::Reverse(a.3)) > (b.1, b.2, std::cmp::Reverse(b.3))
}

impl Lookahead<'_> {
    #[allow(clippy::too_many_arguments)]
    fn dfs(
        &mut self,
        cell: CellId,
        heading: Option<Dir>,
        depth_left: usize,
        energy: f64,
        len: usize,
        first: Option<(CellId, Dir)>,
        best: &mut Option<Choice>,
    ) {
        self.nodes += 1;
        if self.nodes.is_multiple_of(4096) && self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.out_of_time = true;
        }
        if let Some((fc, fd)) = first {
            let choice = (energy / len as f64, len, self.wave[cell as usize], fc, fd);
            if best.as_ref().is_none_or(|b| better(&choice, b)) {
                *best = Some(choice);
            }
        }
        if depth_left == 0 || self.out_of_time {
            return;
        }
        for d in Dir::ALL {
            let Some(n) = self.problem.grid.step(&self.problem.passable, cell, d) else {
                continue;
            };
            if !self.unvisited[n as usize] {
                continue;
            }
            let turn = heading.map_or(0.0, |h| self.turns.between(h, d));
            self.unvisited[n as usize] = false;
            let f = first.or(Some((n, d)));
            self.dfs(
                n,
                Some(d),
                depth_left - 1,
                energy + turn + self.step_cost[d.index()],
                len + 1,
                f,
                best,
            );
            self.unvisited[n as usize] = true;
        }
    }
}

/// Wavefront: steps from `from` over the passable cells.
fn wavefront(problem: &Problem, from: CellId) -> Vec<u32> {
    let mut wave = vec![u32::MAX; problem.grid.len()];
    let mut q = VecDeque::from([from]);
    wave[from as usize] = 0;
    while let Some(c) = q.pop_front() {
        for d in Dir::ALL {
            if let Some(n) = problem.grid.step(&problem.passable, c, d)
                && wave[n as usize] == u32::MAX
            {
                wave[n as usize] = wave[c as usize] + 1;
                q.push_back(n);
            }
        }
    }
    wave
}

/// Runs the DLS baseline. After `deadline` it continues greedily (depth 1).
pub fn dls(
    problem: &Problem,
    oracle: &mut LinkOracle,
    depth: usize,
    deadline: Option<Instant>,
) -> Option<Tour> {
    let grid = problem.grid;
    let model = problem.model;
    let mut la = Lookahead {
        problem,
        unvisited: vec![false; grid.len()],
        wave: wavefront(problem, problem.terminal),
        turns: *oracle.turns(),
        step_cost: std::array::from_fn(|d| {
            model.distance_kj(Dir::from_index(d).length_cells() * grid.cell_m())
        }),
        nodes: 0,
        deadline,
        out_of_time: false,
    };
    for &t in &problem.targets {
        la.unvisited[t as usize] = true;
    }
    let mut remaining = problem.targets.len();
    let mut order = vec![problem.start];
    let mut cur = problem.start;
    let mut heading = problem.initial_heading;
    while remaining > 0 {
        let depth_now = if la.out_of_time { 1 } else { depth.max(1) };
        let mut best = None;
        la.dfs(cur, heading, depth_now, 0.0, 0, None, &mut best);
        let (next, next_heading) = match best {
            Some((_, _, _, c, d)) => (c, Some(d)),
            None => {
                // Backtrack: the unvisited cell with the cheapest link from here.
                let mut pick: Option<(f64, CellId)> = None;
                let near = nearest_unvisited(problem, &la.unvisited, cur);
                for c in near {
                    let cost = oracle.best_cost(cur, c);
                    if pick.is_none_or(|(pc, pcell)| cost < pc || (cost == pc && c < pcell)) {
                        pick = Some((cost, c));
                    }
                }
                let (_, c) = pick?;
                let last = oracle.variants(cur, c).first().map(|v| v.last);
                (c, last)
            }
        };
        la.unvisited[next as usize] = false;
        remaining -= 1;
        order.push(next);
        cur = next;
        heading = next_heading;
    }
    Tour::from_order(problem, oracle, order)
}

/// The unvisited cells at the smallest BFS step count from `from`.
fn nearest_unvisited(problem: &Problem, unvisited: &[bool], from: CellId) -> Vec<CellId> {
    let mut dist = vec![u32::MAX; problem.grid.len()];
    let mut q = VecDeque::from([from]);
    dist[from as usize] = 0;
    let mut found = Vec::new();
    let mut found_at = u32::MAX;
    while let Some(c) = q.pop_front() {
        let dc = dist[c as usize];
        if dc > found_at {
            break;
        }
        if unvisited[c as usize] {
            found.push(c);
            found_at = dc;
            continue;
        }
        for d in Dir::ALL {
            if let Some(n) = problem.grid.step(&problem.passable, c, d)
                && dist[n as usize] == u32::MAX
            {
                dist[n as usize] = dc + 1;
                q.push_back(n);
            }
        }
    }
    found
}
