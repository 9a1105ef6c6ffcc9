//! How far LKH-D's tours are from lower bounds: the LP bound
//! (`plan::lower_bound`) on the example maps, then on seeded campus-like
//! grids with holes of 100 to 1,100 cells at three turn/move ratios (the
//! paper's, 5 and 50 moves per 90°) in the 4-neighbourhood, each plan at the
//! default budget. Where `benches/data/passage_optima.csv` holds a proved
//! bound for a map (the integer passage formulation solved by HiGHS, see
//! `tools/passage_optimum.py`; most are proved optima) or
//! `benches/data/example_bounds.csv` one for an example map (the campus
//! map's from `tools/region_bound.py`), tour / that bound is printed too.
//! The baseline measured in the same run is the same search from one start
//! (`lp_start: false`, the default before the LP-guided start). Prints per
//! map and the mean per size and ratio.
//! `cargo bench --bench bound`.

use eecpp::area::{self, Area, LoadOptions, Neighbourhood, campus_map, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, Problem, SolveOptions, lower_bound, solve};
use serde::Deserialize;
use std::collections::HashMap;
use std::time::Instant;

const OPTIMA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/data/passage_optima.csv");
/// Proved bounds of example maps (the paper's model, 8-neighbourhood).
const EXAMPLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/data/example_bounds.csv");

/// One row of the proved bounds file.
#[derive(Deserialize)]
struct Proved {
    side: u32,
    seed: u64,
    moves_per_90: String,
    free_cells: usize,
    lp_kj: f64,
    best_bound_kj: f64,
    kind: String,
}

type ProvedKey = (u32, u64, String);

fn proved() -> HashMap<ProvedKey, Proved> {
    let mut r = csv::Reader::from_path(OPTIMA).unwrap_or_else(|e| panic!("{OPTIMA}: {e}"));
    r.deserialize::<Proved>()
        .map(|row| {
            let p = row.unwrap_or_else(|e| panic!("{OPTIMA}: {e}"));
            ((p.side, p.seed, p.moves_per_90.clone()), p)
        })
        .collect()
}

/// One row of the example maps' bounds file.
#[derive(Deserialize)]
struct ExampleBound {
    map: String,
    free_cells: usize,
    lp_kj: f64,
    best_bound_kj: f64,
    kind: String,
}

/// The example maps' proved bounds, by map name, as [`Proved`] rows.
fn example_bounds() -> HashMap<String, Proved> {
    let mut r = csv::Reader::from_path(EXAMPLES).unwrap_or_else(|e| panic!("{EXAMPLES}: {e}"));
    r.deserialize::<ExampleBound>()
        .map(|row| {
            let e = row.unwrap_or_else(|e| panic!("{EXAMPLES}: {e}"));
            let p = Proved {
                side: 0,
                seed: 0,
                moves_per_90: "paper".into(),
                free_cells: e.free_cells,
                lp_kj: e.lp_kj,
                best_bound_kj: e.best_bound_kj,
                kind: e.kind,
            };
            (e.map, p)
        })
        .collect()
}

/// γ for a 90° turn worth `moves` moves of 10 m at the paper's λ.
fn gamma_for(moves: f64) -> f64 {
    moves * EnergyModel::PAPER.lambda_kj_per_m * 10.0 / 90.0
}

/// What one map measured: tour / LP bound, tour / proved bound, plan time,
/// and the one-start baseline's tour / LP bound and time.
struct Measured {
    lp: f64,
    proved: Option<f64>,
    ms: f64,
    one_start_lp: f64,
    one_start_ms: f64,
}

fn plan(p: &Problem, lp_start: bool) -> (f64, f64) {
    let t = Instant::now();
    let lkhd = LkhdOptions { lp_start, ..LkhdOptions::default() };
    let s = solve(p, &SolveOptions { algo: Algo::Lkhd, lkhd, dls_depth: 6 }).expect("a tour");
    (s.stats.energy_kj, t.elapsed().as_secs_f64() * 1e3)
}

fn measure(name: &str, area: &Area, model: EnergyModel, proved: Option<&Proved>) -> Measured {
    let p = Problem::closed_tour(&area.grid, area.starts[0], model).expect("a problem");
    let (kj, ms) = plan(&p, true);
    let (one_kj, one_ms) = plan(&p, false);
    let b = lower_bound(&p).expect("a bound");
    if let Some(q) = proved {
        let same_lp = (q.lp_kj - b.lp_kj).abs() <= 1e-4 * b.lp_kj;
        assert!(
            q.free_cells == area.grid.free_count() && same_lp,
            "the bound of {name} ({OPTIMA} or {EXAMPLES}) is for {} free cells and LP {:.4} kJ, \
             this map has {} and {:.4}: the map changed; rerun tools/passage_optimum.py \
             or tools/region_bound.py",
            q.free_cells,
            q.lp_kj,
            area.grid.free_count(),
            b.lp_kj
        );
    }
    let m = Measured {
        lp: kj / b.kj,
        proved: proved.map(|q| kj / q.best_bound_kj),
        ms,
        one_start_lp: one_kj / b.kj,
        one_start_ms: one_ms,
    };
    let proved_col = match proved {
        Some(q) => format!("{:>11.2} {:>7.4} {:<7}", q.best_bound_kj, kj / q.best_bound_kj, q.kind),
        None => format!("{:>11} {:>7} {:<7}", "-", "-", ""),
    };
    println!(
        "{name:<24} {:>5} {kj:>10.2} {:>10.2} {:>7.4} {ms:>7.0} {:>6.0} {proved_col} {:>8.4} {:>7.0}{}",
        area.grid.free_count(),
        b.kj,
        m.lp,
        b.solve_ms,
        m.one_start_lp,
        one_ms,
        if b.negative_reduced_costs > 0 { "  (dual not quite feasible)" } else { "" }
    );
    m
}

fn header() {
    println!(
        "{:<24} {:>5} {:>10} {:>10} {:>7} {:>7} {:>6} {:>11} {:>7} {:<7} {:>8} {:>7}",
        "map",
        "cells",
        "tour kJ",
        "LP kJ",
        "/LP",
        "plan ms",
        "LP ms",
        "proved kJ",
        "/proved",
        "kind",
        "1 start",
        "its ms"
    );
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn summary_line(side: u32, label: &str, rows: &[Measured]) -> String {
    let lp = mean(rows.iter().map(|m| m.lp));
    let worst = rows.iter().map(|m| m.lp).fold(0.0, f64::max);
    let one = mean(rows.iter().map(|m| m.one_start_lp));
    let proved = if rows.iter().all(|m| m.proved.is_some()) {
        let p: Vec<f64> = rows.iter().filter_map(|m| m.proved).collect();
        let worst = p.iter().copied().fold(0.0, f64::max);
        format!("/proved mean {:.4} worst {worst:.4}", mean(p.into_iter()))
    } else {
        "/proved -".to_string()
    };
    format!(
        "{side:>2}×{side:<2} 90° = {label:<6} /LP mean {lp:.4} worst {worst:.4}  {proved}  \
         plan {:.0} ms  (one start: /LP {one:.4}, {:.0} ms; ours / it {:.4})",
        mean(rows.iter().map(|m| m.ms)),
        mean(rows.iter().map(|m| m.one_start_ms)),
        lp / one
    )
}

fn main() {
    let optima = proved();
    let examples = example_bounds();
    println!("== example maps, paper model, 8-neighbourhood ==");
    header();
    for name in
        ["rect2x4", "rect3x6", "rect4x8", "rect5x10", "area1", "area2", "area3", "area4", "campus"]
    {
        let path = format!("{}/config/examples/{name}.txt", env!("CARGO_MANIFEST_DIR"));
        let a = area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("loads");
        measure(name, &a, EnergyModel::PAPER, examples.get(name));
    }
    println!();
    println!("== campus-like grids with holes, 4-neighbourhood, seeds 1..=4 ==");
    header();
    let mut summary = Vec::new();
    for (label, moves) in
        [("paper", 90.0 * EnergyModel::PAPER_GAMMA / 1.164), ("5", 5.0), ("50", 50.0)]
    {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, gamma_for(moves)).expect("a model");
        for side in [12u32, 20, 28, 38] {
            let mut rows = Vec::new();
            for seed in 1..=4u64 {
                let text = campus_map(seed, side, side);
                let a = parse_ascii("campus", &text, 10.0, Neighbourhood::Four).expect("parses");
                let name = format!("{side}x{side} s{seed} 90°={label}");
                rows.push(measure(&name, &a, model, optima.get(&(side, seed, label.to_string()))));
            }
            summary.push(summary_line(side, label, &rows));
        }
    }
    println!();
    println!("== tour / bounds by size and ratio (LKH-D, default budget) ==");
    for s in summary {
        println!("{s}");
    }
}
