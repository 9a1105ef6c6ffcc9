//! Joining the LP's closed trails to other pieces where they meet, so that
//! the chain has fewer pieces to join by flights across covered ground. A
//! closed trail is flown from inside another piece (a closed one stays
//! closed, a path a path):
//! - where both pass through one cell, from there (the cell is passed
//!   twice, as the LP already does);
//! - where a move of each are opposite sides of a 2×2 square, across the
//!   square's other two sides instead.
//!
//! Cheapest join first, priced by the turns it changes, until no two
//! pieces meet that way.

use crate::area::{CellId, Dir};
use crate::plan::Problem;
use crate::plan::links::TurnCosts;
use smallvec::SmallVec;

/// A walked piece: its cells in flying order (a cell may come twice), and
/// whether its last cell joins its first.
#[derive(Clone, Debug)]
pub(super) struct Piece {
    pub cells: Vec<CellId>,
    pub closed: bool,
}

/// A place in a piece: (piece, index into its cells).
type Place = (usize, usize);

/// One possible join: closed piece `c` flown from piece `p` between its
/// cells at `p_at` and the next one, entering `c` at `u_at` and leaving it
/// at `v_at` (neighbours in `c`, flown from `u_at` away from `v_at`). For a
/// shared cell (`shared`) `u_at` is that cell's place in `c` (the same cell
/// as `p_at`'s) and `v_at` the place beside it that is flown last, just
/// before the cell is passed again.
#[derive(Clone, Copy, Debug)]
struct Join {
    p: usize,
    p_at: usize,
    c: usize,
    u_at: usize,
    v_at: usize,
    shared: bool,
}

/// The pieces after every join that can be made, cheapest first; a closed
/// piece holding the start is turned to begin there.
pub(super) fn join_cycles(problem: &Problem, mut pieces: Vec<Piece>) -> Vec<Piece> {
    let turns = TurnCosts::new(&problem.model);
    while let Some(join) = cheapest(problem, &turns, &pieces) {
        let merged = merge(&pieces, join);
        pieces[join.c] = Piece { cells: Vec::new(), closed: false };
        pieces[join.p] = merged;
    }
    pieces.retain(|p| !p.cells.is_empty());
    let at_start = |p: &Piece| p.cells.iter().position(|&c| c == problem.start);
    if let Some((piece, k)) =
        pieces.iter_mut().filter(|p| p.closed).find_map(|p| at_start(p).map(|k| (p, k)))
    {
        piece.cells.rotate_left(k);
    }
    pieces
}

/// The cheapest join of any two pieces, if some pair meets.
fn cheapest(problem: &Problem, turns: &TurnCosts, pieces: &[Piece]) -> Option<Join> {
    let grid = problem.grid;
    let mut visits: Vec<SmallVec<[Place; 1]>> = vec![SmallVec::new(); grid.len()];
    for (k, piece) in pieces.iter().enumerate() {
        for (i, &c) in piece.cells.iter().enumerate() {
            visits[c as usize].push((k, i));
        }
    }
    let once = |c: CellId| match visits[c as usize].as_slice() {
        [one] => Some(*one),
        _ => None,
    };
    let step = |c: CellId, d: Dir| grid.step(&problem.passable, c, d);
    let mut best: Option<(f64, Join)> = None;
    let mut consider = |join: Join| {
        let cost = price(problem, turns, pieces, join);
        if best.is_none_or(|(b, _)| cost < b) {
            best = Some((cost, join));
        }
    };
    for c in 0..grid.len() as CellId {
        let here = &visits[c as usize];
        for (n, &(p, p_at)) in here.iter().enumerate() {
            for &(k, at) in &here[n + 1..] {
                for ((p, p_at), (k, at)) in [((p, p_at), (k, at)), ((k, at), (p, p_at))] {
                    if p == k || !pieces[k].closed || (pieces[p].closed && p > k) {
                        continue;
                    }
                    for beside in [next(&pieces[k], at), prev(&pieces[k], at)].into_iter().flatten()
                    {
                        consider(Join { p, p_at, c: k, u_at: at, v_at: beside, shared: true });
                    }
                }
            }
        }
        // The square with `c` top-left; its two pairs of opposite sides.
        let Some(e) = step(c, Dir::E) else { continue };
        let (Some(s), Some(se)) = (step(c, Dir::S), step(e, Dir::S)) else { continue };
        for (side, across) in [((c, e), (s, se)), ((c, s), (e, se))] {
            for (one, other) in [(side, across), (across, side)] {
                let places = [one.0, one.1, other.0, other.1].map(once);
                let [Some(pa), Some(pb), Some(ca), Some(cb)] = places else { continue };
                if let Some(join) = across_square(pieces, pa, pb, ca, cb) {
                    consider(join);
                }
            }
        }
    }
    best.map(|(_, j)| j)
}

/// The join of the piece flying `pa`–`pb` with the closed piece flying
/// `ca`–`cb` beside it (`ca` beside `pa`), if they are moves of two pieces.
fn across_square(pieces: &[Piece], pa: Place, pb: Place, ca: Place, cb: Place) -> Option<Join> {
    if pa.0 != pb.0 || ca.0 != cb.0 || pa.0 == ca.0 {
        return None;
    }
    let (p, c) = (pa.0, ca.0);
    let cyc = &pieces[c];
    if !cyc.closed || (next(cyc, ca.1) != Some(cb.1) && next(cyc, cb.1) != Some(ca.1)) {
        return None;
    }
    let piece = &pieces[p];
    let join = |p_at, u_at, v_at| Some(Join { p, p_at, c, u_at, v_at, shared: false });
    if next(piece, pa.1) == Some(pb.1) {
        join(pa.1, ca.1, cb.1)
    } else if next(piece, pb.1) == Some(pa.1) {
        join(pb.1, cb.1, ca.1)
    } else {
        None
    }
}

fn next(piece: &Piece, i: usize) -> Option<usize> {
    let n = piece.cells.len();
    if i + 1 < n {
        Some(i + 1)
    } else if piece.closed && n > 2 {
        Some(0)
    } else {
        None
    }
}

fn prev(piece: &Piece, i: usize) -> Option<usize> {
    if i > 0 {
        Some(i - 1)
    } else if piece.closed && piece.cells.len() > 2 {
        Some(piece.cells.len() - 1)
    } else {
        None
    }
}

/// The closed piece's place beside `at` other than `other`.
fn beyond(piece: &Piece, at: usize, other: usize) -> usize {
    let n = piece.cells.len();
    let (fwd, back) = ((at + 1) % n, (at + n - 1) % n);
    if fwd == other { back } else { fwd }
}

/// Energy the join adds: the turns it changes, after less before.
fn price(problem: &Problem, turns: &TurnCosts, pieces: &[Piece], j: Join) -> f64 {
    let dir = |a: CellId, b: CellId| problem.grid.step_dir(&problem.passable, a, b);
    let turn = |p: Option<CellId>, c: CellId, s: Option<CellId>| match (p, s) {
        (Some(p), Some(s)) => match (dir(p, c), dir(c, s)) {
            (Some(a), Some(b)) => turns.between(a, b),
            _ => 0.0,
        },
        _ => 0.0,
    };
    let (piece, cyc) = (&pieces[j.p], &pieces[j.c]);
    let q_at = next(piece, j.p_at);
    let (p, q) = (piece.cells[j.p_at], q_at.map(|i| piece.cells[i]));
    let before_p = prev(piece, j.p_at).map(|i| piece.cells[i]);
    let (u, v) = (cyc.cells[j.u_at], cyc.cells[j.v_at]);
    let u_o = cyc.cells[beyond(cyc, j.u_at, j.v_at)];
    if j.shared {
        // p is u: the piece arrives, flies the cycle from u's other
        // neighbour round to v, passes p again and goes on to q.
        let after = turn(before_p, p, Some(u_o)) + turn(Some(v), p, q);
        return after - turn(before_p, p, q) - turn(Some(u_o), u, Some(v));
    }
    let (Some(q), Some(q_at)) = (q, q_at) else { return f64::INFINITY };
    let after_q = next(piece, q_at).map(|i| piece.cells[i]);
    let v_o = cyc.cells[beyond(cyc, j.v_at, j.u_at)];
    let before = turn(before_p, p, Some(q))
        + turn(Some(p), q, after_q)
        + turn(Some(u_o), u, Some(v))
        + turn(Some(u), v, Some(v_o));
    let after = turn(before_p, p, Some(u))
        + turn(Some(p), u, Some(u_o))
        + turn(Some(v_o), v, Some(q))
        + turn(Some(v), q, after_q);
    after - before
}

/// Piece `p` with closed piece `c` flown inside it as the join says.
fn merge(pieces: &[Piece], j: Join) -> Piece {
    let (piece, cyc) = (&pieces[j.p], &pieces[j.c]);
    let n = cyc.cells.len();
    // The cycle from u, away from v, round to v.
    let forward = (j.u_at + 1) % n != j.v_at;
    let mut around: Vec<CellId> = (0..n)
        .map(|k| cyc.cells[if forward { (j.u_at + k) % n } else { (j.u_at + n - k) % n }])
        .collect();
    if j.shared {
        // From the shared cell: the cycle's cells after it, back to it.
        around.rotate_left(1);
    }
    let mut cells = Vec::with_capacity(piece.cells.len() + n);
    let split = j.p_at + 1;
    if piece.closed {
        // Turned to end at the move's first cell, so that it closes there.
        let q_at = split % piece.cells.len();
        cells.extend(piece.cells[q_at..].iter().chain(&piece.cells[..q_at]));
        cells.extend(around);
    } else {
        cells.extend(&piece.cells[..split]);
        cells.extend(around);
        cells.extend(&piece.cells[split..]);
    }
    Piece { cells, closed: piece.closed }
}
