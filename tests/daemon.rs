//! The daemon end to end against the simulated drone (real MAVLink bytes on
//! loopback, a register-level ADS1115 on the vehicle's power draw, the
//! vehicle's clock sped up): refit, replan, prediction, GCS display; SIGTERM
//! mid-flight; the control API and its token; systemd notification.

mod common;

use eecpp::daemon::DaemonConfig;
use eecpp::mission::{MissionEnd, MissionSettings};
use eecpp::sim::TruthModel;
use eecpp::simulate::{SimulationOptions, run};
use eecpp::store::{Store, StoreConfig};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::new(&format!("daemon-{name}"))
}

/// The simulated flights run one at a time: each runs its vehicle 25× faster
/// than real time, so a millisecond of scheduling delay is 25 ms of flight,
/// and two of them sharing the CI machine's two cores would measure the
/// machine rather than the daemon.
static ONE_FLIGHT_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_flight_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_FLIGHT_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

fn sim_config(store: &Path) -> DaemonConfig {
    let mut c = DaemonConfig::default();
    c.store.dir = store.to_path_buf();
    c.sense.sensor = "acs712-30a".into();
    c
}

#[test]
fn a_simulated_flight_refits_replans_and_predicts_its_remainder() {
    let _turn = one_flight_at_a_time();
    let dir = temp_dir("e2e");
    let opts = SimulationOptions {
        map: concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt").into(),
        cell_m: 10.0,
        start: None,
        settings: MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl },
        // 2 % per-leg scatter: nearly every coverage leg turns by 90°, so λ
        // and γ are told apart only by the legs' lengths and one flight's 95 %
        // interval on λ is ±3.5 % at 2 % scatter (±4.5 % at 3 %).
        truth: TruthModel {
            lambda_kj_per_m: 0.10,
            gamma_kj_per_deg: 0.02,
            leg_noise: 0.02,
            idle_w: 0.0,
        },
        time_scale: 25.0,
        config: sim_config(&dir.join("store")),
        work_dir: dir.clone(),
        seed: 7,
        timeout: Duration::from_secs(240),
        stop_after_s: None,
        cancel: None,
        adc_outage: None,
        battery_monitor: eecpp::sim::BatteryMonitor::default(),
    };
    let r = runtime().block_on(run(opts)).expect("the simulated flight completes");
    let p = &r.policy;
    // The daemon started from the paper's model…
    assert_eq!(r.start_model, eecpp::energy::EnergyModel::PAPER);
    // …and its fit lands within 5 % of the truth.
    let f = p.last_fit.as_ref().expect("a fit was made");
    let dl = (f.fit.lambda_kj_per_m / 0.10 - 1.0).abs();
    let dg = (f.fit.gamma_kj_per_deg / 0.02 - 1.0).abs();
    eprintln!(
        "fit λ {:.4} ± {:.4}, γ {:.5} ± {:.5} from {} legs",
        f.fit.lambda_kj_per_m,
        f.fit.lambda_ci95,
        f.fit.gamma_kj_per_deg,
        f.fit.gamma_ci95,
        f.fit.used
    );
    assert!(
        dl < 0.05 && dg < 0.05,
        "fit λ {:.4} γ {:.5} ({:.1} %, {:.1} %)",
        f.fit.lambda_kj_per_m,
        f.fit.gamma_kj_per_deg,
        dl * 100.0,
        dg * 100.0
    );
    assert!(p.adopted_fits >= 1, "{p:?}");
    assert!(p.model != eecpp::energy::EnergyModel::PAPER);
    // It replanned in flight and uploaded a mission that passes an independent check.
    assert!(!p.replans.is_empty(), "no replan: {:?}", p.last_replan_error);
    assert_eq!(p.replans[0].trigger, "refit");
    // Uploaded while holding in LOITER: no "Auto mission changed" alarm.
    assert_eq!(r.mission_change_alarms, 0);
    let check = r.final_mission_check.as_deref().unwrap_or("none");
    assert!(check.starts_with("ok"), "final mission: {check}");
    // The whole area was covered.
    let flight = p.last_flight.as_ref().expect("the flight closed");
    assert_eq!(flight.covered_cells, r.cells);
    // The prediction made at the last replan matches what was then logged.
    let err = flight.prediction_error.expect("a prediction to compare");
    assert!(
        err.abs() < 0.05,
        "predicted {:?} kJ, logged {:?} kJ",
        flight.predicted_remainder_kj,
        flight.logged_remainder_kj
    );
    // The logged energy matches the simulated drone's.
    assert!(
        (r.logged_kj / r.truth_kj - 1.0).abs() < 0.02,
        "logged {} kJ, truth {} kJ",
        r.logged_kj,
        r.truth_kj
    );
    // The ground station saw our energy.
    assert!(
        r.gcs_named_values >= 4 && r.gcs_battery_status >= 1,
        "{} {}",
        r.gcs_named_values,
        r.gcs_battery_status
    );

    // The store holds the closed flight, its legs and the fit history.
    let (store, report) = Store::open(StoreConfig::new(dir.join("store"))).unwrap();
    assert!(report.recovered.is_empty());
    let flights = store.flights().unwrap();
    assert_eq!(flights.len(), 1);
    assert!(!flights[0].recovered);
    let data = store.read_flight(flights[0].id).unwrap();
    assert!(data.segments.len() >= 20, "{} legs", data.segments.len());
    // The leg flown while the mission changed (the hold for the upload in it)
    // is kept but never fitted.
    assert!(
        data.segments.iter().any(|s| s.tag.as_deref() == Some("replan")),
        "{:?}",
        data.segments
    );
    let fits = store.fits().unwrap();
    assert!(fits.iter().any(|f| f.adopted));
    assert_eq!(fits.len() as u64, p.fits);
}

#[test]
fn sigterm_mid_flight_closes_the_flight_and_keeps_the_store_consistent() {
    let _turn = one_flight_at_a_time();
    let dir = temp_dir("sigterm");
    let store = dir.join("store");
    let child = common::eecpp()
        .args(["simulate", "--time-scale", "25", "--store"])
        .arg(&store)
        .arg("--map")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the flight file grows, then a little longer: mid-flight.
    let log = store.join("flights/000001.log");
    let t0 = Instant::now();
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 20_000 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no flight started");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    assert!(sigterm(child.id()), "SIGTERM sent");
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let (s, report) = Store::open(StoreConfig::new(&store)).unwrap();
    assert!(report.recovered.is_empty(), "the flight needed recovery: it was not closed");
    assert_eq!(report.truncated_bytes, 0);
    let flights = s.flights().unwrap();
    assert_eq!(flights.len(), 1);
    let m = &flights[0];
    let totals = m.totals.expect("closed with totals");
    let data = s.read_flight(m.id).unwrap();
    // The totals are those of the samples on disk.
    let mut t = eecpp::store::Totals::default();
    for x in &data.samples {
        t.add(x);
    }
    assert_eq!(t.samples, totals.samples);
    assert!((t.energy_kj - totals.energy_kj).abs() < 1e-9);
    assert!(totals.energy_kj > 10.0, "{totals:?}");
    assert!(!data.segments.is_empty());
    // Mid-flight: the vehicle was still airborne, so far less than a whole flight was logged.
    assert!(totals.energy_kj < 150.0, "{totals:?}");
}

fn http(method: &str, url: &str, token: Option<&str>) -> (u16, String, Option<String>) {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().into();
    let r = match method {
        "POST" => {
            let mut q = agent.post(url).header("Content-Type", "application/json");
            if let Some(t) = token {
                q = q.header("Authorization", format!("Bearer {t}"));
            }
            q.send("{}")
        }
        _ => {
            let mut q = agent.get(url);
            if let Some(t) = token {
                q = q.header("Authorization", format!("Bearer {t}"));
            }
            q.call()
        }
    };
    let mut resp = r.unwrap();
    let www =
        resp.headers().get("www-authenticate").and_then(|v| v.to_str().ok()).map(str::to_string);
    (resp.status().as_u16(), resp.body_mut().read_to_string().unwrap(), www)
}

#[test]
fn the_api_answers_only_with_its_token() {
    let dir = temp_dir("api");
    let rt = runtime();
    let token = "correct-horse-battery-staple";
    let mut cfg = sim_config(&dir.join("store"));
    cfg.link.address = "tcpout:127.0.0.1:9".into(); // nothing there
    cfg.api.bind = "127.0.0.1:0".into();
    cfg.api.token = Some(token.into());
    let d = rt.block_on(common::idle_daemon(cfg.clone())).unwrap();
    let base = format!("http://{}", d.api_addr.unwrap());
    let (code, _, www) = http("GET", &format!("{base}/status"), None);
    assert_eq!(code, 401);
    assert_eq!(www.as_deref(), Some("Bearer"));
    assert_eq!(http("GET", &format!("{base}/status"), Some("wrong-token-wrong-token")).0, 401);
    assert_eq!(http("POST", &format!("{base}/replan"), None).0, 401);
    let (code, body, _) = http("GET", &format!("{base}/status"), Some(token));
    assert_eq!(code, 200);
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["policy"]["model"]["lambda_kj_per_m"], 0.1164);
    let (code, body, _) = http("GET", &format!("{base}/flights"), Some(token));
    assert_eq!((code, body.as_str()), (200, "[]"));
    assert_eq!(http("GET", &format!("{base}/flights/9/samples.csv"), Some(token)).0, 404);
    assert_eq!(http("GET", &format!("{base}/flights/x/segments.csv"), Some(token)).0, 400);
    assert_eq!(http("GET", &format!("{base}/nothing"), Some(token)).0, 404);
    let (code, body, _) = http("GET", &format!("{base}/fit"), Some(token));
    assert_eq!(code, 200, "{body}");
    // No assignment and no vehicle: a replan is refused with the reason.
    let (code, body, _) = http("POST", &format!("{base}/replan"), Some(token));
    assert_eq!(code, 409);
    assert!(body.contains("assignment"), "{body}");
    rt.block_on(d.shutdown());

    // Beyond loopback without a token: refused before anything starts.
    let mut open = cfg.clone();
    open.api.bind = "0.0.0.0:0".into();
    open.api.token = None;
    let e = rt.block_on(common::idle_daemon(open)).err().expect("refused");
    assert!(e.contains("api.bind") && e.contains("token"), "{e}");
    // A short token is refused too.
    let mut short = cfg;
    short.api.token = Some("abc".into());
    assert!(rt.block_on(common::idle_daemon(short)).err().unwrap().contains("api.token"));
}

#[test]
fn the_daemon_binary_notifies_systemd_and_stops_on_sigterm() {
    use std::os::unix::net::UnixDatagram;
    let dir = temp_dir("notify");
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let cfg_path = dir.join("eecpp.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "[link]\naddress = \"tcpout:127.0.0.1:9\"\n[store]\ndir = \"{}\"\n[api]\nbind = \"127.0.0.1:0\"\n",
            dir.join("store").display()
        ),
    )
    .unwrap();
    let mut child = common::eecpp()
        .args(["daemon", "--config"])
        .arg(&cfg_path)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "1000000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) {
        let Ok(n) = sock.recv(&mut buf) else { break };
        let msg = String::from_utf8_lossy(&buf[..n]).to_string();
        got.push(msg.clone());
        if got.iter().any(|m| m.contains("READY=1"))
            && got.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2
        {
            break;
        }
    }
    assert!(got.iter().any(|m| m.contains("READY=1")), "{got:?}");
    // The sampler (retrying a missing bus), the logger and the link all show
    // progress, so the watchdog is fed.
    assert!(got.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2, "{got:?}");
    assert!(sigterm(child.id()), "SIGTERM sent");
    let mut stopping = false;
    while let Ok(n) = sock.recv(&mut buf) {
        if String::from_utf8_lossy(&buf[..n]).contains("STOPPING=1") {
            stopping = true;
            break;
        }
    }
    assert!(stopping);
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
}

#[test]
fn an_assignment_given_through_the_api_is_checked_kept_and_used() {
    let _turn = one_flight_at_a_time();
    let dir = temp_dir("assign");
    let out = dir.join("plan");
    let r = common::eecpp()
        .args(["plan", "--map", "config/examples/area4.txt", "--origin", "43.0,-78.79", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let file = out.join("drone-1.assignment.json");
    let rt = runtime();
    let mut cfg = sim_config(&dir.join("store"));
    cfg.link.address = "tcpout:127.0.0.1:9".into();
    cfg.api.bind = "127.0.0.1:0".into();
    let d = rt.block_on(common::idle_daemon(cfg.clone())).unwrap();
    let base = format!("http://{}", d.api_addr.unwrap());
    // Not an assignment: 400, with what is wrong.
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().into();
    let mut resp = agent
        .post(format!("{base}/assignment"))
        .header("Content-Type", "application/json")
        .send("{\"format\": 7}")
        .unwrap();
    assert_eq!(resp.status().as_u16(), 400);
    assert!(resp.body_mut().read_to_string().unwrap().contains("the uploaded assignment"));
    // A bad file is named by the CLI before anything is sent.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "[]").unwrap();
    let r = common::eecpp().args(["assign", "--api", &base]).arg(&bad).output().unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("bad.json"));
    // The real one: kept next to the store and in use.
    let r = common::eecpp().args(["assign", "--api", &base]).arg(&file).output().unwrap();
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{said}{}", String::from_utf8_lossy(&r.stderr));
    assert!(said.contains("drone 1 now covers 104 cells"), "{said}");
    let kept = dir.join("assignment.json");
    let json = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    assert_eq!(json(&kept), json(&file));
    let status = |base: &str| -> serde_json::Value {
        let (code, body, _) = http("GET", &format!("{base}/status"), None);
        assert_eq!(code, 200);
        serde_json::from_str(&body).unwrap()
    };
    let v = status(&base);
    assert_eq!(v["policy"]["assignment_cells"], 104);
    assert_eq!(v["policy"]["assignment"], kept.display().to_string());
    rt.block_on(d.shutdown());
    // After a restart the daemon still has it.
    let d = rt.block_on(common::idle_daemon(cfg)).unwrap();
    let v = status(&format!("http://{}", d.api_addr.unwrap()));
    assert_eq!(v["policy"]["assignment_cells"], 104);
    rt.block_on(d.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_adc_unplugged_mid_flight_is_bridged_by_the_autopilot_and_taken_back() {
    let _turn = one_flight_at_a_time();
    let dir = temp_dir("outage");
    let opts = SimulationOptions {
        map: concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt").into(),
        cell_m: 10.0,
        start: None,
        settings: MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl },
        truth: TruthModel {
            lambda_kj_per_m: 0.10,
            gamma_kj_per_deg: 0.02,
            leg_noise: 0.02,
            idle_w: 0.0,
        },
        time_scale: 25.0,
        config: sim_config(&dir.join("store")),
        work_dir: dir.clone(),
        seed: 7,
        timeout: Duration::from_secs(240),
        stop_after_s: None,
        cancel: None,
        // Unplugged from 60 s to 90 s after take-off; a power module reading 3 % high.
        adc_outage: Some((60.0, 90.0)),
        battery_monitor: eecpp::sim::BatteryMonitor { lag_s: 0.2, noise_a: 0.3, scale: 1.03 },
    };
    let r = runtime().block_on(run(opts)).expect("the simulated flight completes");
    let m = r.flight_meta.clone().expect("the flight in the store");
    let t = m.totals.expect("closed");
    // The energy went on from the autopilot: under a second unintegrated in all.
    println!("gaps: {:?}\ntotals {t:?}", r.flight_gaps);
    assert_eq!(t.gaps, 2, "one switch each way");
    assert!(t.gap_s < 1.0, "{} s without energy", t.gap_s);
    let to_ap: Vec<_> =
        r.flight_gaps.iter().filter(|g| g.reason.starts_with("energy source autopilot")).collect();
    let back: Vec<_> =
        r.flight_gaps.iter().filter(|g| g.reason.starts_with("energy source ads1115")).collect();
    assert_eq!((to_ap.len(), back.len()), (1, 1), "{:?}", r.flight_gaps);
    let outage_s = (back[0].t_us - to_ap[0].t_us) as f64 / 1e6;
    // The ADC is taken back after a second of good scans, once the sampler's
    // retry finds it: its backoff is up to 1 s of real time, 25 s of this
    // 25× simulated time.
    println!("on the autopilot for {outage_s:.1} s of a 30 s outage");
    assert!((29.5..30.0 + 1.0 + 25.0).contains(&outage_s), "on the autopilot for {outage_s} s");
    // The flight total stays within 2 % of the truth.
    let err = (r.logged_kj - r.truth_kj) / r.truth_kj;
    println!("logged {:.2} kJ, truth {:.2} kJ ({:+.2} %)", r.logged_kj, r.truth_kj, err * 100.0);
    assert!(err.abs() < 0.02);
    // Both sources were kept and compared: the power module's 3 % shows.
    let c = m.comparison.expect("both sources compared");
    let ratio = c.ratio().unwrap();
    println!("autopilot / ADC over {:.0} s: {ratio:.4}", c.overlap_s);
    assert!((ratio - 1.03).abs() < 0.01, "{c:?}");
    assert!(m.autopilot_totals.is_some());
    // The ground station heard of it once each way; the status shows it is back.
    println!("GCS: {:?}", r.gcs_texts);
    assert_eq!(
        r.gcs_texts,
        vec!["eecpp: ADC failed, energy from power module", "eecpp: ADC back"],
        "once each way"
    );
    assert_eq!(r.energy.source, Some(eecpp::store::EnergySource::Ads1115));
    assert_eq!(r.energy.adc.state, eecpp::daemon::ingest::AdcState::Ok);
    // The next fit would scale the autopilot's legs by the measured ratio.
    let scale = &r.policy.autopilot_scale;
    assert!(
        (scale.factor - 1.0 / ratio).abs() < 1e-9 && scale.from_flight == Some(m.id),
        "{scale:?}"
    );
}

#[test]
fn a_flight_measured_by_the_autopilot_alone_fits_and_logs_like_the_adc() {
    // The same flight as the end-to-end test, without the ADC: the daemon
    // on the simulated power module (10 Hz, 0.2 s lag, 0.2 A noise, 2 % high).
    let _turn = one_flight_at_a_time();
    let dir = temp_dir("autopilot-only");
    let mut config = sim_config(&dir.join("store"));
    config.sense.source = eecpp::sense::SourceMode::Autopilot;
    let opts = SimulationOptions {
        map: concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt").into(),
        cell_m: 10.0,
        start: None,
        settings: MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl },
        truth: TruthModel {
            lambda_kj_per_m: 0.10,
            gamma_kj_per_deg: 0.02,
            leg_noise: 0.02,
            idle_w: 0.0,
        },
        time_scale: 25.0,
        config,
        work_dir: dir.clone(),
        seed: 7,
        timeout: Duration::from_secs(240),
        stop_after_s: None,
        cancel: None,
        adc_outage: None,
        battery_monitor: eecpp::sim::BatteryMonitor { lag_s: 0.2, noise_a: 0.2, scale: 1.02 },
    };
    let r = runtime().block_on(run(opts)).expect("the simulated flight completes");
    assert_eq!(r.energy.source, Some(eecpp::store::EnergySource::Autopilot));
    assert_eq!(r.energy.adc.state, eecpp::daemon::ingest::AdcState::Off);
    let err = r.logged_kj / r.truth_kj - 1.0;
    let f = r.policy.last_fit.as_ref().expect("a fit").fit.clone();
    let scatter = r.policy.source_scatter.clone().expect("scatter measured");
    println!(
        "autopilot only: logged {:.2} kJ, truth {:.2} kJ ({:+.2} %); λ {:.4} ± {:.4} ({:+.1} %), γ {:.5} ± {:.5} ({:+.1} %); leg scatter {:.1} % over {} legs",
        r.logged_kj,
        r.truth_kj,
        err * 100.0,
        f.lambda_kj_per_m,
        f.lambda_ci95,
        (f.lambda_kj_per_m / 0.10 - 1.0) * 100.0,
        f.gamma_kj_per_deg,
        f.gamma_ci95,
        (f.gamma_kj_per_deg / 0.02 - 1.0) * 100.0,
        scatter.autopilot.unwrap_or(f64::NAN) * 100.0,
        scatter.autopilot_legs
    );
    // The power module's own 2 % is all the log is off by; the fit carries it too.
    assert!((err - 0.02).abs() < 0.01, "{err}");
    assert!(((f.lambda_kj_per_m / 0.10 - 1.0) - 0.02).abs() < 0.05);
    assert!(((f.gamma_kj_per_deg / 0.02 - 1.0) - 0.02).abs() < 0.06);
    // Every leg of this flight is the autopilot's.
    let (store, _) = Store::open(StoreConfig::new(dir.join("store"))).unwrap();
    let id = store.flights().unwrap()[0].id;
    let legs = store.read_flight(id).unwrap().segments;
    assert!(
        legs.iter().all(|s| s.source == Some(eecpp::store::EnergySource::Autopilot)),
        "{legs:?}"
    );
}

/// One raw HTTP/1.1 exchange (so the test controls every header).
fn raw_http(addr: std::net::SocketAddr, request: &str) -> String {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out
}

#[test]
fn a_web_page_cannot_drive_the_api_even_on_loopback_without_a_token() {
    let dir = temp_dir("csrf");
    let rt = runtime();
    let mut cfg = sim_config(&dir.join("store"));
    cfg.link.address = "tcpout:127.0.0.1:9".into();
    cfg.api.bind = "127.0.0.1:0".into();
    let d = rt.block_on(common::idle_daemon(cfg)).unwrap();
    let addr = d.api_addr.unwrap();
    let host = format!("127.0.0.1:{}", addr.port());
    let body = r#"{"plan": {}, "legs": [], "start": true}"#;
    let post = |headers: &str| {
        raw_http(
            addr,
            &format!(
                "POST /calibration HTTP/1.1\r\n{headers}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            ),
        )
    };
    // What a page on another site can send without a preflight: text/plain, its Origin.
    let r = post(&format!(
        "Host: {host}\r\nOrigin: http://evil.example\r\nContent-Type: text/plain\r\n"
    ));
    assert!(r.starts_with("HTTP/1.1 403"), "{r}");
    assert!(r.contains("Origin"), "{r}");
    // A form post without an Origin: not JSON, refused.
    let r = post(&format!("Host: {host}\r\nContent-Type: application/x-www-form-urlencoded\r\n"));
    assert!(r.starts_with("HTTP/1.1 415"), "{r}");
    // DNS rebinding: the page's own name pointed at 127.0.0.1.
    let r = post("Host: evil.example\r\nContent-Type: application/json\r\n");
    assert!(r.starts_with("HTTP/1.1 421"), "{r}");
    // Reading from a foreign page is refused too.
    let r = raw_http(
        addr,
        &format!(
            "GET /flights HTTP/1.1\r\nHost: {host}\r\nOrigin: null\r\nConnection: close\r\n\r\n"
        ),
    );
    assert!(r.starts_with("HTTP/1.1 403"), "{r}");
    // Our own clients pass: the body reaches the handler (and is judged there).
    let r = post(&format!("Host: {host}\r\nContent-Type: application/json\r\n"));
    assert!(r.starts_with("HTTP/1.1 400"), "{r}");
    assert!(r.contains("plan"), "{r}");
    let r = raw_http(
        addr,
        &format!(
            "GET /flights HTTP/1.1\r\nHost: localhost:{}\r\nConnection: close\r\n\r\n",
            addr.port()
        ),
    );
    assert!(r.starts_with("HTTP/1.1 200"), "{r}");
    rt.block_on(d.shutdown());
}

#[test]
fn idle_and_slow_connections_cannot_hold_the_api() {
    use std::io::{Read, Write};
    use std::time::{Duration, Instant};
    let dir = temp_dir("idle");
    let rt = runtime();
    let mut cfg = sim_config(&dir.join("store"));
    cfg.link.address = "tcpout:127.0.0.1:9".into();
    cfg.api.bind = "127.0.0.1:0".into();
    cfg.api.max_connections = 16;
    cfg.api.request_timeout_s = 1.0;
    let d = rt.block_on(common::idle_daemon(cfg)).unwrap();
    let addr = d.api_addr.unwrap();
    let held = || api_connections(addr.port());
    let before = held();
    // 60 connections that send nothing, and one that trickles its headers.
    let mut idle: Vec<std::net::TcpStream> =
        (0..60).map(|_| std::net::TcpStream::connect(addr).unwrap()).collect();
    let mut slow = std::net::TcpStream::connect(addr).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let open = held();
    assert!(open <= 16, "the server holds {open} connections, beyond its cap of 16");
    let t0 = Instant::now();
    let mut slow_closed = None;
    for chunk in ["GET /status HTTP/1.1\r\n", "Host: 127", ".0.0.1\r\n", "X-A: 1\r\n", "X-B: 2\r\n"]
    {
        if slow.write_all(chunk.as_bytes()).is_err() {
            slow_closed = Some(t0.elapsed());
            break;
        }
        std::thread::sleep(Duration::from_millis(400));
    }
    // The server closes every one of them: at once beyond the cap, within
    // the request timeout otherwise.
    let mut buf = [0u8; 64];
    for s in &mut idle {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let n = s.read(&mut buf);
        assert!(
            matches!(n, Ok(0)) || n.is_err_and(|e| e.kind() == std::io::ErrorKind::ConnectionReset),
            "an idle connection was closed by the server"
        );
    }
    let closed_by = t0.elapsed();
    slow.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let slow_read = slow.read(&mut buf);
    assert!(
        slow_closed.is_some() || matches!(slow_read, Ok(0)) || slow_read.is_err(),
        "the slow sender was cut off"
    );
    assert!(closed_by < Duration::from_secs(4), "closed within {closed_by:?}");
    // Meanwhile the API answers its own clients again, and holds no extra descriptors.
    let host = format!("127.0.0.1:{}", addr.port());
    let r = raw_http(
        addr,
        &format!("GET /status HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
    );
    assert!(r.starts_with("HTTP/1.1 200"), "{r}");
    drop(idle);
    drop(slow);
    // The server lets go of their sockets within a moment. Counted on the
    // API's port only: the other tests of this file run in this process
    // and open descriptors of their own (a count of all of them once read
    // 29 for 19).
    let t1 = Instant::now();
    let mut after = held();
    while after > before && t1.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(100));
        after = held();
    }
    assert_eq!(before, 0, "connections on the API's port before the test");
    assert_eq!(after, 0, "connections on the API's port still open 5 s after the clients left");
    println!("61 idle or slow connections closed within {closed_by:?}; all let go");
    rt.block_on(d.shutdown());
}

/// TCP connections this process holds on local `port` — the server's ends
/// of its clients' connections; the listening socket is not counted. Read
/// from /proc: the socket inodes among this process's descriptors, matched
/// against /proc/net/tcp.
fn api_connections(port: u16) -> usize {
    let ours: std::collections::HashSet<String> = std::fs::read_dir("/proc/self/fd")
        .map(|d| {
            d.filter_map(|e| e.ok().and_then(|e| std::fs::read_link(e.path()).ok()))
                .filter_map(|l| {
                    let l = l.to_string_lossy().into_owned();
                    l.strip_prefix("socket:[")?.strip_suffix(']').map(str::to_owned)
                })
                .collect()
        })
        .unwrap_or_default();
    let table = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    let local_port = format!(":{port:04X}");
    table
        .lines()
        .skip(1)
        .filter(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            // sl, local, remote, state, queues, timer, retransmits, uid, timeout, inode
            f.len() > 9 && f[1].ends_with(&local_port) && f[3] != "0A" && ours.contains(f[9])
        })
        .count()
}

/// SIGTERM to a process, as systemd stops the daemon (kill(1): no unsafe code in the tests).
fn sigterm(pid: u32) -> bool {
    std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success())
}
