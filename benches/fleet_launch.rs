//! Fleet balance from awkward launch points: the campus map (3,251 cells)
//! split among 20 drones launching (a) all from the S cell, (b) along the
//! west and east edges, (c) from seeded random free cells, and (d) spread
//! over the map for reference. For each: max/mean of the final tours'
//! energies, the max, plan time, the smallest and largest region, with our
//! chain transfers and, as the baseline in the same run, with transfers
//! between neighbouring pairs only. `cargo bench --bench fleet_launch`;
//! `FLEET_DRONES=K` and `FLEET_SEEDS=7,8,…` change the fleet and the random
//! layouts; `FLEET_DETAIL=1` lists every drone.

use eecpp::area::{self, Grid, LoadOptions};
use eecpp::energy::EnergyModel;
use eecpp::plan::{FleetOptions, FleetPlan, edge_homes, plan_fleet, random_homes, spread_homes};

fn run(grid: &Grid, homes: &[u32], chain: usize) -> FleetPlan {
    let opts = FleetOptions { max_chain: chain, ..FleetOptions::default() };
    plan_fleet(grid, homes, EnergyModel::PAPER, &opts, &mut |_| {}).expect("fleet plans")
}

fn row(label: &str, p: &FleetPlan, base: &FleetPlan) {
    let (lo, hi) = p
        .drones
        .iter()
        .fold((usize::MAX, 0), |(lo, hi), d| (lo.min(d.region.len()), hi.max(d.region.len())));
    println!(
        "{label:<22} | {:>8.3} {:>8.1} {:>6.2} s {:>4}–{:<4} {:>3}/{:<4} | {:>8.3} {:>8.1} {:>6.2} s | {:>7.3}",
        p.imbalance(),
        p.max_kj(),
        p.runtime.as_secs_f64(),
        lo,
        hi,
        p.transfers,
        p.rounds,
        base.imbalance(),
        base.max_kj(),
        base.runtime.as_secs_f64(),
        p.max_kj() / base.max_kj(),
    );
}

/// Per drone: launch cell, cells, energy, and whether it launches inside its region.
fn detail(g: &Grid, p: &FleetPlan) {
    for (i, d) in p.drones.iter().enumerate() {
        let inside = d.region.binary_search(&d.home).is_ok();
        println!(
            "    drone {i:>2} at {} {:>4} cells {:>7.1} kJ{}",
            g.cell(d.home),
            d.region.len(),
            d.solution.stats.energy_kj,
            if inside { "" } else { "  (launches outside its region)" }
        );
    }
}

fn main() {
    let path = format!("{}/config/examples/campus.txt", env!("CARGO_MANIFEST_DIR"));
    let area =
        area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("campus loads");
    let g = &area.grid;
    let k: usize = std::env::var("FLEET_DRONES")
        .ok()
        .map(|v| v.trim().parse().expect("FLEET_DRONES is a drone count"))
        .unwrap_or(20);
    let seeds: Vec<u64> = std::env::var("FLEET_SEEDS")
        .ok()
        .map(|v| {
            v.split(',')
                .map(|s| s.trim().parse().expect("FLEET_SEEDS is a list of seeds"))
                .collect()
        })
        .unwrap_or_else(|| vec![7]);
    println!(
        "campus: {} free cells, {k} drones, {} threads; goal max/mean ≤ 1.05 in ≤ 3 s",
        g.free_count(),
        FleetOptions::default().threads
    );
    let chain = FleetOptions::default().max_chain;
    println!(
        "{:<22} | {:>8} {:>8} {:>8} {:>9} {:>8} | {:>8} {:>8} {:>8} | {:>7}",
        "launch points",
        "max/mean",
        "max kJ",
        "time",
        "cells",
        "moves",
        "pairs:",
        "max kJ",
        "time",
        "max/base"
    );
    let mut layouts: Vec<(String, Vec<u32>)> = vec![
        ("(a) one shared point".into(), vec![area.starts[0]; k]),
        ("(b) two opposite edges".into(), edge_homes(g, k)),
    ];
    for s in seeds {
        layouts.push((format!("(c) random, seed {s}"), random_homes(g, k, s)));
    }
    layouts.push(("(d) spread".into(), spread_homes(g, area.starts[0], k)));
    for (label, homes) in layouts {
        let ours = run(g, &homes, chain);
        let base = run(g, &homes, 1);
        row(&label, &ours, &base);
        if std::env::var_os("FLEET_DETAIL").is_some() {
            detail(g, &ours);
        }
    }
    println!(
        "moves: transfers kept / tried; pairs: transfers between neighbours only (max_chain 1)"
    );
}
