//! The mission that continues a survey after an onboard replan. The new
//! path starts at the waypoint the vehicle is already flying to (the
//! *anchor*), so the drone never leaves its present, validated leg; the
//! mission is laid out so that this waypoint keeps its sequence number
//! (see [`Mission::continuation`]). Before upload the mission itself — not
//! just the planner's path — is checked: its legs are re-walked cell by cell
//! and must stay on passable cells, start at the anchor, end at home, and
//! pass over every target.

use crate::area::{CellId, Dir, LatLon};
use crate::mav::Autopilot;
use crate::mission::{Mission, MissionItem, cmd, turn_points};
use crate::plan::Assignment;

/// Where the new path starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    /// Sequence number of the waypoint the vehicle is flying to.
    pub seq: u16,
    pub cell: CellId,
    /// Heading of the leg into it.
    pub heading: Option<Dir>,
    /// Local position of the waypoint and of the leg's start.
    pub pos: (f64, f64),
    pub from: (f64, f64),
}

/// Index of the first waypoint in a fresh survey mission as the autopilot numbers it.
pub fn natural_first_seq(autopilot: Autopilot) -> usize {
    // ArduPilot: home, takeoff, speed; PX4: takeoff, speed.
    if autopilot == Autopilot::ArduPilot { 3 } else { 2 }
}

/// Finds the anchor: the vehicle's current item must be a waypoint on a free cell of the assignment.
pub fn anchor(
    a: &Assignment,
    items: &[MissionItem],
    current: u16,
    vehicle: (f64, f64),
) -> Result<Anchor, String> {
    let it = items
        .get(current as usize)
        .ok_or_else(|| format!("the current item {current} is not in the known mission"))?;
    if it.command != cmd::NAV_WAYPOINT {
        return Err(format!(
            "the vehicle is flying to item {current} (command {}), not a survey waypoint",
            it.command
        ));
    }
    let pos = a.local(LatLon { lat: it.lat, lon: it.lon });
    let cell = a
        .grid
        .cell_at_m(pos.0, pos.1)
        .filter(|&c| a.passable[c as usize])
        .ok_or_else(|| format!("waypoint {current} is not over a cell this drone may fly"))?;
    // The leg's start: the previous waypoint if there is one, else where the drone is.
    let from = (1..current as usize)
        .rev()
        .map(|k| &items[k])
        .find(|i| i.command == cmd::NAV_WAYPOINT)
        .map(|i| a.local(LatLon { lat: i.lat, lon: i.lon }))
        .unwrap_or(vehicle);
    let heading = Dir::nearest(pos.0 - from.0, pos.1 - from.1)
        .or_else(|| Dir::nearest(pos.0 - vehicle.0, pos.1 - vehicle.1));
    Ok(Anchor { seq: current, cell, heading, pos, from })
}

/// The continuation mission for a planned path (anchor first, home last).
pub fn mission_for(
    a: &Assignment,
    path: &[CellId],
    home: LatLon,
    anchor_seq: u16,
    autopilot: Autopilot,
) -> Mission {
    let pts = turn_points(&a.grid, path);
    // The last point is home: RTL flies the final leg.
    let keep = if pts.len() > 1 { &pts[..pts.len() - 1] } else { &pts[..] };
    let wps: Vec<LatLon> = keep.iter().map(|&c| cell_latlon(a, c)).collect();
    let pad = (anchor_seq as usize).saturating_sub(natural_first_seq(autopilot));
    Mission::continuation(home, &wps, &a.settings(), pad)
}

fn cell_latlon(a: &Assignment, c: CellId) -> LatLon {
    let (e, n) = a.grid.centre_m(c);
    a.frame.to_geo(e, n)
}

/// Walks straight legs between cells, step by step over the assignment's
/// passable cells; refuses a leg off the grid directions or over a cell the
/// drone may not fly.
pub fn walk(a: &Assignment, cells: &[CellId]) -> Result<Vec<CellId>, String> {
    let g = &a.grid;
    let mut walked: Vec<CellId> = cells.first().copied().into_iter().collect();
    for w in cells.windows(2) {
        let (p, q) = (g.cell(w[0]), g.cell(w[1]));
        let (dr, dc) = (i64::from(q.row) - i64::from(p.row), i64::from(q.col) - i64::from(p.col));
        let n = dr.abs().max(dc.abs());
        if n == 0 {
            continue;
        }
        if !(dr == 0 || dc == 0 || dr.abs() == dc.abs()) {
            return Err(format!("the leg {p} → {q} is not along a grid direction"));
        }
        let d = Dir::from_delta((dr / n) as i32, (dc / n) as i32)
            .ok_or_else(|| format!("the leg {p} → {q} has no heading"))?;
        let mut at = w[0];
        for _ in 0..n {
            at = g.step(&a.passable, at, d).ok_or_else(|| {
                format!(
                    "the leg {p} → {q} crosses a cell this drone may not fly over near {}",
                    g.cell(at)
                )
            })?;
            walked.push(at);
        }
    }
    Ok(walked)
}

fn waypoint_cells(a: &Assignment, wps: &[LatLon]) -> Result<Vec<CellId>, String> {
    wps.iter()
        .map(|&p| {
            let (e, n) = a.local(p);
            a.grid.cell_at_m(e, n).ok_or_else(|| format!("waypoint {p:?} is outside the grid"))
        })
        .chain(std::iter::once(Ok(a.home)))
        .collect()
}

/// The cells the vehicle's mission still flies over, from item `from` (its
/// current waypoint) to home; `None` when it does not follow the grid.
pub fn remaining_path(a: &Assignment, items: &[MissionItem], from: u16) -> Option<Vec<CellId>> {
    let wps: Vec<LatLon> = items
        .iter()
        .skip(from as usize)
        .filter(|i| i.command == cmd::NAV_WAYPOINT)
        .map(|i| LatLon { lat: i.lat, lon: i.lon })
        .collect();
    walk(a, &waypoint_cells(a, &wps).ok()?).ok()
}

/// Re-walks the mission's waypoints (then home) cell by cell and checks it.
pub fn check(
    a: &Assignment,
    m: &Mission,
    anchor: CellId,
    targets: &[CellId],
) -> Result<Vec<CellId>, String> {
    let cells = waypoint_cells(a, &m.waypoints())?;
    if cells.first() != Some(&anchor) {
        return Err("the mission does not start at the waypoint the vehicle is flying to".into());
    }
    let walked = walk(a, &cells)?;
    let g = &a.grid;
    let mut seen = vec![false; g.len()];
    for &c in &walked {
        seen[c as usize] = true;
    }
    if let Some(&miss) = targets.iter().find(|&&c| !seen[c as usize]) {
        return Err(format!("the mission leaves cell {} uncovered", g.cell(miss)));
    }
    Ok(walked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::EnergyModel;
    use crate::mav::mission::items_for;
    use crate::mission::MissionSettings;
    use crate::plan::replan::plan_remaining;
    use crate::plan::{Algo, SolveOptions};

    use crate::plan::replan::tests::assignment;

    #[test]
    fn continuation_keeps_the_anchor_sequence_and_passes_its_check() {
        let a = assignment();
        // The vehicle flies the top row eastwards, towards cell 4 as item 5.
        let home = cell_latlon(&a, 0);
        let old = Mission::survey(
            home,
            &[cell_latlon(&a, 2), cell_latlon(&a, 3), cell_latlon(&a, 4)],
            &MissionSettings::default(),
        );
        let items = items_for(&old, Autopilot::ArduPilot);
        let vehicle = (33.0, 35.0);
        let an = anchor(&a, &items, 5, vehicle).unwrap();
        assert_eq!(an.cell, 4);
        assert_eq!(an.heading, Some(Dir::E));
        let targets: Vec<CellId> = a.region.iter().copied().filter(|&c| c > 4).collect();
        let old_rest = remaining_path(&a, &items, 5).unwrap();
        assert_eq!(old_rest.first(), Some(&4));
        let sol = plan_remaining(
            &a,
            &targets,
            an.cell,
            an.heading,
            EnergyModel::PAPER,
            &SolveOptions { algo: Algo::Lkhd, ..Default::default() },
            Some(crate::plan::replan::order_along(&old_rest, an.cell, &targets)),
        )
        .unwrap();
        let m = mission_for(&a, &sol.path, home, an.seq, Autopilot::ArduPilot);
        let up = items_for(&m, Autopilot::ArduPilot);
        let first = up.iter().skip(1).position(|i| i.command == cmd::NAV_WAYPOINT).unwrap() + 1;
        assert_eq!(first, 5, "the anchor keeps its sequence number");
        assert_eq!(up[5].lat, items[5].lat);
        let walked = check(&a, &m, an.cell, &targets).unwrap();
        assert_eq!(walked.first(), Some(&4));
        assert_eq!(walked.last(), Some(&a.home));
    }

    #[test]
    fn a_mission_through_an_obstacle_or_missing_a_cell_is_refused() {
        let a = assignment();
        let home = cell_latlon(&a, 0);
        // Straight from cell 1 (row 0, col 1) to cell 25 (row 3, col 1) is fine; 2 → 26 crosses the block.
        let through = Mission::survey(
            home,
            &[cell_latlon(&a, 2), cell_latlon(&a, 26)],
            &MissionSettings::default(),
        );
        let e = check(&a, &through, 2, &[]).unwrap_err();
        assert!(e.contains("may not fly"), "{e}");
        let short = Mission::survey(home, &[cell_latlon(&a, 1)], &MissionSettings::default());
        let e = check(&a, &short, 1, &[31]).unwrap_err();
        assert!(e.contains("uncovered"), "{e}");
        let wrong_start = Mission::survey(home, &[cell_latlon(&a, 1)], &MissionSettings::default());
        assert!(check(&a, &wrong_start, 7, &[]).is_err());
    }
}
