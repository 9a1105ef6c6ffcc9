//! Message ids taken from the dialect (each message's `MessageData::ID`),
//! so stream requests and the simulator's stream table never carry bare
//! numbers.

use mavlink::MessageData;
use mavlink::dialects::ardupilotmega as apm;

pub const SYS_STATUS: u32 = apm::SYS_STATUS_DATA::ID;
pub const GPS_RAW_INT: u32 = apm::GPS_RAW_INT_DATA::ID;
pub const ATTITUDE: u32 = apm::ATTITUDE_DATA::ID;
pub const GLOBAL_POSITION_INT: u32 = apm::GLOBAL_POSITION_INT_DATA::ID;
pub const MISSION_CURRENT: u32 = apm::MISSION_CURRENT_DATA::ID;
pub const VFR_HUD: u32 = apm::VFR_HUD_DATA::ID;
pub const BATTERY_STATUS: u32 = apm::BATTERY_STATUS_DATA::ID;
pub const AUTOPILOT_VERSION: u32 = apm::AUTOPILOT_VERSION_DATA::ID;
pub const EKF_STATUS_REPORT: u32 = apm::EKF_STATUS_REPORT_DATA::ID;
pub const HOME_POSITION: u32 = apm::HOME_POSITION_DATA::ID;
pub const EXTENDED_SYS_STATE: u32 = apm::EXTENDED_SYS_STATE_DATA::ID;

#[cfg(test)]
mod tests {
    #[test]
    fn the_dialect_numbers_are_the_protocol_numbers() {
        use super::*;
        assert_eq!(
            [SYS_STATUS, GPS_RAW_INT, ATTITUDE, GLOBAL_POSITION_INT, MISSION_CURRENT, VFR_HUD],
            [1, 24, 30, 33, 42, 74]
        );
        assert_eq!(
            [
                BATTERY_STATUS,
                AUTOPILOT_VERSION,
                EKF_STATUS_REPORT,
                HOME_POSITION,
                EXTENDED_SYS_STATE
            ],
            [147, 148, 193, 242, 245]
        );
    }
}
