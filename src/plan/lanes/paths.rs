//! Two starts from the passage LP's flight, walked into pieces: its
//! passages followed into trails ([`trails`](super::trails)), or the moves
//! it flies at least half-way, at most two per cell. The closed pieces are
//! flown from inside the pieces they meet ([`merge`](super::merge)), every
//! wanted cell the LP leaves out is a piece of its own, and the pieces are
//! chained like lanes. The LP is nearly a cycle cover, so the pieces cover
//! the area almost without revisits; what joining them costs, the chain
//! and LKH-D decide.

use super::merge::Piece;
use super::{Lane, fly, merge, trails, wanted_mask};
use crate::area::{CellId, Dir};
use crate::plan::Problem;
use crate::plan::bound::PassageFlow;
use crate::plan::links::LinkOracle;
use crate::plan::tour::Tour;
use smallvec::SmallVec;

/// The LP-trail start from the LP's passages; `None` when some link is
/// impossible.
pub(super) fn lp_trails(
    problem: &Problem,
    oracle: &mut LinkOracle,
    flows: &[PassageFlow],
) -> Option<Tour> {
    fly_pieces(problem, oracle, trails::trails(problem, flows))
}

/// The LP-move start from the LP's move flows (per cell and heading):
/// each move it flies at least half-way kept, heaviest first, at most two
/// per cell, and walked.
pub(super) fn lp_moves(
    problem: &Problem,
    oracle: &mut LinkOracle,
    flow: &[[f64; 8]],
) -> Option<Tour> {
    let want = wanted_mask(problem);
    let adj = kept_moves(problem, &want, flow);
    let mut seen = vec![false; problem.grid.len()];
    let mut pieces = Vec::new();
    // Paths from their ends first, then what is left: cycles.
    for ends_only in [true, false] {
        for c in 0..problem.grid.len() {
            if want[c] && !seen[c] && (!ends_only || adj[c].len() <= 1) {
                let cells = walk(&adj, c as CellId, &mut seen);
                pieces.push(Piece { closed: !ends_only && cells.len() > 2, cells });
            }
        }
    }
    fly_pieces(problem, oracle, pieces)
}

/// The pieces joined where they meet, the wanted cells they miss added
/// alone, chained and flown.
fn fly_pieces(problem: &Problem, oracle: &mut LinkOracle, mut pieces: Vec<Piece>) -> Option<Tour> {
    pieces = merge::join_cycles(problem, pieces);
    let mut left = wanted_mask(problem);
    for &c in pieces.iter().flat_map(|p| &p.cells) {
        left[c as usize] = false;
    }
    let mut lanes: Vec<Lane> = pieces.into_iter().map(|p| as_lane(problem, p.cells)).collect();
    let alone = (0..problem.grid.len()).filter(|&c| left[c]);
    lanes.extend(alone.map(|c| as_lane(problem, vec![c as CellId])));
    fly(problem, oracle, &lanes)
}

/// Each wanted cell's kept moves (the neighbours joined to it).
fn kept_moves(problem: &Problem, want: &[bool], flow: &[[f64; 8]]) -> Vec<SmallVec<[CellId; 2]>> {
    let grid = problem.grid;
    let mut moves: Vec<(f64, CellId, CellId)> = Vec::new();
    for c in (0..grid.len() as CellId).filter(|&c| want[c as usize]) {
        for d in Dir::ALL.iter().copied().filter(|d| d.index() < 4) {
            let Some(w) = grid.step(&problem.passable, c, d) else { continue };
            if !want[w as usize] {
                continue;
            }
            let f = 0.5 * (flow[c as usize][d.index()] + flow[w as usize][d.opposite().index()]);
            if f >= 0.5 {
                moves.push((f, c, w));
            }
        }
    }
    moves.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    let mut adj: Vec<SmallVec<[CellId; 2]>> = vec![SmallVec::new(); grid.len()];
    for (_, a, b) in moves {
        if adj[a as usize].len() < 2 && adj[b as usize].len() < 2 {
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    adj
}

/// The piece through `from`, walked from it until it ends or closes.
fn walk(adj: &[SmallVec<[CellId; 2]>], from: CellId, seen: &mut [bool]) -> Vec<CellId> {
    let mut cells = vec![from];
    seen[from as usize] = true;
    let mut here = from;
    while let Some(next) = adj[here as usize].iter().copied().find(|&n| !seen[n as usize]) {
        seen[next as usize] = true;
        cells.push(next);
        here = next;
    }
    cells
}

/// A piece as a lane: its headings at both ends (east for a lone cell).
fn as_lane(problem: &Problem, cells: Vec<CellId>) -> Lane {
    let step = |a: CellId, b: CellId| problem.grid.step_dir(&problem.passable, a, b);
    let n = cells.len();
    let heading = if n >= 2 { step(cells[0], cells[1]) } else { None }.unwrap_or(Dir::E);
    let last = if n >= 2 { step(cells[n - 2], cells[n - 1]) } else { None }.unwrap_or(heading);
    Lane { cells, heading, last }
}
