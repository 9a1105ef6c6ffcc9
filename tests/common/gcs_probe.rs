//! A scripted ground station, as MAVProxy, Mission Planner and MAVSDK
//! talk to an autopilot: asks for telemetry with REQUEST_DATA_STREAM, then
//! by SET_MESSAGE_INTERVAL and MAV_CMD_REQUEST_MESSAGE, and records what
//! the autopilot answered. Used against our simulator (tests/mav.rs) and
//! against ArduCopter SITL beside it (tests/sitl), so the two can be compared.

#![allow(dead_code)]
// REQUEST_DATA_STREAM is deprecated in MAVLink but is how MAVProxy, Mission
// Planner and DroneKit still ask ArduPilot for telemetry.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{AsyncMavConnection, MavHeader};
use std::collections::BTreeSet;
use std::time::Duration;
use tokio::time::Instant;

/// What the autopilot answered.
#[derive(Debug, Default)]
pub struct Answers {
    /// Message ids heard before anything was asked (heartbeats aside).
    pub unasked: BTreeSet<u32>,
    /// Ids heard after REQUEST_DATA_STREAM(all, 4 Hz).
    pub streamed: BTreeSet<u32>,
    /// SYS_STATUS battery voltage, V.
    pub battery_v: Option<f64>,
    /// Heard after POSITION was stopped (GLOBAL_POSITION_INT must be gone)…
    pub after_position_stopped: BTreeSet<u32>,
    /// COMMAND_ACK results: SET_MESSAGE_INTERVAL of EXTENDED_SYS_STATE, of
    /// an id no autopilot sends, REQUEST_MESSAGE AUTOPILOT_VERSION.
    pub interval_ext_sys_state: Option<apm::MavResult>,
    pub interval_unknown: Option<apm::MavResult>,
    pub request_version: Option<apm::MavResult>,
    /// EXTENDED_SYS_STATE's landed state once asked for.
    pub landed_state: Option<apm::MavLandedState>,
    /// AUTOPILOT_VERSION's capabilities.
    pub capabilities: Option<apm::MavProtocolCapability>,
    /// SYS_STATUS sensor bits (present, enabled, healthy) once streaming.
    pub sensors: Option<(u32, u32, u32)>,
    /// BATTERY_STATUS fault bits.
    pub battery_faults: Option<u32>,
    /// MISSION_COUNT answering a geofence list request.
    pub fence_count: Option<u16>,
}

/// The ids this project's autopilot simulator streams.
pub const OURS: &[u32] = &[1, 24, 30, 33, 42, 74, 147, 193];

/// Connects to `address`, retrying for 20 s (SITL opens its port a moment after it starts).
async fn connect(address: &str) -> impl AsyncMavConnection<MavMessage> {
    let t0 = Instant::now();
    loop {
        match mavlink::connect_async::<MavMessage>(address).await {
            Ok(c) => break c,
            Err(e) if t0.elapsed() > Duration::from_secs(20) => panic!("{address}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
        }
    }
}

fn id(m: &MavMessage) -> u32 {
    mavlink::Message::message_id(m)
}

async fn listen(
    c: &impl AsyncMavConnection<MavMessage>,
    for_s: f64,
    mut each: impl FnMut(&MavMessage),
) {
    let until = Instant::now() + Duration::from_secs_f64(for_s);
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        each(&m);
    }
}

async fn command(
    c: &impl AsyncMavConnection<MavMessage>,
    h: MavHeader,
    command: apm::MavCmd,
    p1: f32,
    p2: f32,
    answers: &mut Answers,
) -> Option<apm::MavResult> {
    let msg = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        command,
        param1: p1,
        param2: p2,
        ..Default::default()
    });
    c.send(&h, &msg).await.ok()?;
    let mut result = None;
    let until = Instant::now() + Duration::from_secs(3);
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        match &m {
            MavMessage::COMMAND_ACK(a) if a.command == command => {
                result = Some(a.result);
            }
            MavMessage::AUTOPILOT_VERSION(v) => answers.capabilities = Some(v.capabilities),
            MavMessage::EXTENDED_SYS_STATE(s) => answers.landed_state = Some(s.landed_state),
            _ => {}
        }
        if result.is_some()
            && (command != apm::MavCmd::MAV_CMD_REQUEST_MESSAGE || answers.capabilities.is_some())
        {
            break;
        }
    }
    result
}

/// Talks to the autopilot at `address` (connecting starts SITL) once it has a position.
pub async fn probe(address: &str) -> Answers {
    let c = connect(address).await;
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    let mut a = Answers::default();
    // Wait for the vehicle, and note what it sends unasked.
    let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: apm::MavType::MAV_TYPE_GCS,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        mavlink_version: 3,
        ..Default::default()
    });
    let _ = c.send(&h, &hb).await;
    listen(&c, 3.0, |m| {
        if !matches!(m, MavMessage::HEARTBEAT(_)) {
            a.unasked.insert(id(m));
        }
    })
    .await;
    let ask = |stream: apm::MavDataStream, hz: u16, start: u8| {
        MavMessage::REQUEST_DATA_STREAM(apm::REQUEST_DATA_STREAM_DATA {
            target_system: 1,
            target_component: 1,
            req_stream_id: stream,
            req_message_rate: hz,
            start_stop: start,
        })
    };
    let _ = c.send(&h, &ask(apm::MavDataStream::MAV_DATA_STREAM_ALL, 4, 1)).await;
    listen(&c, 4.0, |m| {
        a.streamed.insert(id(m));
        if let MavMessage::SYS_STATUS(s) = m {
            a.battery_v = Some(f64::from(s.voltage_battery) / 1000.0);
            a.sensors = Some((
                s.onboard_control_sensors_present.bits(),
                s.onboard_control_sensors_enabled.bits(),
                s.onboard_control_sensors_health.bits(),
            ));
        }
        if let MavMessage::BATTERY_STATUS(b) = m {
            a.battery_faults = Some(b.fault_bitmask.bits());
        }
    })
    .await;
    let _ = c.send(&h, &ask(apm::MavDataStream::MAV_DATA_STREAM_POSITION, 0, 0)).await;
    listen(&c, 1.0, |_| {}).await;
    listen(&c, 2.0, |m| {
        a.after_position_stopped.insert(id(m));
    })
    .await;
    let cmd = apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
    a.interval_ext_sys_state = command(&c, h, cmd, 245.0, 250_000.0, &mut a).await;
    listen(&c, 1.5, |m| {
        if let MavMessage::EXTENDED_SYS_STATE(s) = m {
            a.landed_state = Some(s.landed_state);
        }
    })
    .await;
    a.interval_unknown = command(&c, h, cmd, 9999.0, 250_000.0, &mut a).await;
    a.request_version =
        command(&c, h, apm::MavCmd::MAV_CMD_REQUEST_MESSAGE, 148.0, 0.0, &mut a).await;
    // The geofence list, as MAVProxy and QGC ask for it when SYS_STATUS shows a fence.
    let fence = MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: apm::MavMissionType::MAV_MISSION_TYPE_FENCE,
    });
    let _ = c.send(&h, &fence).await;
    let until = Instant::now() + Duration::from_secs(3);
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        if let MavMessage::MISSION_COUNT(n) = m
            && n.mission_type == apm::MavMissionType::MAV_MISSION_TYPE_FENCE
        {
            a.fence_count = Some(n.count);
            break;
        }
    }
    a
}

/// Uploads `points` (lat, lon, rel. alt) as a mission of legacy float
/// MISSION_ITEMs — home, a take-off, the waypoints — answering whichever
/// request the autopilot sends (MISSION_REQUEST or MISSION_REQUEST_INT), as
/// MAVProxy's `wp load` does. Returns the MISSION_ACK result.
pub async fn upload_legacy(
    address: &str,
    points: &[(f64, f64, f32)],
) -> Option<apm::MavMissionResult> {
    let c = connect(address).await;
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    let n = points.len() + 2;
    let item = |seq: u16| {
        let (command, frame, (lat, lon, alt)) = match seq {
            0 => (
                apm::MavCmd::MAV_CMD_NAV_WAYPOINT,
                apm::MavFrame::MAV_FRAME_GLOBAL,
                (points[0].0, points[0].1, 0.0),
            ),
            1 => (
                apm::MavCmd::MAV_CMD_NAV_TAKEOFF,
                apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                (0.0, 0.0, 10.0),
            ),
            k => (
                apm::MavCmd::MAV_CMD_NAV_WAYPOINT,
                apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                points[usize::from(k) - 2],
            ),
        };
        MavMessage::MISSION_ITEM(apm::MISSION_ITEM_DATA {
            target_system: 1,
            target_component: 1,
            seq,
            frame,
            command,
            autocontinue: 1,
            x: lat as f32,
            y: lon as f32,
            z: alt,
            ..Default::default()
        })
    };
    let count = MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
        target_system: 1,
        target_component: 1,
        count: n as u16,
        ..Default::default()
    });
    c.send(&h, &count).await.ok()?;
    // Refused (ArduPilot's storage is not ready for a few seconds after
    // boot): asked again every 2 s for 30 s, on the same connection.
    let until = Instant::now() + Duration::from_secs(30);
    let mut last = None;
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        match m {
            MavMessage::MISSION_REQUEST(r) => {
                let _ = c.send(&h, &item(r.seq)).await;
            }
            MavMessage::MISSION_REQUEST_INT(r) => {
                let _ = c.send(&h, &item(r.seq)).await;
            }
            MavMessage::MISSION_ACK(a)
                if a.mavtype == apm::MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                return Some(a.mavtype);
            }
            MavMessage::MISSION_ACK(a) => {
                last = Some(a.mavtype);
                tokio::time::sleep(Duration::from_secs(2)).await;
                c.send(&h, &count).await.ok()?;
            }
            _ => {}
        }
    }
    last
}

/// What the parameter protocol answered.
#[derive(Debug, Default)]
pub struct ParamAnswers {
    /// PARAM_VALUEs after PARAM_REQUEST_LIST (index → name), and the count they gave.
    pub listed: std::collections::BTreeMap<u16, String>,
    pub count: Option<u16>,
    /// WPNAV_SPEED read by name: (value, type).
    pub wpnav_speed: Option<(f32, apm::MavParamType)>,
    /// The value echoed after PARAM_SET WPNAV_SPEED = 800, and read again.
    pub after_set: Option<f32>,
    pub read_again: Option<f32>,
    /// Whether a read of a name no autopilot has got any answer.
    pub unknown_answered: bool,
}

fn param_id(name: &str) -> mavlink::types::CharArray<16> {
    let mut id = [0u8; 16];
    for (d, c) in id.iter_mut().zip(name.bytes()) {
        *d = c;
    }
    id.into()
}

fn name_of(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

/// Lists, reads and sets parameters as a ground station does on connecting.
/// `list_for_s`: how long to collect the list (SITL's has ~1,300 entries).
pub async fn params_probe(address: &str, list_for_s: f64) -> ParamAnswers {
    let c = connect(address).await;
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    let mut a = ParamAnswers::default();
    // Once the autopilot is up (its first heartbeat), and a moment more.
    let until = Instant::now() + Duration::from_secs(30);
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        if matches!(m, MavMessage::HEARTBEAT(_)) {
            break;
        }
    }
    listen(&c, 1.0, |_| {}).await;
    let list = MavMessage::PARAM_REQUEST_LIST(apm::PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    let _ = c.send(&h, &list).await;
    listen(&c, list_for_s, |m| {
        // Index 65535 is ArduPilot's "not part of a list" (a value sent unasked).
        if let MavMessage::PARAM_VALUE(p) = m
            && p.param_index != u16::MAX
        {
            a.count = Some(p.param_count);
            a.listed.insert(p.param_index, name_of(&p.param_id));
        }
    })
    .await;
    let read = |name: &str| {
        MavMessage::PARAM_REQUEST_READ(apm::PARAM_REQUEST_READ_DATA {
            target_system: 1,
            target_component: 1,
            param_id: param_id(name),
            param_index: -1,
        })
    };
    let _ = c.send(&h, &read("WPNAV_SPEED")).await;
    listen(&c, 2.0, |m| {
        if let MavMessage::PARAM_VALUE(p) = m
            && name_of(&p.param_id) == "WPNAV_SPEED"
        {
            a.wpnav_speed = Some((p.param_value, p.param_type));
        }
    })
    .await;
    let set = MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
        target_system: 1,
        target_component: 1,
        param_id: param_id("WPNAV_SPEED"),
        param_value: 800.0,
        param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    let _ = c.send(&h, &set).await;
    listen(&c, 2.0, |m| {
        if let MavMessage::PARAM_VALUE(p) = m
            && name_of(&p.param_id) == "WPNAV_SPEED"
        {
            a.after_set = Some(p.param_value);
        }
    })
    .await;
    let _ = c.send(&h, &read("WPNAV_SPEED")).await;
    let _ = c.send(&h, &read("NO_SUCH_PARAM_X")).await;
    listen(&c, 2.0, |m| {
        if let MavMessage::PARAM_VALUE(p) = m {
            match name_of(&p.param_id).as_str() {
                "WPNAV_SPEED" => a.read_again = Some(p.param_value),
                "NO_SUCH_PARAM_X" => a.unknown_answered = true,
                _ => {}
            }
        }
    })
    .await;
    a
}

/// Sends a MAVFTP request (list the root directory) and returns the opcode
/// of the reply, if one came within 2 s (128 ACK, 129 NAK).
pub async fn ftp_probe(address: &str) -> Option<u8> {
    let c = connect(address).await;
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    let mut payload = [0u8; 251];
    payload[0..2].copy_from_slice(&7u16.to_le_bytes());
    payload[3] = 3; // ListDirectory
    payload[4] = 1;
    payload[12] = b'/';
    let req = MavMessage::FILE_TRANSFER_PROTOCOL(apm::FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    });
    c.send(&h, &req).await.ok()?;
    let until = Instant::now() + Duration::from_secs(2);
    while let Ok(Ok((_, m))) = tokio::time::timeout_at(until, c.recv()).await {
        if let MavMessage::FILE_TRANSFER_PROTOCOL(f) = m {
            return Some(f.payload[3]);
        }
    }
    None
}
