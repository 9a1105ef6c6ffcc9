//! Mission transfers with the autopilot: their settings, reports and
//! errors, our items as MISSION_ITEM_INT and back, and upload, download and
//! clear over the live link (the protocol itself is in
//! `mav/mission_exchange.rs`). ArduPilot keeps home at seq 0 (we send a
//! placeholder it overwrites, and drop it on download); PX4 does not.

use super::exchange::{self, LinkPort};
use super::link::{Link, LinkError};
pub use super::mission_exchange::{Clear, Download, NO_SPACE_RETRIES, Upload};
use super::telemetry::{Autopilot, Target};
use crate::mission::{Mission, MissionItem, frame};
use mavlink::dialects::ardupilotmega as apm;
use num_traits::{FromPrimitive as _, ToPrimitive as _};
use serde::Serialize;
use std::time::Duration;

/// Timeouts and retries of transfers.
#[derive(Clone, Copy, Debug)]
pub struct TransferConfig {
    /// Waiting for the first reply (MAVLink default 1500 ms).
    pub timeout: Duration,
    /// Waiting for the next item while downloading (default 250 ms).
    pub item_timeout: Duration,
    /// Resends of one step before giving up. The MAVLink suggestion is 5; at
    /// 20 % loss each way a step fails 36 % of the time, so 5 retries lose
    /// a 200-item download one time in three — flight software uses 10.
    pub retries: u32,
}

impl Default for TransferConfig {
    fn default() -> Self {
        TransferConfig {
            timeout: Duration::from_millis(1500),
            item_timeout: Duration::from_millis(250),
            retries: 10,
        }
    }
}

/// How a transfer went.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq, Eq)]
pub struct TransferReport {
    pub items: usize,
    /// Our resends after a timeout.
    pub retries: u32,
    /// Requests for an item already sent (the vehicle's own retries).
    pub duplicate_requests: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum TransferError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("no autopilot on the link yet")]
    NoAutopilot,
    #[error("the autopilot did not answer {what} after {retries} retries")]
    Timeout { what: &'static str, retries: u32 },
    #[error("the autopilot rejected the mission: {0}")]
    Rejected(String),
    #[error("the autopilot asked for item {seq} of a {count}-item mission")]
    BadRequest { seq: u16, count: u16 },
}

/// Our item as MISSION_ITEM_INT (positions in GLOBAL_RELATIVE_ALT_INT, as
/// the autopilots expect in MISSION_ITEM_INT even though the dialect now
/// calls the `_INT` frames deprecated synonyms).
// MAVLink's own widths: parameters and altitude are f32, degrees × 1e7 fit i32.
#[allow(deprecated, clippy::cast_possible_truncation)]
pub fn to_item_int(it: &MissionItem, seq: u16, t: &Target) -> apm::MISSION_ITEM_INT_DATA {
    let frame = match it.frame {
        frame::GLOBAL_RELATIVE_ALT => apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        frame::GLOBAL => apm::MavFrame::MAV_FRAME_GLOBAL_INT,
        f => apm::MavFrame::from_u8(f).unwrap_or(apm::MavFrame::MAV_FRAME_MISSION),
    };
    let p = |x: f64| if x.is_nan() { f32::NAN } else { x as f32 };
    // Positions carry degrees × 1e7; other commands param5/param6 as they are.
    let global = is_global(it.frame) && carries_position(it.command);
    let xy = |v: f64| if global { (v * 1e7).round() as i32 } else { v.round() as i32 };
    apm::MISSION_ITEM_INT_DATA {
        param1: p(it.params[0]),
        param2: p(it.params[1]),
        param3: p(it.params[2]),
        param4: p(it.params[3]),
        x: xy(it.lat),
        y: xy(it.lon),
        z: it.alt as f32,
        seq,
        command: apm::MavCmd::from_u16(it.command).unwrap_or(apm::MavCmd::MAV_CMD_NAV_WAYPOINT),
        target_system: t.system,
        target_component: t.component,
        frame,
        current: 0,
        autocontinue: u8::from(it.autocontinue),
        mission_type: apm::MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

/// Whether an item's x/y are a position: MAV_FRAME_GLOBAL (0),
/// GLOBAL_RELATIVE_ALT (3), their `_INT` twins (5, 6) and the terrain
/// frames (10, 11).
fn is_global(f: u8) -> bool {
    matches!(f, 0 | 3 | 5 | 6 | 10 | 11)
}

/// Whether a command's x/y are a position: ArduPilot's `stored_in_location`
/// list (NAV_WAYPOINT, the loiters, LAND, TAKEOFF, CONTINUE_AND_CHANGE_ALT,
/// LOITER_TO_ALT, SPLINE_WAYPOINT, GUIDED_ENABLE, DO_SET_HOME,
/// DO_LAND_START, DO_GO_AROUND, DO_SET_ROI, the VTOL take-off and landing,
/// PAYLOAD_PLACE).
pub fn carries_position(command: u16) -> bool {
    matches!(command, 16..=19 | 21 | 22 | 30 | 31 | 82 | 84 | 85 | 92 | 94 | 179 | 189 | 191 | 201)
}

/// MISSION_ITEM_INT back to our item.
#[allow(deprecated)]
pub fn from_item_int(m: &apm::MISSION_ITEM_INT_DATA) -> MissionItem {
    let frame = match m.frame {
        apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        | apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => frame::GLOBAL_RELATIVE_ALT,
        apm::MavFrame::MAV_FRAME_GLOBAL_INT | apm::MavFrame::MAV_FRAME_GLOBAL => frame::GLOBAL,
        f => f.to_u8().unwrap_or(frame::MISSION),
    };
    // ArduPilot gives commands without a position back in frame 0 (GLOBAL)
    // with param5/param6 unscaled: the command decides, not the frame.
    let command = m.command.to_u16().unwrap_or(0);
    let scale = if is_global(frame) && carries_position(command) { 1e7 } else { 1.0 };
    MissionItem {
        command,
        frame,
        params: [
            f64::from(m.param1),
            f64::from(m.param2),
            f64::from(m.param3),
            f64::from(m.param4),
        ],
        lat: f64::from(m.x) / scale,
        lon: f64::from(m.y) / scale,
        alt: f64::from(m.z),
        autocontinue: m.autocontinue != 0,
    }
}

/// The items to send for a mission: ArduPilot gets home at seq 0.
pub fn items_for(m: &Mission, autopilot: Autopilot) -> Vec<MissionItem> {
    let mut v = Vec::with_capacity(m.items.len() + 1);
    if autopilot == Autopilot::ArduPilot {
        v.push(MissionItem {
            command: crate::mission::cmd::NAV_WAYPOINT,
            frame: frame::GLOBAL,
            params: [0.0; 4],
            lat: m.home.lat,
            lon: m.home.lon,
            alt: m.home_alt_m,
            autocontinue: true,
        });
    }
    v.extend_from_slice(&m.items);
    v
}

/// Uploads `items` (seq 0 first) and waits for the vehicle's acceptance.
/// A refusal for want of space is retried once a second (see
/// [`NO_SPACE_RETRIES`]: the storage of a vehicle that just booted); every
/// refusal carries the autopilot's own words when it sends any.
pub async fn upload(
    link: &Link,
    items: &[MissionItem],
    cfg: &TransferConfig,
) -> Result<TransferReport, TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    exchange::run(&mut LinkPort::new(link), Upload::new(items, t, *cfg)).await
}

/// Downloads the vehicle's mission (all items, seq 0 first).
pub async fn download(
    link: &Link,
    cfg: &TransferConfig,
) -> Result<(Vec<MissionItem>, TransferReport), TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    exchange::run(&mut LinkPort::new(link), Download::new(t, *cfg)).await
}

/// Clears the vehicle's mission.
pub async fn clear(link: &Link, cfg: &TransferConfig) -> Result<TransferReport, TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    exchange::run(&mut LinkPort::new(link), Clear::new(t, *cfg)).await
}

/// Uploads a mission in the layout the autopilot expects.
pub async fn upload_mission(
    link: &Link,
    m: &Mission,
    cfg: &TransferConfig,
) -> Result<TransferReport, TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    upload(link, &items_for(m, t.autopilot), cfg).await
}
