//! LKH-D from two starts at once: the usual start and the LP-guided start
//! ([`lp_start`]: the cheapest of the passage LP's lanes, moves and trails).
//! Each start is searched on its own thread
//! with its own link oracle (searched links shared through a
//! [`SharedLinks`]) and the full budget; the cheaper end is kept,
//! the usual start's on a tie, so the result is the same on any number of
//! cores. Neither start wins everywhere: searched alone, the LP start ended
//! 1.3 % lower than the usual one on the 12×12 map with holes of seed 1 at
//! 5 moves per 90°, and 8 % higher on seed 4. In the 8-neighbourhood at the
//! paper's ratio, where the usual start alone was searched before, the two
//! ended 1.7 % lower on the campus map (4,911.3 → 4,825.4 kJ) and 0–4.7 %
//! lower on generated maps with holes of 28×28 to 62×62 (seeds 1–3).

use super::Problem;
use super::lanes::lp_start;
use super::links::{LinkOracle, SharedLinks};
use super::lkhd::{LkhdOptions, SearchStats, improve, threshold};
use super::tour::Tour;
use std::time::Instant;

/// One searched start: its tour, what the search did, and the oracle that
/// holds the tour's links.
pub(super) struct Searched<'p> {
    pub tour: Tour,
    pub stats: SearchStats,
    pub oracle: LinkOracle<'p>,
}

/// LKH-D from `init` (searched with `oracle`) and, when `second` is set,
/// from the LP-guided lane start on a second thread with an oracle made by
/// `new_oracle`; the cheaper end.
pub(super) fn improve_from_starts<'p>(
    problem: &'p Problem,
    mut oracle: LinkOracle<'p>,
    init: Tour,
    opts: &LkhdOptions,
    started: Instant,
    second: bool,
    new_oracle: fn(&'p Problem) -> LinkOracle<'p>,
) -> Searched<'p> {
    if !second {
        let (tour, stats) = improve(problem, &mut oracle, init, opts, started);
        return Searched { tour, stats, oracle };
    }
    let shared = SharedLinks::like(&oracle);
    oracle.share_links(shared.clone());
    std::thread::scope(|s| {
        let other = s.spawn(|| {
            let mut o = new_oracle(problem);
            o.share_links(shared.clone());
            let start = lp_start(problem, &mut o)?;
            let (tour, mut stats) = improve(problem, &mut o, start, opts, started);
            stats.lp_start_kept = true;
            Some(Searched { tour, stats, oracle: o })
        });
        let (tour, stats) = improve(problem, &mut oracle, init, opts, started);
        let first = Searched { tour, stats, oracle };
        match other.join() {
            Ok(Some(b)) if b.tour.total() < first.tour.total() - threshold(first.tour.total()) => b,
            _ => first,
        }
    })
}

#[cfg(test)]
mod tests {
    use crate::area::{Neighbourhood, campus_map, parse_ascii};
    use crate::energy::EnergyModel;
    use crate::plan::{Algo, LkhdOptions, Problem, SolveOptions, solve};

    fn energy(side: u32, seed: u64, model: EnergyModel, lp_start: bool) -> (f64, bool) {
        energy_in(Neighbourhood::Four, side, seed, model, lp_start)
    }

    fn energy_in(
        moves: Neighbourhood,
        side: u32,
        seed: u64,
        model: EnergyModel,
        lp_start: bool,
    ) -> (f64, bool) {
        let area = parse_ascii("m", &campus_map(seed, side, side), 10.0, moves)
            .expect("a generated map parses");
        let p = Problem::closed_tour(&area.grid, area.starts[0], model).expect("a problem");
        // 6 kicks per cell (the lone plan's floor of 3,000 would hide the
        // start's part on these small maps; lane-shaped ones keep theirs).
        let lkhd = LkhdOptions { lp_start, kick_floor: 0, ..LkhdOptions::default() };
        let s = solve(&p, &SolveOptions { algo: Algo::Lkhd, lkhd, dls_depth: 6 }).expect("a tour");
        (s.stats.energy_kj, s.search.is_some_and(|x| x.lp_start_kept))
    }

    /// Two starts never end above the usual one (its end is kept on ties)
    /// and, over the 12×12 maps with holes at the paper's ratio and at 50
    /// moves per 90°, end lower: the LP start leaves local optima the usual
    /// start's search stays in (seed 1 at 50 moves: 1,536.5 → 1,480.6 kJ,
    /// the proved optimum in benches/data/passage_optima.csv).
    #[test]
    fn two_starts_end_lower_and_never_higher() {
        let steep =
            EnergyModel::new(EnergyModel::PAPER_LAMBDA, 50.0 * 1.164 / 90.0).expect("a model");
        let (mut ones, mut twos) = (0.0, 0.0);
        for seed in 1..=4 {
            for model in [EnergyModel::PAPER, steep] {
                let (one, _) = energy(12, seed, model, false);
                let (two, _) = energy(12, seed, model, true);
                assert!(two <= one, "seed {seed}: {two:.2} kJ from two starts, {one:.2} from one");
                ones += one;
                twos += two;
            }
        }
        assert!(twos <= 0.995 * ones, "two starts {twos:.2} kJ in all, one start {ones:.2}");
    }

    /// In the 8-neighbourhood at the paper's ratio too (the lanes' orientation
    /// from the LP without diagonal moves): 20×20 maps with holes, seeds 1–3,
    /// at 6 kicks per cell (as a fleet's tours are searched).
    #[test]
    fn two_starts_end_lower_in_the_eight_neighbourhood_too() {
        let (mut ones, mut twos) = (0.0, 0.0);
        for seed in 1..=3 {
            let (one, _) = energy_in(Neighbourhood::Eight, 20, seed, EnergyModel::PAPER, false);
            let (two, _) = energy_in(Neighbourhood::Eight, 20, seed, EnergyModel::PAPER, true);
            eprintln!("seed {seed}: one start {one:.2} kJ, two {two:.2}");
            assert!(two <= one, "seed {seed}: {two:.2} kJ from two starts, {one:.2} from one");
            ones += one;
            twos += two;
        }
        assert!(twos <= 0.99 * ones, "two starts {twos:.2} kJ in all, one start {ones:.2}");
    }

    #[test]
    fn two_starts_are_deterministic() {
        let a = energy(12, 3, EnergyModel::PAPER, true);
        assert_eq!(a, energy(12, 3, EnergyModel::PAPER, true), "same seed and budget, same tour");
    }
}
