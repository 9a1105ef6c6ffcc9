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

#[test]
fn a_ring_is_flown_as_one_path_without_revisits() {
    // A frame one cell wide around a block: the LP flies the ring, so its
    // paths start is the ring itself, every link a single step.
    let g = grid("......\n.####.\n.####.\n......");
    let p = Problem::closed_tour(&g, 0, EnergyModel::PAPER).expect("a problem");
    let mut o = LinkOracle::new(&g, &p.passable, &p.model);
    let flows = lp_flows(&p).expect("the LP solves");
    let t = paths::lp_paths(&p, &mut o, &flows).expect("a tour");
    let cells = t.cells();
    assert_eq!(cells.len(), g.free_count(), "every cell once: {cells:?}");
    let step = |a: CellId, b: CellId| g.step_dir(&p.passable, a, b).is_some();
    for (i, w) in cells.windows(2).enumerate() {
        assert!(step(w[0], w[1]), "link {i} {} → {} is not one step", w[0], w[1]);
    }
    assert!(step(cells[cells.len() - 1], p.terminal), "the ring closes at the start");
}

#[test]
fn the_lp_start_is_the_cheaper_of_its_lanes_and_paths() {
    let area = crate::area::parse_ascii(
        "m",
        &crate::area::campus_map(2, 20, 20),
        10.0,
        Neighbourhood::Four,
    )
    .expect("a generated map parses");
    let p =
        Problem::closed_tour(&area.grid, area.starts[0], EnergyModel::PAPER).expect("a problem");
    let mut o = LinkOracle::new(&area.grid, &p.passable, &p.model);
    let flows = lp_flows(&p).expect("the LP solves");
    let lanes = lp_lanes(&p, &mut o, &flows).expect("a lane tour");
    let paths = paths::lp_paths(&p, &mut o, &flows).expect("a path tour");
    let best = lp_start(&p, &mut o).expect("a tour");
    assert_eq!(best.total(), lanes.total().min(paths.total()));
    assert_eq!(best.len(), area.grid.free_count(), "every free cell once");
}
