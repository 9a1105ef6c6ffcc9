//! Telemetry: what streams (ArduCopter's stream groups, message intervals,
//! PX4's defaults) and each message as the vehicle's state gives it.

use super::messages;
use super::*;
use crate::mav::message_ids as ids;

#[allow(deprecated)]
impl Session {
    /// REQUEST_DATA_STREAM, as ArduPilot's GCS link takes it: every message
    /// of the stream group (or of all groups) at the rate asked, or stopped
    /// (`start_stop` 0); a start with rate 0 changes nothing.
    pub(super) fn request_data_stream(&mut self, r: &apm::REQUEST_DATA_STREAM_DATA) {
        let hz = match (r.start_stop, r.req_message_rate) {
            (0, _) => 0.0,
            (_, 0) => return,
            (_, rate) => f64::from(rate),
        };
        for &(group, ids) in STREAM_GROUPS {
            let asked = r.req_stream_id as u8;
            if asked != 0 && asked != group {
                continue;
            }
            for &id in ids {
                if hz == 0.0 {
                    self.streams.remove(&id);
                } else {
                    self.streams.insert(id, (Duration::from_secs_f64(1.0 / hz), Duration::ZERO));
                }
            }
        }
    }

    pub(super) fn streams_due(&mut self, now: Duration) {
        let due: Vec<u32> = self
            .streams
            .iter_mut()
            .filter_map(|(&id, (every, next))| {
                if now >= *next {
                    *next = now + *every;
                    Some(id)
                } else {
                    None
                }
            })
            .collect();
        for id in due {
            if let Some(m) = self.telemetry(id, now) {
                self.send(m);
            }
        }
    }

    pub(super) fn telemetry(&self, id: u32, now: Duration) -> Option<MavMessage> {
        // Report the state of this instant, as an autopilot's main loop does.
        self.shared.advance();
        let v = self.shared.vehicle.lock().ok()?;
        let boot_ms = now.as_millis() as u32;
        // The power module's reading: lagged, noisy, as calibrated.
        let amps = v.reported_amps(self.normal());
        Some(match id {
            ids::GLOBAL_POSITION_INT => messages::global_position(&v, boot_ms),
            ids::VFR_HUD => messages::vfr_hud(&v),
            ids::ATTITUDE => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                yaw: v.heading_deg.to_radians() as f32,
                ..Default::default()
            }),
            ids::SYS_STATUS => messages::sys_status(&v, amps),
            ids::BATTERY_STATUS => messages::battery_status(&v, amps),
            ids::MISSION_CURRENT => {
                drop(v);
                self.mission_current()
            }
            ids::HOME_POSITION if v.position_ready => messages::home_position(&v),
            ids::GPS_RAW_INT => messages::gps_raw(&v, now),
            ids::EKF_STATUS_REPORT => messages::ekf_status(v.position_ready),
            ids::EXTENDED_SYS_STATE => messages::extended_sys_state(&v),
            ids::AUTOPILOT_VERSION => messages::autopilot_version(),
            _ => return None,
        })
    }
}

pub(super) use crate::mav::message_ids::AUTOPILOT_VERSION;

/// Every message this simulator can stream (SET_MESSAGE_INTERVAL for any
/// other is DENIED, as ArduCopter SITL answers for a message it does not know).
pub(super) const STREAMABLE: &[u32] = &[
    ids::SYS_STATUS,
    ids::GPS_RAW_INT,
    ids::ATTITUDE,
    ids::GLOBAL_POSITION_INT,
    ids::MISSION_CURRENT,
    ids::VFR_HUD,
    ids::BATTERY_STATUS,
    ids::EKF_STATUS_REPORT,
    ids::HOME_POSITION,
    ids::EXTENDED_SYS_STATE,
];

/// What PX4 streams on a link without being asked (its MAVLink "normal"
/// mode, `configure_streams_to_default`), cut to the messages this
/// simulator sends: (message id, Hz). MISSION_CURRENT comes from its
/// mission manager at about 1 Hz.
pub(super) const PX4_DEFAULT_STREAMS: &[(u32, f64)] = &[
    (ids::SYS_STATUS, 1.0),
    (ids::GPS_RAW_INT, 1.0),
    (ids::ATTITUDE, 15.0),
    (ids::GLOBAL_POSITION_INT, 5.0),
    (ids::MISSION_CURRENT, 1.0),
    (ids::VFR_HUD, 4.0),
    (ids::BATTERY_STATUS, 0.5),
    (ids::HOME_POSITION, 0.5),
    (ids::EXTENDED_SYS_STATE, 1.0),
];

/// SYS_STATUS sensor bits as ArduCopter 4.5.7 SITL reports them (measured
/// with pymavlink): present never changes; at boot GPS (0x20) and AHRS
/// (0x200000) are not yet enabled or healthy and the pre-arm bit
/// (0x10000000) is not healthy; once the EKF has a position all three are.
pub(super) const SENSORS_PRESENT: u32 = 0x5371_fc2f;
pub(super) const SENSORS_ENABLED_BOOT: u32 = 0x5241_9c0f;
pub(super) const SENSORS_HEALTHY_BOOT: u32 = 0x4751_9c0f;
pub(super) const SENSORS_ENABLED_READY: u32 = 0x5261_9c2f;
pub(super) const SENSORS_HEALTHY_READY: u32 = 0x5771_9c2f;

/// ArduCopter 4.5's stream groups (GCS_Mavlink.cpp `all_stream_entries`),
/// cut to the messages this simulator sends: EXTENDED_STATUS (2) SYS_STATUS,
/// MISSION_CURRENT, GPS_RAW_INT; POSITION (6) GLOBAL_POSITION_INT; EXTRA1
/// (10) ATTITUDE; EXTRA2 (11) VFR_HUD; EXTRA3 (12) BATTERY_STATUS,
/// EKF_STATUS_REPORT. EXTENDED_SYS_STATE and HOME_POSITION are in no group
/// (asked for by interval or REQUEST_MESSAGE), as on ArduCopter.
pub(super) const STREAM_GROUPS: &[(u8, &[u32])] = &[
    (2, &[ids::SYS_STATUS, ids::MISSION_CURRENT, ids::GPS_RAW_INT]),
    (6, &[ids::GLOBAL_POSITION_INT]),
    (10, &[ids::ATTITUDE]),
    (11, &[ids::VFR_HUD]),
    (12, &[ids::BATTERY_STATUS, ids::EKF_STATUS_REPORT]),
];
