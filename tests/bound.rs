//! The LP lower bound (`plan::lower_bound`) is a bound: never above the
//! proven optimum of the exact solver, on small maps with obstacles, in both
//! neighbourhoods, at the paper's turn cost and at a turn-dominated one; it
//! is exact where the LP is integral (an even-sided open rectangle), and it
//! is refused for open paths.

use eecpp::area::{Neighbourhood, parse_ascii};
use eecpp::energy::EnergyModel;
use eecpp::plan::{Algo, LkhdOptions, Problem, SolveOptions, lower_bound, solve};

const MAPS: &[(&str, &str)] = &[
    ("rect 2x4", "S...\n....\n"),
    ("rect 3x6", "S.....\n......\n......\n"),
    ("corridor", "S.....#\n.###...\n.......\n"),
    ("pillars", "..S..\n.#.#.\n.....\n.#.#.\n"),
    ("dead end", "S...#\n.#...\n.#.##\n.....\n"),
    ("start in the middle", "....\n.S#.\n....\n.#..\n"),
];

fn models() -> [(&'static str, EnergyModel); 2] {
    // A 90° turn worth 50 moves of 10 m.
    let heavy = EnergyModel::new(0.1164, 50.0 * 1.164 / 90.0).unwrap();
    [("paper", EnergyModel::PAPER), ("50 moves per 90°", heavy)]
}

#[test]
fn the_bound_never_exceeds_the_optimum() {
    for (name, text) in MAPS {
        for nb in [Neighbourhood::Eight, Neighbourhood::Four] {
            for (label, model) in models() {
                let a = parse_ascii(name, text, 10.0, nb).unwrap();
                let p = Problem::closed_tour(&a.grid, a.starts[0], model).unwrap();
                let opts = SolveOptions { algo: Algo::Exact, ..SolveOptions::default() };
                let optimum = solve(&p, &opts).unwrap().stats.energy_kj;
                let b = lower_bound(&p).unwrap();
                assert!(
                    b.kj <= optimum + 1e-6 && b.kj > 0.5 * optimum,
                    "{name} {nb:?} {label}: bound {} kJ, optimum {optimum} kJ",
                    b.kj
                );
                assert!(
                    b.kj <= b.lp_kj * (1.0 + 1e-6),
                    "{name} {nb:?} {label}: dual {} above the LP {}",
                    b.kj,
                    b.lp_kj
                );
            }
        }
    }
}

#[test]
fn the_bound_is_tight_on_an_open_even_rectangle() {
    let text = "S.......\n........\n........\n........\n";
    for nb in [Neighbourhood::Eight, Neighbourhood::Four] {
        let a = parse_ascii("rect 4x8", text, 10.0, nb).unwrap();
        let p = Problem::closed_tour(&a.grid, a.starts[0], EnergyModel::PAPER).unwrap();
        let tour = solve(
            &p,
            &SolveOptions {
                algo: Algo::Lkhd,
                lkhd: LkhdOptions::default(),
                ..SolveOptions::default()
            },
        )
        .unwrap()
        .stats
        .energy_kj;
        let b = lower_bound(&p).unwrap();
        assert!((tour - b.kj).abs() < 1e-4 * tour, "{nb:?}: tour {tour} kJ, bound {} kJ", b.kj);
    }
}

#[test]
fn open_paths_are_refused_with_a_reason() {
    let a = parse_ascii("t", "S...\n....\n", 10.0, Neighbourhood::Eight).unwrap();
    let mut p = Problem::closed_tour(&a.grid, a.starts[0], EnergyModel::PAPER).unwrap();
    p.terminal = p.targets.pop().unwrap();
    let e = lower_bound(&p).unwrap_err().to_string();
    assert!(e.contains("closed tours"), "{e}");
}
