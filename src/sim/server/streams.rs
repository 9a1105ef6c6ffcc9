//! Telemetry: what streams (ArduCopter's stream groups, message intervals,
//! PX4's defaults) and each message as the vehicle's state gives it.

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
        let ready = v.position_ready;
        let boot_ms = now.as_millis() as u32;
        let p = v.position();
        // The power module's reading: lagged, noisy, as calibrated.
        let amps = v.reported_amps(self.normal());
        let (vn, ve) = {
            let h = v.heading_deg.to_radians();
            (v.speed * h.cos(), v.speed * h.sin())
        };
        Some(match id {
            // 0,0 until the GPS has a fix, as ArduPilot reports it.
            ids::GLOBAL_POSITION_INT => {
                MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat: if ready { (p.lat * 1e7).round() as i32 } else { 0 },
                    lon: if ready { (p.lon * 1e7).round() as i32 } else { 0 },
                    alt: ((v.home_alt_amsl + v.alt) * 1000.0) as i32,
                    relative_alt: (v.alt * 1000.0) as i32,
                    vx: (vn * 100.0) as i16,
                    vy: (ve * 100.0) as i16,
                    vz: 0,
                    hdg: (v.heading_deg * 100.0) as u16,
                })
            }
            ids::VFR_HUD => MavMessage::VFR_HUD(apm::VFR_HUD_DATA {
                airspeed: v.speed as f32,
                groundspeed: v.speed as f32,
                alt: (v.home_alt_amsl + v.alt) as f32,
                climb: 0.0,
                heading: v.heading_deg.round() as i16,
                throttle: if v.armed { 50 } else { 0 },
            }),
            ids::ATTITUDE => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                yaw: v.heading_deg.to_radians() as f32,
                ..Default::default()
            }),
            ids::SYS_STATUS => MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
                onboard_control_sensors_present: apm::MavSysStatusSensor::from_bits_truncate(
                    SENSORS_PRESENT,
                ),
                onboard_control_sensors_enabled: apm::MavSysStatusSensor::from_bits_truncate(
                    if ready { SENSORS_ENABLED_READY } else { SENSORS_ENABLED_BOOT },
                ),
                onboard_control_sensors_health: apm::MavSysStatusSensor::from_bits_truncate(
                    if ready { SENSORS_HEALTHY_READY } else { SENSORS_HEALTHY_BOOT },
                ),
                onboard_control_sensors_present_extended: apm::MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: apm::MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: apm::MavSysStatusSensorExtended::empty(),
                voltage_battery: (v.battery_v * 1000.0) as u16,
                current_battery: (amps * 100.0).round() as i16,
                battery_remaining: (100.0 - v.energy_j / (10.0 * 22.2 * 3600.0) * 100.0)
                    .clamp(0.0, 100.0) as i8,
                ..Default::default()
            }),
            ids::BATTERY_STATUS => MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
                current_consumed: (v.energy_j / v.battery_v.max(1.0) / 3.6) as i32,
                energy_consumed: (v.energy_j / 100.0) as i32,
                current_battery: (amps * 100.0).round() as i16,
                // The pack voltage in the first cell field, the rest unknown (as ArduPilot sends a pack without cell voltages).
                voltages: {
                    let mut c = [u16::MAX; 10];
                    c[0] = (v.battery_v * 1000.0) as u16;
                    c
                },
                id: 0,
                battery_remaining: (100.0 - v.energy_j / (10.0 * 22.2 * 3600.0) * 100.0)
                    .clamp(0.0, 100.0) as i8,
                // No fault (the dialect's default for a flag set is its first flag).
                fault_bitmask: apm::MavBatteryFault::empty(),
                ..Default::default()
            }),
            ids::MISSION_CURRENT => {
                drop(v);
                self.mission_current()
            }
            ids::HOME_POSITION if ready => MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
                latitude: (v.home.lat * 1e7).round() as i32,
                longitude: (v.home.lon * 1e7).round() as i32,
                altitude: (v.home_alt_amsl * 1000.0) as i32,
                ..Default::default()
            }),
            ids::GPS_RAW_INT => MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                time_usec: now.as_micros() as u64,
                fix_type: if ready {
                    apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                lat: if ready { (p.lat * 1e7).round() as i32 } else { 0 },
                lon: if ready { (p.lon * 1e7).round() as i32 } else { 0 },
                satellites_visible: if ready { 12 } else { 0 },
                ..Default::default()
            }),
            ids::EKF_STATUS_REPORT => MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
                flags: if ready {
                    apm::EkfStatusFlags::EKF_ATTITUDE
                        | apm::EkfStatusFlags::EKF_VELOCITY_HORIZ
                        | apm::EkfStatusFlags::EKF_POS_HORIZ_REL
                        | apm::EkfStatusFlags::EKF_POS_HORIZ_ABS
                        | apm::EkfStatusFlags::EKF_POS_VERT_ABS
                } else {
                    apm::EkfStatusFlags::EKF_ATTITUDE
                },
                ..Default::default()
            }),
            ids::EXTENDED_SYS_STATE => {
                MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
                    vtol_state: apm::MavVtolState::MAV_VTOL_STATE_MC,
                    landed_state: match v.phase {
                        Phase::Landed | Phase::ArmedOnGround => {
                            apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND
                        }
                        Phase::TakingOff => apm::MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                        Phase::Landing => apm::MavLandedState::MAV_LANDED_STATE_LANDING,
                        Phase::Cruising | Phase::Returning => {
                            apm::MavLandedState::MAV_LANDED_STATE_IN_AIR
                        }
                    },
                })
            }
            ids::AUTOPILOT_VERSION => MavMessage::AUTOPILOT_VERSION(apm::AUTOPILOT_VERSION_DATA {
                // Only what this simulator does: MAVLink 2 and MISSION_ITEM_INT.
                capabilities: apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                flight_sw_version: (4 << 24) | (5 << 16) | (7 << 8) | 255,
                ..Default::default()
            }),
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
