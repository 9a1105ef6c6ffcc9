//! The MAVLink link against the simulated autopilot over loopback TCP:
//! mission round trips (clean and with 20 % loss each way), a flown mission
//! reporting every item in order, commands and refusals, link loss and
//! recovery, PX4 differences, garbage on the wire, and a ground station's
//! ways of asking for telemetry.

#[path = "common/gcs_probe.rs"]
mod gcs_probe;

use eecpp::area::LatLon;
use eecpp::mav::command::{self, CommandConfig, CommandError};
use eecpp::mav::mission::{TransferConfig, download, items_for, upload, upload_mission};
use eecpp::mav::{Autopilot, FlightMode, Link, LinkConfig, LinkState, Px4Mode, follow, start};
use eecpp::mission::{Mission, MissionSettings, cmd};
use eecpp::sim::{SimAutopilot, SimConfig};
use mavlink::dialects::ardupilotmega::MavMessage;
use std::time::Duration;
use tokio::time::Instant;

const HOME: LatLon = LatLon { lat: 43.0008, lon: -78.7890 };

fn waypoints(n: usize) -> Vec<LatLon> {
    (0..n)
        .map(|k| LatLon {
            lat: HOME.lat + 0.0001 * (k % 10) as f64,
            lon: HOME.lon + 0.0002 * (k / 10) as f64,
        })
        .collect()
}

async fn connect(cfg: SimConfig) -> (SimAutopilot, Link) {
    let sim = SimAutopilot::start(cfg).await.expect("sim starts");
    let link = Link::start(LinkConfig::new(sim.address())).expect("link starts");
    link.wait_up(Duration::from_secs(10)).await.expect("autopilot heartbeat");
    (sim, link)
}

fn same_items(a: &[eecpp::mission::MissionItem], b: &[eecpp::mission::MissionItem]) {
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        // Commands without a position come back in frame 0, as ArduPilot keeps them.
        let frame = |i: &eecpp::mission::MissionItem| {
            if eecpp::mav::mission::carries_position(i.command) { i.frame } else { 0 }
        };
        assert_eq!((x.command, frame(x)), (y.command, frame(y)), "item {k}");
        assert!((x.lat - y.lat).abs() < 1e-7 && (x.lon - y.lon).abs() < 1e-7, "item {k} position");
        assert!((x.alt - y.alt).abs() < 1e-4, "item {k} altitude");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_hundred_items_round_trip() {
    let (_sim, link) = connect(SimConfig::default()).await;
    // Home + takeoff + speed + 196 waypoints + RTL = 200 items on ArduPilot.
    let m = Mission::survey(HOME, &waypoints(196), &MissionSettings::default());
    let items = items_for(&m, Autopilot::ArduPilot);
    assert_eq!(items.len(), 200);
    let cfg = TransferConfig::default();
    let up = upload_mission(&link, &m, &cfg).await.expect("upload");
    assert_eq!((up.items, up.retries), (200, 0));
    let (back, down) = download(&link, &cfg).await.expect("download");
    assert_eq!(down.retries, 0);
    // Item 0 is home, kept by the vehicle; the rest come back as sent.
    same_items(&back[1..], &items[1..]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_percent_loss_still_completes() {
    // On loopback a lost packet can be given up on sooner than on a radio:
    // 60 ms instead of 250 ms between items keeps the test quick.
    let item_timeout = Duration::from_millis(60);
    let cfg = SimConfig { loss: 0.2, reorder: 0.05, seed: 7, item_timeout, ..SimConfig::default() };
    let (sim, link) = connect(cfg).await;
    let m = Mission::survey(HOME, &waypoints(196), &MissionSettings::default());
    let items = items_for(&m, Autopilot::ArduPilot);
    let t = TransferConfig {
        item_timeout,
        timeout: Duration::from_millis(400),
        ..TransferConfig::default()
    };
    let t0 = Instant::now();
    let up = upload(&link, &items, &t).await.expect("upload completes under loss");
    let t1 = Instant::now();
    let (back, down) = download(&link, &t).await.expect("download completes under loss");
    println!("upload {:?}, download {:?}", t1 - t0, t1.elapsed());
    same_items(&back[1..], &items[1..]);
    let s = sim.stats();
    let dropped = s.dropped_in.load(std::sync::atomic::Ordering::Relaxed)
        + s.dropped_out.load(std::sync::atomic::Ordering::Relaxed);
    let vehicle_retries = s.re_requests.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "20 % loss: {dropped} packets dropped; upload: {} our retries, {} duplicate requests, {vehicle_retries} vehicle re-requests; download: {} retries",
        up.retries, up.duplicate_requests, down.retries
    );
    assert!(dropped > 50, "the loss was not exercised");
    assert!(up.duplicate_requests + up.retries + down.retries + vehicle_retries as u32 > 0);
}

fn square_mission() -> Mission {
    let frame = eecpp::area::LocalFrame::new(HOME);
    let square: Vec<LatLon> =
        [(0.0, 30.0), (30.0, 30.0), (30.0, 0.0), (60.0, 0.0), (60.0, 30.0), (0.0, 0.0)]
            .iter()
            .map(|&(e, n)| frame.to_geo(e, n))
            .collect();
    Mission::survey(HOME, &square, &MissionSettings { alt_m: 10.0, ..Default::default() })
}

/// Flies `m` from the ground as `eecpp mav fly` does; returns the raw
/// MISSION_ITEM_REACHED sequence numbers and the items passed.
async fn fly(link: &Link, m: &Mission) -> (Vec<u16>, Vec<u16>, follow::Landed) {
    let items = items_for(m, Autopilot::ArduPilot);
    upload(link, &items, &TransferConfig::default()).await.expect("upload");
    let (raw, collector) = reached_reports(link);
    let c = CommandConfig::default();
    start::start_mission(link, Duration::from_secs(20), &c).await.expect("the start works");
    let mut passed = Vec::new();
    let landed = follow::follow(link, &items, 1, Duration::from_secs(60), |p| passed.push(p.seq))
        .await
        .expect("the flight lands with every item flown");
    collector.abort();
    let raw = raw.lock().unwrap().clone();
    (raw, passed, landed)
}

/// Collects the MISSION_ITEM_REACHED sequence numbers the link receives.
fn reached_reports(
    link: &Link,
) -> (std::sync::Arc<std::sync::Mutex<Vec<u16>>>, tokio::task::JoinHandle<()>) {
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut events = link.subscribe();
    let s = seen.clone();
    let task = tokio::spawn(async move {
        while let Ok(inc) = events.recv().await {
            if let MavMessage::MISSION_ITEM_REACHED(r) = inc.msg {
                s.lock().unwrap().push(r.seq);
            }
        }
    });
    (seen, task)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flown_mission_is_followed_despite_coalesced_reports() {
    let cfg = SimConfig {
        time_scale: 20.0,
        ekf_ready_after: Duration::from_secs(2),
        ..SimConfig::default()
    };
    let (sim, link) = connect(cfg).await;
    let m = square_mission();
    let (raw, passed, landed) = fly(&link, &m).await;
    // seq 0 home, 1 takeoff, 2 speed, 3..=8 the waypoints, 9 RTL. As on
    // ArduCopter 4.5.7 SITL: the take-off's report is overwritten by the
    // speed item's, and the RTL is reported at touchdown.
    assert_eq!(raw, vec![2, 3, 4, 5, 6, 7, 8, 9]);
    assert_eq!(passed, vec![1, 3, 4, 5, 6, 7, 8, 9], "every navigation item once, in order");
    // The take-off at least was inferred (a MISSION_CURRENT may also beat a REACHED).
    assert!(landed.items_passed == 8 && landed.inferred >= 1, "{landed:?}");
    let e = sim.energy_kj();
    assert!(e > 10.0, "the flight used {e} kJ");
    let t = link.telemetry().borrow().clone();
    assert!(!t.armed);
    // After the mission ArduCopter stays in AUTO and reports item 0 of a 10-item mission.
    assert_eq!(t.mode, FlightMode::AUTO);
    assert_eq!(t.mission_items(), Some(10));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_flight_starts_although_the_vehicle_is_still_in_auto() {
    let cfg = SimConfig {
        time_scale: 20.0,
        ekf_ready_after: Duration::from_secs(2),
        ..SimConfig::default()
    };
    let (_sim, link) = connect(cfg).await;
    let m = square_mission();
    fly(&link, &m).await;
    // Arming in AUTO is refused at once, with ArduPilot's reason, not retried.
    let c = CommandConfig::default();
    let t0 = Instant::now();
    let e = command::arm_when_ready(&link, Duration::from_secs(60), &c).await.unwrap_err();
    assert!(e.to_string().contains("AUTO mode not armable"), "{e}");
    assert!(t0.elapsed() < Duration::from_secs(5), "not retried for a minute");
    // The start goes through GUIDED and flies it again.
    let (_, passed, _) = fly(&link, &m).await;
    assert_eq!(passed.len(), 8);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_and_refusals_as_arducopter_gives_them() {
    let cfg = SimConfig { ekf_ready_after: Duration::from_secs(3600), ..SimConfig::default() };
    let (_sim, link) = connect(cfg).await;
    let c = CommandConfig { timeout: Duration::from_millis(500), retries: 1 };
    // It boots in STABILIZE, which arms without a position...
    tokio::time::sleep(Duration::from_millis(1200)).await;
    assert_eq!(link.telemetry().borrow().mode, FlightMode::STABILIZE);
    command::arm(&link, &c).await.expect("STABILIZE arms without a position");
    // ...and then refuses AUTO, the reason coming after the ACK.
    match command::set_mode_auto(&link, &c).await {
        Err(CommandError::Refused { result, reason, .. }) => {
            assert_eq!(result, "FAILED");
            assert_eq!(reason.as_deref(), Some("Mode change to AUTO failed: requires position"));
        }
        other => panic!("AUTO without a position: {other:?}"),
    }
    command::disarm(&link, &c).await.unwrap();
    let e = command::mission_start(&link, &c).await.unwrap_err();
    assert!(e.to_string().contains("MISSION_START refused"), "{e}");
    // Before the fix there is no position: GLOBAL_POSITION_INT's 0,0 is not one.
    let t = link.telemetry().borrow().clone();
    assert!(t.position.is_none() && t.home.is_none() && !t.position_ready(), "{t:?}");
    // A start without a position gives up, leaving the motors disarmed.
    let e = start::start_mission(&link, Duration::from_secs(2), &c).await.unwrap_err();
    assert!(e.to_string().contains("no position"), "{e}");
    assert!(!link.telemetry().borrow().armed);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_that_fails_after_arming_disarms_with_the_autopilots_reason() {
    let cfg = SimConfig {
        time_scale: 20.0,
        ekf_ready_after: Duration::from_secs(1),
        ..SimConfig::default()
    };
    let (_sim, link) = connect(cfg).await;
    // A mission without a take-off: ArduCopter refuses AUTO on the ground.
    let m = square_mission();
    let mut items = items_for(&m, Autopilot::ArduPilot);
    items.remove(1);
    upload(&link, &items, &TransferConfig::default()).await.unwrap();
    let c = CommandConfig::default();
    let e = start::start_mission(&link, Duration::from_secs(20), &c).await.unwrap_err();
    let text = e.to_string();
    assert!(text.contains("Missing Takeoff Cmd") && text.contains("disarmed again"), "{text}");
    let mut t = link.telemetry();
    tokio::time::timeout(
        Duration::from_secs(3),
        t.wait_for(|t| !t.armed && t.mode == FlightMode::GUIDED),
    )
    .await
    .expect("disarmed, in GUIDED")
    .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_has_no_home_item_and_its_own_modes() {
    let cfg = SimConfig { flavour: Autopilot::Px4, ..SimConfig::default() };
    let (_sim, link) = connect(cfg).await;
    assert_eq!(link.target().unwrap().autopilot, Autopilot::Px4);
    let m = Mission::survey(HOME, &waypoints(10), &MissionSettings::default());
    let items = items_for(&m, Autopilot::Px4);
    assert_eq!(items[0].command, cmd::NAV_TAKEOFF);
    upload_mission(&link, &m, &TransferConfig::default()).await.unwrap();
    let (back, _) = download(&link, &TransferConfig::default()).await.unwrap();
    same_items(&back, &items);
    command::set_mode_auto(&link, &CommandConfig::default()).await.unwrap();
    let mut t = link.telemetry();
    t.wait_for(|t| t.mode == FlightMode::Px4(Px4Mode::Mission)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_takes_off_on_auto_mission_and_arming_without_mission_start() {
    // PX4 flies its mission as soon as it is armed in AUTO.MISSION, whichever
    // came first; ArduPilot stays on the ground until MISSION_START.
    for (flavour, arm_first) in
        [(Autopilot::Px4, false), (Autopilot::Px4, true), (Autopilot::ArduPilot, false)]
    {
        let cfg = SimConfig { flavour, time_scale: 5.0, ..SimConfig::default() };
        let (_sim, link) = connect(cfg).await;
        let m = Mission::survey(HOME, &waypoints(4), &MissionSettings::default());
        upload_mission(&link, &m, &TransferConfig::default()).await.unwrap();
        let mut t = link.telemetry();
        tokio::time::timeout(Duration::from_secs(20), t.wait_for(|t| t.position.is_some()))
            .await
            .expect("a position")
            .unwrap();
        let cfg = CommandConfig::default();
        if flavour == Autopilot::ArduPilot {
            command::set_mode_guided(&link, &cfg).await.unwrap();
            command::arm(&link, &cfg).await.unwrap();
            command::set_mode_auto(&link, &cfg).await.unwrap();
        } else if arm_first {
            command::arm(&link, &cfg).await.unwrap();
            command::set_mode_auto(&link, &cfg).await.unwrap();
        } else {
            command::set_mode_auto(&link, &cfg).await.unwrap();
            command::arm(&link, &cfg).await.unwrap();
        }
        // 1.2 s here is 6 simulated seconds: short of ArduCopter's disarm
        // of a vehicle left armed on the ground (10 s).
        let climbed = tokio::time::timeout(
            Duration::from_millis(1200),
            t.wait_for(|t| t.position.is_some_and(|p| p.rel_alt_m > 2.0)),
        )
        .await
        .is_ok();
        assert_eq!(
            climbed,
            flavour == Autopilot::Px4,
            "{flavour:?} (armed first: {arm_first}) took off without MISSION_START: {climbed}"
        );
        if flavour == Autopilot::ArduPilot {
            command::mission_start(&link, &cfg).await.unwrap();
            tokio::time::timeout(
                Duration::from_secs(5),
                t.wait_for(|t| t.position.is_some_and(|p| p.rel_alt_m > 2.0)),
            )
            .await
            .expect("ArduPilot climbs after MISSION_START")
            .unwrap();
        }
        // Started again while flying it: accepted, as both autopilots do.
        command::mission_start(&link, &cfg).await.expect("MISSION_START while flying");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn link_loss_is_reported_and_recovered_without_restarting() {
    let (sim, link) = connect(SimConfig::default()).await;
    let before = link.telemetry().borrow().connections;
    sim.pause(true);
    let paused_at = Instant::now();
    let mut t = link.telemetry();
    tokio::time::timeout(Duration::from_secs(6), t.wait_for(|t| t.link != LinkState::Up))
        .await
        .expect("loss noticed")
        .unwrap();
    let noticed = paused_at.elapsed();
    assert!(noticed <= Duration::from_secs(5), "loss reported after {noticed:?}");
    tokio::time::sleep_until(paused_at + Duration::from_secs(10)).await;
    sim.pause(false);
    tokio::time::timeout(Duration::from_secs(8), t.wait_for(|t| t.link == LinkState::Up))
        .await
        .expect("link recovers")
        .unwrap();
    let after = link.telemetry().borrow().connections;
    assert!(after > before, "the transport was reopened ({before} → {after} connections)");
    // The recovered link works.
    let m = Mission::survey(HOME, &waypoints(5), &MissionSettings::default());
    upload_mission(&link, &m, &TransferConfig::default()).await.expect("upload after recovery");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_heartbeats_alone_do_not_drop_a_talking_autopilot() {
    // A lossy radio can swallow several heartbeats in a row while telemetry
    // and the mission protocol still get through: the link stays up.
    let (sim, link) = connect(SimConfig::default()).await;
    let mut t = link.telemetry();
    tokio::time::timeout(Duration::from_secs(5), t.wait_for(|t| t.position.is_some()))
        .await
        .expect("telemetry flows")
        .unwrap();
    let before = link.telemetry().borrow().connections;
    sim.mute_heartbeats(true);
    let dropped =
        tokio::time::timeout(Duration::from_secs(6), t.wait_for(|t| t.link != LinkState::Up)).await;
    assert!(dropped.is_err(), "the link was dropped while the autopilot kept talking");
    let m = Mission::survey(HOME, &waypoints(5), &MissionSettings::default());
    upload_mission(&link, &m, &TransferConfig::default()).await.expect("upload without heartbeats");
    sim.mute_heartbeats(false);
    assert_eq!(link.telemetry().borrow().connections, before, "the transport was not reopened");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_the_wire_never_stops_the_reader() {
    use mavlink::dialects::ardupilotmega as apm;
    use rand::{RngExt, SeedableRng};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink_version: 3,
            ..Default::default()
        });
        let mut frame = Vec::new();
        let h = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };
        mavlink::write_versioned_msg(&mut frame, mavlink::MavlinkVersion::V2, h, &hb).unwrap();
        for round in 0..200u32 {
            use tokio::io::AsyncWriteExt;
            // Random bytes, start markers included, then a corrupted and a good frame.
            let mut junk: Vec<u8> =
                (0..rng.random_range(1..200)).map(|_| rng.random_range(0..=255u8)).collect();
            if round % 3 == 0 {
                junk.extend_from_slice(&[0xFD, 0x09, 0, 0, 7, 1, 1, 0x60, 0xEA, 0x00]);
            }
            let mut bad = frame.clone();
            let i = rng.random_range(0..bad.len());
            bad[i] ^= 0x5a;
            for chunk in [junk.as_slice(), bad.as_slice(), frame.as_slice()] {
                if s.write_all(chunk).await.is_err() {
                    return;
                }
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        tokio::time::sleep(Duration::from_secs(5)).await;
    });
    let link = Link::start(LinkConfig::new(format!("tcpout:127.0.0.1:{port}"))).unwrap();
    link.wait_up(Duration::from_secs(5)).await.expect("heartbeats found among the garbage");
    let mut t = link.telemetry();
    tokio::time::timeout(Duration::from_secs(10), t.wait_for(|t| t.heartbeats >= 150))
        .await
        .expect("reader keeps going")
        .unwrap();
    assert_eq!(link.state(), LinkState::Up);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udp_listening_link_answers_the_autopilot() {
    use mavlink::dialects::ardupilotmega as apm;
    // Pick a free port for the link to listen on.
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = probe.local_addr().unwrap().port();
    drop(probe);
    let link = Link::start(LinkConfig::new(format!("udpin:127.0.0.1:{port}"))).unwrap();
    let autopilot = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink_version: 3,
        ..Default::default()
    });
    let mut frame = Vec::new();
    mavlink::write_versioned_msg(
        &mut frame,
        mavlink::MavlinkVersion::V2,
        mavlink::MavHeader { system_id: 42, component_id: 1, sequence: 0 },
        &hb,
    )
    .unwrap();
    let mut buf = [0u8; 512];
    let mut answered = false;
    for _ in 0..40 {
        autopilot.send_to(&frame, ("127.0.0.1", port)).await.unwrap();
        if let Ok(Ok((n, _))) =
            tokio::time::timeout(Duration::from_millis(250), autopilot.recv_from(&mut buf)).await
        {
            // Our heartbeat comes back as system 42 (the autopilot's id), component 191.
            if n > 10 && buf[0] == 0xFD && buf[5] == 42 && buf[6] == 191 {
                answered = true;
                break;
            }
        }
    }
    assert!(answered, "no heartbeat from the companion with the autopilot's system id");
    assert_eq!(link.target().unwrap().system, 42);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_a_vehicle_becomes_the_target_not_system_0_or_a_ground_station() {
    use mavlink::dialects::ardupilotmega as apm;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        use tokio::io::AsyncWriteExt;
        let (mut s, _) = listener.accept().await.unwrap();
        let hb = |mavtype, autopilot| {
            MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                mavtype,
                autopilot,
                mavlink_version: 3,
                ..Default::default()
            })
        };
        let ardupilot = apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        // System 0 claiming to be a copter, a ground station, a camera, then the vehicle.
        let senders = [
            (0u8, 1u8, hb(apm::MavType::MAV_TYPE_QUADROTOR, ardupilot)),
            (255, 190, hb(apm::MavType::MAV_TYPE_GCS, apm::MavAutopilot::MAV_AUTOPILOT_INVALID)),
            (255, 190, hb(apm::MavType::MAV_TYPE_GCS, ardupilot)),
            (9, 100, hb(apm::MavType::MAV_TYPE_CAMERA, ardupilot)),
            (7, 1, hb(apm::MavType::MAV_TYPE_QUADROTOR, ardupilot)),
        ];
        for round in 0..40u8 {
            for (k, (sys, comp, msg)) in senders.iter().enumerate() {
                // The vehicle speaks only from the fourth round on.
                if k == senders.len() - 1 && round < 4 {
                    continue;
                }
                let mut frame = Vec::new();
                let h = mavlink::MavHeader {
                    system_id: (*sys).into(),
                    component_id: *comp,
                    sequence: round,
                };
                mavlink::write_versioned_msg(&mut frame, mavlink::MavlinkVersion::V2, h, msg)
                    .unwrap();
                if s.write_all(&frame).await.is_err() {
                    return;
                }
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        tokio::time::sleep(Duration::from_secs(5)).await;
    });
    let link = Link::start(LinkConfig::new(format!("tcpout:127.0.0.1:{port}"))).unwrap();
    let target = link.wait_up(Duration::from_secs(5)).await.expect("the vehicle is found");
    assert_eq!((target.system, target.component), (7, 1), "{target:?}");
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(link.target().map(|t| t.system), Some(7), "and it stays the target");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_gets_what_it_asks_for_and_truthful_answers() {
    use mavlink::dialects::ardupilotmega as apm;
    let cfg = SimConfig {
        time_scale: 5.0,
        ekf_ready_after: Duration::from_secs(1),
        ..SimConfig::default()
    };
    let sim = SimAutopilot::start(cfg).await.unwrap();
    let a = gcs_probe::probe(&sim.address()).await;
    println!("{a:?}");
    assert!(a.unasked.is_empty(), "nothing streams until asked, as on ArduPilot: {:?}", a.unasked);
    for id in gcs_probe::OURS {
        assert!(
            a.streamed.contains(id),
            "REQUEST_DATA_STREAM(all) brings message {id}: {:?}",
            a.streamed
        );
    }
    assert!(a.battery_v.is_some_and(|v| v > 20.0), "battery voltage {:?}", a.battery_v);
    assert!(
        !a.after_position_stopped.contains(&33),
        "POSITION stopped: {:?}",
        a.after_position_stopped
    );
    assert!(a.after_position_stopped.contains(&30), "the other groups go on");
    assert_eq!(a.interval_ext_sys_state, Some(apm::MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(a.landed_state, Some(apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND));
    assert_eq!(
        a.interval_unknown,
        Some(apm::MavResult::MAV_RESULT_DENIED),
        "no ACK for what it cannot send (DENIED, as SITL answers)"
    );
    assert_eq!(a.request_version, Some(apm::MavResult::MAV_RESULT_ACCEPTED));
    let caps = a.capabilities.expect("AUTOPILOT_VERSION");
    assert!(caps.contains(apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2));
    assert!(caps.contains(apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    // Sensor health as SITL reports it once it has a position (MAVSDK's
    // health checks read these bits): GPS, AHRS and the pre-arm checks good.
    let (present, enabled, healthy) = a.sensors.expect("SYS_STATUS");
    for bit in [0x20, 0x20_0000, 0x1000_0000] {
        assert!(
            present & bit != 0 && healthy & bit != 0,
            "bit {bit:#x}: {present:#x} {healthy:#x}"
        );
    }
    assert!(enabled & 0x20 != 0, "GPS enabled: {enabled:#x}");
    assert_eq!(a.battery_faults, Some(0), "a battery without faults");
    assert_eq!(a.fence_count, Some(0), "an empty geofence list, at once");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eecpp_sim_serves_a_ground_station_and_the_daemon_on_ports_of_their_own() {
    // Two free loopback ports (taken and released: another process could
    // grab one in between, which would fail this test, not hide anything).
    let free = || std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (a, b) = (free(), free());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_eecpp"))
        .args(["sim", "--port", &a.to_string(), "--port", &b.to_string(), "--seconds", "20"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let gcs = Link::start(LinkConfig::new(format!("tcpout:127.0.0.1:{a}"))).unwrap();
    let companion = Link::start(LinkConfig {
        component_id: 191,
        ..LinkConfig::new(format!("tcpout:127.0.0.1:{b}"))
    })
    .unwrap();
    let (x, y) = tokio::join!(
        gcs.wait_up(Duration::from_secs(10)),
        companion.wait_up(Duration::from_secs(10))
    );
    assert_eq!(x.map(|t| t.system), Some(1), "the vehicle on port {a}");
    assert_eq!(y.map(|t| t.system), Some(1), "the same vehicle on port {b}");
    let mut t = companion.telemetry();
    tokio::time::timeout(Duration::from_secs(10), t.wait_for(|t| t.position.is_some()))
        .await
        .expect("telemetry on the second port")
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mission_of_legacy_float_items_is_accepted_as_ardupilot_accepts_it() {
    let sim = SimAutopilot::start(SimConfig::default()).await.unwrap();
    let points =
        [(43.0010, -78.7890, 20.0f32), (43.0012, -78.7885, 20.0), (43.0008, -78.7880, 25.0)];
    let r = gcs_probe::upload_legacy(&sim.address(), &points).await;
    assert_eq!(r, Some(mavlink::dialects::ardupilotmega::MavMissionResult::MAV_MISSION_ACCEPTED));
    let link = Link::start(LinkConfig::new(sim.address())).unwrap();
    link.wait_up(Duration::from_secs(10)).await.unwrap();
    let (back, _) = download(&link, &TransferConfig::default()).await.unwrap();
    assert_eq!(back.len(), points.len() + 2);
    for (k, p) in points.iter().enumerate() {
        let b = &back[k + 2];
        assert!((b.lat - p.0).abs() < 1e-5 && (b.lon - p.1).abs() < 1e-5, "item {}: {b:?}", k + 2);
        assert!((b.alt - f64::from(p.2)).abs() < 1e-3);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mav_download_writes_the_speed_home_altitude_and_firmware_it_flies_with() {
    let sim = SimAutopilot::start(SimConfig { home: HOME, ..SimConfig::default() }).await.unwrap();
    let dir = std::env::temp_dir().join(format!("eecpp-mav-download-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let m = Mission::survey(
        HOME,
        &waypoints(4),
        &MissionSettings { speed_m_s: 7.5, ..MissionSettings::default() },
    );
    let plan = dir.join("up.plan");
    std::fs::write(&plan, serde_json::to_string(&eecpp::mission::write_qgc_plan(&m)).unwrap())
        .unwrap();
    let address = sim.address();
    let (plan2, back) = (plan.clone(), dir.join("back.plan"));
    let back2 = back.clone();
    let out = tokio::task::spawn_blocking(move || {
        let run = |args: &[&str]| {
            std::process::Command::new(env!("CARGO_BIN_EXE_eecpp"))
                .args(["mav", "--connect", &address])
                .args(args)
                .output()
                .unwrap()
        };
        let up = run(&["upload", plan2.to_str().unwrap()]);
        assert!(up.status.success(), "{}", String::from_utf8_lossy(&up.stderr));
        run(&["download", "--out", back2.to_str().unwrap()])
    })
    .await
    .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&back).unwrap()).unwrap();
    let mission = &doc["mission"];
    assert_eq!(mission["firmwareType"], 3, "ArduPilot, as the vehicle said");
    assert_eq!(mission["cruiseSpeed"], 7.5, "the mission's DO_CHANGE_SPEED");
    let home_alt = mission["plannedHomePosition"][2].as_f64().unwrap();
    assert!((home_alt - 180.0).abs() < 0.01, "home AMSL as the vehicle keeps it: {home_alt}");
    let again = eecpp::mission::read_qgc_plan(&std::fs::read_to_string(&back).unwrap()).unwrap();
    assert_eq!(again.items.len(), m.items.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parameters_list_read_and_set_and_mavftp_is_refused_at_once() {
    let sim = SimAutopilot::start(SimConfig::default()).await.unwrap();
    let a = gcs_probe::params_probe(&sim.address(), 1.0).await;
    println!("{a:?}");
    let n = a.count.expect("PARAM_VALUEs for the list");
    assert_eq!(a.listed.len(), usize::from(n), "every index once: {:?}", a.listed);
    assert!(a.listed.values().any(|p| p == "WPNAV_SPEED"));
    let cruise = SimConfig::default().kinematics.cruise_m_s;
    assert_eq!(
        a.wpnav_speed,
        Some((
            (cruise * 100.0) as f32,
            mavlink::dialects::ardupilotmega::MavParamType::MAV_PARAM_TYPE_REAL32
        )),
        "the vehicle's own cruise speed, in cm/s"
    );
    assert_eq!((a.after_set, a.read_again), (Some(800.0), Some(800.0)));
    assert!(
        sim.with_vehicle(|v| v.kin.cruise_m_s) == Some(8.0),
        "the vehicle flies at the new speed"
    );
    assert!(!a.unknown_answered, "an unknown name gets no answer, as on ArduPilot");
    assert_eq!(gcs_probe::ftp_probe(&sim.address()).await, Some(129), "MAVFTP: NAK at once");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_streams_its_defaults_without_being_asked() {
    let cfg = SimConfig {
        flavour: Autopilot::Px4,
        time_scale: 5.0,
        ekf_ready_after: Duration::from_secs(1),
        ..SimConfig::default()
    };
    let sim = SimAutopilot::start(cfg).await.unwrap();
    let a = gcs_probe::probe(&sim.address()).await;
    // Heard in the first 3 s, before anything was asked for.
    for id in [1, 24, 30, 33, 74, 245] {
        assert!(a.unasked.contains(&id), "PX4 streams {id} unasked: {:?}", a.unasked);
    }
    // An ArduPilot-only message is not among them.
    assert!(!a.unasked.contains(&193), "{:?}", a.unasked);
}
