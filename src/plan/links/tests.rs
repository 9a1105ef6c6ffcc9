//! Unit tests of the link oracle: variants, domination, open-ground shortcuts.

use super::*;
use crate::area::Neighbourhood;
use crate::area::parse_ascii;

fn grid(text: &str) -> Grid {
    parse_ascii("t", text, 10.0, Neighbourhood::Eight).unwrap().grid
}

#[test]
fn adjacent_cells_have_one_direct_variant() {
    let g = grid("...\n...\n");
    let mask = g.free_mask().to_vec();
    let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
    let v = o.variants(0, 1);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].first, Dir::E);
    assert!((v[0].cost - 1.164).abs() < 1e-12);
    let d = o.variants(0, 4);
    assert!((d[0].cost - 1.164 * std::f64::consts::SQRT_2).abs() < 1e-12);
}

#[test]
fn knight_link_has_two_mirror_variants() {
    let g = grid("....\n....\n....\n");
    let mask = g.free_mask().to_vec();
    let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
    // (0,0) → (1,2): E then SE, or SE then E; both cost λ(10+14.14)+45γ.
    let v = o.variants(0, 6);
    assert_eq!(v.len(), 2, "{v:?}");
    let want = 0.1164 * (10.0 + 10.0 * std::f64::consts::SQRT_2) + 45.0 * 0.0173;
    for x in &v {
        assert!((x.cost - want).abs() < 1e-9);
    }
    let back = o.variants(6, 0);
    assert_eq!(back.len(), 2);
    assert_eq!(back[0], v[0].reversed());
}

#[test]
fn detour_around_a_wall_is_charged_its_turns() {
    let g = grid(".#.\n.#.\n...\n");
    let mask = g.free_mask().to_vec();
    let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
    let v = o.variants(0, 2);
    assert!(!v.is_empty());
    // Cheapest: S, S(or SE...), E, E, N, N with corner turns; length ≥ 6 cells
    // minus the diagonals the wall permits at the bottom corners.
    let best = v[0];
    let path = o.path(0, 2, best).unwrap();
    assert_eq!(*path.last().unwrap(), 2);
    assert!(path.iter().all(|&c| g.is_free(c)));
    assert!(best.cost > o.lower_bound(0, 2) * 2.0);
}

#[test]
fn open_ground_shortcut_matches_the_search() {
    // Every pair on maps with scattered obstacles: whenever the shortcut
    // answers, the full search must find exactly the same variants.
    let maps = [
        "......\n.#....\n......\n...#..\n......\n",
        "........\n..#.....\n........\n.....#..\n........\n",
        "#.....\n......\n..##..\n......\n",
    ];
    for (k, text) in maps.iter().enumerate() {
        for nb in [Neighbourhood::Eight, Neighbourhood::Four] {
            let g = parse_ascii("t", text, 10.0, nb).unwrap().grid;
            let mask = g.free_mask().to_vec();
            let o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
            let mut full = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
            let mut shortcuts = 0;
            for a in g.free_cells() {
                for b in g.free_cells() {
                    if a >= b || o.direct(a, b).is_some() {
                        continue;
                    }
                    if let Some(quick) = o.open_ground(a, b) {
                        shortcuts += 1;
                        let slow = full.search_variants(a, b);
                        let key = |v: &Variant| (v.first, v.last);
                        let mut q: Vec<_> = quick.iter().copied().collect();
                        let mut s: Vec<_> = slow.iter().copied().collect();
                        q.sort_by_key(key);
                        s.sort_by_key(key);
                        assert_eq!(q.len(), s.len(), "map {k} {nb:?} {a}->{b}: {q:?} vs {s:?}");
                        for (x, y) in q.iter().zip(&s) {
                            assert_eq!(key(x), key(y), "map {k} {a}->{b}");
                            assert!((x.cost - y.cost).abs() < 1e-9);
                        }
                    }
                }
            }
            assert!(shortcuts > 20, "map {k}: only {shortcuts} shortcuts exercised");
        }
    }
}

#[test]
fn unreachable_pairs_have_no_variant() {
    let g = grid(".#.\n.#.\n");
    let mask = g.free_mask().to_vec();
    let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
    assert!(o.variants(0, 2).is_empty());
    assert!(o.best_cost(0, 2).is_infinite());
}

#[test]
fn kept_variants_do_not_dominate_each_other() {
    let g = grid(".....\n..#..\n.....\n.....\n");
    let mask = g.free_mask().to_vec();
    let mut o = LinkOracle::new(&g, &mask, &EnergyModel::PAPER);
    let turns = *o.turns();
    for a in g.free_cells() {
        for b in g.free_cells() {
            if a == b {
                continue;
            }
            let v = o.variants(a, b);
            for (i, x) in v.iter().enumerate() {
                for (j, y) in v.iter().enumerate() {
                    assert!(i == j || !dominates(x, y, &turns), "{a}->{b}: {x:?} dominates {y:?}");
                }
                let p = o.path(a, b, *x).unwrap();
                assert_eq!(*p.last().unwrap(), b);
            }
        }
    }
}

/// Cheapest cost from `a` to `b` for every (first, last) heading pair, by
/// plain Dijkstra over (cell, heading) states: no estimate, no pruning.
fn reference_costs(
    g: &Grid,
    mask: &[bool],
    model: &EnergyModel,
    a: CellId,
    b: CellId,
) -> Vec<Variant> {
    let turns = TurnCosts::new(model);
    let step = |d: Dir| model.distance_kj(d.length_cells() * g.cell_m());
    let mut out = Vec::new();
    for f in Dir::ALL {
        let Some(n0) = g.step(mask, a, f) else { continue };
        let mut best = vec![f64::INFINITY; g.len() * 8];
        let mut heap = std::collections::BinaryHeap::new();
        best[n0 as usize * 8 + f.index()] = step(f);
        heap.push(std::cmp::Reverse((step(f).to_bits(), n0, f.index())));
        while let Some(std::cmp::Reverse((bits, c, d))) = heap.pop() {
            let cost = f64::from_bits(bits);
            if cost > best[c as usize * 8 + d] {
                continue;
            }
            for nd in Dir::ALL {
                let Some(n) = g.step(mask, c, nd) else { continue };
                let nc = cost + step(nd) + turns.between(Dir::from_index(d), nd);
                if nc < best[n as usize * 8 + nd.index()] {
                    best[n as usize * 8 + nd.index()] = nc;
                    heap.push(std::cmp::Reverse((nc.to_bits(), n, nd.index())));
                }
            }
        }
        for l in Dir::ALL {
            let c = best[b as usize * 8 + l.index()];
            if c.is_finite() {
                out.push(Variant { first: f, last: l, cost: c });
            }
        }
    }
    out
}

/// Walls that force detours, in both neighbourhoods, at the paper's turn
/// cost and at 5 and 50 moves per 90°: `check(grid, mask, neighbourhood,
/// moves per 90°, model)` for each.
fn detour_cases(mut check: impl FnMut(&Grid, &[bool], Neighbourhood, f64, EnergyModel)) {
    let text = "........\n.####.#.\n.#....#.\n.#.##.#.\n...#....\n";
    for nb in [Neighbourhood::Four, Neighbourhood::Eight] {
        let g = parse_ascii("t", text, 10.0, nb).unwrap().grid;
        let mask = g.free_mask().to_vec();
        for moves in [1.34, 5.0, 50.0] {
            let model = EnergyModel::new(0.1164, moves * 1.164 / 90.0).unwrap();
            check(&g, &mask, nb, moves, model);
        }
    }
}

#[test]
fn turn_aware_search_finds_what_plain_dijkstra_finds() {
    // Walls that force detours, at the paper's turn cost and at 5 and 50
    // moves per 90°: every kept variant costs exactly the cheapest path of
    // its headings, and every cheapest path is matched by a kept variant.
    detour_cases(|g, mask, nb, moves, model| {
        let turns = TurnCosts::new(&model);
        let mut o = LinkOracle::new(g, mask, &model);
        for a in g.free_cells() {
            for b in g.free_cells() {
                if a >= b || o.direct(a, b).is_some() {
                    continue;
                }
                let kept = o.search_variants(a, b);
                let all = reference_costs(g, mask, &model, a, b);
                for v in kept.iter() {
                    let r = all.iter().find(|r| r.first == v.first && r.last == v.last);
                    let r = r.expect("a kept variant exists in the reference");
                    assert!(
                        (r.cost - v.cost).abs() < 1e-9,
                        "{nb:?} {moves} {a}->{b}: {v:?} vs {r:?}"
                    );
                }
                for r in &all {
                    assert!(
                        kept.iter()
                            .any(|v| dominates(v, r, &turns)
                                || (v.first == r.first && v.last == r.last)),
                        "{nb:?} {moves} {a}->{b}: {r:?} is not covered by {kept:?}"
                    );
                }
            }
        }
    });
}

#[test]
fn source_table_gives_the_searched_variants() {
    // Every link into and out of two sources, on walls that force detours,
    // at three turn costs: read off the table, the same headings and costs
    // as the per-link search.
    detour_cases(|g, mask, nb, moves, model| {
        for source in [0, 21] {
            let table = std::sync::Arc::new(LinkOracle::new(g, mask, &model).source_links(source));
            let mut read = LinkOracle::new(g, mask, &model);
            assert!(read.use_source_links(table.clone()));
            let mut first_ask = LinkOracle::new(g, mask, &model);
            assert!(first_ask.use_source_links(table.clone()));
            let mut searched = LinkOracle::new(g, mask, &model);
            let mut compared = 0;
            for other in g.free_cells() {
                let (a, b) = (source.min(other), source.max(other));
                if a == b || read.direct(a, b).is_some() || read.open_ground(a, b).is_some() {
                    continue;
                }
                compared += 1;
                let key = |v: &Variant| (v.first, v.last);
                let mut got: Vec<_> = read.variants(a, b).iter().copied().collect();
                let mut want: Vec<_> = searched.search_variants(a, b).iter().copied().collect();
                got.sort_by_key(key);
                want.sort_by_key(key);
                assert_eq!(got.len(), want.len(), "{nb:?} {moves} {a}->{b}: {got:?} vs {want:?}");
                for (x, y) in got.iter().zip(&want) {
                    assert_eq!(key(x), key(y), "{nb:?} {moves} {a}->{b}");
                    assert!((x.cost - y.cost).abs() < 1e-9, "{nb:?} {moves} {a}->{b}");
                }
                // A bounded ask, on an oracle that has not stored the link yet.
                let cheapest = want.iter().map(|v| v.cost).fold(f64::INFINITY, f64::min);
                assert_eq!(first_ask.cheapest_within(b, a, cheapest - 1e-6), None);
                let got = first_ask.cheapest_within(a, b, cheapest + 1e-6);
                assert!(got.is_some_and(|c| (c - cheapest).abs() < 1e-9), "{a}->{b}: {got:?}");
            }
            for o in [&read, &first_ask] {
                assert!(o.stats.pops == 0, "the table was not used: {:?}", o.stats);
            }
            assert!(compared > 10, "only {compared} links compared");
        }
    });
}

#[test]
fn source_table_is_refused_on_other_cells_or_another_model() {
    refused_elsewhere(|o| std::sync::Arc::new(o.source_links(0)), |o, t| o.use_source_links(t));
}

/// Builds something with `make` on an oracle of a small map, then checks
/// that `attach` refuses it on fewer cells and on the turn-blind model and
/// takes it on the same cells and model.
fn refused_elsewhere<T: Clone>(
    make: impl Fn(&mut LinkOracle) -> T,
    attach: impl Fn(&mut LinkOracle, T) -> bool,
) {
    let g = grid("......\n.##...\n......\n");
    let mask = g.free_mask().to_vec();
    let made = make(&mut LinkOracle::new(&g, &mask, &EnergyModel::PAPER));
    let mut fewer = mask.clone();
    fewer[5] = false;
    assert!(!attach(&mut LinkOracle::new(&g, &fewer, &EnergyModel::PAPER), made.clone()));
    let blind = EnergyModel::PAPER.distance_only();
    assert!(!attach(&mut LinkOracle::new(&g, &mask, &blind), made.clone()));
    assert!(attach(&mut LinkOracle::new(&g, &mask, &EnergyModel::PAPER), made));
}

#[test]
fn shared_links_give_the_same_variants_without_searching_again() {
    detour_cases(|g, mask, _nb, moves, model| {
        let store = super::SharedLinks::like(&LinkOracle::new(g, mask, &model));
        let mut first = LinkOracle::new(g, mask, &model);
        let mut second = LinkOracle::new(g, mask, &model);
        let mut alone = LinkOracle::new(g, mask, &model);
        assert!(first.share_links(store.clone()) && second.share_links(store.clone()));
        let pairs: Vec<(CellId, CellId)> = g
            .free_cells()
            .into_iter()
            .flat_map(|a| g.free_cells().into_iter().map(move |b| (a, b)))
            .filter(|&(a, b)| a != b)
            .collect();
        for &(a, b) in &pairs {
            first.variants(a, b);
        }
        assert!(!store.is_empty(), "{moves} moves per 90°: the detours were searched");
        let before = second.stats.searches;
        for &(a, b) in &pairs {
            let (shared, own) = (second.variants(a, b), alone.variants(a, b));
            assert!(shared.iter().eq(own.iter()), "{a} → {b} at {moves} moves per 90°");
        }
        assert_eq!(second.stats.searches, before, "the second oracle searched nothing");
        assert!(alone.stats.searches > 0);
    });
}

#[test]
fn shared_links_are_refused_on_other_cells_or_another_model() {
    refused_elsewhere(|o| super::SharedLinks::like(o), |o, s| o.share_links(s));
}

#[test]
fn bound_with_end_turns_never_exceeds_the_cheapest_way() {
    // Every pair of the detour maps, every pair of end headings (free
    // included): the bound with end turns is at most the cheapest path's
    // cost with those turns (plain Dijkstra), and above the plain bound
    // somewhere in both neighbourhoods.
    detour_cases(|g, mask, nb, moves, model| {
        let turns = TurnCosts::new(&model);
        let o = LinkOracle::new(g, mask, &model);
        let ends: Vec<Option<Dir>> = std::iter::once(None).chain(Dir::ALL.map(Some)).collect();
        let mut raised = 0;
        for a in g.free_cells() {
            for b in g.free_cells() {
                if a == b {
                    continue;
                }
                let all = reference_costs(g, mask, &model, a, b);
                for &tin in &ends {
                    for &tout in &ends {
                        let truth = all
                            .iter()
                            .map(|v| {
                                tin.map_or(0.0, |d| turns.between(d, v.first))
                                    + v.cost
                                    + tout.map_or(0.0, |d| turns.between(v.last, d))
                            })
                            .fold(f64::INFINITY, f64::min);
                        let bound = o.lower_bound_between(a, b, tin, tout);
                        assert!(
                            bound <= truth + 1e-9,
                            "{nb:?} {moves} {a}->{b} {tin:?}/{tout:?}: bound {bound}, way {truth}"
                        );
                        if bound > o.lower_bound(a, b) + 1e-9 {
                            raised += 1;
                        }
                    }
                }
            }
        }
        assert!(raised > 0, "{nb:?} {moves}: never above the plain bound");
    });
}
