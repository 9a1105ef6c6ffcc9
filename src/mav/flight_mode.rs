//! Flight modes as types: ArduCopter's are the dialect's own `CopterMode`
//! (custom_mode numbers from ardupilotmega.xml), PX4's are its main and sub
//! mode packed in custom_mode. One place turns a heartbeat into a mode, a
//! mode into DO_SET_MODE parameters, and says which mode flies a mission.

use super::telemetry::Autopilot;
use mavlink::dialects::ardupilotmega as apm;
use num_traits::{FromPrimitive as _, ToPrimitive as _};
use serde::{Serialize, Serializer};
use std::fmt;

/// PX4's modes (main mode, and the AUTO sub modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Px4Mode {
    Manual,
    Altitude,
    Position,
    Acro,
    Offboard,
    Stabilized,
    Takeoff,
    Hold,
    Mission,
    Return,
    Land,
}

/// (main mode, sub mode) of each PX4 mode, as in PX4's `px4_custom_mode.h`.
const PX4_MODES: [(Px4Mode, u8, u8, &str); 11] = [
    (Px4Mode::Manual, 1, 0, "MANUAL"),
    (Px4Mode::Altitude, 2, 0, "ALTCTL"),
    (Px4Mode::Position, 3, 0, "POSCTL"),
    (Px4Mode::Takeoff, 4, 2, "AUTO.TAKEOFF"),
    (Px4Mode::Hold, 4, 3, "AUTO.LOITER"),
    (Px4Mode::Mission, 4, 4, "AUTO.MISSION"),
    (Px4Mode::Return, 4, 5, "AUTO.RTL"),
    (Px4Mode::Land, 4, 6, "AUTO.LAND"),
    (Px4Mode::Acro, 5, 0, "ACRO"),
    (Px4Mode::Offboard, 6, 0, "OFFBOARD"),
    (Px4Mode::Stabilized, 7, 0, "STABILIZED"),
];

impl Px4Mode {
    fn entry(self) -> (Px4Mode, u8, u8, &'static str) {
        PX4_MODES.iter().copied().find(|e| e.0 == self).unwrap_or(PX4_MODES[0])
    }
}

/// The vehicle's flight mode.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum FlightMode {
    /// No heartbeat from the autopilot yet.
    #[default]
    Unknown,
    Copter(apm::CopterMode),
    Px4(Px4Mode),
    /// A custom mode this build has no name for.
    Other {
        custom_mode: u32,
    },
}

impl FlightMode {
    /// ArduCopter AUTO.
    pub const AUTO: FlightMode = FlightMode::Copter(apm::CopterMode::COPTER_MODE_AUTO);
    /// ArduCopter GUIDED: arms with a position, leaves for AUTO on the ground.
    pub const GUIDED: FlightMode = FlightMode::Copter(apm::CopterMode::COPTER_MODE_GUIDED);
    pub const LOITER: FlightMode = FlightMode::Copter(apm::CopterMode::COPTER_MODE_LOITER);
    pub const STABILIZE: FlightMode = FlightMode::Copter(apm::CopterMode::COPTER_MODE_STABILIZE);

    /// The mode a heartbeat's `custom_mode` means on this autopilot.
    pub fn from_heartbeat(autopilot: Autopilot, custom_mode: u32) -> FlightMode {
        match autopilot {
            Autopilot::Px4 => {
                let main = ((custom_mode >> 16) & 0xff) as u8;
                let sub = ((custom_mode >> 24) & 0xff) as u8;
                PX4_MODES
                    .iter()
                    .find(|(_, m, s, _)| *m == main && (*s == sub || (*s == 0 && main != 4)))
                    .map_or(FlightMode::Other { custom_mode }, |e| FlightMode::Px4(e.0))
            }
            _ => apm::CopterMode::from_u32(custom_mode)
                .map_or(FlightMode::Other { custom_mode }, FlightMode::Copter),
        }
    }

    /// The mode that flies the uploaded mission.
    pub fn mission(autopilot: Autopilot) -> FlightMode {
        match autopilot {
            Autopilot::Px4 => FlightMode::Px4(Px4Mode::Mission),
            _ => FlightMode::AUTO,
        }
    }

    /// The mode that holds position.
    pub fn hold(autopilot: Autopilot) -> FlightMode {
        match autopilot {
            Autopilot::Px4 => FlightMode::Px4(Px4Mode::Hold),
            _ => FlightMode::LOITER,
        }
    }

    /// Whether the vehicle flies its mission in this mode.
    pub fn is_mission(self) -> bool {
        matches!(self, FlightMode::Copter(apm::CopterMode::COPTER_MODE_AUTO))
            || self == FlightMode::Px4(Px4Mode::Mission)
    }

    /// MAV_CMD_DO_SET_MODE's parameters 1–3 (custom mode enabled, custom
    /// mode, sub mode), or None for a mode that cannot be asked for.
    pub fn set_mode_params(self) -> Option<[f32; 3]> {
        const CUSTOM_MODE_ENABLED: f32 = 1.0;
        match self {
            FlightMode::Copter(m) => {
                Some([CUSTOM_MODE_ENABLED, m.to_u32().map_or(0.0, |n| n as f32), 0.0])
            }
            FlightMode::Px4(m) => {
                let (_, main, sub, _) = m.entry();
                Some([CUSTOM_MODE_ENABLED, f32::from(main), f32::from(sub)])
            }
            FlightMode::Unknown | FlightMode::Other { .. } => None,
        }
    }
}

impl fmt::Display for FlightMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FlightMode::Unknown => f.write_str("UNKNOWN"),
            FlightMode::Copter(m) => {
                let name = format!("{m:?}");
                f.write_str(name.strip_prefix("COPTER_MODE_").unwrap_or(&name))
            }
            FlightMode::Px4(m) => f.write_str(m.entry().3),
            FlightMode::Other { custom_mode } => write!(f, "OTHER({custom_mode})"),
        }
    }
}

/// Serialized as its name ("AUTO", "AUTO.MISSION"), as the API always showed it.
impl Serialize for FlightMode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // test data
mod tests {
    use super::*;

    #[test]
    fn heartbeats_name_the_modes_ground_stations_show() {
        let copter = |n| FlightMode::from_heartbeat(Autopilot::ArduPilot, n).to_string();
        assert_eq!(copter(0), "STABILIZE");
        assert_eq!(copter(3), "AUTO");
        assert_eq!(copter(4), "GUIDED");
        assert_eq!(copter(21), "SMART_RTL");
        assert_eq!(copter(8), "OTHER(8)");
        let px4 = |main: u32, sub: u32| {
            FlightMode::from_heartbeat(Autopilot::Px4, (main << 16) | (sub << 24)).to_string()
        };
        assert_eq!(px4(4, 4), "AUTO.MISSION");
        assert_eq!(px4(4, 3), "AUTO.LOITER");
        assert_eq!(px4(3, 0), "POSCTL");
        assert!(px4(4, 9).starts_with("OTHER("), "an AUTO sub mode we do not name");
        assert_eq!(FlightMode::default().to_string(), "UNKNOWN");
    }

    #[test]
    fn mission_and_hold_modes_round_trip_through_set_mode() {
        for autopilot in [Autopilot::ArduPilot, Autopilot::Px4] {
            for mode in [FlightMode::mission(autopilot), FlightMode::hold(autopilot)] {
                let [enabled, main, sub] = mode.set_mode_params().expect("settable");
                assert_eq!(enabled, 1.0);
                let custom = match autopilot {
                    Autopilot::Px4 => ((main as u32) << 16) | ((sub as u32) << 24),
                    _ => main as u32,
                };
                assert_eq!(FlightMode::from_heartbeat(autopilot, custom), mode);
            }
            assert!(FlightMode::mission(autopilot).is_mission());
            assert!(!FlightMode::hold(autopilot).is_mission());
        }
        assert_eq!(FlightMode::GUIDED.set_mode_params(), Some([1.0, 4.0, 0.0]));
        assert_eq!(FlightMode::Px4(Px4Mode::Mission).set_mode_params(), Some([1.0, 4.0, 4.0]));
        assert_eq!(serde_json::to_string(&FlightMode::AUTO).ok().as_deref(), Some("\"AUTO\""));
    }
}
