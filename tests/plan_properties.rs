//! Properties every plan must have, on random maps, for every planner:
//! every free cell visited, every leg a legal move between free cells (no
//! obstacle crossed, no corner cut), the energy reported equal to the energy
//! recomputed here from the flown cells, and the same seed giving the same tour.

mod common;

use eecpp::area::{CellId, Grid, Neighbourhood};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, Problem, Solution, SolveOptions, solve};
use proptest::prelude::*;

/// Energy of a flown cell sequence computed from scratch: step lengths and
/// the angle between consecutive step directions, none charged at the start.
fn energy_from_cells(g: &Grid, path: &[CellId], model: &EnergyModel) -> f64 {
    let rc = |c: CellId| {
        let x = g.cell(c);
        (i64::from(x.row), i64::from(x.col))
    };
    let mut dist = 0.0;
    let mut turn = 0.0;
    let mut prev: Option<(i64, i64)> = None;
    for w in path.windows(2) {
        let (a, b) = (rc(w[0]), rc(w[1]));
        let d = (b.0 - a.0, b.1 - a.1);
        dist += ((d.0 * d.0 + d.1 * d.1) as f64).sqrt() * g.cell_m();
        if let Some(p) = prev {
            let dot = (p.0 * d.0 + p.1 * d.1) as f64;
            let cross = (p.0 * d.1 - p.1 * d.0) as f64;
            turn += cross.abs().atan2(dot).to_degrees();
        }
        prev = Some(d);
    }
    model.lambda_kj_per_m * dist + model.gamma_kj_per_deg * turn
}

fn check_solution(g: &Grid, start: CellId, sol: &Solution, model: &EnergyModel) {
    let path = &sol.path;
    assert_eq!(path.first(), Some(&start));
    assert_eq!(path.last(), Some(&start));
    for &c in path {
        assert!(g.is_free(c), "{:?} visits obstacle {:?}", sol.algo, g.cell(c));
    }
    for w in path.windows(2) {
        let (a, b) = (g.cell(w[0]), g.cell(w[1]));
        let dr = i64::from(b.row) - i64::from(a.row);
        let dc = i64::from(b.col) - i64::from(a.col);
        assert!(
            dr.abs() <= 1 && dc.abs() <= 1 && (dr, dc) != (0, 0),
            "leg {a} → {b} is not one step"
        );
        if dr != 0 && dc != 0 {
            assert_eq!(
                g.neighbourhood(),
                Neighbourhood::Eight,
                "diagonal leg in a 4-neighbourhood"
            );
            let side1 = g.id(eecpp::area::Cell { row: b.row, col: a.col }).unwrap();
            let side2 = g.id(eecpp::area::Cell { row: a.row, col: b.col }).unwrap();
            assert!(
                g.is_free(side1) && g.is_free(side2),
                "leg {a} → {b} cuts a corner past an obstacle"
            );
        }
    }
    let mut seen = vec![false; g.len()];
    for &c in path {
        seen[c as usize] = true;
    }
    for c in g.free_cells() {
        assert!(seen[c as usize], "{:?} misses {}", sol.algo, g.cell(c));
    }
    assert_eq!(sol.order.len(), g.free_count());
    let e = energy_from_cells(g, path, model);
    assert!(
        (e - sol.stats.energy_kj).abs() < 1e-9 * e.max(1.0),
        "{:?}: reported {} kJ, recomputed {e} kJ",
        sol.algo,
        sol.stats.energy_kj
    );
}

fn plan(p: &Problem, algo: Algo, seed: u64) -> Solution {
    let opts = SolveOptions {
        algo,
        lkhd: LkhdOptions { seed, kicks: Some(60), ..LkhdOptions::default() },
        dls_depth: 4,
    };
    solve(p, &opts).expect("a connected map always has a plan")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, ..ProptestConfig::default() })]

    #[test]
    fn every_planner_gives_valid_tours(
        seed in 0u64..100_000,
        rows in 1u32..10,
        cols in 2u32..14,
        pct in 0u32..35,
        four in proptest::bool::weighted(0.25),
    ) {
        let nb = if four { Neighbourhood::Four } else { Neighbourhood::Eight };
        let (g, start) = common::random_map(seed, rows, cols, pct, nb);
        prop_assume!(g.free_count() >= 1);
        let model = EnergyModel::PAPER;
        let p = Problem::closed_tour(&g, start, model).unwrap();
        for algo in [Algo::Lkhd, Algo::Lkh, Algo::Raster, Algo::Dls] {
            let sol = plan(&p, algo, seed);
            check_solution(&g, start, &sol, &model);
        }
        // Same seed, same tour.
        let a = plan(&p, Algo::Lkhd, seed);
        let b = plan(&p, Algo::Lkhd, seed);
        prop_assert_eq!(a.order, b.order);
    }
}

#[test]
fn lkhd_never_loses_to_its_baselines_on_obstacle_maps() {
    for seed in 0..15u64 {
        let (g, start) = common::random_map(seed, 8, 15, 15, Neighbourhood::Eight);
        let p = Problem::closed_tour(&g, start, EnergyModel::PAPER).unwrap();
        let lkhd = plan(&p, Algo::Lkhd, 1).stats.energy_kj;
        let raster = plan(&p, Algo::Raster, 1).stats.energy_kj;
        let dls = plan(&p, Algo::Dls, 1).stats.energy_kj;
        assert!(lkhd < raster, "seed {seed}: LKH-D {lkhd} vs raster {raster}");
        assert!(lkhd <= dls + 1e-9, "seed {seed}: LKH-D {lkhd} vs DLS {dls}");
    }
}

#[test]
fn the_search_stops_on_time_whatever_the_energy_scale() {
    // Energies a hundred million times the paper's (past what the CLI
    // accepts, built directly): rounding noise exceeds any absolute
    // threshold, and the search must still end, within its time budget.
    let g = eecpp::area::parse_ascii(
        "t",
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt"))
            .unwrap(),
        10.0,
        Neighbourhood::Eight,
    )
    .unwrap();
    let start = g.starts[0];
    let grid: &'static Grid = Box::leak(Box::new(g.grid));
    for (lambda, gamma) in [(1e8, 0.0173), (0.1164e8, 0.0173e8), (0.1164, 1e8)] {
        let model = EnergyModel { lambda_kj_per_m: lambda, gamma_kj_per_deg: gamma };
        let opts = SolveOptions {
            algo: Algo::Lkhd,
            lkhd: LkhdOptions {
                time_limit: Some(std::time::Duration::from_millis(300)),
                ..LkhdOptions::default()
            },
            dls_depth: 6,
        };
        // On a thread of its own: a search that never ends fails the test
        // (the thread is left behind) instead of hanging it.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let p = Problem::closed_tour(grid, start, model).unwrap();
            let _ = tx.send(solve(&p, &opts));
        });
        let sol = rx
            .recv_timeout(std::time::Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("λ {lambda}, γ {gamma}: the search did not end (a budget of 300 ms, waited 30 s)"))
            .unwrap();
        check_solution(grid, start, &sol, &model);
    }
}
