//! The mission that continues a survey after an onboard replan.
//!
//! The continuation keeps the vehicle's own items up to the waypoint it is
//! flying to (the *anchor*) unchanged, at their sequence numbers, and
//! replaces only what follows: the new path starts at the anchor. Nothing
//! is sent to make an item current: the vehicle flies on to the same
//! waypoint as before, so it can never be sent back to one it has passed.
//! (ArduCopter 4.5 raises a CRITICAL "Auto mission changed, restarted
//! command" for every item written while it flies AUTO, whatever the item —
//! measured on SITL — so the policy uploads while the vehicle holds in
//! LOITER; see `policy`.)
//!
//! The new path ends with a waypoint over the plan's home cell before the
//! RTL (RTL flies to where the copter was armed, not to the home cell), or
//! with LAND there when the straight line from the home cell to the arming
//! point would cross a cell the drone may not fly over.
//!
//! Before upload the mission itself — not just the planner's path — is
//! checked: its legs from the anchor are re-walked cell by cell and must
//! stay on passable cells, end at home, and pass over every target; the
//! kept items must equal the vehicle's.

use crate::area::{CellId, Dir, LatLon};
use crate::mav::progress::is_nav;
use crate::mission::{MissionEnd, MissionItem, cmd, turn_points};
use crate::plan::Assignment;
use crate::survey::{SurveySteps, TriggerMode};

/// Waypoints kept unchanged from the one being flown (it included).
pub const FIXED_WAYPOINTS: usize = 1;

/// Where the new path starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchor {
    /// Sequence number of the last kept waypoint.
    pub seq: u16,
    pub cell: CellId,
    /// Heading of the leg into it.
    pub heading: Option<Dir>,
    /// Local position of the anchor and of the waypoint before it.
    pub pos: (f64, f64),
    pub from: (f64, f64),
    /// The kept waypoints still to fly, from the one being flown to the
    /// anchor (local positions): the vehicle flies these whatever the plan.
    pub ahead: Vec<(f64, f64)>,
}

/// Finds the anchor from the item being flown (`current`): the kept
/// waypoints must be survey waypoints over cells of the assignment.
pub fn anchor(
    a: &Assignment,
    items: &[MissionItem],
    current: u16,
    vehicle: (f64, f64),
) -> Result<Anchor, String> {
    let it = items
        .get(usize::from(current))
        .ok_or_else(|| format!("the current item {current} is not in the known mission"))?;
    if it.command != cmd::NAV_WAYPOINT {
        return Err(format!(
            "the vehicle is flying to item {current} (command {}), not a survey waypoint",
            it.command
        ));
    }
    let mut kept = Vec::new();
    for (seq, item) in items.iter().enumerate().skip(usize::from(current)) {
        if kept.len() == FIXED_WAYPOINTS {
            break;
        }
        if !is_nav(item.command) {
            continue;
        }
        if item.command != cmd::NAV_WAYPOINT {
            return Err(format!(
                "the mission ends within {} waypoints (item {seq} is command {}): nothing left to replan",
                FIXED_WAYPOINTS, item.command
            ));
        }
        kept.push(seq as u16);
    }
    if kept.len() < FIXED_WAYPOINTS {
        return Err(format!(
            "fewer than {FIXED_WAYPOINTS} waypoints are left: nothing left to replan"
        ));
    }
    let local = |seq: u16| {
        let i = &items[usize::from(seq)];
        a.local(LatLon { lat: i.lat, lon: i.lon })
    };
    let ahead: Vec<(f64, f64)> = kept.iter().map(|&s| local(s)).collect();
    let seq = kept[kept.len() - 1];
    let pos = ahead[ahead.len() - 1];
    let cell = a
        .grid
        .cell_at_m(pos.0, pos.1)
        .filter(|&c| a.passable[c as usize])
        .ok_or_else(|| format!("waypoint {seq} is not over a cell this drone may fly"))?;
    let from = if ahead.len() >= 2 { ahead[ahead.len() - 2] } else { vehicle };
    let heading = Dir::nearest(pos.0 - from.0, pos.1 - from.1);
    Ok(Anchor { seq, cell, heading, pos, from, ahead })
}

fn cell_latlon(a: &Assignment, c: CellId) -> LatLon {
    let (e, n) = a.grid.centre_m(c);
    a.frame.to_geo(e, n)
}

/// The cells a straight line between two local points passes over (sampled
/// at a tenth of a cell), for the RTL leg from the home cell to where the
/// copter was armed.
fn cells_on_line(a: &Assignment, p: (f64, f64), q: (f64, f64)) -> Vec<Option<CellId>> {
    let len = (q.0 - p.0).hypot(q.1 - p.1);
    let steps = ((len / (a.grid.cell_m() / 10.0)).ceil() as usize).max(1);
    (0..=steps)
        .map(|k| {
            let f = k as f64 / steps as f64;
            a.grid.cell_at_m(p.0 + f * (q.0 - p.0), p.1 + f * (q.1 - p.1))
        })
        .collect()
}

/// How the continuation ends: RTL from the home cell, unless the straight
/// flight from there to the arming point (`armed_at`) would cross a cell of
/// the grid this drone may not fly over — then LAND on the home cell.
pub fn ending(a: &Assignment, armed_at: Option<LatLon>) -> MissionEnd {
    let Some(p) = armed_at else { return MissionEnd::Rtl };
    let home = a.grid.centre_m(a.home);
    let blocked = cells_on_line(a, home, a.local(p))
        .into_iter()
        .any(|c| c.is_some_and(|c| !a.passable[c as usize]));
    if blocked { MissionEnd::Land } else { MissionEnd::Rtl }
}

/// The continuation: the vehicle's items up to the anchor, unchanged, then
/// the planned path (from the anchor cell to home) as waypoints, a waypoint
/// over the home cell, and the end.
pub fn mission_for(
    a: &Assignment,
    items: &[MissionItem],
    anchor_seq: u16,
    path: &[CellId],
    end: MissionEnd,
) -> Vec<MissionItem> {
    let s = a.settings();
    let mut out: Vec<MissionItem> = items[..=usize::from(anchor_seq)].to_vec();
    let pts = turn_points(&a.grid, path);
    // The first turn point is the anchor itself, the last the home cell;
    // the camera commands of the ground plan's triggering come with them.
    let (mode, distance) =
        a.file.camera.map_or((TriggerMode::None, 0.0), |c| (c.mode, c.distance_m));
    let steps = SurveySteps::new(&a.grid, path, mode, distance);
    out.extend(steps.items_after_first_waypoint(&a.grid, &a.frame, &s));
    if pts.len() <= 1 {
        out.push(MissionItem::waypoint(cell_latlon(a, a.home), s.alt_m, 0.0));
    }
    out.push(MissionItem::end(end, cell_latlon(a, a.home)));
    out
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

/// The cells of the waypoints from item `from` on (a LAND's position
/// counts; RTL flies to the arming point, which is not a grid waypoint).
fn waypoint_cells(a: &Assignment, items: &[MissionItem], from: u16) -> Result<Vec<CellId>, String> {
    items
        .iter()
        .enumerate()
        .skip(usize::from(from))
        .filter(|(_, i)| matches!(i.command, cmd::NAV_WAYPOINT | cmd::NAV_LAND))
        .map(|(seq, i)| {
            let (e, n) = a.local(LatLon { lat: i.lat, lon: i.lon });
            a.grid.cell_at_m(e, n).ok_or_else(|| format!("item {seq} is outside the grid"))
        })
        .collect()
}

/// The cells the vehicle's mission still flies over, from item `from` to
/// the home cell; `None` when it does not follow the grid.
pub fn remaining_path(a: &Assignment, items: &[MissionItem], from: u16) -> Option<Vec<CellId>> {
    let mut cells = waypoint_cells(a, items, from).ok()?;
    if cells.last() != Some(&a.home) {
        cells.push(a.home);
    }
    walk(a, &cells).ok()
}

/// Checks a continuation before upload: the items up to the anchor equal
/// the vehicle's, and the legs from the anchor re-walked cell by cell stay
/// on passable cells, end on the home cell and pass over every target.
pub fn check(
    a: &Assignment,
    vehicle_items: &[MissionItem],
    new: &[MissionItem],
    anchor: &Anchor,
    targets: &[CellId],
) -> Result<Vec<CellId>, String> {
    let keep = usize::from(anchor.seq) + 1;
    let kept = new.len() >= keep
        && vehicle_items.len() >= keep
        && new[..keep].iter().zip(&vehicle_items[..keep]).all(|(x, y)| x.same_as(y));
    if !kept {
        return Err(format!(
            "the mission does not keep the vehicle's items 0..={} unchanged",
            anchor.seq
        ));
    }
    let cells = waypoint_cells(a, new, anchor.seq)?;
    if cells.first() != Some(&anchor.cell) {
        return Err("the new path does not start at the anchor waypoint".into());
    }
    if cells.last() != Some(&a.home) {
        return Err("the mission does not end over the home cell".into());
    }
    let last = new.last().map(|i| i.command);
    if !matches!(last, Some(cmd::NAV_RETURN_TO_LAUNCH | cmd::NAV_LAND)) {
        return Err("the mission does not end with RTL or LAND".into());
    }
    let walked = walk(a, &cells)?;
    let mut seen = vec![false; a.grid.len()];
    for &c in &walked {
        seen[c as usize] = true;
    }
    if let Some(&miss) = targets.iter().find(|&&c| !seen[c as usize]) {
        return Err(format!("the mission leaves cell {} uncovered", a.grid.cell(miss)));
    }
    Ok(walked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::EnergyModel;
    use crate::mav::Autopilot;
    use crate::mav::mission::items_for;
    use crate::mission::{Mission, MissionSettings};
    use crate::plan::replan::plan_remaining;
    use crate::plan::{Algo, SolveOptions};

    use crate::plan::replan::tests::assignment;

    fn along_top_row(a: &Assignment) -> Vec<MissionItem> {
        let home = cell_latlon(a, 0);
        let wps: Vec<LatLon> = (0..7).map(|c| cell_latlon(a, c)).collect();
        items_for(&Mission::survey(home, &wps, &MissionSettings::default()), Autopilot::ArduPilot)
    }

    #[test]
    fn the_continuation_keeps_the_watched_items_and_passes_its_check() {
        let a = assignment();
        // The vehicle flies the top row eastwards: items 0 home, 1 take-off,
        // 2 speed, 3.. waypoints over cells 0..6; it is flying to item 5 (cell 2).
        let items = along_top_row(&a);
        let vehicle = (13.0, 35.0);
        let an = anchor(&a, &items, 5, vehicle).unwrap();
        assert_eq!(an.seq, 5 + FIXED_WAYPOINTS as u16 - 1);
        assert_eq!(an.cell, 2 + FIXED_WAYPOINTS as u32 - 1);
        assert_eq!(an.heading, Some(Dir::E));
        assert_eq!(an.ahead.len(), FIXED_WAYPOINTS);
        let targets: Vec<CellId> = a.region.iter().copied().filter(|&c| c > 6).collect();
        let old_rest = remaining_path(&a, &items, an.seq).unwrap();
        assert_eq!(old_rest.first(), Some(&an.cell));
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
        let new = mission_for(&a, &items, an.seq, &sol.path, MissionEnd::Rtl);
        assert!(new.iter().zip(&items).take(usize::from(an.seq) + 1).all(|(x, y)| x.same_as(y)));
        let walked = check(&a, &items, &new, &an, &targets).unwrap();
        assert_eq!(walked.first(), Some(&an.cell));
        assert_eq!(walked.last(), Some(&a.home));
        assert_eq!(new[new.len() - 2].command, cmd::NAV_WAYPOINT, "home cell before RTL");
        assert_eq!(new.last().map(|i| i.command), Some(cmd::NAV_RETURN_TO_LAUNCH));
        // Changing a kept item is refused.
        let mut moved = new.clone();
        moved[usize::from(an.seq)].lat += 1e-4;
        assert!(check(&a, &items, &moved, &an, &targets).is_err());
        // Flying to the RTL there is nothing to replan.
        assert!(anchor(&a, &items, items.len() as u16 - 1, vehicle).is_err());
    }

    #[test]
    fn a_continuation_keeps_the_ground_plans_camera_triggers() {
        let mut a = assignment();
        a.file.camera =
            Some(crate::survey::CameraTrigger { mode: TriggerMode::Distance, distance_m: 4.0 });
        let items = along_top_row(&a);
        let an = anchor(&a, &items, 5, (13.0, 35.0)).unwrap();
        let targets: Vec<CellId> = a.region.iter().copied().filter(|&c| c > 6).collect();
        let sol = plan_remaining(
            &a,
            &targets,
            an.cell,
            an.heading,
            EnergyModel::PAPER,
            &SolveOptions { algo: Algo::Lkhd, ..Default::default() },
            None,
        )
        .unwrap();
        let new = mission_for(&a, &items, an.seq, &sol.path, MissionEnd::Rtl);
        let after = &new[usize::from(an.seq) + 1..];
        // Triggering starts right after the anchor and is stopped at the end.
        assert_eq!(after[0].command, cmd::DO_SET_CAM_TRIGG_DIST);
        assert_eq!(after[0].params[0], 4.0);
        let last_cam = after.iter().rev().find(|i| i.command == cmd::DO_SET_CAM_TRIGG_DIST);
        assert_eq!(last_cam.map(|i| i.params[0]), Some(0.0));
        check(&a, &items, &new, &an, &targets).unwrap();
    }

    #[test]
    fn a_mission_through_an_obstacle_or_missing_a_cell_is_refused() {
        let a = assignment();
        let items = along_top_row(&a);
        let an = anchor(&a, &items, 6, (25.0, 35.0)).unwrap();
        assert_eq!(an.cell, 3);
        // Straight from the anchor (cell 3, row 0) to cell 27 (row 3, col 3) crosses the block.
        let mut through = items[..=usize::from(an.seq)].to_vec();
        for c in [27, a.home] {
            through.push(MissionItem::waypoint(cell_latlon(&a, c), 30.0, 0.0));
        }
        through.push(MissionItem::end(MissionEnd::Rtl, cell_latlon(&a, a.home)));
        let e = check(&a, &items, &through, &an, &[]).unwrap_err();
        assert!(e.contains("may not fly") || e.contains("grid direction"), "{e}");
        let short = mission_for(&a, &items, an.seq, &[an.cell, 2, 1, 0], MissionEnd::Rtl);
        let e = check(&a, &items, &short, &an, &[31]).unwrap_err();
        assert!(e.contains("uncovered"), "{e}");
    }

    #[test]
    fn rtl_across_an_obstacle_becomes_a_landing_on_the_home_cell() {
        let a = assignment();
        let home = a.grid.centre_m(a.home);
        // Armed right next to the home cell: RTL is fine.
        assert_eq!(ending(&a, Some(a.frame.to_geo(home.0 + 3.0, home.1))), MissionEnd::Rtl);
        // Armed beyond the obstacle block (see the fixture): land on the home cell instead.
        let beyond = a.grid.centre_m(27);
        let far = a.frame.to_geo(beyond.0, beyond.1 - 10.0);
        let through = cells_on_line(&a, home, a.local(far))
            .into_iter()
            .any(|c| c.is_some_and(|c| !a.passable[c as usize]));
        assert_eq!(ending(&a, Some(far)), if through { MissionEnd::Land } else { MissionEnd::Rtl });
        assert!(through, "the fixture's block lies between home and that point");
    }
}
