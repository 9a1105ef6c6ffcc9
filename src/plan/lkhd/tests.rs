//! Or-opt's long segments and its turn-aware gap test on a large
//! turn-dominated map.

use super::LONG_SEGMENT_MIN_TOUR;
use crate::area::{Neighbourhood, campus_map, parse_ascii};
use crate::energy::EnergyModel;
use crate::plan::{Algo, LkhdOptions, Problem, SolveOptions, solve};

/// Energy and moves evaluated on the 38×38 map with holes of `seed` at 50
/// moves per 90°, 1,500 kicks, with these switches.
fn search(seed: u64, long_segments: bool, turn_aware_gap: bool) -> (f64, u64) {
    let gamma = 50.0 * EnergyModel::PAPER.lambda_kj_per_m * 10.0 / 90.0;
    let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, gamma).expect("a model");
    let area =
        parse_ascii("holes", &campus_map(seed, 38, 38), 10.0, Neighbourhood::Four).expect("a map");
    assert!(area.grid.free_count() >= LONG_SEGMENT_MIN_TOUR, "the map is large enough");
    let p = Problem::closed_tour(&area.grid, area.starts[0], model).expect("a problem");
    assert!(p.turn_dominated());
    let lkhd =
        LkhdOptions { kicks: Some(1_500), long_segments, turn_aware_gap, ..LkhdOptions::default() };
    let s = solve(&p, &SolveOptions { algo: Algo::Lkhd, lkhd, dls_depth: 6 }).expect("a tour");
    (s.stats.energy_kj, s.search.map_or(0, |x| x.evaluations))
}

/// The sums over seeds 1–3 of [`search`]'s energy and evaluations.
fn three_maps(long_segments: bool, turn_aware_gap: bool) -> (f64, u64) {
    (1..=3)
        .map(|s| search(s, long_segments, turn_aware_gap))
        .fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

#[test]
fn long_segments_lower_large_turn_dominated_tours() {
    let (with, _) = three_maps(true, true);
    let (without, _) = three_maps(false, true);
    // Measured: 31,044 kJ against 31,100 kJ (−0.18 %) since the LP-guided
    // start also walks the LP's trails; 31,826 against 31,980 kJ (−0.5 %)
    // from its lanes and moves; 31,456 against 32,254 kJ (−2.5 %) from its
    // lanes alone: the better the start, the less long segments repair.
    assert!(with < 0.999 * without, "with long segments {with:.2} kJ, without {without:.2} kJ");
}

#[test]
fn the_turn_aware_gap_test_evaluates_fewer_moves_for_as_good_tours() {
    let (on_kj, on_moves) = three_maps(true, true);
    let (off_kj, off_moves) = three_maps(true, false);
    // Measured from the LP lanes start alone (before the paths start):
    // 31,456 kJ from 1.10 M moves against 31,423 kJ from 2.67 M.
    assert!(
        (on_moves as f64) < 0.7 * off_moves as f64,
        "{on_moves} moves evaluated with the test, {off_moves} without"
    );
    assert!(on_kj < 1.01 * off_kj, "{on_kj:.2} kJ with the test, {off_kj:.2} kJ without");
}
