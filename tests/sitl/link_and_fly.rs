//! The link, telemetry, a mission round trip and `eecpp mav fly` on a real ArduCopter.

use crate::daemon::work_dir;
use crate::harness::*;
use eecpp::area::LatLon;
use eecpp::mav::dialect::MavMessage;
use eecpp::mav::mission::{TransferConfig, download, items_for, upload};
use eecpp::mav::{Autopilot, FlightMode, Link};
use eecpp::mission::{cmd, read_wpl};
use std::time::Duration;

/// A small survey next to SITL's home (a 6×4 field with one obstacle cell).
pub const SMALL: &str = "S.....\n......\n..#...\n......\n";

/// Counts the GLOBAL_POSITION_INTs at 0,0 before the first real one, and
/// how many of them the link took as a position.
async fn zeros_before_the_fix(link: &Link) -> (usize, usize) {
    let mut raw = link.subscribe();
    let (mut zeros, mut zeros_as_positions) = (0, 0);
    let t0 = std::time::Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        let Ok(Ok(inc)) = tokio::time::timeout(Duration::from_secs(5), raw.recv()).await else {
            continue;
        };
        if let MavMessage::GLOBAL_POSITION_INT(p) = inc.msg {
            if p.lat == 0 && p.lon == 0 {
                zeros += 1;
                zeros_as_positions += usize::from(link.telemetry().borrow().position.is_some());
            } else {
                break;
            }
        }
    }
    (zeros, zeros_as_positions)
}

/// What a link sees once the vehicle has a position: (mode, home known, fix type).
async fn after_the_fix(link: &Link) -> (FlightMode, bool, Option<u8>, Option<LatLon>) {
    let mut t = link.telemetry();
    tokio::time::timeout(Duration::from_secs(90), t.wait_for(|t| t.position_ready()))
        .await
        .expect("a position to fly from")
        .unwrap();
    let now = link.telemetry().borrow().clone();
    let pos = now.position.map(|p| LatLon { lat: p.lat, lon: p.lon });
    (now.mode, now.home.is_some(), now.gps_fix, pos)
}

/// Uploads the mission and waits for MISSION_CURRENT to report it; returns
/// the `total` the vehicle reports.
async fn upload_and_total(link: &Link, items: &[eecpp::mission::MissionItem]) -> u16 {
    let up = upload(link, items, &TransferConfig::default())
        .await
        .expect("upload (retried while the storage is not ready)");
    assert_eq!(up.items, items.len());
    let mut t = link.telemetry();
    let n = items.len();
    tokio::time::timeout(Duration::from_secs(10), t.wait_for(|t| t.mission_items() == Some(n)))
        .await
        .expect("MISSION_CURRENT reports the mission")
        .unwrap();
    link.telemetry().borrow().mission_total.expect("a total")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_after_the_fix_and_a_mission_round_trip() {
    let (_sitl, _twin, link, sim_link) = sitl_and_twin(10).await;
    assert_eq!(link.target().unwrap().autopilot, Autopilot::ArduPilot);
    assert_eq!(sim_link.target().unwrap().autopilot, Autopilot::ArduPilot);
    // Before the GPS fix GLOBAL_POSITION_INT says 0,0: not taken as a
    // position; our simulator does the same.
    let ((zeros, taken), (sim_zeros, sim_taken)) =
        tokio::join!(zeros_before_the_fix(&link), zeros_before_the_fix(&sim_link));
    println!("0,0 before the fix: SITL {zeros}, simulator {sim_zeros}");
    assert!(zeros > 0, "SITL reported 0,0 before its fix");
    assert!(sim_zeros > 0, "the simulator reports 0,0 before its fix, as SITL does");
    assert_eq!((taken, sim_taken), (0, 0));
    let ((mode, home, fix, pos), (sim_mode, sim_home, sim_fix, _)) =
        tokio::join!(after_the_fix(&link), after_the_fix(&sim_link));
    let p = pos.unwrap();
    assert!(metres(HOME, p) < 5.0, "{p:?}");
    assert!(home && fix.is_some_and(|f| f >= 3), "home {home}, fix {fix:?}");
    assert_eq!(mode, FlightMode::STABILIZE, "ArduCopter boots in STABILIZE");
    assert_eq!(
        (sim_mode, sim_home, sim_fix.is_some_and(|f| f >= 3)),
        (mode, home, true),
        "the simulator after its fix reports as SITL does"
    );

    // A mission up and down: every item as sent, positions within 1 cm.
    let dir = work_dir("roundtrip");
    let plan = plan_survey(&dir, "small", SMALL, 10.0);
    let m = read_wpl(&std::fs::read_to_string(plan.join("drone-1.waypoints")).unwrap()).unwrap();
    let items = items_for(&m, Autopilot::ArduPilot);
    // MISSION_CURRENT's total is the last sequence number: the items held.
    let (total, sim_total) =
        tokio::join!(upload_and_total(&link, &items), upload_and_total(&sim_link, &items));
    println!("{} items: MISSION_CURRENT.total SITL {total}, simulator {sim_total}", items.len());
    assert_eq!(total, items.len() as u16 - 1);
    assert_eq!(sim_total, total, "the simulator's total means what ArduCopter's does");
    let (back, _) = download(&link, &TransferConfig::default()).await.expect("download");
    assert_eq!(back.len(), items.len());
    for (k, (a, b)) in items.iter().zip(&back).enumerate().skip(1) {
        assert_eq!(a.command, b.command, "item {k}");
        if a.command == cmd::NAV_WAYPOINT {
            let d = metres(LatLon { lat: a.lat, lon: a.lon }, LatLon { lat: b.lat, lon: b.lon });
            assert!(d < 0.01, "item {k} moved {d} m");
            assert!((a.alt - b.alt).abs() < 0.01, "item {k} altitude");
            assert_eq!(a.frame, b.frame, "item {k} frame");
        }
    }
    link.shutdown();
    sim_link.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every waypoint of the mission, and how close the vehicle's track came to it (m).
fn closest_approaches(obs: &Observer, waypoints: &[LatLon]) -> Vec<f64> {
    obs.snapshot(|r| {
        waypoints
            .iter()
            .map(|w| {
                r.track
                    .iter()
                    .filter(|p| p.armed && p.rel_alt_m > 5.0)
                    .map(|p| metres(*w, p.pos))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mav_fly_from_a_cold_boot_and_again_while_still_in_auto() {
    let sitl = Sitl::start(10);
    let dir = work_dir("fly");
    let plan = plan_survey(&dir, "small", SMALL, 10.0);
    let mission = plan.join("drone-1.waypoints");
    let m = read_wpl(&std::fs::read_to_string(&mission).unwrap()).unwrap();
    let waypoints = m.waypoints();
    // Cold: the first upload after boot is refused for want of storage,
    // arming for want of a position; `fly` waits them out.
    let first = mav_fly(&sitl.address(0), &mission);
    let obs = Observer::attach(sitl.address(2)).await;
    // The same flight on our simulator, beside it, for comparison.
    let twin = Twin::start(10).await;
    let twin_first = mav_fly(&twin.sim.address(), &mission);
    let (ok, out, err) = join(first, Duration::from_secs(240)).await;
    assert!(ok, "first flight failed:\n{out}\n{err}\n{}", sitl.log_tail());
    assert!(out.contains("landed and disarmed"), "{out}");
    let misses = closest_approaches(&obs, &waypoints);
    assert!(misses.iter().all(|&d| d < 2.0), "the vehicle passed every waypoint: {misses:?}");
    let (reached, texts) = obs.snapshot(|r| (r.reached.clone(), r.texts.len()));
    println!("first flight: {out}\nREACHED as sent: {reached:?}; {texts} STATUSTEXTs");
    // What the simulator reproduces (tests/mav.rs): the take-off's report is
    // overwritten by the DO item after it, every waypoint is reported, and
    // the final RTL at touchdown.
    let items = eecpp::mav::mission::items_for(&m, Autopilot::ArduPilot);
    let do_after_takeoff =
        items.iter().position(|i| i.command == cmd::DO_CHANGE_SPEED).unwrap() as u16;
    let mut want = vec![do_after_takeoff];
    want.extend(
        items
            .iter()
            .enumerate()
            .filter(|(_, i)| i.command == cmd::NAV_WAYPOINT)
            .skip(1)
            .map(|(k, _)| k as u16),
    );
    want.push(items.len() as u16 - 1);
    assert_eq!(reached, want, "REACHED as ArduCopter coalesces it");
    assert!(!obs.snapshot(|r| r.armed), "disarmed after landing");
    let (ok, twin_out, err) = join(twin_first, Duration::from_secs(240)).await;
    assert!(ok, "the simulator's first flight failed:\n{twin_out}\n{err}");
    let (twin_reached, twin_texts) = twin.obs.snapshot(|r| (r.reached.clone(), r.texts.len()));
    println!("simulator: REACHED {twin_reached:?}; {twin_texts} STATUSTEXTs");
    assert_eq!(twin_reached, reached, "the simulator reports REACHED as SITL did");
    assert_eq!(
        twin.obs.link.telemetry().borrow().mode,
        FlightMode::AUTO,
        "the simulator stays in AUTO too"
    );
    let twin_second = mav_fly(&twin.sim.address(), &mission);
    // Again at once: the vehicle is still in AUTO, which is not armable.
    assert_eq!(obs.link.telemetry().borrow().mode, FlightMode::AUTO);
    obs.snapshot(|_| ());
    obs.record.lock().unwrap().track.clear();
    let second = mav_fly(&sitl.address(0), &mission);
    let (ok, out, err) = join(second, Duration::from_secs(240)).await;
    assert!(ok, "second flight failed:\n{out}\n{err}");
    assert!(out.contains("was in AUTO") && out.contains("landed and disarmed"), "{out}");
    let misses = closest_approaches(&obs, &waypoints);
    assert!(misses.iter().all(|&d| d < 2.0), "second flight: {misses:?}");
    println!("second flight: {out}");
    let (ok, twin_out, err) = join(twin_second, Duration::from_secs(240)).await;
    assert!(ok, "the simulator's second flight failed:\n{twin_out}\n{err}");
    assert!(
        twin_out.contains("was in AUTO"),
        "the simulator refuses to arm in AUTO too: {twin_out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_that_fails_leaves_the_motors_disarmed_with_ardupilots_reason() {
    let sitl = Sitl::start(10);
    let dir = work_dir("failstart");
    let plan = plan_survey(&dir, "small", SMALL, 10.0);
    // The same mission without its take-off: ArduCopter refuses AUTO on the ground.
    let text = std::fs::read_to_string(plan.join("drone-1.waypoints")).unwrap();
    let mut m = read_wpl(&text).unwrap();
    m.items.retain(|i| i.command != cmd::NAV_TAKEOFF);
    let broken = dir.join("no-takeoff.waypoints");
    std::fs::write(&broken, eecpp::mission::write_wpl(&m)).unwrap();
    let run = mav_fly(&sitl.address(0), &broken);
    let obs = Observer::attach(sitl.address(2)).await;
    let twin = Twin::start(10).await;
    let twin_run = mav_fly(&twin.sim.address(), &broken);
    let (ok, out, err) = join(run, Duration::from_secs(240)).await;
    assert!(!ok, "the start must fail: {out}");
    assert!(err.contains("Missing Takeoff Cmd"), "ArduPilot's own reason: {err}");
    assert!(err.contains("disarmed again"), "{err}");
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert!(!obs.link.telemetry().borrow().armed, "the vehicle reports itself disarmed");
    println!("{err}");
    let (ok, _, twin_err) = join(twin_run, Duration::from_secs(240)).await;
    assert!(
        !ok && twin_err.contains("Missing Takeoff Cmd"),
        "the simulator gives SITL's reason: {twin_err}"
    );
    assert!(twin_err.contains("disarmed again"), "{twin_err}");
    assert!(!twin.obs.link.telemetry().borrow().armed);
    let _ = std::fs::remove_dir_all(&dir);
}
