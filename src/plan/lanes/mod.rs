//! A starting tour for turn-dominated problems: the targets covered by the
//! fewest, shortest straight lanes, flown one after another.
//!
//! Every target lies on one maximal row run and one maximal column run of
//! targets. Choosing runs so that every target is on a chosen one, at the
//! least total weight (a lane's two end turns plus its length), is a
//! minimum-weight vertex cover of the bipartite graph rows × columns with an
//! edge per target — by König's theorem a minimum cut, found exactly by
//! max-flow (`pathfinding`'s Edmonds–Karp). [`order`] chains the lanes and
//! improves the chain by moving and reversing whole lanes. A cell on two
//! chosen lanes is visited on the first and flown over on the second.
//!
//! LKH-D continues from this tour. Its cell-level moves cannot move a lane
//! longer than `or_opt_max` cells, and when a 90° turn costs as much as tens
//! of cells of flight the look-ahead start sweeps short columns that no
//! local move turns into long rows: this start already flies them.

mod merge;
mod order;
mod paths;
mod trails;

use super::Problem;
use super::bound::PassageFlow;
use super::links::LinkOracle;
use super::tour::Tour;
use crate::area::{CellId, Dir, Neighbourhood};
use pathfinding::directed::edmonds_karp::edmonds_karp_sparse;

/// One straight lane: its cells in the order of `heading`.
#[derive(Clone, Debug)]
pub(crate) struct Lane {
    pub cells: Vec<CellId>,
    /// E for a row run, S for a column run; for a bent path its first step.
    pub heading: Dir,
    /// The heading of its last step (`heading` for a straight lane).
    pub last: Dir,
}

/// The lane start: every target (and the start cell) covered by chosen
/// lanes, chained and expanded to a visiting order. `None` when the problem
/// has no targets or some link is impossible.
pub fn lanes(problem: &Problem, oracle: &mut LinkOracle) -> Option<Tour> {
    if problem.targets.is_empty() {
        return None;
    }
    fly(problem, oracle, &cover(problem))
}

/// The LP-guided start: the cheapest of three tours built from one solve
/// of the passage LP's relaxation ([`lp_flows`]), each chained and
/// expanded like the lane start, the first on a tie:
/// - its lanes: each wanted cell on a row or a column lane as the LP flies
///   it more, the lanes the maximal runs of cells of one orientation;
/// - its moves ([`paths::lp_moves`]): those it flies at least half-way, at
///   most two per cell, walked;
/// - its trails ([`paths::lp_trails`]): its passages walked, crossings
///   and all.
///
/// The walked pieces are joined where they meet first ([`merge`]). None
/// wins everywhere: on the campus map the moves start is the cheapest, on
/// 38×38 maps with holes at 50 moves per 90° mostly the trails.
pub fn lp_start(problem: &Problem, oracle: &mut LinkOracle) -> Option<Tour> {
    if problem.targets.is_empty() {
        return None;
    }
    let flows = lp_flows(problem)?;
    let flown = moves_flown(problem, &flows);
    let starts = [
        lp_lanes(problem, oracle, &flown),
        paths::lp_moves(problem, oracle, &flown),
        paths::lp_trails(problem, oracle, &flows),
    ];
    // `min_by` keeps the first of equal minima.
    starts.into_iter().flatten().min_by(|a, b| a.total().total_cmp(&b.total()))
}

/// For each cell and heading, how much the LP flies the move out of the
/// cell that way (a U-turn passage counts its move twice).
fn moves_flown(problem: &Problem, flows: &[PassageFlow]) -> Vec<[f64; 8]> {
    let mut flown = vec![[0.0; 8]; problem.grid.len()];
    for p in flows {
        flown[p.cell as usize][p.a.index()] += p.x;
        flown[p.cell as usize][p.b.index()] += p.x;
    }
    flown
}

/// The lane start from the LP's flows: each wanted cell on a row or a
/// column lane as the LP flies it more.
fn lp_lanes(problem: &Problem, oracle: &mut LinkOracle, flown: &[[f64; 8]]) -> Option<Tour> {
    let rows: Vec<bool> = flown
        .iter()
        .map(|f| f[Dir::E.index()] + f[Dir::W.index()] >= f[Dir::N.index()] + f[Dir::S.index()])
        .collect();
    let want = wanted_mask(problem);
    let along = |by_rows: bool| -> Vec<bool> {
        want.iter().zip(&rows).map(|(&w, &r)| w && r == by_rows).collect()
    };
    let mut lanes = runs(problem, &along(true), true);
    lanes.extend(runs(problem, &along(false), false));
    fly(problem, oracle, &lanes)
}

/// How much the passage LP flies each passage ([`bound::passage_flows`](super::bound::passage_flows)).
/// Lanes are rows and columns, so in the 8-neighbourhood the LP of the
/// same area without diagonal moves decides — a third of the passages
/// (campus: 26,268 against 82,305; 0.27 s against 1.27 s), and on the
/// generated 8-neighbourhood maps of 28×28 to 62×62 (seeds 1–3) its lane
/// starts ended lower on 7 of 9 than the full LP's. Where that LP cannot be
/// solved (cells joined only diagonally), the full one decides.
fn lp_flows(problem: &Problem) -> Option<Vec<PassageFlow>> {
    if problem.grid.neighbourhood() == Neighbourhood::Eight {
        let four = problem.grid.clone().with_neighbourhood(Neighbourhood::Four);
        let rows_and_columns = Problem { grid: &four, start_links: None, ..problem.clone() };
        if let Some(flows) = super::bound::passage_flows(&rows_and_columns) {
            return Some(flows);
        }
    }
    super::bound::passage_flows(problem)
}

/// Chains `lanes` and expands the chain to a visiting order.
fn fly(problem: &Problem, oracle: &mut LinkOracle, lanes: &[Lane]) -> Option<Tour> {
    let chain = order::chain(problem, oracle, lanes);
    let mut seen = vec![false; problem.grid.len()];
    seen[problem.start as usize] = true;
    let mut visit = Vec::with_capacity(problem.targets.len() + 1);
    visit.push(problem.start);
    for (lane, backwards) in chain {
        let cells = &lanes[lane].cells;
        let mut push = |c: CellId| {
            if !seen[c as usize] {
                seen[c as usize] = true;
                visit.push(c);
            }
        };
        if backwards {
            cells.iter().rev().for_each(|&c| push(c));
        } else {
            cells.iter().for_each(|&c| push(c));
        }
    }
    // The terminal of an open path is not a target; any lane cell outside
    // the targets (the terminal itself) is dropped again.
    let wanted = wanted_mask(problem);
    visit.retain(|&c| c == problem.start || (wanted[c as usize] && c != problem.terminal));
    Tour::from_order(problem, oracle, visit)
}

/// Targets and the start: the cells lanes must cover.
fn wanted_mask(problem: &Problem) -> Vec<bool> {
    let mut want = vec![false; problem.grid.len()];
    for &c in problem.targets.iter().chain([problem.start].iter()) {
        want[c as usize] = true;
    }
    want
}

/// The maximal runs of wanted cells along rows (`by_rows`) or columns.
fn runs(problem: &Problem, want: &[bool], by_rows: bool) -> Vec<Lane> {
    let grid = problem.grid;
    let (outer, inner) =
        if by_rows { (grid.rows(), grid.cols()) } else { (grid.cols(), grid.rows()) };
    let heading = if by_rows { Dir::E } else { Dir::S };
    let mut out = Vec::new();
    for o in 0..outer {
        let mut run: Vec<CellId> = Vec::new();
        for i in 0..inner {
            let id = if by_rows { o * grid.cols() + i } else { i * grid.cols() + o };
            let joined = run.last().is_none_or(|&prev| {
                grid.step(&problem.passable, prev, heading) == Some(id as CellId)
            });
            if want[id as usize] && joined {
                run.push(id as CellId);
                continue;
            }
            if !run.is_empty() {
                out.push(Lane { cells: std::mem::take(&mut run), heading, last: heading });
            }
            if want[id as usize] {
                run.push(id as CellId);
            }
        }
        if !run.is_empty() {
            out.push(Lane { cells: run, heading, last: heading });
        }
    }
    out
}

/// The cheapest set of row and column runs covering every wanted cell: a
/// minimum cut between row runs (source side) and column runs (sink side).
fn cover(problem: &Problem) -> Vec<Lane> {
    let want = wanted_mask(problem);
    let rows = runs(problem, &want, true);
    let cols = runs(problem, &want, false);
    let turns = super::links::TurnCosts::new(&problem.model);
    let step = problem.model.distance_kj(problem.grid.cell_m());
    // Integer weights (µJ-ish units) for the integer max-flow.
    let weight = |l: &Lane| {
        (((2.0 * turns.between(Dir::E, Dir::N)) + step * l.cells.len() as f64) * 1e6).round() as i64
            + 1
    };
    let mut in_row = vec![usize::MAX; problem.grid.len()];
    for (k, l) in rows.iter().enumerate() {
        l.cells.iter().for_each(|&c| in_row[c as usize] = k);
    }
    let (source, sink) = (0usize, 1usize);
    let row_node = |k: usize| 2 + k;
    let col_node = |k: usize| 2 + rows.len() + k;
    let vertices: Vec<usize> = (0..2 + rows.len() + cols.len()).collect();
    let infinite = i64::MAX / 4;
    let mut caps: Vec<((usize, usize), i64)> = Vec::new();
    caps.extend(rows.iter().enumerate().map(|(k, l)| ((source, row_node(k)), weight(l))));
    caps.extend(cols.iter().enumerate().map(|(k, l)| ((col_node(k), sink), weight(l))));
    for (k, l) in cols.iter().enumerate() {
        for &c in &l.cells {
            caps.push(((row_node(in_row[c as usize]), col_node(k)), infinite));
        }
    }
    let (_, _, cut) = edmonds_karp_sparse(&vertices, &source, &sink, caps);
    let mut chosen = Vec::new();
    for ((from, to), _) in cut {
        if from == source {
            chosen.push(rows[to - 2].clone());
        } else if to == sink {
            chosen.push(cols[from - 2 - rows.len()].clone());
        }
    }
    chosen.sort_by_key(|l| (l.cells[0], l.heading));
    chosen
}

#[cfg(test)]
mod tests;
