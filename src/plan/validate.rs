//! The flight-safety gate every solver's output passes before anyone sees it:
//! the flown path starts and ends where it should, every step is a legal move
//! between free cells of the drone's region (so it never crosses an obstacle
//! or cuts a corner past one), every target is covered, and the energy the
//! solver claims equals the energy recomputed from the coordinates alone.

use super::{PlanError, Problem};
use crate::area::CellId;
use crate::energy::{PathStats, evaluate_polyline};

/// Checks a flown path against its problem and returns its independently
/// recomputed statistics.
pub fn validate(
    problem: &Problem,
    path: &[CellId],
    claimed_kj: f64,
) -> Result<PathStats, PlanError> {
    let grid = problem.grid;
    let bad = |m: String| Err(PlanError::Invalid(m));
    let (Some(&first), Some(&last)) = (path.first(), path.last()) else {
        return bad("the path is empty".into());
    };
    if first != problem.start {
        return bad(format!(
            "the path starts at {} instead of the start {}",
            grid.cell(first),
            grid.cell(problem.start)
        ));
    }
    if last != problem.terminal {
        return bad(format!(
            "the path ends at {} instead of {}",
            grid.cell(last),
            grid.cell(problem.terminal)
        ));
    }
    for &c in path {
        if (c as usize) >= grid.len() || !grid.is_free(c) {
            return bad(format!(
                "the path enters obstacle cell {}",
                grid.cell(c.min(grid.len() as u32 - 1))
            ));
        }
        if !problem.passable[c as usize] {
            return bad(format!("the path leaves the drone's region at {}", grid.cell(c)));
        }
    }
    for w in path.windows(2) {
        if grid.step_dir(&problem.passable, w[0], w[1]).is_none() {
            return bad(format!(
                "the leg {} → {} is not a legal move (not neighbours, or a diagonal cutting past an obstacle)",
                grid.cell(w[0]),
                grid.cell(w[1])
            ));
        }
    }
    let mut seen = vec![false; grid.len()];
    for &c in path {
        seen[c as usize] = true;
    }
    if let Some(&missed) = problem.targets.iter().find(|&&t| !seen[t as usize]) {
        return bad(format!("cell {} is never visited", grid.cell(missed)));
    }
    let pts: Vec<(f64, f64)> = path.iter().map(|&c| grid.centre_m(c)).collect();
    let stats =
        evaluate_polyline(&pts, problem.initial_heading.map(|h| h.unit_en()), &problem.model);
    if (stats.energy_kj - claimed_kj).abs() > 1e-9 * claimed_kj.abs().max(1.0) {
        return bad(format!(
            "the planner claimed {claimed_kj} kJ but the path costs {} kJ",
            stats.energy_kj
        ));
    }
    Ok(stats)
}
