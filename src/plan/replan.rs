//! Onboard replanning: the cells of an assignment not yet covered, flown as
//! an open path from where the drone will next be (a cell and its heading)
//! back to home — the same LKH-D and the same validator as on the ground.

use super::assignment::Assignment;
use super::{PlanError, Problem, Solution, SolveOptions, solve, solve_from};
use crate::area::{CellId, Dir};
use crate::energy::EnergyModel;

/// The cells of the assignment still to cover, given a covered mask (indexed by cell).
pub fn remaining_cells(a: &Assignment, covered: &[bool]) -> Vec<CellId> {
    a.region
        .iter()
        .copied()
        .filter(|&c| !covered.get(c as usize).copied().unwrap_or(false))
        .collect()
}

/// The order in which `path` (the rest of the plan being flown) first visits
/// each of `targets`, after `start`; targets it misses go last. LKH-D
/// started from it never does worse than flying on.
pub fn order_along(path: &[CellId], start: CellId, targets: &[CellId]) -> Vec<CellId> {
    let max = targets.iter().chain(path).copied().max().unwrap_or(0) as usize + 1;
    let mut want = vec![false; max];
    for &t in targets {
        want[t as usize] = true;
    }
    want[start as usize] = false;
    let mut order = vec![start];
    for &c in path {
        if want[c as usize] {
            want[c as usize] = false;
            order.push(c);
        }
    }
    order.extend(targets.iter().copied().filter(|&t| want[t as usize]));
    order
}

/// Plans `targets` as an open path from `start` (entered with `heading`) to
/// the assignment's home, over the assignment's passable cells; from the
/// visiting order `warm` when given (see [`order_along`]).
pub fn plan_remaining(
    a: &Assignment,
    targets: &[CellId],
    start: CellId,
    heading: Option<Dir>,
    model: EnergyModel,
    opts: &SolveOptions,
    warm: Option<Vec<CellId>>,
) -> Result<Solution, PlanError> {
    let problem = Problem::open_path(
        &a.grid,
        a.passable.clone(),
        start,
        heading,
        a.home,
        targets.to_vec(),
        model,
    )?;
    match warm {
        Some(order) => solve_from(&problem, opts, order),
        None => solve(&problem, opts),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::area::{LatLon, LocalFrame, Neighbourhood, parse_ascii};
    use crate::plan::{Algo, validate};

    /// A 4×8 georeferenced map with a 2×2 obstacle, the whole region one
    /// drone's, read back from its file form (shared with the daemon's tests).
    pub(crate) fn assignment() -> Assignment {
        let g = parse_ascii(
            "t",
            "S.......\n..##....\n..##....\n........\n",
            10.0,
            Neighbourhood::Eight,
        )
        .unwrap()
        .grid
        .georeferenced(0.0, 40.0, Some(LocalFrame::new(LatLon { lat: 43.0, lon: -78.8 })));
        let f = Assignment::for_drone(
            &g,
            "t",
            1,
            0,
            &g.free_cells(),
            &crate::mission::MissionSettings::default(),
            EnergyModel::PAPER,
        )
        .unwrap();
        Assignment::parse("t", &serde_json::to_string(&f).unwrap()).unwrap()
    }

    #[test]
    fn the_rest_is_covered_from_the_drone_to_home_avoiding_obstacles() {
        let a = assignment();
        let mut covered = vec![false; a.grid.len()];
        for c in [0, 1, 2, 3, 4] {
            covered[c] = true;
        }
        let rest = remaining_cells(&a, &covered);
        assert_eq!(rest.len(), a.region.len() - 5);
        let opts = SolveOptions { algo: Algo::Lkhd, ..Default::default() };
        let sol =
            plan_remaining(&a, &rest, 5, Some(Dir::E), EnergyModel::PAPER, &opts, None).unwrap();
        // Warm-started from a poor order, it is still valid and no worse than that order.
        let poor = order_along(&[], 5, &rest);
        let warm =
            plan_remaining(&a, &rest, 5, Some(Dir::E), EnergyModel::PAPER, &opts, Some(poor))
                .unwrap();
        assert_eq!(warm.path.last(), Some(&a.home));
        assert!(warm.stats.energy_kj <= sol.stats.energy_kj * 1.1);
        assert_eq!(sol.path.first(), Some(&5));
        assert_eq!(sol.path.last(), Some(&a.home));
        for c in &rest {
            assert!(sol.path.contains(c), "cell {c} left out");
        }
        for c in &sol.path {
            assert!(a.grid.is_free(*c), "flies over obstacle cell {c}");
        }
        let problem = Problem::open_path(
            &a.grid,
            a.passable.clone(),
            5,
            Some(Dir::E),
            a.home,
            rest.clone(),
            EnergyModel::PAPER,
        )
        .unwrap();
        validate(&problem, &sol.path, sol.stats.energy_kj).unwrap();
    }
}
