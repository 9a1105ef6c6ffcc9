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
    let t = paths::lp_trails(&p, &mut o, &flows).expect("a tour");
    let cells = t.cells();
    assert_eq!(cells.len(), g.free_count(), "every cell once: {cells:?}");
    let step = |a: CellId, b: CellId| g.step_dir(&p.passable, a, b).is_some();
    for (i, w) in cells.windows(2).enumerate() {
        assert!(step(w[0], w[1]), "link {i} {} → {} is not one step", w[0], w[1]);
    }
    assert!(step(cells[cells.len() - 1], p.terminal), "the ring closes at the start");
}

#[test]
fn the_lp_start_is_the_cheapest_of_its_lanes_moves_and_trails() {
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
    let flown = moves_flown(&p, &flows);
    let lanes = lp_lanes(&p, &mut o, &flown).expect("a lane tour");
    let moves = paths::lp_moves(&p, &mut o, &flown).expect("a move tour");
    let trails = paths::lp_trails(&p, &mut o, &flows).expect("a trail tour");
    let best = lp_start(&p, &mut o).expect("a tour");
    assert_eq!(best.total(), lanes.total().min(moves.total()).min(trails.total()));
    assert_eq!(best.len(), area.grid.free_count(), "every free cell once");
}

/// The LP flight of rings: each cell of each ring (cells as (row, col))
/// passed once, to its two ring neighbours.
fn ring_flows(g: &Grid, rings: &[&[(u32, u32)]]) -> Vec<crate::plan::bound::PassageFlow> {
    let id = |(r, c): (u32, u32)| r * g.cols() + c;
    let mut flows = Vec::new();
    for ring in rings {
        let n = ring.len();
        for i in 0..n {
            let here = id(ring[i]);
            let side = |o: (u32, u32)| g.step_dir(&vec![true; g.len()], here, id(o));
            let (Some(a), Some(b)) = (side(ring[(i + n - 1) % n]), side(ring[(i + 1) % n])) else {
                panic!("ring cells {i} and its neighbours are not neighbours");
            };
            flows.push(crate::plan::bound::PassageFlow { cell: here, a, b, x: 1.0 });
        }
    }
    flows
}

/// A ring of the 8 cells around (r, c), clockwise from the top-left.
fn ring_around(r: u32, c: u32) -> Vec<(u32, u32)> {
    let (t, l) = (r - 1, c - 1);
    vec![(t, l), (t, c), (t, c + 1), (r, c + 1), (r + 1, c + 1), (r + 1, c), (r + 1, l), (r, l)]
}

fn assert_one_closed_walk(g: &Grid, pieces: &[merge::Piece], cells: usize) {
    assert_eq!(pieces.len(), 1, "{pieces:?}");
    let (walk, mask) = (&pieces[0].cells, vec![true; g.len()]);
    assert!(pieces[0].closed);
    assert_eq!(walk.len(), cells, "{walk:?}");
    for i in 0..walk.len() {
        let (a, b) = (walk[i], walk[(i + 1) % walk.len()]);
        assert!(g.step_dir(&mask, a, b).is_some(), "{a} → {b} is not one step: {walk:?}");
    }
}

#[test]
fn rings_touching_at_a_corner_are_two_trails_flown_as_one() {
    // Two rings sharing the cell (2, 2): the LP passes it twice, once per
    // ring; the trails keep the rings apart, the join flies the second
    // from the shared cell.
    let g = grid("...##\n.#.##\n.....\n##.#.\n##...");
    let p = Problem::closed_tour(&g, 0, EnergyModel::PAPER).expect("a problem");
    let flows = ring_flows(&g, &[&ring_around(1, 1), &ring_around(3, 3)]);
    let pieces = trails::trails(&p, &flows);
    assert_eq!(pieces.len(), 2, "{pieces:?}");
    assert!(pieces.iter().all(|t| t.closed && t.cells.len() == 8), "{pieces:?}");
    let joined = merge::join_cycles(&p, pieces);
    assert_one_closed_walk(&g, &joined, 16);
    assert_eq!(joined[0].cells[0], p.start, "turned to begin at the start");
}

#[test]
fn rings_side_by_side_are_joined_across_a_square() {
    let g = grid("......\n.#..#.\n......");
    let p = Problem::closed_tour(&g, 0, EnergyModel::PAPER).expect("a problem");
    let flows = ring_flows(&g, &[&ring_around(1, 1), &ring_around(1, 4)]);
    let pieces = trails::trails(&p, &flows);
    assert_eq!(pieces.len(), 2, "{pieces:?}");
    let joined = merge::join_cycles(&p, pieces);
    assert_one_closed_walk(&g, &joined, 16);
    let mut cells = joined[0].cells.clone();
    cells.sort_unstable();
    cells.dedup();
    assert_eq!(cells.len(), 16, "every cell once");
}

#[test]
fn a_move_flown_less_than_half_way_ends_a_path() {
    let g = grid("...\n.#.\n...");
    let p = Problem::closed_tour(&g, 0, EnergyModel::PAPER).expect("a problem");
    let mut flows = ring_flows(&g, &[&ring_around(1, 1)]);
    flows[3].x = 0.4;
    let pieces = trails::trails(&p, &flows);
    assert_eq!(pieces.len(), 1, "{pieces:?}");
    assert!(!pieces[0].closed);
    assert_eq!(pieces[0].cells.len(), 7, "the ring less the passage flown 0.4");
}
