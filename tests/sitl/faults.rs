//! Faults on a real ArduCopter: the autopilot restarted in flight, the
//! daemon restarted in flight.

use crate::daemon::{MEDIUM, covered_by_track, until, work_dir};
use crate::harness::*;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_autopilot_restart_in_flight_is_not_a_landing() {
    let mut sitl = Sitl::start(10);
    let dir = work_dir("reboot");
    let plan = plan_survey(&dir, "medium", MEDIUM, 10.0);
    let cfg =
        daemon_config(&dir, &sitl.address(1), Some(&plan.join("drone-1.assignment.json")), "");
    let daemon = DaemonProcess::start(&cfg);
    let fly = mav_fly(&sitl.address(0), &plan.join("drone-1.waypoints"));
    let obs = Observer::attach(sitl.address(2)).await;
    assert!(
        until(Duration::from_secs(120), || obs
            .snapshot(|r| r.current.last().is_some_and(|&c| c >= 6)))
        .await,
        "the survey got going"
    );
    // The autopilot dies in the air and comes back (on the ground, disarmed, a fresh clock).
    sitl.restart();
    let (ok, out, err) = join(fly, Duration::from_secs(120)).await;
    println!("mav fly: {out}\n{err}");
    assert!(!ok, "mav fly must fail: {out}");
    assert!(err.contains("rebooted"), "{err}");
    // The daemon reconnects and closes the flight as what it was.
    assert!(
        until(Duration::from_secs(60), || {
            let s = daemon.get("/status");
            s["link"]["link"] == "up" && s["link"]["connections"].as_u64().unwrap_or(0) >= 2
        })
        .await,
        "the daemon reconnected: {}",
        daemon.log_text()
    );
    assert!(
        until(Duration::from_secs(30), || daemon
            .get("/flights")
            .as_array()
            .is_some_and(|f| f.len() == 1 && f[0]["ended"].is_string()))
        .await,
        "{}",
        daemon.log_text()
    );
    let flights = daemon.get("/flights");
    let ended = flights[0]["ended"].as_str().unwrap().to_string();
    println!("flight ended: {ended}");
    assert!(ended.contains("restarted") && ended.contains("not a landing"), "{ended}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_daemon_restart_in_flight_carries_on_with_the_same_flight() {
    let sitl = Sitl::start(10);
    let dir = work_dir("restart");
    let plan = plan_survey(&dir, "medium", MEDIUM, 10.0);
    let assignment = plan.join("drone-1.assignment.json");
    let a = eecpp::daemon::assignment_file::load(&assignment).unwrap();
    let cfg = daemon_config(&dir, &sitl.address(1), Some(&assignment), "[model]\nresume = false\n");
    let mut daemon = DaemonProcess::start(&cfg);
    let fly = mav_fly(&sitl.address(0), &plan.join("drone-1.waypoints"));
    let obs = Observer::attach(sitl.address(2)).await;
    assert!(
        until(Duration::from_secs(120), || obs
            .snapshot(|r| r.current.last().is_some_and(|&c| c >= 6)))
        .await,
        "the survey got going"
    );
    let (status, body) = daemon.post("/replan", "");
    assert_eq!(status, 200, "{body}");
    let before = daemon.get("/status");
    let covered_before = before["policy"]["covered_cells"].as_u64().unwrap();
    assert!(covered_before > 5, "{before}");
    // systemd restarts the service mid-flight.
    let exit = daemon.stop();
    assert!(exit.success(), "{exit:?}: {}", daemon.log_text());
    let first_log = daemon.log_text();
    assert!(first_log.contains("left open"), "{first_log}");
    drop(daemon);
    let daemon = DaemonProcess::start(&cfg);
    let (ok, out, err) = join(fly, Duration::from_secs(300)).await;
    assert!(ok, "the survey flight: {out}\n{err}");
    assert!(
        until(Duration::from_secs(30), || daemon.get("/status")["policy"]["last_flight"]
            .is_object())
        .await,
        "{}",
        daemon.log_text()
    );
    println!("{}", daemon.log_text());
    let flights = daemon.get("/flights");
    let flights = flights.as_array().unwrap();
    assert_eq!(flights.len(), 1, "one flight, not split: {flights:?}");
    assert_eq!(flights[0]["ended"], "disarmed");
    let st = daemon.get("/status");
    let report = &st["policy"]["last_flight"];
    println!("after the restart: {report}");
    // The replan and the cells covered before the restart are still the flight's.
    assert!(report["replans"].as_u64().unwrap() >= 1, "{report}");
    assert_eq!(report["covered_cells"].as_u64().unwrap() as usize, a.region.len(), "{report}");
    let (covered, missed) = covered_by_track(&obs, &a, 5.0);
    assert!(missed.is_empty(), "{covered} covered; missed {missed:?}");
    assert!(daemon.log_text().contains("flight resumed flight=1"), "{}", daemon.log_text());
    let _ = std::fs::remove_dir_all(&dir);
}
