//! The MAVLink mission protocol, as a state machine per transfer: upload
//! (MISSION_COUNT → the vehicle requests each item → MISSION_ITEM_INT →
//! MISSION_ACK), download (MISSION_REQUEST_LIST → MISSION_COUNT → request
//! each item → MISSION_ACK) and clear. Duplicate and out-of-order requests
//! are answered, the legacy MISSION_REQUEST is treated like
//! MISSION_REQUEST_INT (ArduCopter sends it), MISSION_ACK errors are
//! reported by name. ArduPilot keeps home at seq 0 (we send a placeholder it
//! overwrites, and drop it on download); PX4 does not.

use super::link::{Incoming, Link, LinkError};
use super::telemetry::{Autopilot, Target};
use crate::mission::{Mission, MissionItem, frame};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use num_traits::{FromPrimitive as _, ToPrimitive as _};
use serde::Serialize;
use std::time::Duration;
use tokio::sync::broadcast;
use tokio::time::Instant;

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

fn mission_type() -> apm::MavMissionType {
    apm::MavMissionType::MAV_MISSION_TYPE_MISSION
}

/// Our item as MISSION_ITEM_INT (positions in GLOBAL_RELATIVE_ALT_INT, as
/// the autopilots expect in MISSION_ITEM_INT even though the dialect now
/// calls the `_INT` frames deprecated synonyms).
#[allow(deprecated)]
pub fn to_item_int(it: &MissionItem, seq: u16, t: &Target) -> apm::MISSION_ITEM_INT_DATA {
    let frame = match it.frame {
        frame::GLOBAL_RELATIVE_ALT => apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        frame::GLOBAL => apm::MavFrame::MAV_FRAME_GLOBAL_INT,
        f => apm::MavFrame::from_u8(f).unwrap_or(apm::MavFrame::MAV_FRAME_MISSION),
    };
    let p = |x: f64| if x.is_nan() { f32::NAN } else { x as f32 };
    apm::MISSION_ITEM_INT_DATA {
        param1: p(it.params[0]),
        param2: p(it.params[1]),
        param3: p(it.params[2]),
        param4: p(it.params[3]),
        x: (it.lat * 1e7).round() as i32,
        y: (it.lon * 1e7).round() as i32,
        z: it.alt as f32,
        seq,
        command: apm::MavCmd::from_u16(it.command).unwrap_or(apm::MavCmd::MAV_CMD_NAV_WAYPOINT),
        target_system: t.system,
        target_component: t.component,
        frame,
        current: 0,
        autocontinue: u8::from(it.autocontinue),
        mission_type: mission_type(),
    }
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
    MissionItem {
        command: m.command.to_u16().unwrap_or(0),
        frame,
        params: [
            f64::from(m.param1),
            f64::from(m.param2),
            f64::from(m.param3),
            f64::from(m.param4),
        ],
        lat: f64::from(m.x) / 1e7,
        lon: f64::from(m.y) / 1e7,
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

async fn next(
    rx: &mut broadcast::Receiver<Incoming>,
    system: u8,
    deadline: Instant,
) -> Option<MavMessage> {
    loop {
        let left = deadline.checked_duration_since(Instant::now())?;
        match tokio::time::timeout(left, rx.recv()).await {
            Ok(Ok(inc)) if inc.header.system_id as u8 == system => return Some(inc.msg),
            Ok(Ok(_)) | Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
            Ok(Err(broadcast::error::RecvError::Closed)) | Err(_) => return None,
        }
    }
}

fn result_name(r: apm::MavMissionResult) -> String {
    format!("{r:?}").trim_start_matches("MAV_MISSION_").to_string()
}

/// How long an upload refused with MAV_MISSION_NO_SPACE is retried: right
/// after boot ArduPilot's mission storage is not ready ("Only 0 items are
/// supported") and the same upload succeeds seconds later.
const NO_SPACE_RETRY: Duration = Duration::from_secs(30);

/// Uploads `items` (seq 0 first) and waits for the vehicle's acceptance.
/// Answers the legacy MISSION_REQUEST too (ArduCopter uses it). A refusal
/// for want of space is retried once a second for `NO_SPACE_RETRY` (the
/// storage of a vehicle that just booted); every refusal carries the
/// autopilot's own words when it sends any.
pub async fn upload(
    link: &Link,
    items: &[MissionItem],
    cfg: &TransferConfig,
) -> Result<TransferReport, TransferError> {
    let started = Instant::now();
    let mut retries = 0;
    loop {
        match upload_once(link, items, cfg).await {
            Err(TransferError::Rejected(why))
                if why.starts_with("NO_SPACE") && started.elapsed() < NO_SPACE_RETRY =>
            {
                tracing::info!("mission upload refused ({why}); retrying in 1 s");
                retries += 1;
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
            Ok(mut r) => {
                r.retries += retries;
                return Ok(r);
            }
            Err(e) => return Err(e),
        }
    }
}

#[allow(deprecated)]
async fn upload_once(
    link: &Link,
    items: &[MissionItem],
    cfg: &TransferConfig,
) -> Result<TransferReport, TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    let count = items.len() as u16;
    let mut rx = link.subscribe();
    let mut report = TransferReport { items: items.len(), ..Default::default() };
    let count_msg = MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
        count,
        target_system: t.system,
        target_component: t.component,
        mission_type: mission_type(),
        opaque_id: 0,
    });
    link.send(&count_msg).await?;
    let mut last_sent: Option<u16> = None;
    let mut sent = vec![false; items.len()];
    let mut tries = 0;
    // Only the mission protocol's own messages move the deadline: telemetry
    // keeps arriving after a lost final ACK, and must not stall the retry.
    let mut deadline = Instant::now() + cfg.timeout;
    loop {
        let Some(msg) = next(&mut rx, t.system, deadline).await else {
            tries += 1;
            report.retries += 1;
            if tries > cfg.retries {
                return Err(TransferError::Timeout {
                    what: "the mission upload",
                    retries: cfg.retries,
                });
            }
            match last_sent {
                Some(seq) => {
                    link.send(&MavMessage::MISSION_ITEM_INT(to_item_int(
                        &items[seq as usize],
                        seq,
                        &t,
                    )))
                    .await?
                }
                None => link.send(&count_msg).await?,
            }
            deadline = Instant::now() + cfg.timeout;
            continue;
        };
        let seq = match msg {
            MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == mission_type() => r.seq,
            MavMessage::MISSION_REQUEST(r) if r.mission_type == mission_type() => r.seq,
            MavMessage::MISSION_ACK(a) if a.mission_type == mission_type() => {
                if a.mavtype == apm::MavMissionResult::MAV_MISSION_ACCEPTED {
                    return Ok(report);
                }
                let why = super::command::reason_after(&mut rx, t.system).await;
                return Err(TransferError::Rejected(match why {
                    Some(w) => format!("{} ({w})", result_name(a.mavtype)),
                    None => result_name(a.mavtype),
                }));
            }
            _ => continue,
        };
        if seq >= count {
            return Err(TransferError::BadRequest { seq, count });
        }
        tries = 0;
        if sent[seq as usize] {
            report.duplicate_requests += 1;
        }
        sent[seq as usize] = true;
        last_sent = Some(seq);
        link.send(&MavMessage::MISSION_ITEM_INT(to_item_int(&items[seq as usize], seq, &t)))
            .await?;
        deadline = Instant::now() + cfg.timeout;
    }
}

/// Downloads the vehicle's mission (all items, seq 0 first).
pub async fn download(
    link: &Link,
    cfg: &TransferConfig,
) -> Result<(Vec<MissionItem>, TransferReport), TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    let mut rx = link.subscribe();
    let mut report = TransferReport::default();
    let list = MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA {
        target_system: t.system,
        target_component: t.component,
        mission_type: mission_type(),
    });
    link.send(&list).await?;
    let mut tries = 0;
    let mut deadline = Instant::now() + cfg.timeout;
    let count = loop {
        match next(&mut rx, t.system, deadline).await {
            Some(MavMessage::MISSION_COUNT(c)) if c.mission_type == mission_type() => {
                break c.count;
            }
            // ArduPilot refuses a download while someone uploads (DENIED).
            Some(MavMessage::MISSION_ACK(a))
                if a.mission_type == mission_type()
                    && a.mavtype != apm::MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                return Err(TransferError::Rejected(result_name(a.mavtype)));
            }
            Some(_) => continue,
            None => {
                tries += 1;
                report.retries += 1;
                if tries > cfg.retries {
                    return Err(TransferError::Timeout {
                        what: "the mission list request",
                        retries: cfg.retries,
                    });
                }
                link.send(&list).await?;
                deadline = Instant::now() + cfg.timeout;
            }
        }
    };
    let mut items = Vec::with_capacity(usize::from(count));
    for seq in 0..count {
        let request = MavMessage::MISSION_REQUEST_INT(apm::MISSION_REQUEST_INT_DATA {
            seq,
            target_system: t.system,
            target_component: t.component,
            mission_type: mission_type(),
        });
        link.send(&request).await?;
        let mut tries = 0;
        let wait = if seq == 0 { cfg.timeout } else { cfg.item_timeout };
        let mut deadline = Instant::now() + wait;
        loop {
            match next(&mut rx, t.system, deadline).await {
                Some(MavMessage::MISSION_ITEM_INT(m)) if m.mission_type == mission_type() => {
                    if m.seq == seq {
                        items.push(from_item_int(&m));
                        break;
                    }
                    report.duplicate_requests += 1;
                }
                Some(_) => {}
                None => {
                    tries += 1;
                    report.retries += 1;
                    if tries > cfg.retries {
                        return Err(TransferError::Timeout {
                            what: "a mission item request",
                            retries: cfg.retries,
                        });
                    }
                    link.send(&request).await?;
                    deadline = Instant::now() + wait;
                }
            }
        }
    }
    link.send(&MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
        target_system: t.system,
        target_component: t.component,
        mavtype: apm::MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: mission_type(),
        opaque_id: 0,
    }))
    .await?;
    report.items = items.len();
    Ok((items, report))
}

/// Clears the vehicle's mission.
pub async fn clear(link: &Link, cfg: &TransferConfig) -> Result<TransferReport, TransferError> {
    let t = link.target().ok_or(TransferError::NoAutopilot)?;
    let mut rx = link.subscribe();
    let mut report = TransferReport::default();
    let msg = MavMessage::MISSION_CLEAR_ALL(apm::MISSION_CLEAR_ALL_DATA {
        target_system: t.system,
        target_component: t.component,
        mission_type: mission_type(),
    });
    link.send(&msg).await?;
    let mut tries = 0;
    let mut deadline = Instant::now() + cfg.timeout;
    loop {
        match next(&mut rx, t.system, deadline).await {
            Some(MavMessage::MISSION_ACK(a)) if a.mission_type == mission_type() => {
                if a.mavtype == apm::MavMissionResult::MAV_MISSION_ACCEPTED {
                    return Ok(report);
                }
                return Err(TransferError::Rejected(result_name(a.mavtype)));
            }
            Some(_) => {}
            None => {
                tries += 1;
                report.retries += 1;
                if tries > cfg.retries {
                    return Err(TransferError::Timeout {
                        what: "the mission clear",
                        retries: cfg.retries,
                    });
                }
                link.send(&msg).await?;
                deadline = Instant::now() + cfg.timeout;
            }
        }
    }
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
