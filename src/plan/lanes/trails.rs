//! The passage LP's flight as trails: every passage the LP flies at least
//! half-way (twice if it flies it about twice) is kept, each move's ends
//! are paired with the kept passages at the far cell that use the same
//! move, and the pairs are followed. Where two passages share a cell (the
//! LP crosses or touches itself there) each keeps its own pair of moves,
//! so the LP's closed walks come out whole, flyovers included. A passage
//! side without a partner (the LP flies that move less than half-way) ends
//! a path.

use super::merge::Piece;
use crate::area::{CellId, Dir};
use crate::plan::Problem;
use crate::plan::bound::PassageFlow;
use rustc_hash::FxHashMap;

/// Copies of one passage kept at most (a passage flown about twice is
/// kept twice).
const MOST_COPIES: f64 = 2.0;

/// A kept passage: its cell and the headings out of its two sides.
struct Kept {
    cell: CellId,
    sides: [Dir; 2],
}

/// The kept passages walked into paths (from their open ends) and closed
/// trails, in a fixed order.
pub(super) fn trails(problem: &Problem, flows: &[PassageFlow]) -> Vec<Piece> {
    let kept: Vec<Kept> = flows
        .iter()
        .filter(|p| p.x >= 0.5)
        .flat_map(|p| {
            let copies = p.x.round().clamp(1.0, MOST_COPIES) as usize;
            (0..copies).map(move |_| Kept { cell: p.cell, sides: [p.a, p.b] })
        })
        .collect();
    let partner = partners(problem, &kept);
    let mut walked = vec![false; kept.len()];
    let mut pieces = Vec::new();
    for k in 0..kept.len() {
        let open = (0..2).find(|&s| partner[2 * k + s].is_none());
        if let (Some(open), false) = (open, walked[k]) {
            pieces.push(walk(&kept, &partner, &mut walked, k, 1 - open));
        }
    }
    for k in 0..kept.len() {
        if !walked[k] {
            pieces.push(walk(&kept, &partner, &mut walked, k, 1));
        }
    }
    pieces
}

/// For each side (2 × passage + side) the side of the kept passage at the
/// far end of its move that it is paired with.
fn partners(problem: &Problem, kept: &[Kept]) -> Vec<Option<usize>> {
    let mut ends: FxHashMap<(CellId, usize), Vec<usize>> = FxHashMap::default();
    for (k, p) in kept.iter().enumerate() {
        for (s, d) in p.sides.iter().enumerate() {
            ends.entry((p.cell, d.index())).or_default().push(2 * k + s);
        }
    }
    let mut partner = vec![None; 2 * kept.len()];
    let mut keys: Vec<(CellId, usize)> = ends.keys().copied().collect();
    keys.sort_unstable();
    for (c, d) in keys.into_iter().filter(|&(_, d)| d < 4) {
        let dir = Dir::from_index(d);
        let Some(w) = problem.grid.step(&problem.passable, c, dir) else { continue };
        let (Some(here), Some(there)) = (ends.get(&(c, d)), ends.get(&(w, dir.opposite().index())))
        else {
            continue;
        };
        for (&a, &b) in here.iter().zip(there) {
            partner[a] = Some(b);
            partner[b] = Some(a);
        }
    }
    partner
}

/// The cells from kept passage `from`, leaving by its side `side`, until
/// the walk ends or comes back (then the piece is closed).
fn walk(
    kept: &[Kept],
    partner: &[Option<usize>],
    walked: &mut [bool],
    from: usize,
    side: usize,
) -> Piece {
    let mut cells = vec![kept[from].cell];
    walked[from] = true;
    let (mut here, mut out) = (from, side);
    let mut closed = false;
    while let Some(end) = partner[2 * here + out] {
        let (next, entered) = (end / 2, end % 2);
        if next == from && entered == 1 - side {
            closed = true;
            break;
        }
        if walked[next] {
            break;
        }
        walked[next] = true;
        cells.push(kept[next].cell);
        (here, out) = (next, 1 - entered);
    }
    Piece { closed: closed && cells.len() > 2, cells }
}
