//! The planner benchmark: the paper's Fig. 6 (rectangles), Fig. 8 / Table I
//! (8×15 maps with obstacles) and a ≥ 3,000-cell map, with every planner
//! measured in the same run and the ratios printed. `cargo bench --bench planner`.

use eecpp::area::{self, Area, LoadOptions};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, MAX_EXACT_CELLS, Problem, Solution, SolveOptions, solve};
use std::process::Command;
use std::time::Duration;

fn load(name: &str) -> Area {
    let path = format!("{}/config/examples/{name}.txt", env!("CARGO_MANIFEST_DIR"));
    area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("example map loads")
}

fn run(area: &Area, algo: Algo, seed: u64) -> Solution {
    let p = Problem::closed_tour(&area.grid, area.starts[0], EnergyModel::PAPER).expect("problem");
    let opts =
        SolveOptions { algo, lkhd: LkhdOptions { seed, ..LkhdOptions::default() }, dls_depth: 6 };
    solve(&p, &opts).expect("plans")
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

const SEEDS: u64 = 9;

fn row(name: &str, s: &Solution, time: f64, extra: &str) {
    println!(
        "{name:<8} {:>10.2} {:>10.1} {:>8.0} {:>6} {:>10.2} {extra}",
        s.stats.energy_kj,
        s.stats.distance_m,
        s.stats.turn_deg,
        s.order.len(),
        time
    );
}

type Summary = Vec<(String, f64, f64, Option<f64>, Vec<f64>)>;

fn table(maps: &[&str]) -> Summary {
    let mut summary = Vec::new();
    for name in maps {
        let area = load(name);
        println!(
            "\n== {name}: {}×{} cells, {} free",
            area.grid.rows(),
            area.grid.cols(),
            area.grid.free_count()
        );
        println!(
            "{:<8} {:>10} {:>10} {:>8} {:>6} {:>10}",
            "algo", "energy kJ", "dist m", "turn °", "cells", "time ms"
        );
        let raster = run(&area, Algo::Raster, 1);
        row("raster", &raster, ms(raster.runtime), "");
        let dls = run(&area, Algo::Dls, 1);
        row("dls", &dls, ms(dls.runtime), "(depth 6)");
        let lkh = run(&area, Algo::Lkh, 1);
        row("lkh", &lkh, ms(lkh.runtime), "(turn-blind search, charged with turns)");
        let runs: Vec<Solution> = (1..=SEEDS).map(|s| run(&area, Algo::Lkhd, s)).collect();
        let ttb = median(runs.iter().map(|s| ms(s.time_to_best)).collect());
        let total = median(runs.iter().map(|s| ms(s.runtime)).collect());
        let best = runs.iter().map(|s| s.stats.energy_kj).fold(f64::INFINITY, f64::min);
        let mean = runs.iter().map(|s| s.stats.energy_kj).sum::<f64>() / runs.len() as f64;
        row(
            "lkhd",
            &runs[0],
            ttb,
            &format!(
                "(seed 1; median over {SEEDS} seeds: best found at {ttb:.1} ms, run {total:.1} ms; energy mean {mean:.2}, best {best:.2})"
            ),
        );
        let exact = (area.grid.free_count() <= MAX_EXACT_CELLS).then(|| run(&area, Algo::Exact, 1));
        if let Some(x) = &exact {
            row("exact", x, ms(x.runtime), "(Held–Karp optimum)");
        } else {
            println!("{:<8} {:>10}", "exact", "— (more than 18 cells)");
        }
        let l = runs[0].stats.energy_kj;
        print!(
            "ratios: lkhd/raster {:.3} (−{:.1} %)  lkhd/dls {:.3}  lkhd/lkh {:.3}",
            l / raster.stats.energy_kj,
            100.0 * (1.0 - l / raster.stats.energy_kj),
            l / dls.stats.energy_kj,
            l / lkh.stats.energy_kj
        );
        if let Some(x) = &exact {
            print!("  lkhd/exact {:.4}", l / x.stats.energy_kj);
        }
        println!();
        summary.push((
            name.to_string(),
            l / raster.stats.energy_kj,
            l / dls.stats.energy_kj,
            exact.map(|x| l / x.stats.energy_kj),
            runs.iter().map(|s| ms(s.time_to_best)).collect(),
        ));
    }
    summary
}

fn main() {
    println!(
        "eecpp planner benchmark (λ = {} kJ/m, γ = {} kJ/deg, 10 m cells)",
        EnergyModel::PAPER_LAMBDA,
        EnergyModel::PAPER_GAMMA
    );
    println!("\n### Rectangles without obstacles (paper Fig. 6)");
    table(&["rect2x4", "rect3x6", "rect4x8", "rect5x10"]);
    println!("\n### 8×15 maps with obstacles (paper Fig. 8, Table I)");
    let s = table(&["area1", "area2", "area3", "area4"]);
    let ttbs: Vec<f64> = s.iter().flat_map(|r| r.4.iter().copied()).collect();
    let runs = ttbs.len();
    println!(
        "\nobstacle maps: LKH-D better than raster by {} %; median time to best over all {runs} runs {:.1} ms",
        s.iter().map(|r| format!("{:.1}", 100.0 * (1.0 - r.1))).collect::<Vec<_>>().join(" / "),
        median(ttbs)
    );

    println!("\n### Large map (campus.txt) — LKH-D time and memory, in a child process");
    let exe = env!("CARGO_BIN_EXE_eecpp");
    let map = format!("{}/config/examples/campus.txt", env!("CARGO_MANIFEST_DIR"));
    for algo in ["raster", "lkh", "lkhd"] {
        let out = Command::new(exe)
            .args(["plan", "--map", &map, "--algo", algo, "--json"])
            .output()
            .expect("runs eecpp");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
        let d = &doc["drones"][0];
        println!(
            "{algo:<8} cells {:>5}  energy {:>9.2} kJ  time {:>7.1} ms (best at {:>7.1} ms)  peak RSS {:>6} KB",
            d["cells"],
            d["energy_kj"].as_f64().unwrap_or(f64::NAN),
            d["runtime_ms"].as_f64().unwrap_or(f64::NAN),
            d["time_to_best_ms"].as_f64().unwrap_or(f64::NAN),
            doc["peak_rss_kb"]
        );
    }

    // The same map in the 4-neighbourhood where turns cost more: the
    // ground's "about a second" for ≤ 3,500 cells, with the raster sweep of
    // the same run as the baseline.
    println!("\n### campus.txt, 4-neighbourhood — a 90° turn worth 1.34 (paper), 5 and 50 moves");
    for (label, moves) in [("paper", None), ("5", Some(5.0)), ("50", Some(50.0))] {
        let gamma = moves.map_or(EnergyModel::PAPER.gamma_kj_per_deg, |m: f64| {
            m * EnergyModel::PAPER.lambda_kj_per_m * 10.0 / 90.0
        });
        let mut energy = [f64::NAN; 2];
        let mut time = f64::NAN;
        for (i, algo) in ["raster", "lkhd"].into_iter().enumerate() {
            let out = Command::new(exe)
                .args(["plan", "--map", &map, "--algo", algo, "--neighbourhood", "4", "--json"])
                .args(["--gamma", &gamma.to_string()])
                .output()
                .expect("runs eecpp");
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
            energy[i] = doc["drones"][0]["energy_kj"].as_f64().unwrap_or(f64::NAN);
            time = doc["drones"][0]["runtime_ms"].as_f64().unwrap_or(f64::NAN);
        }
        println!(
            "90° = {label:<5}  raster {:>9.2} kJ  lkhd {:>9.2} kJ  lkhd/raster {:.3}  lkhd time {:>7.1} ms",
            energy[0],
            energy[1],
            energy[1] / energy[0],
            time
        );
    }
}
