//! How far LKH-D's tours are from the LP lower bound (`plan::lower_bound`):
//! the example maps, then seeded campus-like grids with holes of 100 to
//! 1,100 cells at three turn/move ratios (the paper's, 5 and 50 moves per
//! 90°), in the 4-neighbourhood, each plan at the default budget.
//! Prints energy / bound and both times per map, and the mean per size and
//! ratio; the same plan without the lane start (`lane_start: false`, the
//! look-ahead start alone) is the baseline measured in the same run.
//! `cargo bench --bench bound`.

use eecpp::area::{self, Area, LoadOptions, Neighbourhood, campus_map, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, Problem, SolveOptions, lower_bound, solve};
use std::time::Instant;

/// γ for a 90° turn worth `moves` moves of 10 m at the paper's λ.
fn gamma_for(moves: f64) -> f64 {
    moves * EnergyModel::PAPER.lambda_kj_per_m * 10.0 / 90.0
}

/// (energy / bound, plan ms, bound ms, energy without the lane start / bound)
/// of one map and model.
fn measure(name: &str, area: &Area, model: EnergyModel) -> (f64, f64, f64, f64) {
    let p = Problem::closed_tour(&area.grid, area.starts[0], model).expect("a problem");
    let t = Instant::now();
    let opts = SolveOptions { algo: Algo::Lkhd, lkhd: LkhdOptions::default(), dls_depth: 6 };
    let s = solve(&p, &opts).expect("a tour");
    let plan_ms = t.elapsed().as_secs_f64() * 1e3;
    let lookahead_only = SolveOptions {
        lkhd: LkhdOptions { lane_start: false, ..LkhdOptions::default() },
        ..opts.clone()
    };
    let t = Instant::now();
    let old = solve(&p, &lookahead_only).expect("a tour").stats.energy_kj;
    let old_ms = t.elapsed().as_secs_f64() * 1e3;
    let b = lower_bound(&p).expect("a bound");
    let ratio = s.stats.energy_kj / b.kj;
    println!(
        "{name:<26} {:>5} {:>11.2} {:>11.2} {:>7.4} {:>9.0} {:>9.0} {:>8.4} {:>8.0}{}",
        area.grid.free_count(),
        s.stats.energy_kj,
        b.kj,
        ratio,
        plan_ms,
        b.solve_ms,
        old / b.kj,
        old_ms,
        if b.negative_reduced_costs > 0 { "  (dual not quite feasible)" } else { "" }
    );
    (ratio, plan_ms, b.solve_ms, old / b.kj)
}

fn header() {
    println!(
        "{:<26} {:>5} {:>11} {:>11} {:>7} {:>9} {:>9} {:>8} {:>8}",
        "map", "cells", "tour kJ", "bound kJ", "ratio", "plan ms", "LP ms", "no lanes", "its ms"
    );
}

fn main() {
    println!("== example maps, paper model, 8-neighbourhood ==");
    header();
    for name in
        ["rect2x4", "rect3x6", "rect4x8", "rect5x10", "area1", "area2", "area3", "area4", "campus"]
    {
        let path = format!("{}/config/examples/{name}.txt", env!("CARGO_MANIFEST_DIR"));
        let a = area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("loads");
        measure(name, &a, EnergyModel::PAPER);
    }
    println!();
    println!("== campus-like grids with holes, 4-neighbourhood, seeds 1..=4 ==");
    header();
    let mut summary = Vec::new();
    for (label, moves) in
        [("paper 1.34", 90.0 * EnergyModel::PAPER_GAMMA / 1.164), ("5", 5.0), ("50", 50.0)]
    {
        let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, gamma_for(moves)).expect("a model");
        for side in [12u32, 20, 28, 38] {
            let mut ratios = Vec::new();
            let mut times = Vec::new();
            let mut without = Vec::new();
            for seed in 1..=4u64 {
                let text = campus_map(seed, side, side);
                let a = parse_ascii("campus", &text, 10.0, Neighbourhood::Four).expect("parses");
                let name = format!("{side}x{side} s{seed} 90°={label}");
                let (r, plan_ms, _, old) = measure(&name, &a, model);
                ratios.push(r);
                times.push(plan_ms);
                without.push(old);
            }
            let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
            let worst = ratios.iter().copied().fold(0.0, f64::max);
            let t = times.iter().sum::<f64>() / times.len() as f64;
            let old = without.iter().sum::<f64>() / without.len() as f64;
            summary.push(format!(
                "{side:>2}×{side:<2} 90° = {label:<10} mean {mean:.4}  worst {worst:.4}  plan {t:.0} ms  \
                 (look-ahead start only: mean {old:.4}, ours / it {:.4})",
                mean / old
            ));
        }
    }
    println!();
    println!("== tour / bound by size and ratio (LKH-D, default budget) ==");
    for s in summary {
        println!("{s}");
    }
}
