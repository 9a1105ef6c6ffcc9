//! Calibration flights against the simulator: one flown through the whole
//! chain (the daemon's API uploads and starts it, the simulated ADS1115
//! measures it, the daemon tags and logs the legs), fitted within 3 % of a
//! ground truth chosen here (1 % scatter per leg: this flight pins the
//! pipeline, at 10× real time so that a stall of the test machine stays
//! short in flight time); and 50 seeded flights of the same physics and
//! segmenter without the sockets, whose 95 % intervals must contain the
//! truth at least 90 % of the time.

mod common;

use eecpp::area::{LatLon, LocalFrame};
use eecpp::calib::{self, CalibSettings};
use eecpp::daemon::monitor::{LegEvent, leg_event};
use eecpp::daemon::segmenter::Segmenter;
use eecpp::daemon::{Daemon, DaemonConfig};
use eecpp::energy::EnergyModel;
use eecpp::mav::Autopilot;
use eecpp::mav::mission::items_for;
use eecpp::mav::progress::MissionProgress;
use eecpp::mission::{MissionEnd, cmd, write_qgc_plan};
use eecpp::sense::{SimAds1115, SimFaults};
use eecpp::sim::{Event, Kinematics, SimAutopilot, SimConfig, TruthModel, Vehicle, copter_mode};
use eecpp::store::{SegmentRecord, Store, StoreConfig};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

const LAMBDA: f64 = 0.09;
const GAMMA: f64 = 0.025;
const HOME: LatLon = LatLon { lat: 43.0008, lon: -78.7890 };

/// The flight through the daemon runs 10× faster than real time; the CPU-bound
/// seeded trials would otherwise share the two cores with it.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn settings(repeats: usize) -> CalibSettings {
    CalibSettings {
        home: HOME,
        repeats,
        speed_m_s: 5.0,
        alt_m: 10.0,
        box_m: 50.0,
        pause_s: 2.0,
        end: MissionEnd::Rtl,
    }
}

fn truth(noise: f64) -> TruthModel {
    TruthModel { lambda_kj_per_m: LAMBDA, gamma_kj_per_deg: GAMMA, leg_noise: noise, idle_w: 0.0 }
}

#[test]
fn a_calibration_flight_through_the_daemon_recovers_lambda_and_gamma() {
    let _turn = one_at_a_time();
    let dir = std::env::temp_dir().join(format!("eecpp-calib-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let plan = calib::plan_calibration(&settings(3)).unwrap();
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let store_dir = dir.join("store");
    rt.block_on(async {
        let sim = SimAutopilot::start(SimConfig {
            time_scale: 10.0,
            truth: truth(0.01),
            seed: 11,
            home: HOME,
            ekf_ready_after: Duration::from_secs(2),
            ..SimConfig::default()
        })
        .await
        .unwrap();
        let mut cfg = DaemonConfig::default();
        cfg.store.dir = store_dir.clone();
        cfg.sense.sensor = "acs712-30a".into();
        cfg.link.address = sim.add_port().await.unwrap();
        cfg.api.bind = "127.0.0.1:0".into();
        let clock = sim.clock();
        let signal = sim.adc_signal(cfg.sense.sensor(), cfg.sense.divider);
        let faults = Arc::new(SimFaults::default());
        let (sig, clk) = (signal.clone(), clock.clone());
        let open = move || {
            Ok::<_, String>(SimAds1115::new(0x48, sig.clone(), clk.clone(), faults.clone(), 1))
        };
        let daemon = Daemon::start(cfg, open, clock, Duration::from_micros(150)).await.unwrap();
        daemon.link().wait_up(Duration::from_secs(10)).await.expect("link up");
        let mut energy = daemon.energy.clone();
        let _ = tokio::time::timeout(
            Duration::from_secs(10),
            energy.wait_for(|e| e.zero.as_ref().is_some_and(|z| z.scans > 0)),
        )
        .await;
        // What `eecpp calibrate fly --start` sends.
        let url = format!("http://{}/calibration", daemon.api_addr.unwrap());
        let body = serde_json::json!({
            "plan": write_qgc_plan(&plan.mission),
            "legs": plan.table,
            "start": true,
        });
        let reply = tokio::task::spawn_blocking(move || {
            let agent: ureq::Agent =
                ureq::Agent::config_builder().http_status_as_error(false).build().into();
            let mut r = agent
                .post(&url)
                .header("Content-Type", "application/json")
                .send(body.to_string())
                .unwrap();
            (r.status().as_u16(), r.body_mut().read_to_string().unwrap())
        })
        .await
        .unwrap();
        assert_eq!(reply.0, 200, "{}", reply.1);
        let mut pol = daemon.policy.clone();
        tokio::time::timeout(Duration::from_secs(150), pol.wait_for(|p| p.last_flight.is_some()))
            .await
            .expect("the calibration flight lands within 150 s")
            .unwrap();
        daemon.shutdown().await;
    });
    let (store, _) = Store::open(StoreConfig::new(&store_dir)).unwrap();
    let flights = store.flights().unwrap();
    assert_eq!(flights.len(), 1);
    let segs = store.read_flight(flights[0].id).unwrap().segments;
    // Every pattern leg carries its tag — except a leg the daemon could not
    // trust: when this machine stalls the test, samples or positions stop
    // for a while (10× time makes a 0.1 s stall a second of flight), and the
    // legs across the hole are tagged `gap` and left out of the fit.
    let count =
        |p: &dyn Fn(&str) -> bool| segs.iter().filter(|s| s.tag.as_deref().is_some_and(p)).count();
    let tagged = count(&|t| t.starts_with("cal:"));
    let gaps = count(&|t| t == "gap");
    let want = plan.table.legs.iter().filter(|l| l.tag.starts_with("cal:")).count();
    assert!(
        tagged <= want && tagged + gaps >= want,
        "{tagged} pattern legs, {gaps} gaps, {want} planned"
    );
    let f = calib::fit_calibration(&[(flights[0].id, segs)], &calib::standard(), 3).unwrap();
    let (dl, dg) = (f.lambda.value / LAMBDA - 1.0, f.gamma.value / GAMMA - 1.0);
    eprintln!(
        "calibration ({gaps} gap legs): λ {:.4} ± {:.4} ({:+.1} %), γ {:.5} ± {:.5} ({:+.1} %)",
        f.lambda.value,
        f.lambda.ci95,
        dl * 100.0,
        f.gamma.value,
        f.gamma.ci95,
        dg * 100.0
    );
    assert!(dl.abs() < 0.03 && dg.abs() < 0.03, "{:?} {:?}", f.lambda, f.gamma);
    // The only warnings a run may give: repetitions left out for a gap, and
    // the patterns that left with fewer than asked for (on a loaded machine
    // at 10× time a 0.1 s hold-up is a second of flight: 44 gap legs were
    // seen with one other busy process, and the straight reference went).
    let of_gaps = |w: &str| {
        w.contains("repetitions with missing legs")
            || w.contains(", fewer than 3")
            || w.contains("fewer than 2 repetitions of turn-0")
    };
    let unexpected: Vec<&String> =
        f.warnings.iter().filter(|w| !(gaps > 0 && of_gaps(w))).collect();
    assert!(unexpected.is_empty(), "{unexpected:?}");
    assert!(f.applicable().is_ok());
    drop(store);

    // The command line on that store: fit, apply, report.
    let r = common::eecpp()
        .args(["calibrate", "fit", "--apply", "--store"])
        .arg(&store_dir)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}{}", out, String::from_utf8_lossy(&r.stderr));
    assert!(
        out.contains("turn-180") && out.contains("shown, not fitted") && out.contains("λ ="),
        "{out}"
    );
    let applied = eecpp::calib::applied::AppliedCalibration::load(&dir.join("calibration.json"))
        .unwrap()
        .unwrap();
    assert!((applied.lambda_kj_per_m - f.lambda.value).abs() < 1e-12);
    let svg = dir.join("fit.svg");
    let r = common::eecpp()
        .args(["calibrate", "report", "--store"])
        .arg(&store_dir)
        .arg("--out")
        .arg(&svg)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("energy vs distance")
            && text.contains("energy vs turn angle")
            && text.contains("180° not fitted")
    );
    // Every mark explained, a title without "flight(s) [1]".
    assert!(text.contains("each repetition") && text.contains("pattern mean ± 1 sd"));
    assert!(text.contains("bars ±1 standard deviation"));
    assert!(text.contains("Calibration of λ and γ — flight ") && !text.contains("flight(s)"));
    let png = dir.join("fit.png");
    let r = common::eecpp()
        .args(["calibrate", "report", "--store"])
        .arg(&store_dir)
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    if let Ok(keep) = std::env::var("EECPP_KEEP_PICTURES") {
        std::fs::copy(&png, std::path::Path::new(&keep).join("calibration-report.png")).unwrap();
    }
    let img = resvg::tiny_skia::Pixmap::decode_png(&std::fs::read(&png).unwrap()).unwrap();
    assert_eq!(
        (img.width(), img.height()),
        (3000, 1120),
        "the 1500×560 report (panels and key) at 2×"
    );
    // A daemon started on this store now begins from the calibration.
    let mut cfg = DaemonConfig::default();
    cfg.store.dir = store_dir.clone();
    cfg.api.enabled = false;
    cfg.link.address = "tcpout:127.0.0.1:9".into();
    let model = rt.block_on(async {
        let d = common::idle_daemon(cfg).await.unwrap();
        let mut pol = d.policy.clone();
        let p = tokio::time::timeout(
            Duration::from_secs(5),
            pol.wait_for(|p| !p.model_source.is_empty()),
        )
        .await
        .map(|r| r.map(|p| p.clone()));
        d.shutdown().await;
        p.expect("the policy publishes its model").unwrap()
    });
    assert!(model.model_source.starts_with("calibration"), "{}", model.model_source);
    assert!((model.model.lambda_kj_per_m - f.lambda.value).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Flies `plan` with the simulator's physics directly (no sockets, no ADC:
/// the vehicle's own energy integral, positions at 10 Hz), through the
/// daemon's segmenter with the plan's leg table.
fn fly_offline(plan: &calib::CalibPlan, noise: f64, seed: u64) -> Vec<SegmentRecord> {
    let mut v = Vehicle::new(HOME, 180.0, Kinematics::default(), truth(noise), seed);
    v.items = items_for(&plan.mission, Autopilot::ArduPilot);
    let frame = LocalFrame::new(HOME);
    let mut seg = Segmenter::new();
    let mut tags = HashMap::new();
    for l in &plan.table.legs {
        tags.insert((l.from_item as u16 + 1, l.to_item as u16 + 1), l.tag.clone());
    }
    seg.leg_tags = Some(Arc::new(tags));
    // Armed in GUIDED with a position, then AUTO, as a real start goes.
    v.position_ready = true;
    v.set_mode(copter_mode::GUIDED, false, false).unwrap();
    v.arm().unwrap();
    v.set_mode(copter_mode::AUTO, true, false).unwrap();
    let mut progress = MissionProgress::new(&v.items, 1);
    let mut events = Vec::new();
    assert!(v.start_mission(&mut events));
    let dt = 0.01;
    let mut out = Vec::new();
    for k in 0..400_000u64 {
        v.step(dt, &mut events);
        let t_us = (k + 1) * 10_000;
        if k % 5 == 4 {
            seg.energy(t_us, v.energy_j / 1000.0);
        }
        if k % 10 == 9 {
            seg.position(t_us, v.pos);
        }
        let mut landed = false;
        for e in events.drain(..) {
            match e {
                // Coalesced as ArduPilot sends them: the daemon's progress
                // and leg rules turn them into legs.
                Event::ItemReached(s) => {
                    for p in progress.reached(s) {
                        let item = v.items.get(usize::from(p.seq));
                        let local = |q: LatLon| Some(frame.to_local(q));
                        match leg_event(item, Some(v.pos), local) {
                            Some(LegEvent::Start(pos)) => {
                                seg.reached_item(t_us, Some(p.seq), pos, true)
                            }
                            Some(LegEvent::Waypoint(pos)) => {
                                seg.reached_item(t_us, Some(p.seq), pos, false)
                            }
                            Some(LegEvent::End) => seg.break_chain(),
                            None => {}
                        }
                    }
                }
                Event::Disarmed => landed = true,
                _ => {}
            }
        }
        out.extend(seg.poll());
        if landed {
            break;
        }
    }
    out
}

#[test]
fn intervals_contain_the_truth_in_nine_of_ten_seeded_flights() {
    let _turn = one_at_a_time();
    let plan = calib::plan_calibration(&settings(3)).unwrap();
    let (mut lambda_in, mut gamma_in, mut worst) = (0, 0, 0.0f64);
    let trials = 50;
    for seed in 0..trials {
        let segs = fly_offline(&plan, 0.03, seed);
        let f = calib::fit_calibration(&[(1, segs)], &calib::standard(), 3).unwrap();
        if (f.lambda.value - LAMBDA).abs() <= f.lambda.ci95 {
            lambda_in += 1;
        }
        if (f.gamma.value - GAMMA).abs() <= f.gamma.ci95 {
            gamma_in += 1;
        }
        worst = worst
            .max((f.lambda.value / LAMBDA - 1.0).abs())
            .max((f.gamma.value / GAMMA - 1.0).abs());
    }
    eprintln!(
        "95 % intervals held the truth: λ {lambda_in}/{trials}, γ {gamma_in}/{trials}; worst error {:.1} %",
        worst * 100.0
    );
    assert!(lambda_in >= 45 && gamma_in >= 45, "λ {lambda_in}/50, γ {gamma_in}/50");
}

#[test]
fn the_cli_plans_inside_the_box_and_refuses_a_fit_without_legs() {
    let dir = std::env::temp_dir().join(format!("eecpp-calib-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("calib.plan");
    let r = common::eecpp()
        .args(["calibrate", "plan", "--home", "43.0008,-78.7890", "--repeats", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // The files read back and pass the check together.
    let text = std::fs::read_to_string(&out).unwrap();
    let m = eecpp::mission::read_qgc_plan(&text).unwrap();
    let table: calib::LegTable =
        serde_json::from_str(&std::fs::read_to_string(dir.join("calib.legs.json")).unwrap())
            .unwrap();
    calib::check(&m, &table).unwrap();
    let frame = LocalFrame::new(HOME);
    for it in m.items.iter().filter(|i| i.command == cmd::NAV_WAYPOINT) {
        let (e, n) = frame.to_local(LatLon { lat: it.lat, lon: it.lon });
        assert!(e.abs() <= 50.5 && n.abs() <= 50.5, "({e}, {n})");
    }
    // Too small a box.
    let r = common::eecpp()
        .args(["calibrate", "plan", "--home", "43.0008,-78.7890", "--box", "20", "--out"])
        .arg(dir.join("x.plan"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--box 20"));
    // A store without calibration legs: a clear refusal, nothing applied.
    let store = dir.join("store");
    drop(Store::open(StoreConfig::new(&store)).unwrap());
    let r = common::eecpp()
        .args(["calibrate", "fit", "--apply", "--store"])
        .arg(&store)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("no flight"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(!dir.join("calibration.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_calibration_applied_while_the_daemon_runs_is_taken_up() {
    let _turn = one_at_a_time();
    let dir = std::env::temp_dir().join(format!("eecpp-calib-live-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store_dir = dir.join("store");
    let mut cfg = DaemonConfig::default();
    cfg.store.dir = store_dir.clone();
    cfg.api.enabled = false;
    cfg.link.address = "tcpout:127.0.0.1:9".into();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (before, broken, after) = rt.block_on(async {
        let d = common::idle_daemon(cfg).await.unwrap();
        let mut pol = d.policy.clone();
        let wait = |pol: &mut tokio::sync::watch::Receiver<eecpp::daemon::policy::PolicyStatus>,
                    want: &'static str| {
            let mut pol = pol.clone();
            async move {
                tokio::time::timeout(
                    Duration::from_secs(5),
                    pol.wait_for(|p| p.model_source.starts_with(want)),
                )
                .await
                .ok()
                .and_then(|r| r.ok().map(|p| p.clone()))
            }
        };
        let before = wait(&mut pol, "config").await.expect("starts from the config");
        let path = calib::applied::path_for(&store_dir);
        // A file that is not a calibration changes nothing.
        std::fs::write(&path, "{ not json").unwrap();
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let broken = pol.borrow().clone();
        let applied = calib::applied::AppliedCalibration {
            lambda_kj_per_m: 0.085,
            gamma_kj_per_deg: 0.031,
            lambda_ci95: 0.002,
            gamma_ci95: 0.001,
            unix_ms: 1,
            flights: vec![4, 5],
        };
        applied.save(&path).unwrap();
        let after = wait(&mut pol, "calibration").await;
        d.shutdown().await;
        (before, broken, after)
    });
    assert_eq!(before.model, EnergyModel::PAPER);
    assert_eq!(broken.model, EnergyModel::PAPER, "{}", broken.model_source);
    let after = after.expect("the applied calibration is taken up within seconds");
    assert_eq!(after.model_source, "calibration of flights [4, 5]");
    assert!((after.model.lambda_kj_per_m - 0.085).abs() < 1e-12);
    assert!((after.model.gamma_kj_per_deg - 0.031).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}
