//! QGroundControl `.plan` files (JSON, mission version 2): what QGC opens
//! and MAVSDK's MissionRaw imports.

use super::{Mission, MissionError, MissionItem};
use crate::area::LatLon;
use serde_json::{Value, json};

fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// An unset parameter (NaN, e.g. a waypoint's yaw): `null` for PX4, where
/// NaN means "keep the current yaw behaviour" and 0 would mean north; 0 for
/// ArduPilot, which ignores these fields, stores them as 0 and gives 0 back
/// on download — so an ArduPilot `.plan` carries exactly what its
/// `.waypoints` twin carries.
fn param(x: f64, firmware_type: u8) -> Value {
    if x.is_nan() && firmware_type != FIRMWARE_PX4 { json!(0.0) } else { num(x) }
}

/// `firmwareType` of a `.plan` for ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA):
/// QGroundControl warns when a plan's firmware is not the vehicle's, and 0
/// (generic) is neither ArduPilot's nor PX4's.
pub const FIRMWARE_ARDUPILOT: u8 = 3;
/// `firmwareType` for PX4 (MAV_AUTOPILOT_PX4).
pub const FIRMWARE_PX4: u8 = 12;

/// The mission as a `.plan` document for ArduPilot.
pub fn write_qgc_plan(m: &Mission) -> Value {
    write_qgc_plan_for(m, FIRMWARE_ARDUPILOT)
}

/// The mission as a `.plan` document for the firmware `firmware_type` (MAV_AUTOPILOT).
pub fn write_qgc_plan_for(m: &Mission, firmware_type: u8) -> Value {
    let items: Vec<Value> = m
        .items
        .iter()
        .enumerate()
        .map(|(k, it)| {
            let mut v = json!({
                "type": "SimpleItem",
                "autoContinue": it.autocontinue,
                "command": it.command,
                "doJumpId": k + 1,
                "frame": it.frame,
                "params": [
                    param(it.params[0], firmware_type),
                    param(it.params[1], firmware_type),
                    param(it.params[2], firmware_type),
                    param(it.params[3], firmware_type),
                    it.lat,
                    it.lon,
                    it.alt,
                ],
            });
            // QGroundControl's altitude modes: 1 relative to home, 2 AMSL.
            let mode = match it.frame {
                super::frame::GLOBAL_RELATIVE_ALT => Some(1),
                super::frame::GLOBAL => Some(2),
                _ => None,
            };
            if let Some(mode) = mode {
                v["AMSLAltAboveTerrain"] = Value::Null;
                v["Altitude"] = json!(it.alt);
                v["AltitudeMode"] = json!(mode);
            }
            v
        })
        .collect();
    let amsl = m
        .items
        .iter()
        .any(|i| i.command == super::cmd::NAV_WAYPOINT && i.frame == super::frame::GLOBAL);
    json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "eecpp",
        "geoFence": { "version": 2, "polygons": [], "circles": [] },
        "rallyPoints": { "version": 2, "points": [] },
        "mission": {
            "version": 2,
            "firmwareType": firmware_type,
            "vehicleType": 2,
            "globalPlanAltitudeMode": if amsl { 2 } else { 1 },
            "cruiseSpeed": m.speed_m_s,
            "hoverSpeed": m.speed_m_s,
            "plannedHomePosition": [m.home.lat, m.home.lon, m.home_alt_m],
            "items": items,
        }
    })
}

fn field<'a>(v: &'a Value, key: &str, at: &str) -> Result<&'a Value, MissionError> {
    v.get(key).ok_or_else(|| MissionError::new(format!("{at}: missing \"{key}\"")))
}

fn float(v: &Value, at: &str) -> Result<f64, MissionError> {
    match v {
        Value::Null => Ok(f64::NAN),
        _ => v
            .as_f64()
            .ok_or_else(|| MissionError::new(format!("{at}: expected a number, found {v}"))),
    }
}

/// Reads the simple mission items of a `.plan` file.
pub fn read_qgc_plan(text: &str) -> Result<Mission, MissionError> {
    let root: Value = serde_json::from_str(text)
        .map_err(|e| MissionError::new(format!("not valid JSON: {e}")))?;
    if root.get("fileType").and_then(Value::as_str) != Some("Plan") {
        return Err(MissionError::new("not a QGroundControl plan: fileType must be \"Plan\""));
    }
    let mission = field(&root, "mission", "plan")?;
    let home_arr = field(mission, "plannedHomePosition", "mission")?
        .as_array()
        .filter(|a| a.len() >= 2)
        .ok_or_else(|| MissionError::new("mission.plannedHomePosition must be [lat, lon, alt]"))?;
    let home_lat = float(&home_arr[0], "plannedHomePosition[0]")?;
    let home_lon = float(&home_arr[1], "plannedHomePosition[1]")?;
    let home = LatLon::new(home_lat, home_lon)
        .map_err(|m| MissionError::new(format!("plannedHomePosition: {m}")))?;
    let home_alt_m =
        home_arr.get(2).map(|v| float(v, "plannedHomePosition[2]")).transpose()?.unwrap_or(0.0);
    let speed_m_s = mission.get("cruiseSpeed").and_then(Value::as_f64).unwrap_or(0.0);
    let list = field(mission, "items", "mission")?
        .as_array()
        .ok_or_else(|| MissionError::new("mission.items must be an array"))?;
    let mut items = Vec::with_capacity(list.len());
    for (k, it) in list.iter().enumerate() {
        let at = format!("mission.items[{k}]");
        match it.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => {}
            Some(other) => {
                return Err(MissionError::new(format!(
                    "{at}: {other} items (surveys, corridors) are not supported; expand them to simple waypoints"
                )));
            }
            None => return Err(MissionError::new(format!("{at}: missing \"type\""))),
        }
        let command = field(it, "command", &at)?
            .as_u64()
            .and_then(|c| u16::try_from(c).ok())
            .ok_or_else(|| MissionError::new(format!("{at}: command must be a MAV_CMD number")))?;
        let frame = field(it, "frame", &at)?
            .as_u64()
            .and_then(|c| u8::try_from(c).ok())
            .ok_or_else(|| MissionError::new(format!("{at}: frame must be a MAV_FRAME number")))?;
        let params = field(it, "params", &at)?
            .as_array()
            .filter(|p| p.len() == 7)
            .ok_or_else(|| MissionError::new(format!("{at}: params must hold 7 values")))?;
        let mut p = [0.0; 7];
        for (i, v) in params.iter().enumerate() {
            p[i] = float(v, &format!("{at}.params[{i}]"))?;
        }
        let autocontinue = it.get("autoContinue").and_then(Value::as_bool).unwrap_or(true);
        items.push(MissionItem {
            command,
            frame,
            params: [p[0], p[1], p[2], p[3]],
            lat: p[4],
            lon: p[5],
            alt: p[6],
            autocontinue,
        });
    }
    Ok(Mission { home, home_alt_m, items, speed_m_s })
}
