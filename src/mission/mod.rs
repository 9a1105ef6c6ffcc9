//! Missions: a planned tour as the waypoint list an autopilot flies, and
//! that list to and from files — QGroundControl `.plan` JSON and the
//! QGC WPL 110 text format (Mission Planner's, the reference's). MAVLink
//! command and frame numbers are the common dialect's.

mod qgc_plan;
mod wpl;

pub use qgc_plan::{
    FIRMWARE_ARDUPILOT, FIRMWARE_PX4, read_qgc_plan, write_qgc_plan, write_qgc_plan_for,
};
pub use wpl::{read_wpl, write_wpl};

use crate::area::{CellId, Grid, LatLon, LocalFrame};
use serde::Serialize;

/// MAVLink `MAV_CMD` numbers used in our missions.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const DO_CHANGE_SPEED: u16 = 178;
    pub const DO_DIGICAM_CONTROL: u16 = 203;
    pub const DO_SET_CAM_TRIGG_DIST: u16 = 206;
}

/// MAVLink `MAV_FRAME` numbers used in our missions.
pub mod frame {
    pub const GLOBAL: u8 = 0;
    pub const MISSION: u8 = 2;
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
}

/// How the drone ends its mission.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MissionEnd {
    /// NAV_RETURN_TO_LAUNCH: the autopilot flies home and lands.
    Rtl,
    /// NAV_LAND at the home position (the tour already ends there).
    Land,
}

/// Altitude, speed and ending of generated missions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissionSettings {
    /// Flight altitude above home, metres.
    pub alt_m: f64,
    /// Ground speed, m/s.
    pub speed_m_s: f64,
    pub end: MissionEnd,
}

impl Default for MissionSettings {
    fn default() -> Self {
        MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl }
    }
}

impl MissionSettings {
    /// Refuses settings no drone should fly.
    pub fn check(&self) -> Result<(), MissionError> {
        if !(self.alt_m.is_finite() && self.alt_m > 0.0 && self.alt_m <= 500.0) {
            return Err(MissionError::new(format!(
                "altitude {} m is not valid: use 0 < alt ≤ 500 m above home",
                self.alt_m
            )));
        }
        if !(self.speed_m_s.is_finite() && self.speed_m_s > 0.0 && self.speed_m_s <= 30.0) {
            return Err(MissionError::new(format!(
                "speed {} m/s is not valid: use 0 < speed ≤ 30 m/s",
                self.speed_m_s
            )));
        }
        Ok(())
    }
}

/// One mission item, as MAVLink's MISSION_ITEM_INT carries it: in global
/// frames x/y are degrees (`lat`, `lon`); in other frames they are the
/// command's param5/param6 as plain numbers (DO_DIGICAM_CONTROL's
/// "shoot" is `lat` = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissionItem {
    pub command: u16,
    pub frame: u8,
    /// param1..param4; NaN means "unset/keep" (written as null in `.plan`).
    pub params: [f64; 4],
    pub lat: f64,
    pub lon: f64,
    pub alt: f64,
    pub autocontinue: bool,
}

impl MissionItem {
    /// The same item as the autopilot stores it: NaN parameters ("unset")
    /// equal each other, positions equal to the 1e-7° of MISSION_ITEM_INT
    /// and altitudes to a millimetre.
    pub fn same_as(&self, o: &MissionItem) -> bool {
        let param = |a: f64, b: f64| (a.is_nan() && b.is_nan()) || a == b;
        self.command == o.command
            && self.frame == o.frame
            && self.autocontinue == o.autocontinue
            && self.params.iter().zip(&o.params).all(|(a, b)| param(*a, *b))
            && (self.lat - o.lat).abs() < 0.5e-7
            && (self.lon - o.lon).abs() < 0.5e-7
            && (self.alt - o.alt).abs() < 1e-3
    }

    fn at(command: u16, frame: u8, params: [f64; 4], p: LatLon, alt: f64) -> Self {
        MissionItem { command, frame, params, lat: p.lat, lon: p.lon, alt, autocontinue: true }
    }

    /// NAV_TAKEOFF at `home` to `alt_m` above it.
    pub fn takeoff(home: LatLon, alt_m: f64) -> Self {
        Self::at(
            cmd::NAV_TAKEOFF,
            frame::GLOBAL_RELATIVE_ALT,
            [0.0, 0.0, 0.0, f64::NAN],
            home,
            alt_m,
        )
    }

    /// NAV_WAYPOINT at `p`, `alt_m` above home, holding `hold_s` seconds there.
    pub fn waypoint(p: LatLon, alt_m: f64, hold_s: f64) -> Self {
        Self::at(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL_RELATIVE_ALT,
            [hold_s, 0.0, 0.0, f64::NAN],
            p,
            alt_m,
        )
    }

    /// DO_CHANGE_SPEED to `speed_m_s` ground speed.
    pub fn change_speed(speed_m_s: f64) -> Self {
        MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, speed_m_s, -1.0, 0.0],
            lat: 0.0,
            lon: 0.0,
            alt: 0.0,
            autocontinue: true,
        }
    }

    /// A non-positional command (MAV_FRAME_MISSION) with params 1–4 and param5.
    fn command(command: u16, params: [f64; 4], param5: f64) -> Self {
        MissionItem {
            command,
            frame: frame::MISSION,
            params,
            lat: param5,
            lon: 0.0,
            alt: 0.0,
            autocontinue: true,
        }
    }

    /// DO_SET_CAM_TRIGG_DIST: an image every `distance_m` (0 stops), and
    /// one at once when `shoot_now`.
    pub fn camera_distance(distance_m: f64, shoot_now: bool) -> Self {
        Self::command(
            cmd::DO_SET_CAM_TRIGG_DIST,
            [distance_m, 0.0, if shoot_now { 1.0 } else { 0.0 }, 0.0],
            0.0,
        )
    }

    /// DO_DIGICAM_CONTROL with "shoot" set: one image now.
    pub fn camera_shoot() -> Self {
        Self::command(cmd::DO_DIGICAM_CONTROL, [0.0; 4], 1.0)
    }

    /// The last item: RTL, or LAND at `home`.
    pub fn end(end: MissionEnd, home: LatLon) -> Self {
        match end {
            MissionEnd::Rtl => MissionItem {
                command: cmd::NAV_RETURN_TO_LAUNCH,
                frame: frame::MISSION,
                params: [0.0; 4],
                lat: 0.0,
                lon: 0.0,
                alt: 0.0,
                autocontinue: true,
            },
            MissionEnd::Land => Self::at(
                cmd::NAV_LAND,
                frame::GLOBAL_RELATIVE_ALT,
                [0.0, 0.0, 0.0, f64::NAN],
                home,
                0.0,
            ),
        }
    }
}

/// A mission: the home position and the items after it.
#[derive(Clone, Debug, PartialEq)]
pub struct Mission {
    pub home: LatLon,
    /// Home altitude AMSL when known (0 otherwise; autopilots use their own).
    pub home_alt_m: f64,
    pub items: Vec<MissionItem>,
    /// Cruise speed recorded in `.plan` files, m/s.
    pub speed_m_s: f64,
}

impl Mission {
    /// The ground speed the mission's first DO_CHANGE_SPEED sets, m/s.
    pub fn speed_from_items(items: &[MissionItem]) -> Option<f64> {
        items
            .iter()
            .find(|i| i.command == cmd::DO_CHANGE_SPEED && i.params[1] > 0.0)
            .map(|i| i.params[1])
    }

    /// Takeoff at home, the speed, every waypoint at the survey altitude, then RTL or LAND.
    pub fn survey(home: LatLon, waypoints: &[LatLon], s: &MissionSettings) -> Mission {
        let mut items =
            vec![MissionItem::takeoff(home, s.alt_m), MissionItem::change_speed(s.speed_m_s)];
        items.extend(waypoints.iter().map(|&w| MissionItem::waypoint(w, s.alt_m, 0.0)));
        items.push(MissionItem::end(s.end, home));
        Mission { home, home_alt_m: 0.0, items, speed_m_s: s.speed_m_s }
    }

    /// The same mission with altitudes above mean sea level: every item
    /// above home becomes MAV_FRAME_GLOBAL at `ground_amsl_m` plus its
    /// altitude (flat ground), and home sits at `ground_amsl_m`.
    pub fn to_amsl(mut self, ground_amsl_m: f64) -> Mission {
        for it in &mut self.items {
            if it.frame == frame::GLOBAL_RELATIVE_ALT {
                it.frame = frame::GLOBAL;
                it.alt += ground_amsl_m;
            }
        }
        self.home_alt_m = ground_amsl_m;
        self
    }

    /// Index in `items` of the first NAV_WAYPOINT.
    pub fn first_waypoint_index(&self) -> Option<usize> {
        self.items.iter().position(|i| i.command == cmd::NAV_WAYPOINT)
    }

    /// The NAV_WAYPOINT positions, in order.
    pub fn waypoints(&self) -> Vec<LatLon> {
        self.items
            .iter()
            .filter(|i| i.command == cmd::NAV_WAYPOINT)
            .map(|i| LatLon { lat: i.lat, lon: i.lon })
            .collect()
    }
}

/// Something wrong with a mission file or setting.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{message}")]
pub struct MissionError {
    pub message: String,
}

impl MissionError {
    pub fn new(message: impl Into<String>) -> Self {
        MissionError { message: message.into() }
    }
}

/// Turn points of a flown cell path: the first and last cell and every cell
/// where the heading changes. Collinear cell centres in between are merged
/// into one leg; they all still lie on it.
pub fn turn_points(grid: &Grid, path: &[CellId]) -> Vec<CellId> {
    turn_indices(grid, path).into_iter().map(|k| path[k]).collect()
}

/// Where in `path` its turn points are (see [`turn_points`]).
pub fn turn_indices(grid: &Grid, path: &[CellId]) -> Vec<usize> {
    let mask = grid.free_mask();
    (0..path.len())
        .filter(|&k| {
            k == 0
                || k + 1 == path.len()
                || grid.step_dir(mask, path[k - 1], path[k])
                    != grid.step_dir(mask, path[k], path[k + 1])
        })
        .collect()
}

/// The geographic position of a cell centre.
pub fn cell_position(grid: &Grid, frame: &LocalFrame, c: CellId) -> LatLon {
    let (e, n) = grid.centre_m(c);
    frame.to_geo(e, n)
}

/// A drone's survey mission from its flown path (home first and last).
/// The first and last turn points — the home cell — are waypoints too: the
/// copter climbs wherever it was armed and ArduPilot's RTL flies to that
/// arming point, so only explicit waypoints over the home cell make the
/// first and last legs the planned ones (and cover their cells).
pub fn mission_for_path(
    grid: &Grid,
    frame: &LocalFrame,
    path: &[CellId],
    s: &MissionSettings,
) -> Mission {
    let pts = turn_points(grid, path);
    let home = cell_position(grid, frame, pts[0]);
    let wps: Vec<LatLon> = pts.iter().map(|&c| cell_position(grid, frame, c)).collect();
    Mission::survey(home, &wps, s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Neighbourhood, parse_ascii};

    #[test]
    fn collinear_centres_merge_but_stay_on_the_path() {
        let g = parse_ascii("t", "S....\n.....\n", 10.0, Neighbourhood::Eight).unwrap().grid;
        // Along the top row and back along the bottom.
        let path = [0, 1, 2, 3, 4, 9, 8, 7, 6, 5, 0];
        let tp = turn_points(&g, &path);
        assert_eq!(tp, vec![0, 4, 9, 5, 0]);
        // Every dropped centre lies on the segment between its turn points.
        for w in tp.windows(2) {
            let (a, b) = (g.centre_m(w[0]), g.centre_m(w[1]));
            let ia = path.iter().position(|&c| c == w[0]).unwrap();
            for &c in path.iter().skip(ia + 1).take_while(|&&c| c != w[1]) {
                let p = g.centre_m(c);
                let cross = (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0);
                assert!(cross.abs() < 1e-9);
            }
        }
    }

    #[test]
    fn survey_mission_shape() {
        let home = LatLon { lat: 43.0, lon: -78.79 };
        let wps = [LatLon { lat: 43.001, lon: -78.79 }, LatLon { lat: 43.001, lon: -78.789 }];
        let m = Mission::survey(home, &wps, &MissionSettings::default());
        let cmds: Vec<u16> = m.items.iter().map(|i| i.command).collect();
        assert_eq!(cmds, vec![22, 178, 16, 16, 20]);
        assert_eq!(m.items[2].frame, frame::GLOBAL_RELATIVE_ALT);
        assert_eq!(m.items[2].alt, 30.0);
        assert_eq!(m.waypoints(), wps.to_vec());
        let land = Mission::survey(
            home,
            &wps,
            &MissionSettings { end: MissionEnd::Land, ..Default::default() },
        );
        assert_eq!(land.items.last().unwrap().command, cmd::NAV_LAND);
        assert!(MissionSettings { alt_m: -5.0, ..Default::default() }.check().is_err());
        assert!(MissionSettings { speed_m_s: 0.0, ..Default::default() }.check().is_err());
    }
}
