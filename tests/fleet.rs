//! Multi-drone planning: every cell assigned to exactly one drone, every
//! region contiguous, every tour valid, results independent of thread count,
//! a fair split on the campus map, and clear errors for impossible fleets.

mod common;

use eecpp::area::{self, CellId, Dir, Grid, LoadOptions, Neighbourhood, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::plan::{
    FleetOptions, FleetPlan, LkhdOptions, PlanError, SolveOptions, Split, edge_homes, plan_fleet,
    random_homes, spread_homes,
};
use proptest::prelude::*;
use std::collections::VecDeque;

fn fast_opts(threads: usize) -> FleetOptions {
    FleetOptions {
        tours: SolveOptions {
            lkhd: LkhdOptions { kicks: Some(40), ..LkhdOptions::default() },
            ..SolveOptions::default()
        },
        threads,
        max_rounds: 60,
        polish_rounds: 3,
        ..FleetOptions::default()
    }
}

fn campus() -> area::Area {
    area::load(std::path::Path::new("config/examples/campus.txt"), &LoadOptions::default()).unwrap()
}

fn four_connected(g: &Grid, region: &[CellId]) -> bool {
    if region.is_empty() {
        return true;
    }
    let mut inside = vec![false; g.len()];
    for &c in region {
        inside[c as usize] = true;
    }
    let mut seen = vec![false; g.len()];
    let mut q = VecDeque::from([region[0]]);
    seen[region[0] as usize] = true;
    let mut n = 0;
    while let Some(c) = q.pop_front() {
        n += 1;
        for d in [Dir::E, Dir::N, Dir::W, Dir::S] {
            if let Some(x) = g.step(&inside, c, d)
                && !seen[x as usize]
            {
                seen[x as usize] = true;
                q.push_back(x);
            }
        }
    }
    n == region.len()
}

fn check_fleet(g: &Grid, homes: &[CellId], plan: &FleetPlan, contiguous: bool) {
    let mut owner = vec![usize::MAX; g.len()];
    for (k, d) in plan.drones.iter().enumerate() {
        assert_eq!(d.home, homes[k]);
        for &c in &d.region {
            assert!(g.is_free(c));
            assert_eq!(owner[c as usize], usize::MAX, "cell {} in two regions", g.cell(c));
            owner[c as usize] = k;
        }
        if contiguous {
            assert!(four_connected(g, &d.region), "drone {k}'s region is not contiguous");
        }
        // The tour starts and ends at the drone's home and covers its region.
        let path = &d.solution.path;
        assert_eq!(path.first(), Some(&d.home));
        assert_eq!(path.last(), Some(&d.home));
        let mut seen = vec![false; g.len()];
        for &c in path {
            assert!(g.is_free(c));
            seen[c as usize] = true;
        }
        assert!(d.region.iter().all(|&c| seen[c as usize]), "drone {k} misses a cell");
    }
    for c in g.free_cells() {
        assert_ne!(owner[c as usize], usize::MAX, "cell {} assigned to nobody", g.cell(c));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn every_cell_once_regions_contiguous(
        seed in 0u64..10_000,
        rows in 3u32..12,
        cols in 3u32..14,
        pct in 0u32..25,
        drones in 1usize..6,
        shared in proptest::bool::weighted(0.2),
    ) {
        let (g, start) = common::random_map(seed, rows, cols, pct, Neighbourhood::Eight);
        prop_assume!(g.free_count() >= drones);
        let homes = if shared { vec![start; drones] } else { spread_homes(&g, start, drones) };
        prop_assume!(homes.len() == drones);
        let plan = plan_fleet(&g, &homes, EnergyModel::PAPER, &fast_opts(2), &mut |_| {}).unwrap();
        check_fleet(&g, &homes, &plan, true);
        // The thread count changes nothing.
        let again = plan_fleet(&g, &homes, EnergyModel::PAPER, &fast_opts(1), &mut |_| {}).unwrap();
        prop_assert_eq!(plan.energies(), again.energies());
        let regions: Vec<_> = plan.drones.iter().map(|d| d.region.clone()).collect();
        let regions2: Vec<_> = again.drones.iter().map(|d| d.region.clone()).collect();
        prop_assert_eq!(regions, regions2);
    }
}

#[test]
fn reference_split_covers_everything_but_scatters() {
    let (g, start) = common::random_map(5, 10, 14, 10, Neighbourhood::Eight);
    let homes = spread_homes(&g, start, 4);
    let opts = FleetOptions { split: Split::MinMaxDistance, ..fast_opts(2) };
    let plan = plan_fleet(&g, &homes, EnergyModel::PAPER, &opts, &mut |_| {}).unwrap();
    check_fleet(&g, &homes, &plan, false);
}

#[test]
fn campus_twenty_drones_is_fair_and_beats_the_reference_split() {
    let area = campus();
    let g = &area.grid;
    let homes = spread_homes(g, area.starts[0], 20);
    let ours =
        plan_fleet(g, &homes, EnergyModel::PAPER, &FleetOptions::default(), &mut |_| {}).unwrap();
    check_fleet(g, &homes, &ours, true);
    // Measured 1.037.
    assert!(ours.imbalance() <= 1.05, "max/mean {}", ours.imbalance());
    let reference = FleetOptions { split: Split::MinMaxDistance, ..FleetOptions::default() };
    let theirs = plan_fleet(g, &homes, EnergyModel::PAPER, &reference, &mut |_| {}).unwrap();
    assert!(
        ours.max_kj() < 0.8 * theirs.max_kj(),
        "ours {} vs eq. 11 split {}",
        ours.max_kj(),
        theirs.max_kj()
    );
}

#[test]
fn a_team_from_one_launch_point_shares_the_work() {
    // Twelve drones from the campus's corner launch cell: growing every
    // region from that one cell boxed most drones in with a cell or two
    // (max/mean 1.80, max 935 kJ before the seeds were spread).
    let area = campus();
    let g = &area.grid;
    let homes = vec![area.starts[0]; 12];
    let plan =
        plan_fleet(g, &homes, EnergyModel::PAPER, &FleetOptions::default(), &mut |_| {}).unwrap();
    check_fleet(g, &homes, &plan, true);
    // Measured 1.035.
    assert!(plan.imbalance() <= 1.05, "max/mean {}", plan.imbalance());
    let smallest = plan.drones.iter().map(|d| d.region.len()).min().unwrap_or(0);
    assert!(smallest >= g.free_count() / 12 / 4, "a drone covers only {smallest} cells");
}

#[test]
fn awkward_launch_points_still_share_the_work_fairly() {
    // Twenty drones along two opposite edges, and at random cells (seed 7,
    // six of them crowding the north): growing regions around the launch
    // points alone gave max/mean 1.185 and 1.341 (a drone boxed in with 69
    // cells); measured 1.060 and 1.042 with regions away from home, 1.025
    // and 1.022 with final transfers judged on full tours (the goal: 1.05).
    let area = campus();
    let g = &area.grid;
    let fair = g.free_count() / 20;
    for homes in [edge_homes(g, 20), random_homes(g, 20, 7)] {
        let plan = plan_fleet(g, &homes, EnergyModel::PAPER, &FleetOptions::default(), &mut |_| {})
            .unwrap();
        check_fleet(g, &homes, &plan, true);
        assert!(plan.imbalance() <= 1.05, "max/mean {}", plan.imbalance());
        let smallest = plan.drones.iter().map(|d| d.region.len()).min().unwrap_or(0);
        assert!(smallest >= fair * 2 / 3, "a drone covers only {smallest} cells");
    }
}

#[test]
fn impossible_fleets_are_refused() {
    let a = parse_ascii("t", "S..\n.#.\n", 10.0, Neighbourhood::Eight).unwrap();
    let g = &a.grid;
    let too_many =
        plan_fleet(g, &[0, 1, 2, 3, 5, 5], EnergyModel::PAPER, &fast_opts(1), &mut |_| {})
            .unwrap_err();
    assert!(too_many.to_string().contains("6 drones but only 5 free cells"), "{too_many}");
    let on_wall =
        plan_fleet(g, &[0, 4], EnergyModel::PAPER, &fast_opts(1), &mut |_| {}).unwrap_err();
    assert!(matches!(on_wall, PlanError::BadCell { .. }), "{on_wall}");
    let split = parse_ascii("t", "S.#..\n..#..\n", 10.0, Neighbourhood::Eight).unwrap();
    let lost =
        plan_fleet(&split.grid, &[0], EnergyModel::PAPER, &fast_opts(1), &mut |_| {}).unwrap_err();
    assert!(matches!(lost, PlanError::Unreachable { count: 4, .. }), "{lost}");
    // …but a split area with a drone in each part is fine.
    let both =
        plan_fleet(&split.grid, &[0, 4], EnergyModel::PAPER, &fast_opts(1), &mut |_| {}).unwrap();
    check_fleet(&split.grid, &[0, 4], &both, true);
}
