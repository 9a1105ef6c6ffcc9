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
                    assert!(
                        i == j || !dominates(x, y, &turns),
                        "{a}->{b}: {x:?} dominates {y:?}"
                    );
                }
                let p = o.path(a, b, *x).unwrap();
                assert_eq!(*p.last().unwrap(), b);
            }
        }
    }
}
