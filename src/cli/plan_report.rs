//! What `eecpp plan` reports: the summary (JSON: the area, the model, the
//! fleet, each drone's tour, waypoints and bound) and the text a person reads.

use super::draw::draw_path;
use super::plan_cmd::{Outcome, PlanArgs};
use super::plan_survey::{DroneBrief, Survey};
use eecpp::area::{Area, Grid, Neighbourhood};
use eecpp::energy::EnergyModel;
use eecpp::plan::{DronePlan, LowerBound};
use eecpp::survey::Estimate;
use serde_json::{Value, json};

fn area_json(area: &Area) -> Value {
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

/// Peak resident memory of this process (Linux), for the benchmark's memory figure.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn drone_json(grid: &Grid, k: usize, d: &DronePlan, b: &DroneBrief, seed: u64) -> Value {
    let sol = &d.solution;
    let tour: Vec<[u32; 2]> = sol.order.iter().map(|&c| grid.cell(c).into()).collect();
    let wps: Vec<Value> = b
        .steps
        .numbered_waypoints()
        .into_iter()
        .map(|(c, seq)| {
            let cell = grid.cell(c);
            let (x, y) = grid.centre_m(c);
            let mut v = json!({"seq": seq, "row": cell.row, "col": cell.col, "x_m": x, "y_m": y});
            if let Some(f) = grid.frame() {
                let g = f.to_geo(x, y);
                v["lat"] = json!(g.lat);
                v["lon"] = json!(g.lon);
            }
            v
        })
        .collect();
    json!({
        "drone": k + 1,
        "algo": sol.algo,
        "seed": seed,
        "start": <[u32; 2]>::from(grid.cell(d.home)),
        "cells": d.region.len(),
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
        "estimate": estimate_json(&b.estimate),
    })
}

fn estimate_json(e: &Estimate) -> Value {
    let mut v = json!(e);
    v["more_than_one_battery"] = json!(e.batteries.map(|n| n > 1));
    v
}

fn survey_json(s: &Survey) -> Value {
    json!({
        "cell_m": s.cell_m,
        "alt_m": s.alt_m,
        "alt_mode": if s.amsl_ground_m.is_some() { "amsl" } else { "relative" },
        "amsl_ground_m": s.amsl_ground_m,
        "camera": s.footprint,
        "trigger": s.trigger,
        "trigger_m": s.footprint.as_ref().map(|f| f.trigger_m),
        "profile": s.profile,
    })
}

fn bound_json(b: &LowerBound, energy_kj: f64) -> Value {
    let mut v = json!(b);
    v["gap"] = json!(energy_kj / b.kj - 1.0);
    v
}

pub(super) fn summary_json(
    area: &Area,
    model: &EnergyModel,
    o: &Outcome,
    args: &PlanArgs,
    survey: &Survey,
    briefs: &[DroneBrief],
) -> Value {
    let e: Vec<f64> = o.drones.iter().map(|d| d.solution.stats.energy_kj).collect();
    let max = e.iter().copied().fold(0.0, f64::max);
    let mean = e.iter().sum::<f64>() / e.len().max(1) as f64;
    let mut fleet = json!({
        "drones": o.drones.len(),
        "max_kj": max,
        "mean_kj": mean,
        "max_over_mean": if mean > 0.0 { max / mean } else { 1.0 },
        "total_kj": e.iter().sum::<f64>(),
        "runtime_ms": o.runtime.as_secs_f64() * 1e3,
        "time_max_s": briefs.iter().map(|b| b.estimate.time_s).fold(0.0, f64::max),
        "photos": briefs.iter().map(|b| b.estimate.photos).sum::<usize>(),
        "batteries": briefs.iter().map(|b| b.estimate.batteries).sum::<Option<u32>>(),
    });
    if !o.bounds.is_empty() {
        // A bound on this split's dearest tour (not on every split's).
        fleet["bound_max_kj"] = json!(o.bounds.iter().map(|b| b.kj).fold(0.0, f64::max));
    }
    if let Some((split, rounds, transfers)) = o.split {
        fleet["split"] = json!(split);
        fleet["transfer_rounds"] = json!(rounds);
        fleet["transfers"] = json!(transfers);
    }
    json!({
        "area": area_json(area),
        "model": model,
        "survey": survey_json(survey),
        "fleet": fleet,
        "drones": o.drones.iter().zip(briefs).enumerate().map(|(k, (d, b))| {
            let mut v = drone_json(&area.grid, k, d, b, args.seed);
            if let Some(b) = o.bounds.get(k) {
                v["bound"] = bound_json(b, d.solution.stats.energy_kj);
            }
            v
        }).collect::<Vec<_>>(),
        "peak_rss_kb": peak_rss_kb(),
    })
}

pub(super) fn print_human(
    area: &Area,
    o: &Outcome,
    model: &EnergyModel,
    args: &PlanArgs,
    survey: &Survey,
    briefs: &[DroneBrief],
) {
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
    if let Some(line) = survey.describe() {
        println!("{line}");
    }
    for (k, (d, b)) in o.drones.iter().zip(briefs).enumerate() {
        print_drone(g, k, d, b, o.bounds.get(k), args.seed, survey);
    }
    if o.drones.len() > 1 {
        print_fleet(o, briefs, survey);
    }
    if let Some(dir) = &args.out {
        println!("wrote {}", dir.display());
    }
    if o.drones.len() == 1 && g.cols() <= 100 && g.rows() <= 60 && args.out.is_none() {
        println!();
        print!("{}", draw_path(g, &o.drones[0].solution.path));
    }
}

/// A drone's time, battery and photo lines.
fn print_estimate(e: &Estimate, survey: &Survey) {
    println!(
        "  time      {} (climb {:.0} s, cruise {:.0} s, turns {:.0} s, landing {:.0} s)",
        e.time_text(),
        e.climb_s,
        e.cruise_s,
        e.turns_s,
        e.landing_s
    );
    if let (Some(share), Some(n), Some(wh)) =
        (e.battery_share, e.batteries, survey.profile.battery_wh)
    {
        let more = if n > 1 {
            format!(
                ": needs {n} batteries with a {:.0} % reserve — more than one battery, split it (more drones) or plan a battery change",
                survey.profile.reserve * 100.0
            )
        } else {
            format!("; one battery, {:.0} % reserve kept", survey.profile.reserve * 100.0)
        };
        println!(
            "  battery   {:.0} % of {wh} Wh ({:.1} kJ with climb and descent){more}",
            share * 100.0,
            e.energy_kj
        );
    }
    if e.battery_share.is_none() {
        println!(
            "  battery   {:.1} kJ with climb and descent (give --battery-wh for the share of a battery)",
            e.energy_kj
        );
    }
    if survey.footprint.is_some() {
        println!("  photos    {}", e.photos);
    }
}

/// One drone's lines.
fn print_drone(
    g: &Grid,
    k: usize,
    d: &DronePlan,
    b: &DroneBrief,
    bound: Option<&LowerBound>,
    seed: u64,
    survey: &Survey,
) {
    let sol = &d.solution;
    let s = &sol.stats;
    let t = &s.turns;
    println!("drone {} from {} — {} (seed {})", k + 1, g.cell(d.home), sol.algo.name(), seed);
    println!("  energy    {:.2} kJ", s.energy_kj);
    println!("  distance  {:.1} m", s.distance_m);
    println!(
        "  turns     {:.0}° (45°×{} 90°×{} 135°×{} 180°×{})",
        s.turn_deg, t.deg45, t.deg90, t.deg135, t.deg180
    );
    println!(
        "  cells     {} ({} flown over, {} waypoints)",
        d.region.len(),
        sol.path.len() - 1,
        b.steps.numbered_waypoints().len()
    );
    print_estimate(&b.estimate, survey);
    println!(
        "  runtime   {:.1} ms (best found at {:.1} ms)",
        sol.runtime.as_secs_f64() * 1e3,
        sol.time_to_best.as_secs_f64() * 1e3
    );
    if let Some(b) = bound {
        println!(
            "  bound     {:.2} kJ (LP of {} passages, {:.0} ms): the tour is {:.2} % above it{}",
            b.kj,
            b.passages,
            b.solve_ms,
            (s.energy_kj / b.kj - 1.0) * 100.0,
            if b.negative_reduced_costs > 0 {
                " (approximate: the dual was not quite feasible)"
            } else {
                ""
            }
        );
    }
}

/// The fleet's lines.
fn print_fleet(o: &Outcome, briefs: &[DroneBrief], survey: &Survey) {
    let e: Vec<f64> = o.drones.iter().map(|d| d.solution.stats.energy_kj).collect();
    let max = e.iter().copied().fold(0.0, f64::max);
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    println!(
        "fleet: max {max:.2} kJ, mean {mean:.2} kJ, max/mean {:.3}; planned in {:.0} ms",
        max / mean,
        o.runtime.as_secs_f64() * 1e3
    );
    let longest = briefs.iter().map(|b| &b.estimate).max_by(|a, b| a.time_s.total_cmp(&b.time_s));
    if let Some(e) = longest {
        let photos: usize = briefs.iter().map(|b| b.estimate.photos).sum();
        println!(
            "fleet: longest flight {}{}",
            e.time_text(),
            if survey.footprint.is_some() { format!(", {photos} photos") } else { String::new() }
        );
    }
}
