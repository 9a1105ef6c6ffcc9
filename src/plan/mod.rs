//! Tours for one drone: the problem, links between cells, the tour with its
//! exact running energy, the moves of LKH-D, the baselines (raster, DLS), the
//! exact solver and the validator every result passes. Pure and
//! deterministic: no I/O, no clocks except for reporting run time.

pub mod assignment;
mod balance;
mod bound;
mod candidates;
mod dls;
mod exact;
mod lanes;
mod links;
mod lkhd;
mod problem;
mod raster;
mod reconnect;
pub mod replan;
mod solve;
mod tour;
mod two_starts;
mod validate;

pub use assignment::{Assignment, AssignmentError, AssignmentFile};
pub use balance::{
    DronePlan, FleetOptions, FleetPlan, Progress, Split, edge_homes, plan_fleet, random_homes,
    spread_homes,
};
pub use bound::{LowerBound, lower_bound};
pub use candidates::Candidates;
pub use exact::MAX_EXACT_CELLS;
pub use links::{LinkOracle, LinkRef, OracleStats, TurnCosts, Variant, Variants, dominates};
pub use lkhd::{LkhdOptions, SearchStats, default_kicks, improve};
pub use problem::{Problem, TURN_DOMINATED_MOVES};
pub use reconnect::{Evaluation, Seg, Segs};
pub use solve::{Algo, Solution, SolveOptions, solve, solve_from};
pub use tour::Tour;
pub use validate::validate;

use crate::area::Cell;

/// Why no plan could be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("cell {cell}: {why}")]
    BadCell { cell: Cell, why: String },
    #[error(
        "{count} cell(s) cannot be reached from the start without crossing an obstacle or leaving the region (e.g. {sample})"
    )]
    Unreachable { count: usize, sample: String },
    #[error(
        "the exact solver handles at most {max} cells (start included) and this area has {cells}; use --algo lkhd"
    )]
    TooLargeForExact { cells: usize, max: usize },
    #[error("no tour exists: some cells cannot be linked")]
    NoTour,
    #[error("plan failed validation: {0}")]
    Invalid(String),
    #[error("{0}")]
    Fleet(String),
}
