//! The geofence and rally lists of the simulated autopilot: it holds none,
//! and says so the way ArduCopter does when it holds none (measured with
//! MAVProxy against SITL 4.5.7: `fence list` and `rally list` are answered
//! "0 items" at once). Ground stations that see a geofence in SYS_STATUS ask
//! for them on connecting; without an answer they wait out their timeouts.

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage, MavMissionResult, MavMissionType};

/// Fence and rally lists only: the mission has its own protocol.
fn other_list(t: MavMissionType) -> bool {
    matches!(t, MavMissionType::MAV_MISSION_TYPE_FENCE | MavMissionType::MAV_MISSION_TYPE_RALLY)
}

/// The answer to a fence or rally request from client `to` (system,
/// component), or None when `msg` is not one.
pub(crate) fn answer(msg: &MavMessage, to: (u8, u8)) -> Option<MavMessage> {
    let ack = |mission_type, mavtype| {
        MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype,
            mission_type,
            opaque_id: 0,
        })
    };
    match msg {
        MavMessage::MISSION_REQUEST_LIST(r) if other_list(r.mission_type) => {
            Some(MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
                count: 0,
                target_system: to.0,
                target_component: to.1,
                mission_type: r.mission_type,
                opaque_id: 0,
            }))
        }
        // Clearing an empty list, or "uploading" an empty one, succeeds;
        // points it cannot keep are refused at once rather than asked for.
        MavMessage::MISSION_CLEAR_ALL(c) if other_list(c.mission_type) => {
            Some(ack(c.mission_type, MavMissionResult::MAV_MISSION_ACCEPTED))
        }
        MavMessage::MISSION_COUNT(c) if other_list(c.mission_type) => Some(ack(
            c.mission_type,
            if c.count == 0 {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_UNSUPPORTED
            },
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_lists_are_reported_and_points_refused() {
        let ask = MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA {
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        });
        match answer(&ask, (255, 190)) {
            Some(MavMessage::MISSION_COUNT(c)) => {
                assert_eq!((c.count, c.mission_type), (0, MavMissionType::MAV_MISSION_TYPE_FENCE));
                assert_eq!((c.target_system, c.target_component), (255, 190));
            }
            other => panic!("{other:?}"),
        }
        let upload = MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
            count: 3,
            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
            ..Default::default()
        });
        match answer(&upload, (255, 190)) {
            Some(MavMessage::MISSION_ACK(a)) => {
                assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_UNSUPPORTED);
                assert_eq!(a.mission_type, MavMissionType::MAV_MISSION_TYPE_RALLY);
            }
            other => panic!("{other:?}"),
        }
        // The mission itself is not answered here.
        let mission = MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA::default());
        assert!(answer(&mission, (255, 190)).is_none());
    }
}
