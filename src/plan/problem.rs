//! What a single drone must fly: a start, the cells to cover, where to end,
//! and which cells it may fly over on the way.

use super::PlanError;
use super::links::SourceLinks;
use crate::area::{CellId, Dir, Grid};
use crate::energy::EnergyModel;
use std::collections::VecDeque;
use std::sync::Arc;

/// A 90° turn worth at least this many cell lengths of flight makes a
/// problem turn-dominated (the paper's ratio is 1.34).
pub const TURN_DOMINATED_MOVES: f64 = 2.0;

/// One drone's coverage problem (the paper's MEPP, generalised to open paths
/// for onboard replanning).
///
/// Closed tours (`terminal == start`, the paper's case) leave the turn at the
/// start free. Open paths start at the drone's position with its current
/// `initial_heading` (charged) and end at `terminal` (its turn free).
#[derive(Clone, Debug)]
pub struct Problem<'g> {
    pub grid: &'g Grid,
    /// Cells the drone may fly over (a subset of the free cells).
    pub passable: Vec<bool>,
    pub start: CellId,
    pub terminal: CellId,
    pub initial_heading: Option<Dir>,
    /// Cells to visit other than `start` and `terminal`, in a fixed order.
    pub targets: Vec<CellId>,
    pub model: EnergyModel,
    /// Links out of `start` computed beforehand on these passable cells and
    /// this model (a fleet shares one per launch cell); ignored otherwise.
    pub start_links: Option<Arc<SourceLinks>>,
}

impl<'g> Problem<'g> {
    /// Whether a 90° turn costs at least [`TURN_DOMINATED_MOVES`] cell
    /// lengths of flight: the regime where lanes and larger budgets pay.
    pub fn turn_dominated(&self) -> bool {
        self.model.turn_kj(90.0)
            >= TURN_DOMINATED_MOVES * self.model.distance_kj(self.grid.cell_m())
    }

    /// Whether the best tours are made of long straight lanes: turns
    /// dominate, or the moves are the 4-neighbourhood's, where every change
    /// of line costs two 90° turns. The lane starts are built there, and
    /// the default kick budget has a floor.
    pub fn lane_shaped(&self) -> bool {
        self.grid.neighbourhood() == crate::area::Neighbourhood::Four || self.turn_dominated()
    }

    /// The paper's single-drone problem: visit every free cell from `start` and return.
    pub fn closed_tour(
        grid: &'g Grid,
        start: CellId,
        model: EnergyModel,
    ) -> Result<Self, PlanError> {
        Self::region_tour(grid, &grid.free_cells(), start, model)
    }

    /// Cover `region` from `start` and return. When the region holds the
    /// start and is connected, the drone flies only over its own region;
    /// otherwise (a launch point shared with other drones, or a scattered
    /// region) it may cross any free cell on the way.
    pub fn region_tour(
        grid: &'g Grid,
        region: &[CellId],
        start: CellId,
        model: EnergyModel,
    ) -> Result<Self, PlanError> {
        let mut passable = vec![false; grid.len()];
        for &c in region {
            if grid.is_free(c) {
                passable[c as usize] = true;
            }
        }
        let own = passable.get(start as usize).copied().unwrap_or(false)
            && reach(grid, &passable, start).iter().filter(|&&r| r).count()
                == passable.iter().filter(|&&p| p).count();
        if !own {
            passable.copy_from_slice(grid.free_mask());
        }
        let targets = region.iter().copied().filter(|&c| c != start).collect();
        let p = Problem {
            grid,
            passable,
            start,
            terminal: start,
            initial_heading: None,
            targets,
            model,
            start_links: None,
        };
        p.check()?;
        Ok(p)
    }

    /// An open path: from `start` heading `initial_heading`, cover `targets`, end at `terminal`.
    pub fn open_path(
        grid: &'g Grid,
        passable: Vec<bool>,
        start: CellId,
        initial_heading: Option<Dir>,
        terminal: CellId,
        targets: Vec<CellId>,
        model: EnergyModel,
    ) -> Result<Self, PlanError> {
        let targets = targets.into_iter().filter(|&c| c != start && c != terminal).collect();
        let p = Problem {
            grid,
            passable,
            start,
            terminal,
            initial_heading,
            targets,
            model,
            start_links: None,
        };
        p.check()?;
        Ok(p)
    }

    /// Tour nodes in position order of a trivial tour: start first, then the targets.
    pub fn nodes(&self) -> Vec<CellId> {
        let mut v = Vec::with_capacity(self.targets.len() + 1);
        v.push(self.start);
        v.extend_from_slice(&self.targets);
        v
    }

    pub fn is_closed(&self) -> bool {
        self.terminal == self.start
    }

    /// Same problem with another energy model (e.g. turn-blind).
    pub fn with_model(&self, model: EnergyModel) -> Problem<'g> {
        Problem { model, ..self.clone() }
    }

    fn check(&self) -> Result<(), PlanError> {
        let g = self.grid;
        for (&c, what) in [(&self.start, "start"), (&self.terminal, "end")] {
            if (c as usize) >= g.len() || !g.is_free(c) || !self.passable[c as usize] {
                return Err(PlanError::BadCell {
                    cell: g.cell(c.min(g.len() as CellId - 1)),
                    why: format!("the {what} cell is not a free cell of the drone's region"),
                });
            }
        }
        let seen = reach(g, &self.passable, self.start);
        let mut unreachable: Vec<CellId> = self
            .targets
            .iter()
            .copied()
            .chain(std::iter::once(self.terminal))
            .filter(|&c| (c as usize) >= g.len() || !self.passable[c as usize] || !seen[c as usize])
            .collect();
        if !unreachable.is_empty() {
            unreachable.sort_unstable();
            unreachable.dedup();
            let n = unreachable.len();
            let sample: Vec<String> = unreachable
                .iter()
                .take(5)
                .map(|&c| g.cell(c.min(g.len() as CellId - 1)).to_string())
                .collect();
            return Err(PlanError::Unreachable { count: n, sample: sample.join(", ") });
        }
        Ok(())
    }
}

/// Cells reachable from `from` by legal moves within `mask`.
fn reach(g: &Grid, mask: &[bool], from: CellId) -> Vec<bool> {
    let mut seen = vec![false; g.len()];
    if (from as usize) >= g.len() || !mask[from as usize] {
        return seen;
    }
    let mut queue = VecDeque::from([from]);
    seen[from as usize] = true;
    while let Some(c) = queue.pop_front() {
        for d in Dir::ALL {
            if let Some(n) = g.step(mask, c, d)
                && !seen[n as usize]
            {
                seen[n as usize] = true;
                queue.push_back(n);
            }
        }
    }
    seen
}
