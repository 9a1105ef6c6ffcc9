//! A lower bound on any covering tour: the LP relaxation of the passage
//! formulation (Fekete and Krupke's cycle covers with turn costs). Every
//! visit of a cell is a *passage* — in along one move, out along another
//! (the same one back for a U-turn) — costing half of each move's length and
//! the turn between them. A closed walk that covers the targets uses at
//! least one passage per target, and every move it flies counts once at each
//! end, so the passages at both ends of each move balance. Flying over a
//! covered cell is one more passage there, so links across covered cells are
//! inside the model; the walk need not be connected, hence a bound.
//!
//! The LP is solved by Clarabel (a pure-Rust interior-point solver). The
//! bound reported is the objective of a dual solution made feasible, so it
//! stays a valid bound whatever the solver's tolerance: every target's
//! coverage price is lowered to its cheapest passage's reduced cost, and
//! should a reduced cost be negative (by the solver's rounding), the most a
//! tour could gain from it is subtracted — at most (cheapest tour known /
//! cheapest passage) passages, each by that much; the cheapest tour known is
//! the raster sweep's.

use super::links::TurnCosts;
use super::{PlanError, Problem};
use crate::area::{CellId, Dir};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use serde::Serialize;
use std::collections::HashMap;
use std::time::Instant;

/// A lower bound on the energy of every tour of a problem.
#[derive(Clone, Debug, Serialize)]
pub struct LowerBound {
    /// The bound, kJ: no tour covering the targets from the start and back costs less.
    pub kj: f64,
    /// The LP's own objective (the bound is at most this).
    pub lp_kj: f64,
    pub passages: usize,
    pub moves: usize,
    pub solve_ms: f64,
    /// Passages whose reduced cost came out negative (the solver's rounding);
    /// their most possible gain is already taken off `kj`.
    pub negative_reduced_costs: usize,
}

/// One passage: its cell, the two moves out of it (index into `Dir::ALL`;
/// equal for a U-turn) and its energy.
struct Passage {
    cell: CellId,
    a: usize,
    b: usize,
    kj: f64,
}

/// Passages and moves of a problem's passable cells.
struct Model {
    passages: Vec<Passage>,
    /// Undirected move (cell, heading with index < 4) → its row.
    moves: HashMap<(CellId, usize), usize>,
    /// Cells that must be covered, each with its row after the moves.
    covered: HashMap<CellId, usize>,
}

/// The passages a problem allows: every pair of moves out of each passable
/// cell; at the start the turn is free (a tour's first heading and last
/// arrival there are not charged).
fn build(problem: &Problem) -> Model {
    let grid = problem.grid;
    let mask = &problem.passable;
    let turns = TurnCosts::new(&problem.model);
    let cell_m = grid.cell_m();
    let half = |d: Dir| 0.5 * problem.model.distance_kj(d.length_cells() * cell_m);
    let mut passages = Vec::new();
    let mut moves = HashMap::new();
    for c in (0..grid.len() as CellId).filter(|&c| mask[c as usize]) {
        let out: Vec<Dir> =
            Dir::ALL.iter().copied().filter(|&d| grid.step(mask, c, d).is_some()).collect();
        for (i, &a) in out.iter().enumerate() {
            if a.index() < 4 {
                let row = moves.len();
                moves.insert((c, a.index()), row);
            }
            for &b in &out[i..] {
                // In along `a` backwards (heading a.opposite()), out along `b`.
                let turn = if c == problem.start { 0.0 } else { turns.between(a.opposite(), b) };
                passages.push(Passage {
                    cell: c,
                    a: a.index(),
                    b: b.index(),
                    kj: half(a) + half(b) + turn,
                });
            }
        }
    }
    let mut covered = HashMap::new();
    for &c in problem.targets.iter().chain([problem.start, problem.terminal].iter()) {
        let next = moves.len() + covered.len();
        covered.entry(c).or_insert(next);
    }
    Model { passages, moves, covered }
}

impl Model {
    /// Each passage's energy, in column order: the LP's objective.
    fn costs(&self) -> Vec<f64> {
        self.passages.iter().map(|p| p.kj).collect()
    }

    /// The row of the move out of `c` in heading `d`, and its sign (+1 at
    /// the cell that owns the row, −1 at the far end).
    fn move_row(&self, problem: &Problem, c: CellId, d: usize) -> Option<(usize, f64)> {
        if d < 4 {
            return self.moves.get(&(c, d)).map(|&r| (r, 1.0));
        }
        let dir = Dir::from_index(d);
        let w = problem.grid.step(&problem.passable, c, dir)?;
        self.moves.get(&(w, dir.opposite().index())).map(|&r| (r, -1.0))
    }

    /// The constraint matrix by columns: move balance (= 0), coverage
    /// (−Σ passages ≤ −1) and x ≥ 0 (−x ≤ 0), in that row order.
    fn matrix(&self, problem: &Problem) -> Result<CscMatrix<f64>, PlanError> {
        let (nm, nc, np) = (self.moves.len(), self.covered.len(), self.passages.len());
        let mut colptr = Vec::with_capacity(np + 1);
        let mut rowval = Vec::with_capacity(4 * np);
        let mut nzval = Vec::with_capacity(4 * np);
        colptr.push(0);
        for (k, p) in self.passages.iter().enumerate() {
            let missing = || PlanError::Invalid(format!("bound: cell {} lost a move", p.cell));
            let (ra, sa) = self.move_row(problem, p.cell, p.a).ok_or_else(missing)?;
            let (rb, sb) = self.move_row(problem, p.cell, p.b).ok_or_else(missing)?;
            let mut col: Vec<(usize, f64)> =
                if ra == rb { vec![(ra, sa + sb)] } else { vec![(ra, sa), (rb, sb)] };
            if let Some(&r) = self.covered.get(&p.cell) {
                col.push((r, -1.0));
            }
            col.push((nm + nc + k, -1.0));
            col.sort_by_key(|e| e.0);
            for (r, v) in col {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        Ok(CscMatrix::new(nm + nc + np, np, colptr, rowval, nzval))
    }
}

/// The LP bound of a closed tour problem (start and terminal the same cell).
pub fn lower_bound(problem: &Problem) -> Result<LowerBound, PlanError> {
    if problem.start != problem.terminal {
        return Err(PlanError::Invalid(
            "a lower bound is computed for closed tours only (start = terminal)".into(),
        ));
    }
    let started = Instant::now();
    let model = build(problem);
    let (nm, np) = (model.moves.len(), model.passages.len());
    let q = model.costs();
    let s = solve_lp(problem, &model, &q)?;
    let (mut kj, negative, most_negative) = repaired_dual(&model, problem, &q, &s.z);
    if negative > 0 {
        // A tour of energy ≤ upper has at most upper / cheapest passages.
        let upper = super::solve(
            problem,
            &super::SolveOptions { algo: super::Algo::Raster, ..Default::default() },
        )?
        .stats
        .energy_kj;
        let cheapest = q.iter().copied().fold(f64::INFINITY, f64::min);
        kj -= -most_negative * upper / cheapest;
    }
    Ok(LowerBound {
        kj,
        lp_kj: s.obj_val,
        passages: np,
        moves: nm,
        solve_ms: started.elapsed().as_secs_f64() * 1e3,
        negative_reduced_costs: negative,
    })
}

/// The LP's solution: primal passage amounts `x`, move prices `z` and the
/// objective.
struct LpSolution {
    x: Vec<f64>,
    z: Vec<f64>,
    obj_val: f64,
}

/// Solves the passage LP of `model` (costs `q`) with Clarabel.
fn solve_lp(problem: &Problem, model: &Model, q: &[f64]) -> Result<LpSolution, PlanError> {
    let (nm, nc, np) = (model.moves.len(), model.covered.len(), model.passages.len());
    let a = model.matrix(problem)?;
    let mut b = vec![0.0; nm + nc + np];
    b[nm..nm + nc].iter_mut().for_each(|x| *x = -1.0);
    let p = CscMatrix::<f64>::zeros((np, np));
    let cones = [ZeroConeT(nm), NonnegativeConeT(nc + np)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| PlanError::Invalid(format!("bound: solver settings: {e}")))?;
    let mut solver = DefaultSolver::new(&p, q, &a, &b, &cones, settings)
        .map_err(|e| PlanError::Invalid(format!("bound: the LP was refused: {e:?}")))?;
    solver.solve();
    let s = &solver.solution;
    if !matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(PlanError::Invalid(format!("bound: the LP solver ended {:?}", s.status)));
    }
    Ok(LpSolution { x: s.x.clone(), z: s.z[..nm].to_vec(), obj_val: s.obj_val })
}

/// How much the LP relaxation flies one passage: its cell, its two moves
/// (headings out of the cell; equal for a U-turn) and the amount.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PassageFlow {
    pub cell: CellId,
    pub a: Dir,
    pub b: Dir,
    pub x: f64,
}

/// Every passage with the amount the LP relaxation flies it, in the
/// model's order. `None` when the LP cannot be solved.
pub(crate) fn passage_flows(problem: &Problem) -> Option<Vec<PassageFlow>> {
    let model = build(problem);
    let s = solve_lp(problem, &model, &model.costs()).ok()?;
    let flows = model.passages.iter().zip(&s.x);
    let flow = |(p, &x): (&Passage, &f64)| PassageFlow {
        cell: p.cell,
        a: Dir::from_index(p.a),
        b: Dir::from_index(p.b),
        x,
    };
    Some(flows.map(flow).collect())
}

/// The dual objective once feasible: with the move prices `z` fixed, each
/// covered cell's price is its cheapest passage's reduced cost (≥ 0). Also
/// the count of passages whose reduced cost is negative, and the most negative.
fn repaired_dual(model: &Model, problem: &Problem, q: &[f64], z: &[f64]) -> (f64, usize, f64) {
    let mut price: HashMap<CellId, f64> = HashMap::new();
    let (mut negative, mut most_negative) = (0, 0.0f64);
    for (p, &cost) in model.passages.iter().zip(q) {
        let at = |d: usize| model.move_row(problem, p.cell, d).map_or(0.0, |(r, s)| s * z[r]);
        let reduced = cost + at(p.a) + at(p.b);
        if reduced < 0.0 {
            negative += 1;
            most_negative = most_negative.min(reduced);
        }
        if model.covered.contains_key(&p.cell) {
            let e = price.entry(p.cell).or_insert(f64::INFINITY);
            *e = e.min(reduced);
        }
    }
    let kj = model.covered.keys().map(|c| price.get(c).copied().unwrap_or(0.0).max(0.0)).sum();
    (kj, negative, most_negative)
}
