//! `eecpp plan`: load an area, split it among the drones, plan each tour,
//! validate, report, and (with `--out`) write missions, a picture and a summary.

use super::choices::{AlgoArg, EndArg, SplitArg};
use super::plan_angle::{AngleArg, AngleChoice, candidates, parse_angle};
use super::plan_outputs::{Outputs, write_outputs};
use super::plan_report::{print_human, summary_json};
use super::plan_survey::{Survey, SurveyArgs, brief};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use eecpp::area::{
    self, Area, AreaFile, BoundaryRule, CellId, LatLon, LoadOptions, LocalFrame, Neighbourhood,
};
use eecpp::energy::EnergyModel;
use eecpp::mission::MissionSettings;
use eecpp::plan::{
    DronePlan, FleetOptions, LkhdOptions, LowerBound, Problem, SolveOptions, Split, lower_bound,
    plan_fleet, solve,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args, Debug, Clone)]
pub struct PlanArgs {
    /// Area file: ASCII map (.txt), GeoJSON (.geojson) or QGroundControl plan (.plan).
    #[arg(long = "map", visible_alias = "area", value_name = "FILE")]
    pub map: PathBuf,
    /// Cell side in metres (default 10; with a camera, the line spacing).
    #[arg(long, allow_negative_numbers = true)]
    pub cell_m: Option<f64>,
    /// Number of drones (default: one per launch point).
    #[arg(long)]
    pub drones: Option<usize>,
    /// Launch point of a drone, ROW,COL or (geo areas / --origin) LAT,LON; repeat per drone.
    /// One launch point for several drones means they share it.
    #[arg(long, value_name = "ROW,COL|LAT,LON", allow_hyphen_values = true)]
    pub start: Vec<String>,
    /// Planner for each drone's tour.
    #[arg(long, value_enum, default_value_t = AlgoArg::Lkhd)]
    pub algo: AlgoArg,
    /// How the area is divided among drones.
    #[arg(long, value_enum, default_value_t = SplitArg::Grow)]
    pub split: SplitArg,
    /// Seed of LKH-D's kicks (same seed, same tours).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop searching after this many milliseconds (LKH-D kicks, DLS look-ahead), per tour.
    #[arg(long, value_name = "MS")]
    pub time_ms: Option<u64>,
    /// Number of LKH-D kicks per tour (default: 6 per cell, up to 8000; a lone plan at least 3000, 6000 in the 4-neighbourhood or where turns dominate, 8000 for tours of 800 cells or more where turns dominate).
    #[arg(long)]
    pub kicks: Option<usize>,
    /// Moves between cells: 8 (diagonals, no corner cutting) or 4.
    #[arg(long, default_value = "8", value_parser = Neighbourhood::parse)]
    pub neighbourhood: Neighbourhood,
    /// Energy per metre, kJ/m.
    #[arg(long, default_value_t = EnergyModel::PAPER_LAMBDA, allow_negative_numbers = true)]
    pub lambda: f64,
    /// Energy per degree of turn, kJ/deg.
    #[arg(long, default_value_t = EnergyModel::PAPER_GAMMA, allow_negative_numbers = true)]
    pub gamma: f64,
    /// Geo areas: cells on the edge count when wholly inside (inside) or when their centre is (centre).
    #[arg(long, default_value = "inside", value_parser = BoundaryRule::parse)]
    pub boundary: BoundaryRule,
    /// Place an ASCII map on the globe: LAT,LON of its north-west corner.
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub origin: Option<String>,
    /// Look-ahead depth of the DLS baseline.
    #[arg(long, default_value_t = 6)]
    pub dls_depth: usize,
    /// Write drone-<k>.plan, drone-<k>.waypoints, drone-<k>.assignment.json (for the onboard daemon), plan.svg, plan.png and summary.json here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Mission altitude above home, metres (default 30; or from --gsd).
    #[arg(long, allow_negative_numbers = true)]
    pub alt: Option<f64>,
    /// The launch point's ground elevation above mean sea level, metres, written as the
    /// missions' home altitude (QGroundControl's planned home, the .waypoints home row).
    /// Without it home is written at 0 m AMSL; the autopilot replaces it with its own on arming.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub home_amsl: Option<f64>,
    /// Mission ground speed, m/s.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    pub speed: f64,
    /// How missions end.
    #[arg(long, value_enum, default_value_t = EndArg::Rtl)]
    pub end: EndArg,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Geo areas: turn the cell grid this many degrees anticlockwise from
    /// east/north, or `auto`: the angle (0°, the area's edge directions, every
    /// 15°) whose plan has the cheapest dearest drone.
    #[arg(long, value_name = "auto|DEG", value_parser = parse_angle, allow_hyphen_values = true)]
    pub angle: Option<AngleArg>,
    /// Also compute each drone's lower bound (the LP relaxation of the passage
    /// formulation) and the tour's gap to it.
    #[arg(long)]
    pub bound: bool,
    #[command(flatten)]
    pub survey: SurveyArgs,
}

/// The plan of every drone, however it was made.
pub(super) struct Outcome {
    pub(super) drones: Vec<DronePlan>,
    pub(super) runtime: Duration,
    pub(super) split: Option<(Split, usize, usize)>,
    /// Each drone's lower bound, with `--bound`.
    pub(super) bounds: Vec<LowerBound>,
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let model = EnergyModel::new(args.lambda, args.gamma)?;
    if let Some(h) = args.home_amsl
        && !(h.is_finite() && (-500.0..=9000.0).contains(&h))
    {
        bail!("--home-amsl {h} is not a ground elevation: use -500 to 9000 m above mean sea level");
    }
    let survey = Survey::resolve(&args.survey, args.cell_m, args.alt, args.speed, args.home_amsl)?;
    let args = &PlanArgs { cell_m: Some(survey.cell_m), alt: Some(survey.alt_m), ..args.clone() };
    let settings =
        MissionSettings { alt_m: survey.alt_m, speed_m_s: args.speed, end: args.end.into() };
    settings.check().map_err(|e| anyhow!("--alt/--speed: {e}"))?;
    let tours = SolveOptions {
        algo: args.algo.into(),
        lkhd: LkhdOptions {
            seed: args.seed,
            kicks: args.kicks,
            time_limit: args.time_ms.map(Duration::from_millis),
            ..LkhdOptions::default()
        },
        dls_depth: args.dls_depth,
    };
    let (area, mut outcome, angle) = match args.angle {
        None => {
            let area = load_area(args)?;
            let homes = pick_homes(&area, &args.start, args.drones)?;
            let outcome = plan_area(&area, &homes, model, tours, args)?;
            (area, outcome, None)
        }
        Some(a) => plan_turned(args, a, model, &tours)?,
    };
    if args.bound {
        outcome.bounds = bounds(&area, &outcome, model)?;
    }
    let briefs = brief(&area, &outcome, &survey, &model);
    let mut summary = summary_json(&area, &model, &outcome, args, &survey, &briefs);
    if let Some(f) = area.grid.frame() {
        summary["grid_angle_deg"] = json!(f.rotation_deg);
    }
    if let Some(c) = &angle {
        summary["grid_angle_auto"] = json!(c);
    }
    if let Some(dir) = &args.out {
        let written = write_outputs(
            dir,
            &area,
            &outcome,
            &Outputs { settings: &settings, model: &model, survey: &survey, briefs: &briefs },
            args.home_amsl,
        )?;
        summary["files"] = json!(written);
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(dir.join("summary.json"), text + "\n")
            .map_err(|e| anyhow!("cannot write {}: {e}", dir.join("summary.json").display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_human(&area, &outcome, &model, args, &survey, &briefs);
        if let Some(c) = &angle {
            println!("{}", c.line());
        }
    }
    Ok(())
}

fn load_options(args: &PlanArgs) -> LoadOptions {
    LoadOptions {
        cell_m: args.cell_m.unwrap_or(10.0),
        neighbourhood: args.neighbourhood,
        boundary: args.boundary,
    }
}

/// A geo area planned on a turned grid: at the angle given, or at each
/// candidate of `auto` (angles where the area cannot be planned — a launch
/// point on an obstacle, cells cut off — are passed over), keeping the plan
/// whose dearest drone is cheapest.
fn plan_turned(
    args: &PlanArgs,
    angle: AngleArg,
    model: EnergyModel,
    tours: &SolveOptions,
) -> Result<(Area, Outcome, Option<AngleChoice>)> {
    if args.origin.is_some() {
        bail!(
            "--angle turns the grid of a geo area; an ASCII map placed with --origin keeps its own"
        );
    }
    let opts = load_options(args);
    let AreaFile::Geo { name, geo } = area::read(&args.map, &opts)? else {
        bail!(
            "--angle turns the grid of a geo area (.geojson, .plan); {} is a cell map",
            args.map.display()
        );
    };
    let plan_at = |deg: f64| -> Result<(Area, Outcome)> {
        let area = geo.clone().rotated(deg).into_area(&name, &opts)?;
        let homes = pick_homes(&area, &args.start, args.drones)?;
        let outcome = plan_area(&area, &homes, model, tours.clone(), args)?;
        Ok((area, outcome))
    };
    if let AngleArg::Deg(d) = angle {
        let (area, outcome) = plan_at(d)?;
        return Ok((area, outcome, None));
    }
    let started = Instant::now();
    let mut best: Option<(Area, Outcome)> = None;
    let mut tried = Vec::new();
    for deg in candidates(&geo.edge_directions()) {
        let (area, outcome) = match plan_at(deg) {
            Ok(p) => p,
            Err(e) if deg != 0.0 => {
                eprintln!("note: grid angle {deg:.1}° passed over: {e:#}");
                continue;
            }
            Err(e) => return Err(e),
        };
        let max = dearest(&outcome);
        tried.push((deg, max));
        if best.as_ref().is_none_or(|(_, b)| max < dearest(b)) {
            best = Some((area, outcome));
        }
    }
    let choice = AngleChoice::best(tried, started.elapsed().as_secs_f64());
    let (area, outcome) = best.ok_or_else(|| anyhow!("no grid angle could be planned"))?;
    Ok((area, outcome, choice))
}

/// The energy of the plan's dearest drone, kJ.
fn dearest(o: &Outcome) -> f64 {
    o.drones.iter().map(|d| d.solution.stats.energy_kj).fold(0.0, f64::max)
}

/// The area from `--map`, geo-referenced by `--origin` when asked (with a
/// note when its position looks swapped).
fn load_area(args: &PlanArgs) -> Result<Area> {
    let mut area = area::load(&args.map, &load_options(args))?;
    if let Some(o) = &args.origin {
        if area.grid.frame().is_some() {
            bail!("--origin is only for ASCII maps; {} is already geo-referenced", area.source);
        }
        let p = LatLon::parse(o).map_err(|m| anyhow!("--origin: {m}"))?;
        area.grid = area.grid.clone().georeferenced(0.0, 0.0, Some(LocalFrame::new(p)));
    }
    if let Some(f) = area.grid.frame()
        && f.origin.lat.abs() > 66.6
    {
        eprintln!(
            "note: {} lies at latitude {:.4}, longitude {:.4}, inside a polar circle: if it should be at {:.4}, {:.4}, its coordinates are swapped (GeoJSON lists longitude first)",
            area.source, f.origin.lat, f.origin.lon, f.origin.lon, f.origin.lat
        );
    }
    Ok(area)
}

/// One drone's tour over the whole area, or the fleet's split and tours.
fn plan_area(
    area: &Area,
    homes: &[CellId],
    model: EnergyModel,
    tours: SolveOptions,
    args: &PlanArgs,
) -> Result<Outcome> {
    Ok(if homes.len() == 1 {
        area.check_connected()?;
        let started = Instant::now();
        let problem = Problem::closed_tour(&area.grid, homes[0], model)?;
        let solution =
            solve(&problem, &tours).with_context(|| format!("planning {}", area.source))?;
        let region = area.grid.free_cells();
        Outcome {
            drones: vec![DronePlan { home: homes[0], region, solution }],
            runtime: started.elapsed(),
            split: None,
            bounds: Vec::new(),
        }
    } else {
        let fleet_opts =
            FleetOptions { tours, split: args.split.into(), ..FleetOptions::default() };
        let fleet = with_progress(
            fleet_opts.max_rounds + fleet_opts.polish_rounds + fleet_opts.final_rounds,
            |report| plan_fleet(&area.grid, homes, model, &fleet_opts, report),
        )
        .with_context(|| format!("planning {} for {} drones", area.source, homes.len()))?;
        Outcome {
            runtime: fleet.runtime,
            split: Some((fleet.split, fleet.rounds, fleet.transfers)),
            drones: fleet.drones,
            bounds: Vec::new(),
        }
    })
}

/// Each drone's lower bound for the tour it was given (its region from its home).
fn bounds(area: &Area, o: &Outcome, model: EnergyModel) -> Result<Vec<LowerBound>> {
    o.drones
        .iter()
        .map(|d| {
            let problem = Problem::region_tour(&area.grid, &d.region, d.home, model)?;
            Ok(lower_bound(&problem)?)
        })
        .collect()
}

/// Runs `work`, showing a progress bar on stderr only once it has taken a second.
fn with_progress<T>(
    len: usize,
    work: impl FnOnce(&mut dyn FnMut(&eecpp::plan::Progress)) -> T,
) -> T {
    let started = Instant::now();
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::hidden());
    if let Ok(style) = ProgressStyle::with_template(
        "{spinner} balancing {bar:30} {pos}/{len} transfers tried  {msg}",
    ) {
        bar.set_style(style);
    }
    let mut shown = false;
    let out = work(&mut |p| {
        if !shown && started.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
        bar.set_length(p.max_rounds as u64);
        bar.set_position(p.round as u64);
        bar.set_message(format!(
            "max {:.1} kJ, max/mean {:.3}",
            p.max_kj,
            p.max_kj / p.mean_kj.max(1e-9)
        ));
    });
    bar.finish_and_clear();
    out
}

fn parse_start(area: &Area, spec: &str) -> Result<CellId> {
    if area.grid.frame().is_some() && spec.contains('.') {
        let p = LatLon::parse(spec).map_err(|m| anyhow!("--start {spec}: {m}"))?;
        return Ok(area.start_from_latlon(p, "--start")?);
    }
    Ok(area.start_from_rowcol(spec)?)
}

fn pick_homes(area: &Area, specs: &[String], drones: Option<usize>) -> Result<Vec<CellId>> {
    let given: Vec<CellId> = if specs.is_empty() {
        area.starts.clone()
    } else {
        specs.iter().map(|s| parse_start(area, s)).collect::<Result<_>>()?
    };
    if given.is_empty() {
        bail!(
            "{}: no launch cell: mark one with 'S' in the map (or a home point in a geo file) or pass --start ROW,COL",
            area.source
        );
    }
    let cells = area.grid.free_cells().len();
    match drones {
        None => Ok(given),
        Some(0) => bail!("--drones 0: at least one drone is needed"),
        Some(k) if k > cells => {
            bail!(
                "--drones {k}: {k} drones but only {cells} free cells in {}; every drone needs at least one cell",
                area.source
            )
        }
        Some(k) if k == given.len() => Ok(given),
        Some(k) if given.len() == 1 => Ok(vec![given[0]; k]),
        Some(k) => bail!(
            "{} launch points for {k} drones: give one launch point per drone (--start, repeated) or a single shared one",
            given.len()
        ),
    }
}
