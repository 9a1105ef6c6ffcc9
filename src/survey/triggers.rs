//! Camera triggers in a survey mission. `distance`: DO_SET_CAM_TRIGG_DIST
//! switched on (with one image at once) as the drone leaves the first
//! waypoint of every straight run that covers a new cell, and off at the end
//! of the last such run before a transit over covered cells or the end.
//! `cell`: a waypoint over every cell the tour covers first, each followed
//! by DO_DIGICAM_CONTROL (shoot). ArduPilot starts the DO items after a
//! waypoint as soon as that waypoint is reached, so an item placed after a
//! run's first waypoint acts along that run.
//!
//! Photo count (distance): ArduPilot takes one image when triggering starts
//! and another each time the vehicle is a trigger distance (as the crow
//! flies) from the last. It reaches a waypoint it flies on from once within
//! WPNAV_RADIUS (2 m by default) and starts the next run's items there, so
//! a run ending at such a waypoint is flown [`WAYPOINT_RADIUS_M`] short;
//! the last waypoint it stops at. Measured on ArduCopter 4.5.7 SITL with a
//! servo camera: the count is ArduPilot's image count (tests/sitl).

use crate::area::{CellId, Grid, LatLon, LocalFrame};
use crate::mission::{Mission, MissionItem, MissionSettings, cell_position, turn_indices};
use serde::{Deserialize, Serialize};

/// How a mission triggers the camera.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TriggerMode {
    /// No camera commands.
    #[default]
    None,
    /// DO_SET_CAM_TRIGG_DIST on straight runs.
    Distance,
    /// DO_DIGICAM_CONTROL at every cell centre.
    Cell,
}

/// The camera triggering an assignment carries, so that an onboard replan
/// keeps photographing as the ground plan did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraTrigger {
    pub mode: TriggerMode,
    /// Distance between images on a run, m (distance mode).
    pub distance_m: f64,
}

/// ArduCopter's WPNAV_RADIUS default, m: how early a pass-through waypoint
/// counts as reached.
pub const WAYPOINT_RADIUS_M: f64 = 2.0;

/// One step of a survey mission, before it is placed on the globe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    Takeoff,
    Speed,
    Waypoint(CellId),
    /// Distance triggering on at this spacing (with one image at once).
    CameraOn(f64),
    CameraOff,
    Shoot,
    End,
}

/// A survey mission as steps, with its photo count.
#[derive(Clone, Debug, PartialEq)]
pub struct SurveySteps {
    pub steps: Vec<Step>,
    /// Images the camera takes (distance: ArduPilot's count — one at each
    /// run's start, one per trigger distance flown).
    pub photos: usize,
}

impl SurveySteps {
    /// The steps of the tour `path` (home first and last): take-off, speed,
    /// a waypoint at every turn point (and, with `cell`, every newly covered
    /// cell), the camera commands, the end.
    pub fn new(grid: &Grid, path: &[CellId], mode: TriggerMode, trigger_m: f64) -> SurveySteps {
        let mut steps = vec![Step::Takeoff, Step::Speed];
        let photos = match mode {
            TriggerMode::None => {
                let turns = turn_indices(grid, path);
                steps.extend(turns.iter().map(|&i| Step::Waypoint(path[i])));
                0
            }
            TriggerMode::Distance => distance_steps(grid, path, trigger_m, &mut steps),
            TriggerMode::Cell => cell_steps(grid, path, &mut steps),
        };
        steps.push(Step::End);
        SurveySteps { steps, photos }
    }

    /// Each waypoint's cell and its mission sequence number as ground
    /// stations show it (home is 0, the take-off 1).
    pub fn numbered_waypoints(&self) -> Vec<(CellId, u16)> {
        self.steps
            .iter()
            .enumerate()
            .filter_map(|(k, s)| match s {
                Step::Waypoint(c) => Some((*c, u16::try_from(k + 1).unwrap_or(u16::MAX))),
                _ => None,
            })
            .collect()
    }

    /// The mission on the globe.
    pub fn mission(&self, grid: &Grid, frame: &LocalFrame, s: &MissionSettings) -> Mission {
        let home = self
            .steps
            .iter()
            .find_map(|st| match st {
                Step::Waypoint(c) => Some(cell_position(grid, frame, *c)),
                _ => None,
            })
            .unwrap_or(frame.origin);
        let items = self.steps.iter().map(|st| st.item(grid, frame, s, home)).collect();
        Mission { home, home_alt_m: 0.0, items, speed_m_s: s.speed_m_s }
    }

    /// The items after the first waypoint, without the end: what follows
    /// an anchor waypoint when a mission is continued from it.
    pub fn items_after_first_waypoint(
        &self,
        grid: &Grid,
        frame: &LocalFrame,
        s: &MissionSettings,
    ) -> Vec<MissionItem> {
        let home = frame.origin; // only the take-off and end use it; both are skipped
        self.steps
            .iter()
            .skip_while(|st| !matches!(st, Step::Waypoint(_)))
            .skip(1)
            .filter(|st| **st != Step::End)
            .map(|st| st.item(grid, frame, s, home))
            .collect()
    }
}

impl Step {
    /// The mission item of this step.
    fn item(
        &self,
        grid: &Grid,
        frame: &LocalFrame,
        s: &MissionSettings,
        home: LatLon,
    ) -> MissionItem {
        match *self {
            Step::Takeoff => MissionItem::takeoff(home, s.alt_m),
            Step::Speed => MissionItem::change_speed(s.speed_m_s),
            Step::Waypoint(c) => MissionItem::waypoint(cell_position(grid, frame, c), s.alt_m, 0.0),
            Step::CameraOn(d) => MissionItem::camera_distance(d, true),
            Step::CameraOff => MissionItem::camera_distance(0.0, false),
            Step::Shoot => MissionItem::camera_shoot(),
            Step::End => MissionItem::end(s.end, home),
        }
    }
}

/// Straight runs between turn points; each run that covers a cell not seen
/// before is photographed. Returns the photo count.
fn distance_steps(grid: &Grid, path: &[CellId], trigger_m: f64, steps: &mut Vec<Step>) -> usize {
    let turns = turn_indices(grid, path);
    let mut seen = vec![false; grid.len()];
    if let Some(&c) = path.first() {
        seen[c as usize] = true;
    }
    let mut camera_on = false;
    let mut photos = 0;
    for (k, &i) in turns.iter().enumerate() {
        steps.push(Step::Waypoint(path[i]));
        let Some(&j) = turns.get(k + 1) else { break };
        let mut new = k == 0;
        for &c in &path[i + 1..=j] {
            new |= !seen[c as usize];
            seen[c as usize] = true;
        }
        if new {
            steps.push(Step::CameraOn(trigger_m));
            camera_on = true;
            let (a, b) = (grid.centre_m(path[i]), grid.centre_m(path[j]));
            let last = k + 2 == turns.len();
            let early = if last { 0.0 } else { WAYPOINT_RADIUS_M };
            let run_m = ((b.0 - a.0).hypot(b.1 - a.1) - early).max(0.0);
            photos += 1 + whole_spacings(run_m, trigger_m);
        } else if camera_on {
            steps.push(Step::CameraOff);
            camera_on = false;
        }
    }
    if camera_on {
        steps.push(Step::CameraOff);
    }
    photos
}

/// How many whole `spacing_m` fit in `length_m` (a hair of rounding kept).
fn whole_spacings(length_m: f64, spacing_m: f64) -> usize {
    if spacing_m > 0.0 {
        // Trigger distances are finite and positive; the count is small.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let n = (length_m / spacing_m + 1e-9).floor() as usize;
        n
    } else {
        0
    }
}

/// A waypoint at every turn point and every cell covered first, with a shot
/// after each first cover. Returns the photo count.
fn cell_steps(grid: &Grid, path: &[CellId], steps: &mut Vec<Step>) -> usize {
    let turns = turn_indices(grid, path);
    let mut turn_at = vec![false; path.len()];
    for &i in &turns {
        turn_at[i] = true;
    }
    let mut seen = vec![false; grid.len()];
    let mut photos = 0;
    for (i, &c) in path.iter().enumerate() {
        let first = !seen[c as usize];
        seen[c as usize] = true;
        if first || turn_at[i] {
            steps.push(Step::Waypoint(c));
        }
        if first {
            steps.push(Step::Shoot);
            photos += 1;
        }
    }
    photos
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    fn grid() -> Grid {
        parse_ascii("t", "S....\n.....\n", 10.0, Neighbourhood::Four).unwrap().grid
    }

    #[test]
    fn distance_triggers_cover_new_runs_and_stop_on_transit() {
        let g = grid();
        // Top row out, bottom row back, then a transit back over row 0's home.
        let path = [0, 1, 2, 3, 4, 9, 8, 7, 6, 5, 0];
        let s = SurveySteps::new(&g, &path, TriggerMode::Distance, 15.0);
        use Step::*;
        assert_eq!(
            s.steps,
            vec![
                Takeoff,
                Speed,
                Waypoint(0),
                CameraOn(15.0),
                Waypoint(4),
                CameraOn(15.0),
                Waypoint(9),
                CameraOn(15.0),
                Waypoint(5),
                CameraOff,
                Waypoint(0),
                End
            ]
        );
        // 40 m runs, reached 2 m early: 1 + 2 images each; the 10 m run: 1.
        assert_eq!(s.photos, 3 + 1 + 3);
        // An image every 10 m: 1 + 3 (38 m) + 1 + 3.
        assert_eq!(SurveySteps::new(&g, &path, TriggerMode::Distance, 10.0).photos, 4 + 1 + 4);
        let n = s.numbered_waypoints();
        assert_eq!(n[0], (0, 3));
        assert_eq!(n[1], (4, 5));
    }

    #[test]
    fn cell_triggers_shoot_every_cell_once() {
        let g = grid();
        let path = [0, 1, 2, 3, 4, 9, 8, 7, 6, 5, 0];
        let s = SurveySteps::new(&g, &path, TriggerMode::Cell, 10.0);
        assert_eq!(s.photos, 10);
        let shots = s.steps.iter().filter(|x| **x == Step::Shoot).count();
        assert_eq!(shots, 10);
        // The last waypoint (home again, a turn point) has no shot.
        assert_eq!(s.steps[s.steps.len() - 2], Step::Waypoint(0));
    }
}
