//! Each telemetry message as the simulated vehicle's state gives it, with
//! ArduCopter's conventions (0,0 before a GPS fix, the pack voltage in the
//! first cell field, its sensor bits before and after the EKF's position).

use super::streams::{
    SENSORS_ENABLED_BOOT, SENSORS_ENABLED_READY, SENSORS_HEALTHY_BOOT, SENSORS_HEALTHY_READY,
    SENSORS_PRESENT,
};
use crate::sim::physics::{Phase, Vehicle};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::time::Duration;

/// Degrees as MAVLink's 1e7 integers; 0 until the GPS has a fix, as ArduPilot reports it.
fn e7(deg: f64, ready: bool) -> i32 {
    if ready { (deg * 1e7).round() as i32 } else { 0 }
}

/// The battery left, percent, of a 10 Ah 6S pack.
fn remaining(v: &Vehicle) -> i8 {
    (100.0 - v.energy_j / (10.0 * 22.2 * 3600.0) * 100.0).clamp(0.0, 100.0) as i8
}

pub fn global_position(v: &Vehicle, boot_ms: u32) -> MavMessage {
    let ready = v.position_ready;
    let p = v.position();
    let h = v.heading_deg.to_radians();
    let (vn, ve) = (v.speed * h.cos(), v.speed * h.sin());
    MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: e7(p.lat, ready),
        lon: e7(p.lon, ready),
        alt: ((v.home_alt_amsl + v.alt) * 1000.0) as i32,
        relative_alt: (v.alt * 1000.0) as i32,
        vx: (vn * 100.0) as i16,
        vy: (ve * 100.0) as i16,
        vz: 0,
        hdg: (v.heading_deg * 100.0) as u16,
    })
}

pub fn vfr_hud(v: &Vehicle) -> MavMessage {
    MavMessage::VFR_HUD(apm::VFR_HUD_DATA {
        airspeed: v.speed as f32,
        groundspeed: v.speed as f32,
        alt: (v.home_alt_amsl + v.alt) as f32,
        climb: 0.0,
        heading: v.heading_deg.round() as i16,
        throttle: if v.armed { 50 } else { 0 },
    })
}

#[allow(deprecated)]
pub fn sys_status(v: &Vehicle, amps: f64) -> MavMessage {
    let ready = v.position_ready;
    let bits = apm::MavSysStatusSensor::from_bits_truncate;
    MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
        onboard_control_sensors_present: bits(SENSORS_PRESENT),
        onboard_control_sensors_enabled: bits(if ready {
            SENSORS_ENABLED_READY
        } else {
            SENSORS_ENABLED_BOOT
        }),
        onboard_control_sensors_health: bits(if ready {
            SENSORS_HEALTHY_READY
        } else {
            SENSORS_HEALTHY_BOOT
        }),
        onboard_control_sensors_present_extended: apm::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: apm::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: apm::MavSysStatusSensorExtended::empty(),
        voltage_battery: (v.battery_v * 1000.0) as u16,
        current_battery: (amps * 100.0).round() as i16,
        battery_remaining: remaining(v),
        ..Default::default()
    })
}

pub fn battery_status(v: &Vehicle, amps: f64) -> MavMessage {
    // The pack voltage in the first cell field, the rest unknown (as
    // ArduPilot sends a pack without cell voltages).
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (v.battery_v * 1000.0) as u16;
    MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
        current_consumed: (v.energy_j / v.battery_v.max(1.0) / 3.6) as i32,
        energy_consumed: (v.energy_j / 100.0) as i32,
        current_battery: (amps * 100.0).round() as i16,
        voltages,
        id: 0,
        battery_remaining: remaining(v),
        // No fault (the dialect's default for a flag set is its first flag).
        fault_bitmask: apm::MavBatteryFault::empty(),
        ..Default::default()
    })
}

pub fn home_position(v: &Vehicle) -> MavMessage {
    MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
        latitude: (v.home.lat * 1e7).round() as i32,
        longitude: (v.home.lon * 1e7).round() as i32,
        altitude: (v.home_alt_amsl * 1000.0) as i32,
        ..Default::default()
    })
}

pub fn gps_raw(v: &Vehicle, now: Duration) -> MavMessage {
    let ready = v.position_ready;
    let p = v.position();
    MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
        time_usec: now.as_micros() as u64,
        fix_type: if ready {
            apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
        },
        lat: e7(p.lat, ready),
        lon: e7(p.lon, ready),
        satellites_visible: if ready { 12 } else { 0 },
        ..Default::default()
    })
}

pub fn ekf_status(ready: bool) -> MavMessage {
    use apm::EkfStatusFlags as F;
    MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
        flags: if ready {
            F::EKF_ATTITUDE
                | F::EKF_VELOCITY_HORIZ
                | F::EKF_POS_HORIZ_REL
                | F::EKF_POS_HORIZ_ABS
                | F::EKF_POS_VERT_ABS
        } else {
            F::EKF_ATTITUDE
        },
        ..Default::default()
    })
}

pub fn extended_sys_state(v: &Vehicle) -> MavMessage {
    use apm::MavLandedState as L;
    MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
        vtol_state: apm::MavVtolState::MAV_VTOL_STATE_MC,
        landed_state: match v.phase {
            Phase::Landed | Phase::ArmedOnGround => L::MAV_LANDED_STATE_ON_GROUND,
            Phase::TakingOff => L::MAV_LANDED_STATE_TAKEOFF,
            Phase::Landing => L::MAV_LANDED_STATE_LANDING,
            Phase::Cruising | Phase::Returning => L::MAV_LANDED_STATE_IN_AIR,
        },
    })
}

pub fn autopilot_version() -> MavMessage {
    use apm::MavProtocolCapability as C;
    MavMessage::AUTOPILOT_VERSION(apm::AUTOPILOT_VERSION_DATA {
        // Only what this simulator does: MAVLink 2 and MISSION_ITEM_INT.
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2 | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        flight_sw_version: (4 << 24) | (5 << 16) | (7 << 8) | 255,
        ..Default::default()
    })
}
