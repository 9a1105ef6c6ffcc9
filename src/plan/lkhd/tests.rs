//! The long Or-opt segments on a large turn-dominated map.

use super::LONG_SEGMENT_MIN_TOUR;
use crate::area::{Neighbourhood, campus_map, parse_ascii};
use crate::energy::EnergyModel;
use crate::plan::{Algo, LkhdOptions, Problem, SolveOptions, solve};

/// Energy of the 38×38 map with holes of `seed` at 50 moves per 90°,
/// 1,500 kicks, with or without the long segments.
fn energy(seed: u64, long_segments: bool) -> f64 {
    let gamma = 50.0 * EnergyModel::PAPER.lambda_kj_per_m * 10.0 / 90.0;
    let model = EnergyModel::new(EnergyModel::PAPER_LAMBDA, gamma).expect("a model");
    let area =
        parse_ascii("holes", &campus_map(seed, 38, 38), 10.0, Neighbourhood::Four).expect("a map");
    assert!(area.grid.free_count() >= LONG_SEGMENT_MIN_TOUR, "the map is large enough");
    let p = Problem::closed_tour(&area.grid, area.starts[0], model).expect("a problem");
    let lkhd = LkhdOptions { kicks: Some(1_500), long_segments, ..LkhdOptions::default() };
    solve(&p, &SolveOptions { algo: Algo::Lkhd, lkhd, dls_depth: 6 })
        .expect("a tour")
        .stats
        .energy_kj
}

#[test]
fn long_segments_lower_large_turn_dominated_tours() {
    let with: f64 = (1..=3).map(|s| energy(s, true)).sum();
    let without: f64 = (1..=3).map(|s| energy(s, false)).sum();
    // Measured: 31,423 kJ against 32,122 kJ (−2.2 %).
    assert!(with < 0.99 * without, "with long segments {with:.2} kJ, without {without:.2} kJ");
}
