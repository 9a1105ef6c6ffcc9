//! LKH-D finds the proven optimum on every instance the exact solver can
//! finish: the paper's small rectangles and small maps with obstacles, in
//! both neighbourhoods, closed tours and open paths.

mod common;

use eecpp::area::{Dir, Grid, Neighbourhood, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, Problem, SolveOptions, solve};

fn solve_with(problem: &Problem, algo: Algo) -> f64 {
    let opts = SolveOptions { algo, lkhd: LkhdOptions::default(), ..SolveOptions::default() };
    solve(problem, &opts).expect("plans").stats.energy_kj
}

fn assert_matches_exact(name: &str, problem: &Problem) {
    let exact = solve_with(problem, Algo::Exact);
    let lkhd = solve_with(problem, Algo::Lkhd);
    assert!(lkhd >= exact - 1e-9, "{name}: LKH-D {lkhd} below the optimum {exact}?");
    assert!((lkhd - exact).abs() < 1e-6, "{name}: LKH-D {lkhd} kJ, optimum {exact} kJ");
}

fn map(text: &str, nb: Neighbourhood) -> (Grid, u32) {
    let a = parse_ascii("t", text, 10.0, nb).unwrap();
    let start = a.starts[0];
    (a.grid, start)
}

const MAPS: &[(&str, &str)] = &[
    ("rect 2x4", "S...\n....\n"),
    ("rect 3x6 (18 cells)", "S.....\n......\n......\n"),
    ("rect 4x4", "S...\n....\n....\n....\n"),
    ("corridor", "S.....#\n.###...\n.......\n"),
    ("pillars", "..S..\n.#.#.\n.....\n.#.#.\n"),
    ("dead end", "S...#\n.#...\n.#.##\n.....\n"),
    ("start in the middle", "....\n.S#.\n....\n.#..\n"),
];

#[test]
fn closed_tours_eight_neighbourhood() {
    for (name, text) in MAPS {
        let (g, s) = map(text, Neighbourhood::Eight);
        let p = Problem::closed_tour(&g, s, EnergyModel::PAPER).unwrap();
        assert_matches_exact(name, &p);
    }
}

#[test]
fn closed_tours_four_neighbourhood() {
    for (name, text) in MAPS {
        let (g, s) = map(text, Neighbourhood::Four);
        let p = Problem::closed_tour(&g, s, EnergyModel::PAPER).unwrap();
        assert_matches_exact(name, &p);
    }
}

#[test]
fn other_energy_models() {
    // Turn-heavy and turn-light models change which tour is optimal.
    for (lambda, gamma) in [(0.1, 0.05), (0.2, 0.001), (0.1164, 0.0173)] {
        let model = EnergyModel::new(lambda, gamma).unwrap();
        for (name, text) in &MAPS[3..] {
            let (g, s) = map(text, Neighbourhood::Eight);
            let p = Problem::closed_tour(&g, s, model).unwrap();
            assert_matches_exact(&format!("{name} λ={lambda} γ={gamma}"), &p);
        }
    }
}

#[test]
fn open_paths_with_a_heading() {
    for (name, text) in &MAPS[..5] {
        let (g, s) = map(text, Neighbourhood::Eight);
        let cells = g.free_cells();
        let end = *cells.last().unwrap();
        let p = Problem::open_path(
            &g,
            g.free_mask().to_vec(),
            s,
            Some(Dir::S),
            end,
            cells,
            EnergyModel::PAPER,
        )
        .unwrap();
        assert_matches_exact(&format!("open {name}"), &p);
    }
}

#[test]
fn random_small_maps() {
    for seed in 0..12u64 {
        let (g, start) = common::random_map(seed, 4, 4, 20, Neighbourhood::Eight);
        if g.free_count() < 4 {
            continue;
        }
        let p = Problem::closed_tour(&g, start, EnergyModel::PAPER).unwrap();
        assert_matches_exact(&format!("random seed {seed}"), &p);
    }
}
