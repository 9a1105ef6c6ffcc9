//! `eecpp plan`: load an area, plan, validate, report.

use super::draw::draw_path;
use crate::area::{self, Area, BoundaryRule, CellId, Grid, LatLon, LoadOptions, Neighbourhood};
use crate::energy::EnergyModel;
use crate::plan::{Algo, LkhdOptions, Problem, Solution, SolveOptions, solve};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Area file: ASCII map (.txt), GeoJSON (.geojson) or QGroundControl plan (.plan).
    #[arg(long = "map", visible_alias = "area", value_name = "FILE")]
    pub map: PathBuf,
    /// Cell side in metres.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub cell_m: f64,
    /// Planner.
    #[arg(long, value_enum, default_value_t = Algo::Lkhd)]
    pub algo: Algo,
    /// Seed of LKH-D's kicks (same seed, same tour).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop searching after this many milliseconds (LKH-D kicks, DLS look-ahead).
    #[arg(long, value_name = "MS")]
    pub time_ms: Option<u64>,
    /// Number of LKH-D kicks (default: 3 per cell, 300..4000).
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
    /// Launch cell as ROW,COL (or LAT,LON for geo areas) when the file marks none.
    #[arg(long)]
    pub start: Option<String>,
    /// Geo areas: cells on the edge count when wholly inside (inside) or when their centre is (centre).
    #[arg(long, default_value = "inside", value_parser = BoundaryRule::parse)]
    pub boundary: BoundaryRule,
    /// Look-ahead depth of the DLS baseline.
    #[arg(long, default_value_t = 6)]
    pub dls_depth: usize,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let model = EnergyModel::new(args.lambda, args.gamma)?;
    let opts = LoadOptions {
        cell_m: args.cell_m,
        neighbourhood: args.neighbourhood,
        boundary: args.boundary,
    };
    let area = area::load(&args.map, &opts)?;
    area.check_connected()?;
    let start = pick_start(&area, args.start.as_deref())?;
    let problem = Problem::closed_tour(&area.grid, start, model)?;
    let solve_opts = SolveOptions {
        algo: args.algo,
        lkhd: LkhdOptions {
            seed: args.seed,
            kicks: args.kicks,
            time_limit: args.time_ms.map(Duration::from_millis),
            ..LkhdOptions::default()
        },
        dls_depth: args.dls_depth,
    };
    let sol = solve(&problem, &solve_opts).with_context(|| format!("planning {}", area.source))?;
    if args.json {
        let doc = json!({
            "area": area_json(&area),
            "model": model,
            "drones": [drone_json(&area.grid, 1, &sol, args.seed)],
            "peak_rss_kb": peak_rss_kb(),
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_human(&area, &sol, args.seed, &model);
    }
    Ok(())
}

/// Peak resident memory of this process (Linux), for the benchmark's memory figure.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn pick_start(area: &Area, spec: Option<&str>) -> Result<CellId> {
    if let Some(s) = spec {
        if area.grid.frame().is_some() && s.contains('.') {
            let p = LatLon::parse(s).map_err(|m| anyhow::anyhow!("--start: {m}"))?;
            return Ok(area.start_from_latlon(p, "--start")?);
        }
        return Ok(area.start_from_rowcol(s)?);
    }
    match area.starts.as_slice() {
        [one] => Ok(*one),
        [] => bail!(
            "{}: no launch cell: mark one with 'S' in the map (or a home point in a geo file) or pass --start ROW,COL",
            area.source
        ),
        many => bail!(
            "{}: the file marks {} launch cells but single-drone planning needs one; keep one 'S' or pass --start ROW,COL",
            area.source,
            many.len()
        ),
    }
}

fn area_json(area: &Area) -> serde_json::Value {
    let g = &area.grid;
    json!({
        "source": area.source,
        "rows": g.rows(),
        "cols": g.cols(),
        "cell_m": g.cell_m(),
        "free_cells": g.free_count(),
        "neighbourhood": match g.neighbourhood() { Neighbourhood::Eight => 8, Neighbourhood::Four => 4 },
        "origin": g.frame().map(|f| f.origin),
    })
}

/// Turn points of a flown path: start, every cell where the heading changes, end.
pub fn waypoints(grid: &Grid, path: &[CellId]) -> Vec<CellId> {
    let mut out = Vec::new();
    for (k, &c) in path.iter().enumerate() {
        let keep = k == 0
            || k + 1 == path.len()
            || grid.step_dir(grid.free_mask(), path[k - 1], c)
                != grid.step_dir(grid.free_mask(), c, path[k + 1]);
        if keep {
            out.push(c);
        }
    }
    out
}

fn drone_json(grid: &Grid, drone: usize, sol: &Solution, seed: u64) -> serde_json::Value {
    let tour: Vec<[u32; 2]> = sol.order.iter().map(|&c| grid.cell(c).into()).collect();
    let wps: Vec<serde_json::Value> = waypoints(grid, &sol.path)
        .into_iter()
        .map(|c| {
            let cell = grid.cell(c);
            let (x, y) = grid.centre_m(c);
            let mut v = json!({"row": cell.row, "col": cell.col, "x_m": x, "y_m": y});
            if let Some(f) = grid.frame() {
                let g = f.to_geo(x, y);
                v["lat"] = json!(g.lat);
                v["lon"] = json!(g.lon);
            }
            v
        })
        .collect();
    json!({
        "drone": drone,
        "algo": sol.algo,
        "seed": seed,
        "start": <[u32; 2]>::from(grid.cell(sol.order[0])),
        "cells": sol.order.len(),
        "energy_kj": sol.stats.energy_kj,
        "distance_m": sol.stats.distance_m,
        "turn_deg": sol.stats.turn_deg,
        "turns": sol.stats.turns,
        "runtime_ms": sol.runtime.as_secs_f64() * 1e3,
        "time_to_best_ms": sol.time_to_best.as_secs_f64() * 1e3,
        "search": sol.search,
        "links": sol.links,
        "tour": tour,
        "waypoints": wps,
    })
}

fn print_human(area: &Area, sol: &Solution, seed: u64, model: &EnergyModel) {
    let g = &area.grid;
    let nb = match g.neighbourhood() {
        Neighbourhood::Eight => 8,
        Neighbourhood::Four => 4,
    };
    println!(
        "area {}: {}×{} cells of {} m, {} free, {}-neighbourhood; λ = {} kJ/m, γ = {} kJ/deg",
        area.source,
        g.rows(),
        g.cols(),
        g.cell_m(),
        g.free_count(),
        nb,
        model.lambda_kj_per_m,
        model.gamma_kj_per_deg
    );
    let s = &sol.stats;
    let t = &s.turns;
    println!("drone 1 from {} — {} (seed {seed})", g.cell(sol.order[0]), sol.algo.name());
    println!("  energy    {:.2} kJ", s.energy_kj);
    println!("  distance  {:.1} m", s.distance_m);
    println!(
        "  turns     {:.0}° (45°×{} 90°×{} 135°×{} 180°×{})",
        s.turn_deg, t.deg45, t.deg90, t.deg135, t.deg180
    );
    println!(
        "  cells     {} ({} flown over, {} waypoints)",
        sol.order.len(),
        sol.path.len() - 1,
        waypoints(g, &sol.path).len()
    );
    println!(
        "  runtime   {:.1} ms (best found at {:.1} ms)",
        sol.runtime.as_secs_f64() * 1e3,
        sol.time_to_best.as_secs_f64() * 1e3
    );
    if g.cols() <= 100 && g.rows() <= 60 {
        println!();
        print!("{}", draw_path(g, &sol.path));
    }
}
