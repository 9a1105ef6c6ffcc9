//! The onboard daemon (the binary) on SERIAL1 of a real ArduCopter while a
//! survey is flown from SERIAL0: flights, legs, in-flight replans.

use crate::harness::*;
use eecpp::area::LatLon;
use eecpp::daemon::coverage::Coverage;
use eecpp::mission::{cmd, read_wpl};
use eecpp::plan::Assignment;
use std::time::{Duration, Instant};

/// A survey of 79 cells around obstacle blocks, launch in the north-west corner.
pub const MEDIUM: &str = "S..........\n...........\n..##....#..\n..##....#..\n.......##..\n...........\n.....#.....\n...........\n";

/// A work folder for one test, removed when it passes (kept when it fails).
pub fn work_dir(name: &str) -> crate::test_dir::TestDir {
    crate::test_dir::TestDir::absent(&format!("sitl-test-{name}"))
}

/// The cells of the assignment the vehicle's own track covered (within
/// half a cell of their centre, at survey height), and the ones it missed.
pub fn covered_by_track(
    obs: &Observer,
    a: &Assignment,
    min_alt_m: f64,
) -> (usize, Vec<eecpp::area::Cell>) {
    let mut c = Coverage::new(&a.grid, &a.region);
    obs.snapshot(|r| {
        for p in r.track.iter() {
            if p.armed && p.rel_alt_m >= min_alt_m {
                c.observe(&a.grid, a.local(p.pos));
            } else {
                c.lift();
            }
        }
    });
    let missed =
        a.region.iter().filter(|&&k| !c.mask()[k as usize]).map(|&k| a.grid.cell(k)).collect();
    (c.count(), missed)
}

/// Waits until `f` holds (polled), up to `limit`.
pub async fn until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    f()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemon_logs_segments_and_replans_a_survey_quietly() {
    let sitl = Sitl::start(10);
    let dir = work_dir("daemon-survey");
    let plan = plan_survey(&dir, "medium", MEDIUM, 10.0);
    let assignment = plan.join("drone-1.assignment.json");
    let a = eecpp::daemon::assignment_file::load(&assignment).unwrap();
    // Start from a model whose γ/λ is far from this airframe's, so that an
    // adopted fit replans the rest of the survey.
    let cfg = daemon_config(
        &dir,
        &sitl.address(1),
        Some(&assignment),
        "[model]\nlambda_kj_per_m = 0.10\ngamma_kj_per_deg = 0.004\nresume = false\n\n[fit]\nmin_segments = 6\n",
    );
    let daemon = DaemonProcess::start(&cfg);
    let mission = plan.join("drone-1.waypoints");
    let fly = mav_fly(&sitl.address(0), &mission);
    let obs = Observer::attach(sitl.address(2)).await;
    // Mid-survey, a replan asked for through the API.
    let m = read_wpl(&std::fs::read_to_string(&mission).unwrap()).unwrap();
    let n_wp = m.waypoints().len();
    assert!(
        until(Duration::from_secs(120), || obs
            .snapshot(|r| r.current.last().is_some_and(|&c| c >= 8)))
        .await,
        "the survey got going"
    );
    let (status, body) = daemon.post("/replan", "");
    println!("POST /replan: {status} {body}");
    assert_eq!(status, 200, "{body}\n{}", daemon.log_text());
    let (ok, out, err) = join(fly, Duration::from_secs(300)).await;
    assert!(ok, "the survey flight: {out}\n{err}\n{}", daemon.log_text());
    assert!(
        until(Duration::from_secs(20), || daemon.get("/status")["policy"]["last_flight"]
            .is_object())
        .await
    );
    let st = daemon.get("/status");
    let replans = st["policy"]["replans"].as_array().cloned().unwrap_or_default();
    let triggers: Vec<String> =
        replans.iter().map(|r| r["trigger"].as_str().unwrap_or("").to_string()).collect();
    println!("replans: {triggers:?}\n{}", serde_json::to_string_pretty(&replans).unwrap());
    assert!(triggers.iter().any(|t| t == "api"), "{triggers:?}");
    assert!(
        triggers.iter().any(|t| t == "refit"),
        "a refit-triggered replan: {triggers:?}\n{}",
        daemon.log_text()
    );

    // What the vehicle reported: no alarm flood, never back to a passed item, every cell covered.
    let alarms = obs.snapshot(|r| r.critical("Auto mission changed"));
    let texts = obs.snapshot(|r| r.texts.clone());
    println!("{} STATUSTEXTs, {alarms} 'Auto mission changed'", texts.len());
    assert_eq!(alarms, 0, "{texts:?}");
    let mut current = obs.snapshot(|r| r.current.clone());
    // After touchdown ArduPilot reports item 0 (mission complete) before the disarm.
    if current.last() == Some(&0) {
        current.pop();
    }
    assert!(current.windows(2).all(|w| w[1] >= w[0]), "MISSION_CURRENT went back: {current:?}");
    let (covered, missed) = covered_by_track(&obs, &a, 5.0);
    println!("cells covered by the vehicle's track: {covered} of {}", a.region.len());
    assert!(missed.is_empty(), "uncovered: {missed:?}");

    // One flight, from arming to disarm, the mission downloaded once.
    let flights = daemon.get("/flights");
    let flights = flights.as_array().unwrap();
    assert_eq!(flights.len(), 1, "{flights:?}");
    let f = &flights[0];
    assert_eq!(f["ended"], "disarmed");
    assert_eq!(daemon.log_count("mission downloaded"), 1, "{}", daemon.log_text());
    let duration = f["totals"]["duration_s"].as_f64().unwrap();
    println!("flight {}: {:.1} kJ over {duration:.1} s (sim)", f["id"], f["totals"]["energy_kj"]);
    assert!(duration > 60.0, "{f}");
    // Legs: the take-off's tagged, every other one between survey waypoints.
    let legs = daemon_segments(&daemon, f["id"].as_u64().unwrap());
    let fitted: Vec<&serde_json::Value> = legs.iter().filter(|s| s["tag"].is_null()).collect();
    assert!(legs.iter().any(|s| s["tag"] == "takeoff"), "{legs:?}");
    assert!(fitted.len() >= n_wp / 2, "{} fitted legs of {n_wp} waypoints: {legs:?}", fitted.len());
    for s in &fitted {
        let d = s["distance_m"].as_f64().unwrap();
        assert!(d > 5.0, "a fitted leg between waypoints: {s}");
    }
    let _ = cmd::NAV_WAYPOINT;
    let _ = LatLon { lat: 0.0, lon: 0.0 };
    let _ = std::fs::remove_dir_all(&dir);
}

/// A flight's legs from the API's CSV.
pub fn daemon_segments(d: &DaemonProcess, flight: u64) -> Vec<serde_json::Value> {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().into();
    let mut r = agent.get(&format!("{}/flights/{flight}/segments.csv", d.api)).call().unwrap();
    let text = r.body_mut().read_to_string().unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let headers = rd.headers().unwrap().clone();
    rd.records()
        .map(|rec| {
            let rec = rec.unwrap();
            let mut o = serde_json::Map::new();
            for (h, v) in headers.iter().zip(rec.iter()) {
                let val = if v.is_empty() {
                    serde_json::Value::Null
                } else if let Ok(x) = v.parse::<f64>() {
                    serde_json::json!(x)
                } else {
                    serde_json::json!(v)
                };
                o.insert(h.to_string(), val);
            }
            serde_json::Value::Object(o)
        })
        .collect()
}
