//! The raster (boustrophedon) baseline: sweep the cells row by row (or
//! column by column), reversing direction on every line, with obstacles
//! bridged by the cheapest link. The best of the eight sweeps (two axes, two
//! starting edges, two first directions) is returned.

use super::Problem;
use super::links::LinkOracle;
use super::tour::Tour;
use crate::area::CellId;
use std::collections::BTreeMap;

/// The cheapest of the eight sweep orders.
pub fn raster(problem: &Problem, oracle: &mut LinkOracle) -> Option<Tour> {
    let grid = problem.grid;
    let mut best: Option<Tour> = None;
    for by_rows in [true, false] {
        let mut lines: BTreeMap<u32, Vec<(u32, CellId)>> = BTreeMap::new();
        for &c in &problem.targets {
            let cell = grid.cell(c);
            let (line, along) = if by_rows { (cell.row, cell.col) } else { (cell.col, cell.row) };
            lines.entry(line).or_default().push((along, c));
        }
        for line in lines.values_mut() {
            line.sort_unstable();
        }
        for from_far_edge in [false, true] {
            for first_backwards in [false, true] {
                let mut order = Vec::with_capacity(problem.targets.len() + 1);
                order.push(problem.start);
                let ordered: Vec<&Vec<(u32, CellId)>> = if from_far_edge {
                    lines.values().rev().collect()
                } else {
                    lines.values().collect()
                };
                for (k, line) in ordered.into_iter().enumerate() {
                    let backwards = (k % 2 == 1) != first_backwards;
                    if backwards {
                        order.extend(line.iter().rev().map(|&(_, c)| c));
                    } else {
                        order.extend(line.iter().map(|&(_, c)| c));
                    }
                }
                if let Some(t) = Tour::from_order(problem, oracle, order)
                    && best.as_ref().is_none_or(|b| t.total() < b.total())
                {
                    best = Some(t);
                }
            }
        }
    }
    best
}
