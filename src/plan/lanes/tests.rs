use super::*;
use crate::area::{Grid, Neighbourhood};
use crate::energy::EnergyModel;

fn grid(text: &str) -> Grid {
    let rows: Vec<&str> = text.lines().collect();
    let free = rows.iter().flat_map(|r| r.chars().map(|ch| ch == '.')).collect();
    Grid::new(rows.len() as u32, rows[0].len() as u32, 10.0, free)
        .with_neighbourhood(Neighbourhood::Four)
}

fn turn_heavy() -> EnergyModel {
    EnergyModel::new(EnergyModel::PAPER_LAMBDA, 50.0 * EnergyModel::PAPER_LAMBDA * 10.0 / 90.0)
        .expect("a model")
}

#[test]
fn a_wide_block_is_covered_by_its_rows() {
    // 3 rows of 8: three row lanes beat eight column lanes.
    let g = grid("........\n........\n........");
    let p = Problem::closed_tour(&g, 0, turn_heavy()).expect("a problem");
    let lanes = cover(&p);
    assert_eq!(lanes.len(), 3);
    assert!(lanes.iter().all(|l| l.heading == Dir::E && l.cells.len() == 8));
}

#[test]
fn a_cross_takes_one_lane_each_way() {
    // A plus sign: one row and one column cover it; the centre is on both.
    let g = grid("###.###\n###.###\n.......\n###.###\n###.###");
    let p = Problem::closed_tour(&g, 3, turn_heavy()).expect("a problem");
    let lanes = cover(&p);
    assert_eq!(lanes.len(), 2, "{lanes:?}");
    let t = {
        let mut o = LinkOracle::new(&g, &p.passable, &p.model);
        lanes_tour_cells(&p, &mut o)
    };
    let mut sorted = t.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), t.len(), "every cell once");
    assert_eq!(t.len(), g.free_count());
}

fn lanes_tour_cells(p: &Problem, o: &mut LinkOracle) -> Vec<CellId> {
    lanes(p, o).expect("a tour").cells().to_vec()
}

#[test]
fn in_turn_heavy_blocks_lanes_beat_the_lookahead_start() {
    let g =
        grid("............\n............\n.....##.....\n.....##.....\n............\n............");
    let p = Problem::closed_tour(&g, 0, turn_heavy()).expect("a problem");
    let mut o = LinkOracle::new(&g, &p.passable, &p.model);
    let lanes = lanes(&p, &mut o).expect("a tour");
    let greedy = crate::plan::dls::dls(&p, &mut o, 2, None).expect("a tour");
    assert!(
        lanes.total() < greedy.total(),
        "lanes {} vs look-ahead {}",
        lanes.total(),
        greedy.total()
    );
}
