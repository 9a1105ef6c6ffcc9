//! Onboard replanning: 200 remaining cells of a drone's campus region,
//! planned as an open path from the drone's next waypoint home with the
//! daemon's onboard budget (15 ms, 1 kick per cell) started from the rest of
//! the old plan (as the daemon does), against the same budget from scratch,
//! full LKH-D (3 kicks per cell, no time limit) in the same run, and flying
//! on with the old plan. The remainder is priced with the refitted model
//! (λ = 0.10, γ = 0.02) after a ground plan made with the paper's.
//! `cargo bench --bench replan`.

use eecpp::area::{self, Dir, LatLon, LoadOptions, LocalFrame};
use eecpp::energy::{EnergyModel, evaluate_polyline};
use eecpp::mission::MissionSettings;
use eecpp::plan::replan::{order_along, plan_remaining};
use eecpp::plan::{
    Algo, Assignment, FleetOptions, LkhdOptions, SolveOptions, plan_fleet, spread_homes,
};
use std::time::Instant;

const REMAINING: usize = 200;
const RUNS: u64 = 15;

fn main() {
    let path = format!("{}/config/examples/campus.txt", env!("CARGO_MANIFEST_DIR"));
    let mut area =
        area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("campus loads");
    area.grid = area.grid.clone().georeferenced(
        0.0,
        f64::from(area.grid.rows()) * area.grid.cell_m(),
        Some(LocalFrame::new(LatLon { lat: 43.0, lon: -78.79 })),
    );
    let g = &area.grid;
    let homes = spread_homes(g, area.starts[0], 10);
    let fleet = plan_fleet(g, &homes, EnergyModel::PAPER, &FleetOptions::default(), &mut |_| {})
        .expect("fleet plans");
    let truth = EnergyModel::new(0.10, 0.02).expect("model");
    println!(
        "campus, 10 drones; each drone has flown its ground plan (paper model) until {REMAINING} of its cells remain,"
    );
    println!(
        "then replans them with λ = 0.10, γ = 0.02 ({RUNS} seeds each; times are wall clock here)"
    );
    println!(
        "{:>5} {:>6} | {:>24} | {:>17} | {:>20} | {:>10} | {:>8} {:>8}",
        "drone",
        "region",
        "onboard: ms med/max, kJ",
        "cold: ms med, kJ",
        "full LKH-D: ms, kJ",
        "old plan kJ",
        "on/full",
        "on/old"
    );
    let mut all_ms = Vec::new();
    for (k, d) in fleet.drones.iter().enumerate().take(5) {
        if d.region.len() <= REMAINING + 10 {
            continue;
        }
        let file = Assignment::for_drone(
            g,
            "campus",
            k + 1,
            d.home,
            &d.region,
            &MissionSettings::default(),
            EnergyModel::PAPER,
        )
        .expect("geo-referenced");
        let a = Assignment::parse("campus", &serde_json::to_string(&file).expect("json"))
            .expect("assignment");
        // Walk the ground plan until REMAINING region cells are left.
        let path = &d.solution.path;
        let mut covered = vec![false; g.len()];
        let mut count = 0;
        let mut i = 0;
        while i + 1 < path.len() && d.region.len() - count > REMAINING {
            if !covered[path[i] as usize] && a.region.binary_search(&path[i]).is_ok() {
                covered[path[i] as usize] = true;
                count += 1;
            }
            i += 1;
        }
        let anchor = path[i];
        let (p, q) = (g.centre_m(path[i - 1]), g.centre_m(anchor));
        let heading = Dir::nearest(q.0 - p.0, q.1 - p.1);
        let targets: Vec<u32> =
            a.region.iter().copied().filter(|&c| !covered[c as usize] && c != anchor).collect();
        let old: Vec<(f64, f64)> = path[i..].iter().map(|&c| g.centre_m(c)).collect();
        let hv = heading.map(|h| h.unit_en());
        let old_kj = evaluate_polyline(&old, hv, &truth).energy_kj;

        let onboard = |seed: u64| SolveOptions {
            algo: Algo::Lkhd,
            lkhd: LkhdOptions {
                seed,
                kicks: Some(targets.len()),
                time_limit: Some(std::time::Duration::from_millis(15)),
                ..LkhdOptions::default()
            },
            dls_depth: 2,
        };
        let warm = order_along(&path[i..], anchor, &targets);
        let mut ms = Vec::new();
        let mut kj = Vec::new();
        let (mut cold_ms, mut cold_kj) = (Vec::new(), Vec::new());
        for seed in 1..=RUNS {
            let t = Instant::now();
            let s = plan_remaining(
                &a,
                &targets,
                anchor,
                heading,
                truth,
                &onboard(seed),
                Some(warm.clone()),
            )
            .expect("onboard plan");
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            kj.push(s.stats.energy_kj);
            let t = Instant::now();
            let c = plan_remaining(&a, &targets, anchor, heading, truth, &onboard(seed), None)
                .expect("cold plan");
            cold_ms.push(t.elapsed().as_secs_f64() * 1e3);
            cold_kj.push(c.stats.energy_kj);
        }
        cold_ms.sort_by(f64::total_cmp);
        let cold_mean = cold_kj.iter().sum::<f64>() / cold_kj.len() as f64;
        let t = Instant::now();
        let full = plan_remaining(
            &a,
            &targets,
            anchor,
            heading,
            truth,
            &SolveOptions { algo: Algo::Lkhd, ..SolveOptions::default() },
            None,
        )
        .expect("full plan");
        let full_ms = t.elapsed().as_secs_f64() * 1e3;
        ms.sort_by(f64::total_cmp);
        let med = ms[ms.len() / 2];
        let max = ms[ms.len() - 1];
        let mean_kj = kj.iter().sum::<f64>() / kj.len() as f64;
        all_ms.extend_from_slice(&ms);
        println!(
            "{:>5} {:>6} | {:>6.1} / {:>5.1} {:>9.1} | {:>6.1} {:>9.1} | {:>8.1} {:>10.1} | {:>10.1} | {:>8.3} {:>8.3}",
            k + 1,
            d.region.len(),
            med,
            max,
            mean_kj,
            cold_ms[cold_ms.len() / 2],
            cold_mean,
            full_ms,
            full.stats.energy_kj,
            old_kj,
            mean_kj / full.stats.energy_kj,
            mean_kj / old_kj
        );
    }
    all_ms.sort_by(f64::total_cmp);
    if !all_ms.is_empty() {
        println!(
            "onboard replans of {REMAINING} cells: median {:.1} ms, 95th percentile {:.1} ms, max {:.1} ms over {} runs",
            all_ms[all_ms.len() / 2],
            all_ms[(all_ms.len() * 95 / 100).min(all_ms.len() - 1)],
            all_ms[all_ms.len() - 1],
            all_ms.len()
        );
    }
}
