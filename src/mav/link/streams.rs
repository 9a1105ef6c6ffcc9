//! The telemetry the daemon asks the autopilot for (it streams nothing by
//! default), and the streams that fell silent and are asked for again.

use super::{Inner, send_on};
use crate::mav::message_ids as ids;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

/// What the daemon needs streamed (ArduPilot sends nothing until asked).
/// SYS_STATUS carries the battery voltage that turns the motor currents
/// into power; the pack sags by ~1 V between cruise and a hard turn, so it
/// is asked for at 10 Hz — at 1 Hz a turn's power would be reckoned with
/// the cruise voltage. BATTERY_STATUS at 10 Hz is the autopilot energy
/// source. MISSION_CURRENT is only sent at its stream rate, not on change:
/// 4 Hz keeps it at most a quarter second old. HOME_POSITION, GPS_RAW_INT
/// and EKF_STATUS_REPORT tell when the vehicle has a position to fly from.
pub fn default_streams() -> Vec<(u32, f32)> {
    vec![
        (ids::GLOBAL_POSITION_INT, 10.0), // legs are cut at the closest approach
        (ids::VFR_HUD, 4.0),
        (ids::SYS_STATUS, 10.0),
        (ids::BATTERY_STATUS, 10.0),
        (ids::MISSION_CURRENT, 4.0),
        (ids::HOME_POSITION, 0.5),
        (ids::GPS_RAW_INT, 1.0),
        (ids::EKF_STATUS_REPORT, 1.0),
    ]
}

/// A stream silent for this many of its periods (and at least
/// [`STREAM_SILENCE_MIN`]) is asked for again: an autopilot that rebooted
/// behind a serial link forgets what was asked.
const STREAM_SILENCE_PERIODS: f64 = 5.0;
const STREAM_SILENCE_MIN: Duration = Duration::from_secs(5);

#[derive(Clone, Copy, Debug)]
pub(super) struct StreamSeen {
    pub(super) heard: Option<Instant>,
    pub(super) asked: Instant,
}

/// Asks the autopilot for the telemetry we need (it streams nothing by
/// default); `only` limits the request to those message ids.
pub(super) async fn request_streams(
    inner: Arc<Inner>,
    system: u8,
    component: u8,
    only: Option<Vec<u32>>,
) {
    for &(id, hz) in &inner.cfg.streams {
        if only.as_ref().is_some_and(|o| !o.contains(&id)) {
            continue;
        }
        let interval_us = if hz > 0.0 { 1e6 / hz } else { -1.0 };
        let msg = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            target_system: system,
            target_component: component,
            command: apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: id as f32,
            param2: interval_us,
            ..Default::default()
        });
        if let Ok(mut seen) = inner.streams.lock() {
            let e = seen.entry(id).or_insert(StreamSeen { heard: None, asked: Instant::now() });
            e.asked = Instant::now();
        }
        let _ = send_on(&inner, &msg).await;
    }
}

/// Streams asked for but silent for too long (an autopilot that rebooted
/// behind a serial link, or a request that was lost): asked for again.
pub(super) fn silent_streams(inner: &Inner) -> Vec<u32> {
    let Ok(seen) = inner.streams.lock() else { return Vec::new() };
    inner
        .cfg
        .streams
        .iter()
        .filter(|(_, hz)| *hz > 0.0)
        .filter(|&&(id, hz)| {
            let patience = Duration::from_secs_f64(STREAM_SILENCE_PERIODS / f64::from(hz))
                .max(STREAM_SILENCE_MIN);
            seen.get(&id).is_some_and(|s| {
                s.asked.elapsed() > patience && s.heard.is_none_or(|h| h.elapsed() > patience)
            })
        })
        .map(|&(id, _)| id)
        .collect()
}
