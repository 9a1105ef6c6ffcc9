//! Calibration flights through the daemon on a real ArduCopter, and what
//! the model learned from one predicts for the next flight.

use crate::daemon::{daemon_segments, until, work_dir};
use crate::harness::*;
use std::time::Duration;

/// A different area from the calibration's: 9×6 cells, two obstacle blocks.
const SURVEY: &str = "S........\n.........\n...##....\n...##..#.\n.......#.\n.........\n";

fn run_cli(args: &[&str], api: &str) -> (bool, String, String) {
    let out = eecpp().args(args).env("EECPP_API", api).output().expect("eecpp runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_calibration_flight_then_a_survey_predicted_from_it() {
    let sitl = Sitl::start(10);
    let dir = work_dir("calibration");
    std::fs::create_dir_all(&dir).unwrap();
    // Predictions charge take-off and landing as measured on earlier flights.
    let cfg = daemon_config(&dir, &sitl.address(1), None, "[model]\nvertical = \"measured\"\n");
    let daemon = DaemonProcess::start(&cfg);
    // SERIAL0 must have a client for SITL to boot: the observer takes it.
    let obs = Observer::attach(sitl.address(0)).await;
    let plan = dir.join("calib.plan");
    let home = format!("{},{}", HOME.lat, HOME.lon);
    let (ok, out, err) = run_cli(
        &[
            "calibrate",
            "plan",
            "--home",
            &home,
            "--repeats",
            "3",
            "--alt",
            "10",
            "--out",
            plan.to_str().unwrap(),
        ],
        &daemon.api,
    );
    assert!(ok, "{out}{err}");
    println!("{out}");
    let legs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calib.legs.json")).unwrap())
            .unwrap();
    let pattern_legs = legs["legs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["tag"].as_str().unwrap().starts_with("cal:"))
        .count();
    // Through the daemon, which uploads it and starts it (waiting for a position first).
    let t0 = std::time::Instant::now();
    let (ok, out, err) = loop {
        let r = run_cli(
            &[
                "calibrate",
                "fly",
                "--plan",
                plan.to_str().unwrap(),
                "--start",
                "--api",
                &daemon.api,
            ],
            &daemon.api,
        );
        if r.0 || t0.elapsed() > Duration::from_secs(120) {
            break r;
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
    };
    assert!(ok, "calibrate fly: {out}{err}\n{}", daemon.log_text());
    println!("{out}");
    assert!(until(Duration::from_secs(30), || obs.snapshot(|r| r.armed)).await, "it took off");
    assert!(until(Duration::from_secs(400), || !obs.snapshot(|r| r.armed)).await, "it landed");
    assert!(
        until(Duration::from_secs(20), || daemon.get("/status")["policy"]["last_flight"]
            .is_object())
        .await
    );
    let alarms = obs.snapshot(|r| r.critical("Auto mission changed"));
    assert_eq!(alarms, 0);
    // Every pattern leg tagged; the lead-ins, run-outs, transits and take-off never fitted.
    let legs_logged = daemon_segments(&daemon, 1);
    let tagged = legs_logged
        .iter()
        .filter(|s| s["tag"].as_str().is_some_and(|t| t.starts_with("cal:")))
        .count();
    let untagged = legs_logged.iter().filter(|s| s["tag"].is_null()).count();
    println!(
        "calibration flight: {} legs, {tagged} pattern legs of {pattern_legs}, {untagged} untagged",
        legs_logged.len()
    );
    assert_eq!(tagged, pattern_legs, "{legs_logged:?}");
    assert_eq!(untagged, 0, "only pattern legs may be fitted: {legs_logged:?}");

    // Fit while the daemon runs (through its API) and apply: it takes it up while disarmed.
    let store = dir.join("store");
    let (ok, out, err) =
        run_cli(&["calibrate", "fit", "--store", store.to_str().unwrap(), "--apply"], &daemon.api);
    assert!(ok, "calibrate fit: {out}{err}");
    println!("{out}");
    assert!(
        until(Duration::from_secs(10), || daemon.get("/status")["policy"]["model_source"]
            .as_str()
            .is_some_and(|s| s.starts_with("calibration")))
        .await,
        "{}",
        daemon.log_text()
    );

    if let Ok(dump) = std::env::var("EECPP_SITL_DUMP") {
        let agent: ureq::Agent =
            ureq::Agent::config_builder().http_status_as_error(false).build().into();
        let mut r = agent.get(&format!("{}/flights/1/segments.csv", daemon.api)).call().unwrap();
        std::fs::write(
            format!("{dump}/calibration-segments.csv"),
            r.body_mut().read_to_string().unwrap(),
        )
        .unwrap();
    }
    // A survey of another area, flown from the ground station's port.
    let survey = plan_survey(&dir, "survey", SURVEY, 10.0);
    drop(obs);
    let fly = mav_fly(&sitl.address(0), &survey.join("drone-1.waypoints"));
    let (ok, out, err) = join(fly, Duration::from_secs(300)).await;
    assert!(ok, "survey: {out}{err}");
    assert!(
        until(Duration::from_secs(20), || daemon.get("/status")["policy"]["last_flight"]["id"]
            == 2)
        .await
    );
    let st = daemon.get("/status");
    let f = &st["policy"]["last_flight"];
    println!("survey flight: {}", serde_json::to_string_pretty(f).unwrap());
    let flights = daemon.get("/flights");
    println!("flights: {}", serde_json::to_string_pretty(&flights).unwrap());
    // Where the prediction stands and falls: each record against the model.
    let (lambda, gamma) = (
        st["policy"]["model"]["lambda_kj_per_m"].as_f64().unwrap(),
        st["policy"]["model"]["gamma_kj_per_deg"].as_f64().unwrap(),
    );
    let v = &st["policy"]["vertical"];
    println!("model λ = {lambda:.4} kJ/m, γ = {gamma:.5} kJ/deg; vertical {v}");
    println!("  record      tag        d m    turn °   climb m   logged kJ   model kJ   residual");
    let (mut legs_logged, mut legs_model) = (0.0, 0.0);
    for s in daemon_segments(&daemon, 2) {
        let tag = s["tag"].as_str().unwrap_or("-").to_string();
        let (d, t, e) = (
            s["distance_m"].as_f64().unwrap(),
            s["turn_deg"].as_f64().unwrap(),
            s["energy_kj"].as_f64().unwrap(),
        );
        let climb = s["climb_m"].as_f64();
        let model = match (tag.as_str(), climb) {
            ("climb", Some(h)) => v["climb_kj_per_m"].as_f64().unwrap() * h,
            ("landing", Some(h)) => v["landing_kj_per_m"].as_f64().unwrap() * -h + lambda * d,
            _ => lambda * d + gamma * t,
        };
        if tag != "climb" && tag != "landing" {
            legs_logged += e;
            legs_model += model;
        }
        println!(
            "  {:>3}  {tag:>10} {d:>8.1} {t:>8.1} {:>8.1} {e:>11.3} {model:>10.3} {:>+9.1} %",
            s["seq"],
            climb.unwrap_or(0.0),
            (e - model) / e * 100.0
        );
    }
    println!(
        "  legs: logged {legs_logged:.2} kJ, model {legs_model:.2} kJ ({:+.1} %)",
        (legs_logged - legs_model) / legs_logged * 100.0
    );
    if let Ok(dump) = std::env::var("EECPP_SITL_DUMP") {
        let agent: ureq::Agent =
            ureq::Agent::config_builder().http_status_as_error(false).build().into();
        let mut r = agent.get(&format!("{}/flights/2/segments.csv", daemon.api)).call().unwrap();
        std::fs::write(
            format!("{dump}/survey-segments.csv"),
            r.body_mut().read_to_string().unwrap(),
        )
        .unwrap();
    }
    let predicted = f["predicted_flight_kj"].as_f64().expect("a prediction at take-off");
    let logged = f["energy_kj"].as_f64().unwrap();
    let err = (logged - predicted) / logged;
    println!(
        "predicted at take-off {predicted:.2} kJ, logged {logged:.2} kJ ({:+.1} %)",
        err * 100.0
    );
    assert!(err.abs() <= 0.05, "prediction {predicted:.2} vs {logged:.2} kJ");
    let _ = std::fs::remove_dir_all(&dir);
}
