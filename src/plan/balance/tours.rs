//! Solving a fleet plan's tours: every (launch cell, region) job on a few
//! threads, with the links out of each launch cell computed once and
//! shared. A drone whose region lies away from its launch cell flies over
//! the whole area, and the long links out of the launch cell would
//! otherwise be searched again in every tour the balancing tries.

use crate::area::{CellId, Grid};
use crate::energy::EnergyModel;
use crate::plan::links::{LinkOracle, SourceLinks};
use crate::plan::{PlanError, Problem, Solution, SolveOptions, solve, solve_from};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// Solves the tours of one fleet plan.
pub(super) struct TourSolver<'a> {
    grid: &'a Grid,
    model: EnergyModel,
    /// Worker threads (results do not depend on it).
    threads: usize,
    /// Per distinct launch cell: its links over the whole area, once asked for.
    launch_links: Vec<(CellId, OnceLock<Arc<SourceLinks>>)>,
}

impl<'a> TourSolver<'a> {
    pub fn new(grid: &'a Grid, homes: &[CellId], model: EnergyModel, threads: usize) -> Self {
        let mut cells = homes.to_vec();
        cells.sort_unstable();
        cells.dedup();
        let launch_links = cells.into_iter().map(|c| (c, OnceLock::new())).collect();
        TourSolver { grid, model, threads, launch_links }
    }

    /// Solves every (home, region) job, on up to `threads` threads, LKH-D
    /// starting from `orders[i]` where given. The results are the same
    /// whatever the thread count: each job is seeded on its own.
    pub fn solve_all(
        &self,
        jobs: &[(CellId, Vec<CellId>)],
        opts: &SolveOptions,
        orders: Option<&[Vec<CellId>]>,
    ) -> Result<Vec<Solution>, PlanError> {
        let results: Mutex<Vec<Option<Result<Solution, PlanError>>>> =
            Mutex::new((0..jobs.len()).map(|_| None).collect());
        let next = AtomicUsize::new(0);
        let work = || loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some((home, region)) = jobs.get(i) else { break };
            let r = self.problem(region, *home).and_then(|p| match orders {
                Some(o) => solve_from(&p, opts, o[i].clone()),
                None => solve(&p, opts),
            });
            if let Ok(mut slots) = results.lock() {
                slots[i] = Some(r);
            }
        };
        let workers = self.threads.clamp(1, jobs.len().max(1));
        if workers == 1 {
            work();
        } else {
            std::thread::scope(|s| {
                for _ in 0..workers {
                    s.spawn(work);
                }
            });
        }
        let slots = results
            .into_inner()
            .map_err(|_| PlanError::Fleet("a planning thread failed".into()))?;
        slots
            .into_iter()
            .map(|r| r.unwrap_or_else(|| Err(PlanError::Fleet("a tour was not planned".into()))))
            .collect()
    }

    /// One drone's tour problem; when it flies over the whole area (its
    /// launch cell is outside its region), with its launch cell's links.
    fn problem(&self, region: &[CellId], home: CellId) -> Result<Problem<'a>, PlanError> {
        let mut p = Problem::region_tour(self.grid, region, home, self.model)?;
        if p.passable.as_slice() == self.grid.free_mask()
            && let Ok(i) = self.launch_links.binary_search_by_key(&home, |(c, _)| *c)
        {
            let table = self.launch_links[i].1.get_or_init(|| {
                let mask = self.grid.free_mask();
                Arc::new(LinkOracle::new(self.grid, mask, &self.model).source_links(home))
            });
            p.start_links = Some(table.clone());
        }
        Ok(p)
    }
}

/// A visiting order for `region` flown from `home` that follows `old` (a
/// tour of a region that differs by a few cells): the cells still in the
/// region keep their order, and each new one goes in right after the
/// order's cell nearest to it.
pub(super) fn warm_order(
    grid: &Grid,
    old: &[CellId],
    region: &[CellId],
    home: CellId,
) -> Vec<CellId> {
    let mut wanted = vec![false; grid.len()];
    for &c in region {
        wanted[c as usize] = true;
    }
    wanted[home as usize] = false;
    let mut order = vec![home];
    for &c in old.iter().skip(1) {
        if std::mem::take(&mut wanted[c as usize]) {
            order.push(c);
        }
    }
    let at = |c: CellId| {
        let x = grid.cell(c);
        (i64::from(x.row), i64::from(x.col))
    };
    for &c in region {
        if !std::mem::take(&mut wanted[c as usize]) {
            continue;
        }
        let (r, q) = at(c);
        let nearest = (0..order.len())
            .min_by_key(|&i| {
                let (r2, q2) = at(order[i]);
                ((r - r2).abs().max((q - q2).abs()), i)
            })
            .unwrap_or(0);
        order.insert(nearest + 1, c);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn warm_order_keeps_the_old_order_and_places_new_cells_by_their_nearest() {
        let g = parse_ascii("t", "......\n......\n......\n", 10.0, Neighbourhood::Eight)
            .expect("map parses")
            .grid;
        // Row 0 east then row 1 west, from cell 0; the region then loses
        // cells 2 and 7 and gains row 2's cells 12 and 17.
        let old: Vec<CellId> = vec![0, 1, 2, 3, 4, 5, 11, 10, 9, 8, 7, 6];
        let region: Vec<CellId> = vec![0, 1, 3, 4, 5, 6, 8, 9, 10, 11, 12, 17];
        let order = warm_order(&g, &old, &region, 0);
        assert_eq!(order[0], 0);
        let kept: Vec<CellId> = order.iter().copied().filter(|c| old.contains(c)).collect();
        assert_eq!(kept, vec![0, 1, 3, 4, 5, 11, 10, 9, 8, 6]);
        let after = |c: CellId| order[order.iter().position(|&x| x == c).expect("placed") - 1];
        assert_eq!(after(17), 11, "{order:?}");
        assert_eq!(after(12), 6, "{order:?}");
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, region);
        // A launch cell outside the region leads the order and is not repeated.
        let away = warm_order(&g, &[15, 0, 1], &[0, 1, 2], 15);
        assert_eq!(away, vec![15, 0, 1, 2]);
    }
}
