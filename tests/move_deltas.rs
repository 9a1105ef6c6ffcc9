//! Every move's O(1) energy delta against a full re-evaluation, on random
//! tours over random maps — including tiny tours and segments of 1 and 2
//! cells, where off-by-one errors in the delta formulas hide.

mod common;

use eecpp::area::Neighbourhood;
use eecpp::energy::EnergyModel;
use eecpp::plan::{LinkOracle, Problem, Seg, Tour, validate};
use proptest::prelude::*;

/// The segment layouts every move type produces, for cut points drawn from `picks`.
fn layouts(n: usize, picks: &[usize]) -> Vec<Vec<Seg>> {
    let mut out = Vec::new();
    let mut cuts: Vec<usize> = picks.iter().map(|p| p % n).collect();
    cuts.sort_unstable();
    cuts.dedup();
    let tail = |z: usize| (z + 1 < n).then(|| Seg::fwd(z + 1, n - 1));
    // 2-opt: reverse (p, q].
    if let [p, q, ..] = cuts[..]
        && q > p
    {
        let mut v = vec![Seg::fwd(0, p), Seg::rev(p + 1, q)];
        v.extend(tail(q));
        out.push(v);
    }
    // 3-opt reconnections of A=[0..x] B=[x+1..y] C=[y+1..z] D.
    if let [x, y, z, ..] = cuts[..] {
        let b = (x + 1, y);
        let c = (y + 1, z);
        for (first, second) in [
            (Seg::fwd(c.0, c.1), Seg::fwd(b.0, b.1)),
            (Seg::fwd(c.0, c.1), Seg::rev(b.0, b.1)),
            (Seg::rev(c.0, c.1), Seg::fwd(b.0, b.1)),
            (Seg::rev(c.0, c.1), Seg::rev(b.0, b.1)),
        ] {
            let mut v = vec![Seg::fwd(0, x), first, second];
            v.extend(tail(z));
            out.push(v);
        }
        let mut v = vec![Seg::fwd(0, x), Seg::rev(b.0, b.1), Seg::rev(c.0, c.1)];
        v.extend(tail(z));
        out.push(v);
    }
    // Or-opt: move a segment of 1..=3 cells, both orientations, before or after.
    if let [s, p, ..] = cuts[..]
        && s >= 1
    {
        for len in 1..=3usize {
            let e = s + len - 1;
            if e >= n {
                continue;
            }
            for rev in [false, true] {
                let moved = Seg { lo: s as u32, hi: e as u32, rev };
                if p + 1 < s {
                    let mut v = vec![Seg::fwd(0, p), moved, Seg::fwd(p + 1, s - 1)];
                    v.extend(tail(e));
                    out.push(v);
                } else if p > e {
                    let mut v = vec![Seg::fwd(0, s - 1), Seg::fwd(e + 1, p), moved];
                    v.extend(tail(p));
                    out.push(v);
                }
                // Segment to the very end (before the terminal).
                if e + 1 < n {
                    out.push(vec![Seg::fwd(0, s - 1), Seg::fwd(e + 1, n - 1), moved]);
                }
            }
        }
    }
    out
}

fn check(seed: u64, rows: u32, cols: u32, pct: u32, four: bool, open: bool, picks: Vec<usize>) {
    let nb = if four { Neighbourhood::Four } else { Neighbourhood::Eight };
    let (grid, start) = common::random_map(seed, rows, cols, pct, nb);
    if grid.free_count() < 2 {
        return;
    }
    let model = EnergyModel::PAPER;
    let cells = grid.free_cells();
    let problem = if open {
        // Open path: start somewhere with a heading, end elsewhere.
        let end = *cells.iter().find(|&&c| c != start).unwrap();
        Problem::open_path(
            &grid,
            grid.free_mask().to_vec(),
            start,
            Some(eecpp::area::Dir::from_index(seed as usize % 8)),
            end,
            cells.clone(),
            model,
        )
        .unwrap()
    } else {
        Problem::closed_tour(&grid, start, model).unwrap()
    };
    let mut oracle = LinkOracle::new(&grid, &problem.passable, &model);
    let mut order = vec![start];
    order.extend(common::shuffled(seed, problem.targets.clone()));
    let tour = Tour::from_order(&problem, &mut oracle, order).expect("connected map has a tour");
    assert!((tour.total() - tour.recompute_total()).abs() < 1e-9 * tour.total().max(1.0));
    let n = tour.len();
    if n < 2 {
        return;
    }
    check_fast_paths(&tour, &mut oracle, &picks);
    for segs in layouts(n, &picks) {
        let Some(eval) = tour.evaluate(&mut oracle, &segs, false) else {
            panic!("move {segs:?} infeasible on a connected map");
        };
        let mut after = tour.clone();
        after.apply(&segs, &eval);
        let fresh = after.recompute_total();
        assert!(
            (after.total() - fresh).abs() < 1e-9 * fresh.max(1.0),
            "{segs:?}: delta {} but full re-evaluation says {}",
            eval.delta,
            fresh - tour.total()
        );
        // Every cell still once in the tour, and the expanded path is valid.
        let mut seen: Vec<_> = after.cells().to_vec();
        seen.sort_unstable();
        let mut want = tour.cells().to_vec();
        want.sort_unstable();
        assert_eq!(seen, want);
        let path = after.expand(&mut oracle).unwrap();
        let stats = validate(&problem, &path, after.total()).unwrap();
        assert!((stats.energy_kj - after.total()).abs() < 1e-9 * fresh.max(1.0));
        // A pruned evaluation may only decline moves that do not gain.
        match after.evaluate(&mut oracle, &segs_identity(n), true) {
            None => {}
            Some(e) => assert!(e.delta.abs() < 1e-9),
        }
        if let Some(p) = tour.evaluate(&mut oracle, &segs, true) {
            assert!((p.delta - eval.delta).abs() < 1e-9);
        } else {
            assert!(
                eval.delta >= -1e-9,
                "pruning dropped an improving move {segs:?} ({})",
                eval.delta
            );
        }
    }
}

/// The specialised 2-opt and Or-opt evaluations agree with the generic one.
fn check_fast_paths(tour: &Tour, oracle: &mut LinkOracle, picks: &[usize]) {
    let n = tour.len();
    if n < 4 {
        return;
    }
    let a = picks[0] % n;
    let b = picks[1] % n;
    let (p, q) = (a.min(b), a.max(b));
    if q >= p + 2 {
        let mut segs = vec![Seg::fwd(0, p), Seg::rev(p + 1, q)];
        if q + 1 < n {
            segs.push(Seg::fwd(q + 1, n - 1));
        }
        let generic = tour.evaluate(oracle, &segs, false).unwrap();
        match tour.two_opt_move(oracle, p, q) {
            Some((fs, fe)) => {
                assert_eq!(fs.as_slice(), segs.as_slice());
                assert!(
                    (fe.delta - generic.delta).abs() < 1e-9,
                    "2-opt {p},{q}: {} vs {}",
                    fe.delta,
                    generic.delta
                );
                let mut t = tour.clone();
                t.apply(&fs, &fe);
                assert!((t.total() - t.recompute_total()).abs() < 1e-9 * t.total().max(1.0));
            }
            None => {
                assert!(generic.delta >= -1e-9, "2-opt {p},{q} dropped a gain of {}", generic.delta)
            }
        }
    }
    let s = 1 + picks[0] % (n - 1);
    for len in 1..=3usize {
        let e = s + len - 1;
        if e >= n {
            break;
        }
        for p in 0..n {
            if !(p + 3 <= s || p >= e + 2) {
                continue;
            }
            for rev in [false, true] {
                let moved = Seg { lo: s as u32, hi: e as u32, rev };
                let segs = if p + 3 <= s {
                    let mut v = vec![Seg::fwd(0, p), moved, Seg::fwd(p + 1, s - 1)];
                    if e + 1 < n {
                        v.push(Seg::fwd(e + 1, n - 1));
                    }
                    v
                } else {
                    let mut v = vec![Seg::fwd(0, s - 1), Seg::fwd(e + 1, p), moved];
                    if p + 1 < n {
                        v.push(Seg::fwd(p + 1, n - 1));
                    }
                    v
                };
                let generic = tour.evaluate(oracle, &segs, false).unwrap();
                match tour.or_opt_move(oracle, s, e, p, rev) {
                    Some((fs, fe)) => {
                        assert_eq!(fs.as_slice(), segs.as_slice());
                        assert!(
                            (fe.delta - generic.delta).abs() < 1e-9,
                            "or-opt {s}..{e}→{p} {rev}: {} vs {}",
                            fe.delta,
                            generic.delta
                        );
                        let mut t = tour.clone();
                        t.apply(&fs, &fe);
                        assert!(
                            (t.total() - t.recompute_total()).abs() < 1e-9 * t.total().max(1.0)
                        );
                    }
                    None => assert!(
                        generic.delta >= -1e-9,
                        "or-opt dropped a gain of {}",
                        generic.delta
                    ),
                }
            }
        }
    }
}

fn segs_identity(n: usize) -> Vec<Seg> {
    vec![Seg::fwd(0, n - 1)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn deltas_match_full_reevaluation(
        seed in 0u64..10_000,
        rows in 1u32..6,
        cols in 2u32..7,
        pct in 0u32..30,
        four in proptest::bool::weighted(0.2),
        open in proptest::bool::weighted(0.3),
        picks in proptest::collection::vec(0usize..64, 3..4),
    ) {
        check(seed, rows, cols, pct, four, open, picks);
    }
}

#[test]
fn tiny_tours() {
    // Two, three and four cells, every cut pattern.
    for (rows, cols) in [(1, 2), (1, 3), (2, 2), (1, 4)] {
        for a in 0..4 {
            for b in 0..4 {
                for c in 0..4 {
                    check(
                        a as u64 * 16 + b as u64 * 4 + c as u64,
                        rows,
                        cols,
                        0,
                        false,
                        false,
                        vec![a, b, c],
                    );
                    check(7 + a as u64, rows, cols, 0, false, true, vec![a, b, c]);
                }
            }
        }
    }
}
