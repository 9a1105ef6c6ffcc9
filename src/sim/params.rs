//! The simulator's parameters: a small, honest set, served by the
//! parameter protocol (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET)
//! so that ground stations finish connecting. Each one reads the vehicle's
//! own state, and the writable ones change it: nothing is listed that the
//! simulator does not do.

use super::physics::Vehicle;

/// One parameter: its name, ArduCopter's unit scaling, and whether a
/// PARAM_SET changes the vehicle.
struct Param {
    name: &'static str,
    get: fn(&Vehicle, u8) -> f32,
    set: Option<fn(&mut Vehicle, f32)>,
}

const PARAMS: &[Param] = &[
    // Waypoint speed, cm/s (ArduCopter's default 1000; ours the cruise speed).
    Param {
        name: "WPNAV_SPEED",
        get: |v, _| (v.kin.cruise_m_s * 100.0) as f32,
        set: Some(|v, x| v.kin.cruise_m_s = f64::from(x) / 100.0),
    },
    // Climb speed in AUTO, cm/s.
    Param {
        name: "WPNAV_SPEED_UP",
        get: |v, _| (v.kin.climb_m_s * 100.0) as f32,
        set: Some(|v, x| v.kin.climb_m_s = f64::from(x) / 100.0),
    },
    // Horizontal acceleration, cm/s².
    Param {
        name: "WPNAV_ACCEL",
        get: |v, _| (v.kin.accel_m_s2 * 100.0) as f32,
        set: Some(|v, x| v.kin.accel_m_s2 = f64::from(x) / 100.0),
    },
    // Waypoint acceptance radius, cm.
    Param {
        name: "WPNAV_RADIUS",
        get: |v, _| (v.kin.accept_m * 100.0) as f32,
        set: Some(|v, x| v.kin.accept_m = f64::from(x) / 100.0),
    },
    // Read-only facts of this vehicle.
    Param { name: "SYSID_THISMAV", get: |_, sys| f32::from(sys), set: None },
    // Quad.
    Param { name: "FRAME_CLASS", get: |_, _| 1.0, set: None },
    // Analog voltage and current (what the battery monitor simulates).
    Param { name: "BATT_MONITOR", get: |_, _| 4.0, set: None },
];

/// How many parameters there are.
pub fn count() -> u16 {
    PARAMS.len() as u16
}

/// The parameter at `index`: (name, value).
pub fn by_index(v: &Vehicle, system: u8, index: u16) -> Option<(&'static str, f32)> {
    PARAMS.get(usize::from(index)).map(|p| (p.name, (p.get)(v, system)))
}

/// The index and value of the parameter called `name`.
pub fn by_name(v: &Vehicle, system: u8, name: &str) -> Option<(u16, f32)> {
    let i = PARAMS.iter().position(|p| p.name == name)?;
    Some((i as u16, (PARAMS[i].get)(v, system)))
}

/// Sets `name` if it is writable and `value` is a positive finite number;
/// returns its index and the value it has now (as ArduPilot answers a
/// PARAM_SET with a PARAM_VALUE, changed or not), or None for an unknown name.
pub fn set(v: &mut Vehicle, system: u8, name: &str, value: f32) -> Option<(u16, f32)> {
    let i = PARAMS.iter().position(|p| p.name == name)?;
    if let Some(s) = PARAMS[i].set
        && value.is_finite()
        && value > 0.0
    {
        s(v, value);
    }
    Some((i as u16, (PARAMS[i].get)(v, system)))
}
