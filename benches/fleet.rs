//! The multi-drone benchmark after the paper's Fig. 10: the campus map
//! (3,251 cells) split among 5, 10, 15 and 20 drones launched from spread
//! points. For each fleet: the max and mean drone energy and plan time with
//! LKH-D tours, the same with the turn-blind planner (the paper's LKH), and
//! with the reference's distance-only split (eq. 11, scattered regions).
//! Then the same fleets launched together from the S cell alone (a team
//! sharing one launch spot: transit to the far regions is part of the cost).
//! `cargo bench --bench fleet`.

use eecpp::area::{self, LoadOptions};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, FleetOptions, FleetPlan, SolveOptions, Split, plan_fleet, spread_homes};

fn run(grid: &eecpp::area::Grid, homes: &[u32], algo: Algo, split: Split) -> FleetPlan {
    let opts = FleetOptions {
        tours: SolveOptions { algo, ..SolveOptions::default() },
        split,
        ..FleetOptions::default()
    };
    plan_fleet(grid, homes, EnergyModel::PAPER, &opts, &mut |_| {}).expect("fleet plans")
}

fn main() {
    let path = format!("{}/config/examples/campus.txt", env!("CARGO_MANIFEST_DIR"));
    let area =
        area::load(std::path::Path::new(&path), &LoadOptions::default()).expect("campus loads");
    let g = &area.grid;
    println!(
        "campus: {}×{} cells, {} free; homes spread from the S cell; {} threads",
        g.rows(),
        g.cols(),
        g.free_count(),
        FleetOptions::default().threads
    );
    println!(
        "{:>6} | {:>28} | {:>28} | {:>28} | {:>9} {:>9}",
        "drones",
        "LKH-D: max / mean kJ, time",
        "LKH (turn-blind)",
        "eq.11 split + LKH-D",
        "LKH-D/LKH",
        "ours/eq11"
    );
    let sizes: Vec<usize> = match std::env::var("FLEET_SIZES") {
        Ok(v) => v
            .split(',')
            .map(|s| {
                s.trim().parse().expect("FLEET_SIZES is a comma-separated list of drone counts")
            })
            .collect(),
        Err(_) => vec![5, 10, 15, 20],
    };
    for &k in &sizes {
        let homes = spread_homes(g, area.starts[0], k);
        let ours = run(g, &homes, Algo::Lkhd, Split::Grow);
        let blind = run(g, &homes, Algo::Lkh, Split::Grow);
        let eq11 = run(g, &homes, Algo::Lkhd, Split::MinMaxDistance);
        let cell = |p: &FleetPlan| {
            format!("{:>8.1} / {:>7.1} {:>6.2} s", p.max_kj(), p.mean_kj(), p.runtime.as_secs_f64())
        };
        println!(
            "{k:>6} | {} | {} | {} | {:>9.3} {:>9.3}   (max/mean {:.3}; {} transfers in {} rounds)",
            cell(&ours),
            cell(&blind),
            cell(&eq11),
            ours.max_kj() / blind.max_kj(),
            ours.max_kj() / eq11.max_kj(),
            ours.imbalance(),
            ours.transfers,
            ours.rounds
        );
    }
    println!("\nall drones from the S cell {}:", g.cell(area.starts[0]));
    println!(
        "{:>6} | {:>28} | {:>8} {:>8}",
        "drones", "LKH-D: max / mean kJ, time", "max/mean", "cells"
    );
    for &k in &sizes {
        let homes = vec![area.starts[0]; k];
        let p = run(g, &homes, Algo::Lkhd, Split::Grow);
        let (lo, hi) = p
            .drones
            .iter()
            .fold((usize::MAX, 0), |(lo, hi), d| (lo.min(d.region.len()), hi.max(d.region.len())));
        println!(
            "{k:>6} | {:>8.1} / {:>7.1} {:>6.2} s | {:>8.3} {lo}–{hi}",
            p.max_kj(),
            p.mean_kj(),
            p.runtime.as_secs_f64(),
            p.imbalance()
        );
    }
}
