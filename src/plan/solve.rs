//! One entry point for every single-drone solver, returning a validated
//! [`Solution`].

use super::dls::dls;
use super::exact::exact;
use super::lanes::lanes;
use super::links::{LinkOracle, OracleStats};
use super::lkhd::{LkhdOptions, SearchStats, improve};
use super::raster::raster;
use super::tour::Tour;
use super::two_starts::improve_from_starts;
use super::validate::validate;
use super::{PlanError, Problem};
use crate::area::CellId;
use crate::energy::PathStats;
use serde::Serialize;
use std::time::{Duration, Instant};

/// Which planner to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// LKH-D: turn-aware local search (the default).
    Lkhd,
    /// The same search scoring moves by distance only (turn-blind), then
    /// charged with the full model: the paper's LKH comparison.
    Lkh,
    /// Boustrophedon sweep, best of both axes.
    Raster,
    /// Depth-limited search with backtracking (Barrientos et al.).
    Dls,
    /// Held–Karp optimum, small areas only.
    Exact,
}

impl Algo {
    pub fn name(self) -> &'static str {
        match self {
            Algo::Lkhd => "lkhd",
            Algo::Lkh => "lkh",
            Algo::Raster => "raster",
            Algo::Dls => "dls",
            Algo::Exact => "exact",
        }
    }
}

#[derive(Clone, Debug)]
pub struct SolveOptions {
    pub algo: Algo,
    pub lkhd: LkhdOptions,
    /// Look-ahead depth of the DLS baseline.
    pub dls_depth: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions { algo: Algo::Lkhd, lkhd: LkhdOptions::default(), dls_depth: 6 }
    }
}

/// A validated plan for one drone.
#[derive(Clone, Debug)]
pub struct Solution {
    pub algo: Algo,
    /// Tour cells in visiting order, start first.
    pub order: Vec<CellId>,
    /// Every cell flown over, start to terminal.
    pub path: Vec<CellId>,
    /// Recomputed from the path's coordinates by the validator.
    pub stats: PathStats,
    pub runtime: Duration,
    pub time_to_best: Duration,
    pub search: Option<SearchStats>,
    /// Link computations behind the plan.
    pub links: OracleStats,
}

/// Plans one drone's coverage and validates the result.
pub fn solve(problem: &Problem, opts: &SolveOptions) -> Result<Solution, PlanError> {
    let started = Instant::now();
    let mut oracle = problem_oracle(problem);
    let (tour, search) = match opts.algo {
        Algo::Raster => (raster(problem, &mut oracle).ok_or(PlanError::NoTour)?, None),
        Algo::Dls => {
            let deadline = opts.lkhd.time_limit.map(|t| started + t);
            (dls(problem, &mut oracle, opts.dls_depth, deadline).ok_or(PlanError::NoTour)?, None)
        }
        Algo::Exact => (exact(problem, &mut oracle)?, None),
        Algo::Lkhd => {
            let init = construct(problem, &mut oracle, opts.lkhd.lane_start)?;
            let second = opts.lkhd.lp_start;
            let s = improve_from_starts(
                problem,
                oracle,
                init,
                &opts.lkhd,
                started,
                second,
                problem_oracle,
            );
            oracle = s.oracle;
            (s.tour, Some(s.stats))
        }
        Algo::Lkh => {
            let blind = problem.with_model(problem.model.distance_only());
            let mut blind_oracle = LinkOracle::new(blind.grid, &blind.passable, &blind.model);
            let init = construct(&blind, &mut blind_oracle, opts.lkhd.lane_start)?;
            let (t, s) = improve(&blind, &mut blind_oracle, init, &opts.lkhd, started);
            let charged = Tour::from_order(problem, &mut oracle, t.cells().to_vec())
                .ok_or(PlanError::NoTour)?;
            (charged, Some(s))
        }
    };
    let runtime = started.elapsed();
    let time_to_best = search.as_ref().map_or(runtime, |s| s.time_to_best);
    finish(problem, &mut oracle, tour, opts.algo, runtime, time_to_best, search)
}

/// LKH-D started from a given visiting order (the start first, then every
/// target once, in any order) instead of the look-ahead construction: an
/// onboard replan starts from the rest of the plan being flown, so it can
/// only end as good or better than flying on. An order that does not fit
/// the problem falls back to the usual construction.
pub fn solve_from(
    problem: &Problem,
    opts: &SolveOptions,
    order: Vec<CellId>,
) -> Result<Solution, PlanError> {
    let started = Instant::now();
    let mut oracle = problem_oracle(problem);
    let fits =
        order.first() == Some(&problem.start) && order.len() == problem.targets.len() + 1 && {
            let mut want: Vec<CellId> = problem.targets.clone();
            let mut got: Vec<CellId> = order[1..].to_vec();
            want.sort_unstable();
            got.sort_unstable();
            want == got
        };
    let init = match fits.then(|| Tour::from_order(problem, &mut oracle, order)).flatten() {
        Some(t) => t,
        None => construct(problem, &mut oracle, opts.lkhd.lane_start)?,
    };
    let (tour, search) = improve(problem, &mut oracle, init, &opts.lkhd, started);
    let runtime = started.elapsed();
    let time_to_best = search.time_to_best;
    finish(problem, &mut oracle, tour, Algo::Lkhd, runtime, time_to_best, Some(search))
}

/// A link oracle for the problem, reading links out of the start off the
/// problem's table when it has one.
fn problem_oracle<'p>(problem: &'p Problem) -> LinkOracle<'p> {
    let mut oracle = LinkOracle::new(problem.grid, &problem.passable, &problem.model);
    if let Some(t) = &problem.start_links
        && t.source() == problem.start
    {
        oracle.use_source_links(t.clone());
    }
    oracle
}

/// LKH-D's starting tour. The greedy two-step look-ahead (DLS at depth 2)
/// moves to neighbours almost always, so it starts with few long links;
/// starting from the raster instead costs more time and ends higher
/// (measured on the 8×15 examples). The lane cover ([`lanes`]: the fewest
/// straight lanes) is built too and the cheaper start kept where lanes are
/// the natural shape: when turns dominate, and in the 4-neighbourhood, where
/// every change of line costs two 90° turns. In the 8-neighbourhood at the
/// paper's ratio the look-ahead ends better even where the lanes start
/// cheaper (area4: 175.5 vs 185.0 kJ; campus 4,911 vs 4,938 kJ), so it alone
/// is used there.
fn construct(
    problem: &Problem,
    oracle: &mut LinkOracle,
    lane_start: bool,
) -> Result<Tour, PlanError> {
    let greedy = dls(problem, oracle, 2, None);
    let lanes = lanes_fit(problem, lane_start).then(|| lanes(problem, oracle)).flatten();
    match (greedy, lanes) {
        (Some(g), Some(l)) => Ok(if l.total() < g.total() { l } else { g }),
        (g, l) => g.or(l).ok_or(PlanError::NoTour),
    }
}

/// Whether lane starts are built for this problem: asked for, and the
/// problem is [`Problem::lane_shaped`] (see [`construct`]).
fn lanes_fit(problem: &Problem, lane_start: bool) -> bool {
    lane_start && problem.lane_shaped()
}

fn finish(
    problem: &Problem,
    oracle: &mut LinkOracle,
    tour: Tour,
    algo: Algo,
    runtime: Duration,
    time_to_best: Duration,
    search: Option<SearchStats>,
) -> Result<Solution, PlanError> {
    let path = tour
        .expand(oracle)
        .ok_or_else(|| PlanError::Invalid("a link of the tour could not be expanded".into()))?;
    if !tour.total().is_finite() {
        return Err(PlanError::Invalid(format!(
            "the tour's energy is not a finite number ({}): λ, γ or the cell size is out of range",
            tour.total()
        )));
    }
    let stats = validate(problem, &path, tour.total())?;
    Ok(Solution {
        algo,
        order: tour.cells().to_vec(),
        path,
        stats,
        runtime,
        time_to_best,
        search,
        links: oracle.stats,
    })
}
