//! What a ground station asking the MAVProxy / Mission Planner / MAVSDK way
//! gets from ArduCopter SITL, and from our simulator beside it: the same
//! answers for everything the simulator claims to do.

use crate::gcs_probe::{OURS, probe, upload_legacy};
use crate::harness::*;
use mavlink::dialects::ardupilotmega as apm;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_gets_the_same_answers_from_sitl_and_the_simulator() {
    let sitl = Sitl::start(10);
    let twin = Twin::start(10).await;
    let (real_at, ours_at) = (sitl.address(0), twin.sim.address());
    let (real, ours) = tokio::join!(probe(&real_at), probe(&ours_at));
    println!("SITL: {real:?}\nsimulator: {ours:?}");
    for (who, a) in [("SITL", &real), ("simulator", &ours)] {
        let early: Vec<&u32> = a.unasked.iter().filter(|i| OURS.contains(i)).collect();
        assert!(early.is_empty(), "{who}: telemetry before it was asked for: {early:?}");
        for id in OURS {
            assert!(a.streamed.contains(id), "{who}: REQUEST_DATA_STREAM(all) brings {id}");
        }
        assert!(a.battery_v.is_some_and(|v| v > 5.0), "{who}: battery {:?}", a.battery_v);
        assert!(!a.after_position_stopped.contains(&33), "{who}: POSITION stopped");
        assert!(a.after_position_stopped.contains(&30), "{who}: EXTRA1 goes on");
        assert_eq!(a.interval_ext_sys_state, Some(apm::MavResult::MAV_RESULT_ACCEPTED), "{who}");
        assert_eq!(a.landed_state, Some(apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND), "{who}");
        assert_eq!(a.request_version, Some(apm::MavResult::MAV_RESULT_ACCEPTED), "{who}");
        let caps = a.capabilities.unwrap_or_else(|| panic!("{who}: AUTOPILOT_VERSION"));
        assert!(caps.contains(apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2));
        assert!(caps.contains(apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    }
    assert_eq!(ours.interval_unknown, real.interval_unknown, "an id neither can send");
    // The same sensors present (health follows the EKF's progress, which
    // differs in time), no battery fault, an empty geofence list on both.
    let present = |a: &crate::gcs_probe::Answers| a.sensors.map(|s| s.0);
    assert_eq!(present(&ours), present(&real), "SYS_STATUS sensors present");
    assert_eq!((ours.battery_faults, real.battery_faults), (Some(0), Some(0)));
    assert_eq!((ours.fence_count, real.fence_count), (Some(0), Some(0)));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn legacy_float_mission_items_are_accepted_by_sitl_and_the_simulator() {
    use eecpp::mav::mission::{TransferConfig, download};
    use eecpp::mav::{Link, LinkConfig};
    let sitl = Sitl::start(10);
    let twin = Twin::start(10).await;
    let points = [(43.0010, -78.7890, 20.0f32), (43.0012, -78.7885, 20.0)];
    // SITL boots once SERIAL0 has a client: the observer-free link does that.
    let link = Link::start(LinkConfig::new(sitl.address(0))).unwrap();
    link.wait_up(std::time::Duration::from_secs(30)).await.expect("SITL up");
    let real = upload_legacy(&sitl.address(1), &points).await;
    let ours = upload_legacy(&twin.sim.address(), &points).await;
    println!("legacy upload: SITL {real:?}, simulator {ours:?}");
    assert_eq!(real, Some(apm::MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_eq!(ours, real);
    let (back, _) = download(&link, &TransferConfig::default()).await.expect("download");
    assert_eq!(back.len(), points.len() + 2);
    for (k, p) in points.iter().enumerate() {
        let b = &back[k + 2];
        assert!(
            (b.lat - p.0).abs() < 1e-5 && (b.lon - p.1).abs() < 1e-5,
            "SITL item {}: {b:?}",
            k + 2
        );
    }
    link.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parameters_answer_alike_on_sitl_and_the_simulator() {
    use crate::gcs_probe::params_probe;
    let sitl = Sitl::start(10);
    let twin = Twin::start(10).await;
    let (real_at, ours_at) = (sitl.address(0), twin.sim.address());
    let (real, ours) = tokio::join!(params_probe(&real_at, 8.0), params_probe(&ours_at, 1.0));
    println!(
        "SITL: {} of {:?} listed in 8 s, WPNAV_SPEED {:?}, set → {:?}, read → {:?}, unknown answered {}",
        real.listed.len(),
        real.count,
        real.wpnav_speed,
        real.after_set,
        real.read_again,
        real.unknown_answered
    );
    println!("simulator: {ours:?}");
    for (who, a) in [("SITL", &real), ("simulator", &ours)] {
        let n = a.count.unwrap_or_else(|| panic!("{who}: no PARAM_VALUE for the list"));
        assert!(!a.listed.is_empty() && a.listed.keys().all(|&i| i < n), "{who}");
        let (v, t) = a.wpnav_speed.unwrap_or_else(|| panic!("{who}: WPNAV_SPEED not read"));
        assert!(v > 0.0, "{who}: WPNAV_SPEED {v}");
        assert_eq!(t, apm::MavParamType::MAV_PARAM_TYPE_REAL32, "{who}");
        assert_eq!((a.after_set, a.read_again), (Some(800.0), Some(800.0)), "{who}");
        assert!(!a.unknown_answered, "{who}: an unknown name answered");
    }
}
