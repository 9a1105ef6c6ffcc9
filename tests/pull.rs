//! `eecpp pull` end to end: two daemons (each linked to its own `eecpp
//! sim`) pulled into one fleet store through a proxy that cuts one
//! transfer mid-file and corrupts another; the read-only token refused by
//! `/replan`; TLS pinning refusing a wrong certificate; a flight still
//! being flown left for the next pull while logging carries on.

mod common;

use eecpp::daemon::DaemonConfig;
use eecpp::energy::EnergyModel;
use eecpp::store::{FitRecord, SampleRecord, SegmentRecord, Store, StoreConfig};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const CONTROL: &str = "control-token-0123456789";
const READER: &str = "read-only-token-0123456789";

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::new(&format!("pull-{name}"))
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

/// A drone's store with `flights` closed flights (about 170 KB each, legs
/// and all) and a fit history.
fn fill_store(dir: &Path, flights: u32, seed: f64) {
    let (store, _) = Store::open(StoreConfig::new(dir)).unwrap();
    for f in 0..flights {
        let mut w = store.begin_flight(EnergyModel::PAPER, &format!("survey {f}")).unwrap();
        for k in 0..12_000u64 {
            let a = 10.0 + seed + ((k as f64) * 0.01 + f64::from(f)).sin();
            w.push(SampleRecord::new(1_000 + k * 5_000, [a, a, a, a], 22.2, 0)).unwrap();
        }
        for s in 0..20u32 {
            let d = 10.0 * f64::from(1 + s % 3);
            let turn = if s % 2 == 0 { 90.0 } else { 0.0 };
            w.push_segment(&SegmentRecord {
                seq: s + 1,
                t_start_us: u64::from(s) * 3_000_000,
                t_end_us: u64::from(s + 1) * 3_000_000,
                energy_kj: (0.11 + seed * 0.001) * d + 0.018 * turn,
                distance_m: d,
                turn_deg: turn,
                speed_m_s: 5.0,
                tag: None,
                source: None,
                climb_m: None,
            })
            .unwrap();
        }
        let closed = w.close(&store).unwrap();
        store
            .record_fit(&FitRecord {
                // A fit per flight, spread as if a day apart.
                unix_ms: closed.ended_unix_ms.unwrap_or(0) + u64::from(f) * 86_400_000,
                lambda_kj_per_m: 0.11 + seed * 0.001 + f64::from(f) * 0.001,
                gamma_kj_per_deg: 0.018,
                lambda_se: 0.002,
                gamma_se: 0.0005,
                segments: 20,
                adopted: true,
                note: String::new(),
            })
            .unwrap();
    }
}

/// `eecpp sim` on a port of its own; killed when dropped.
struct Sim(Child);

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn start_sim() -> (Sim, u16) {
    let port = free_port();
    let child = common::eecpp()
        .args(["sim", "--port", &port.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    (Sim(child), port)
}

fn daemon_config(state: &Path, sim_port: u16) -> DaemonConfig {
    let mut c = DaemonConfig::default();
    c.store.dir = state.join("store");
    c.sense.sensor = "acs712-30a".into();
    c.link.address = format!("tcpout:127.0.0.1:{sim_port}");
    c.api.bind = "127.0.0.1:0".into();
    c.api.token = Some(CONTROL.into());
    c.api.read_token = Some(READER.into());
    c
}

/// What a fault proxy does to the first answer for a path.
#[derive(Clone)]
enum Fault {
    /// Close both ends after this many bytes of the answer.
    CutAfter(&'static str, usize),
    /// Flip the bits of the answer's body byte at this offset.
    Flip(&'static str, usize),
}

/// A loopback proxy in front of a daemon's API, one request per
/// connection (as `eecpp pull` makes them), each fault used once; it
/// records every request line with its Range header.
fn fault_proxy(upstream: u16, faults: Vec<Fault>) -> (u16, Arc<Mutex<Vec<String>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let faults = Arc::new(Mutex::new(faults));
    let log = seen.clone();
    std::thread::spawn(move || {
        for client in listener.incoming() {
            let Ok(client) = client else { continue };
            let (faults, log) = (faults.clone(), log.clone());
            std::thread::spawn(move || relay(client, upstream, &faults, &log));
        }
    });
    (port, seen)
}

fn relay(
    mut client: TcpStream,
    upstream: u16,
    faults: &Mutex<Vec<Fault>>,
    log: &Mutex<Vec<String>>,
) {
    let mut head = Vec::new();
    let mut buf = [0u8; 4096];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        match client.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(n) => head.extend_from_slice(&buf[..n]),
        }
    }
    let text = String::from_utf8_lossy(&head).into_owned();
    let path = text.split_whitespace().nth(1).unwrap_or("").to_string();
    let range = text
        .lines()
        .find_map(|l| l.to_ascii_lowercase().strip_prefix("range:").map(|r| r.trim().to_string()));
    log.lock().unwrap().push(format!("{path} {}", range.unwrap_or_default()));
    let fault = {
        let mut f = faults.lock().unwrap();
        let at = f.iter().position(|x| match x {
            Fault::CutAfter(p, _) | Fault::Flip(p, _) => *p == path,
        });
        at.map(|i| f.remove(i))
    };
    // As if the client had reached the daemon directly (its Host check).
    let head: String = text
        .split_inclusive("\r\n")
        .map(|l| {
            if l.to_ascii_lowercase().starts_with("host:") {
                format!("host: 127.0.0.1:{upstream}\r\n")
            } else {
                l.to_string()
            }
        })
        .collect();
    let Ok(mut up) = TcpStream::connect(("127.0.0.1", upstream)) else { return };
    if up.write_all(head.as_bytes()).is_err() {
        return;
    }
    let mut answer = Vec::new();
    let mut body_at: Option<usize> = None;
    loop {
        let n = match up.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        let from = answer.len();
        answer.extend_from_slice(&buf[..n]);
        if body_at.is_none() {
            body_at = answer.windows(4).position(|w| w == b"\r\n\r\n").map(|p| p + 4);
        }
        let mut chunk = answer[from..].to_vec();
        match (&fault, body_at) {
            (Some(Fault::CutAfter(_, limit)), _) if answer.len() >= *limit => {
                let keep = limit.saturating_sub(from).min(chunk.len());
                let _ = client.write_all(&chunk[..keep]);
                let _ = client.shutdown(std::net::Shutdown::Both);
                return;
            }
            (Some(Fault::Flip(_, off)), Some(b)) if (from..answer.len()).contains(&(b + off)) => {
                chunk[b + off - from] ^= 0xff;
            }
            _ => {}
        }
        if client.write_all(&chunk).is_err() {
            return;
        }
    }
}

fn pull(args: &[&str]) -> (bool, serde_json::Value, String) {
    let out = common::eecpp().arg("pull").args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = serde_json::from_str(&text).unwrap_or(serde_json::Value::Null);
    (out.status.success(), json, format!("{text}{err}"))
}

fn post(base: &str, path: &str, token: &str) -> u16 {
    let agent: ureq::Agent =
        ureq::Agent::config_builder().http_status_as_error(false).build().into();
    agent
        .post(format!("{base}{path}"))
        .header("Authorization", format!("Bearer {token}"))
        .header("Content-Type", "application/json")
        .send("{}")
        .map(|r| r.status().as_u16())
        .unwrap_or(0)
}

#[test]
fn two_drones_pull_into_one_fleet_store_through_a_cut_and_a_corrupt_transfer() {
    let dir = temp_dir("fleet");
    let (a_state, b_state) = (dir.join("drone-a"), dir.join("drone-b"));
    fill_store(&a_state.join("store"), 3, 0.0);
    fill_store(&b_state.join("store"), 2, 5.0);
    let (_sim_a, pa) = start_sim();
    let (_sim_b, pb) = start_sim();
    let rt = runtime();
    let da = rt.block_on(common::idle_daemon(daemon_config(&a_state, pa))).unwrap();
    let db = rt.block_on(common::idle_daemon(daemon_config(&b_state, pb))).unwrap();
    let (api_a, api_b) = (da.api_addr.unwrap().port(), db.api_addr.unwrap().port());

    // The read-only token reads but cannot replan; the control token can.
    let base_b = format!("http://127.0.0.1:{api_b}");
    assert_eq!(post(&base_b, "/replan", READER), 403);
    assert_ne!(post(&base_b, "/replan", CONTROL), 403);
    assert_eq!(post(&base_b, "/replan", "wrong-token-0123456789"), 401);

    // Drone A is reached through a link that cuts flight 1 at 60 KB and
    // flips a byte of flight 2; the pull resumes the first and refetches the second.
    let (proxy, requests) = fault_proxy(
        api_a,
        vec![Fault::CutAfter("/flights/1/log", 60_000), Fault::Flip("/flights/2/log", 100_000)],
    );
    let fleet = dir.join("ground");
    let t0 = Instant::now();
    let (ok, summary, said) = pull(&[
        &format!("a=http://127.0.0.1:{proxy}"),
        &format!("b=http://127.0.0.1:{api_b}"),
        "--to",
        fleet.to_str().unwrap(),
        "--token",
        READER,
        "--json",
    ]);
    println!("pull took {:.2} s: {summary:#}", t0.elapsed().as_secs_f64());
    assert!(ok, "{said}");
    let a = &summary[0];
    let b = &summary[1];
    assert_eq!(a["pulled"], serde_json::json!([1, 2, 3]), "{said}");
    assert_eq!(b["pulled"], serde_json::json!([1, 2]), "{said}");
    assert!(a["retries"]["resumed"].as_u64() >= Some(1), "{a}");
    assert!(a["retries"]["corrupt"].as_u64() >= Some(1), "{a}");
    assert_eq!(a["fits"], 3);
    let asked = requests.lock().unwrap().clone();
    println!("requests through the proxy: {asked:?}");
    assert!(
        asked.iter().any(|r| r.starts_with("/flights/1/log bytes=") && !r.ends_with("bytes=0-")),
        "flight 1 was resumed with a Range: {asked:?}"
    );
    // Byte for byte what the drones hold, keyed by drone and flight.
    for (drone, state, n) in [("a", &a_state, 3), ("b", &b_state, 2)] {
        for id in 1..=n {
            let name = format!("store/flights/{id:06}.log");
            let theirs = std::fs::read(state.join(&name)).unwrap();
            let ours = std::fs::read(fleet.join(drone).join(&name)).unwrap();
            assert!(theirs == ours, "{drone} flight {id} differs");
        }
        let theirs = std::fs::read(state.join("store/fits.log")).unwrap();
        assert_eq!(theirs, std::fs::read(fleet.join(drone).join("store/fits.log")).unwrap());
    }
    assert!(!fleet.join("a/incoming").exists(), "parts left behind");

    // The fleet store is an ordinary store per drone, listed together.
    let out = common::eecpp()
        .args(["logs", "--store", fleet.to_str().unwrap(), "list", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let listing: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(listing["a"].as_array().map(Vec::len), Some(3));
    assert_eq!(listing["b"].as_array().map(Vec::len), Some(2));
    let out = common::eecpp()
        .args(["logs", "--store", fleet.to_str().unwrap(), "export", "2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--drone"));
    let out = common::eecpp()
        .args(["logs", "--store", fleet.to_str().unwrap(), "--drone", "b", "export", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 12_001);
    // The fleet report draws both drones (the PNG is kept in target/tmp/).
    let report = dir.join("fleet.html");
    let out = common::eecpp()
        .args(["logs", "--store", fleet.to_str().unwrap(), "report", "--out"])
        .arg(&report)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.contains("<svg") && html.matches("<tr><td>a</td>").count() >= 6, "{html}");
    // And as a picture, kept for looking at.
    let png = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fleet-report.png");
    let out = common::eecpp()
        .args(["logs", "--store", fleet.to_str().unwrap(), "report", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    println!("fleet report picture: {}", png.display());

    // Pulled again: nothing new, nothing moved.
    let (ok, again, said) = pull(&[
        &format!("a=http://127.0.0.1:{api_a}"),
        &format!("b=http://127.0.0.1:{api_b}"),
        "--to",
        fleet.to_str().unwrap(),
        "--token",
        READER,
        "--json",
    ]);
    assert!(ok, "{said}");
    assert_eq!(again[0]["pulled"], serde_json::json!([]));
    assert_eq!(again[0]["already"], 3);
    assert_eq!(again[1]["already"], 2);

    rt.block_on(da.shutdown());
    rt.block_on(db.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tls_pins_the_drones_certificate_and_refuses_any_other() {
    let dir = temp_dir("tls");
    let state = dir.join("drone");
    fill_store(&state.join("store"), 1, 1.0);
    let (_sim, port) = start_sim();
    let mut cfg = daemon_config(&state, port);
    cfg.api.tls = "on".into();
    let rt = runtime();
    let d = rt.block_on(common::idle_daemon(cfg)).unwrap();
    let url = format!("https://127.0.0.1:{}", d.api_addr.unwrap().port());
    // The certificate was made at first start and kept beside the store.
    let fingerprint = eecpp::store::Store::holder_fingerprint(&state.join("store"))
        .expect("the daemon records its certificate's fingerprint");
    assert!(state.join("api-cert.pem").is_file() && state.join("api-key.pem").is_file());
    // `eecpp status` over TLS prints it.
    let out = common::eecpp()
        .args(["status", "--api", &url, "--token", READER, "--fingerprint", &fingerprint])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}{}", String::from_utf8_lossy(&out.stderr));
    assert!(said.contains(&format!("certificate SHA-256 {fingerprint}")), "{said}");

    let fleet = dir.join("ground");
    let to = fleet.to_str().unwrap();
    // A wrong pin: refused, and nothing pulled.
    let wrong = eecpp::tls_pin::Fingerprint::of(b"another certificate").to_string();
    let (ok, _, said) =
        pull(&[&url, "--to", to, "--token", READER, "--fingerprint", &wrong, "--json"]);
    assert!(!ok);
    assert!(said.contains("is not the pinned one") && said.contains(&fingerprint), "{said}");
    // No pin: refused, saying which certificate the drone presented.
    let (ok, _, said) = pull(&[&url, "--to", to, "--token", READER]);
    assert!(!ok);
    assert!(
        said.contains("no certificate fingerprint pinned") && said.contains(&fingerprint),
        "{said}"
    );
    // Plain HTTP to a TLS API gets nothing either.
    let plain = url.replace("https://", "http://");
    let (ok, _, _) = pull(&[&plain, "--to", to, "--token", READER]);
    assert!(!ok);
    // The right pin: pulled.
    let (ok, s, said) =
        pull(&[&url, "--to", to, "--token", READER, "--fingerprint", &fingerprint, "--json"]);
    assert!(ok, "{said}");
    assert_eq!(s[0]["pulled"], serde_json::json!([1]));
    // Restarted, the daemon serves the same certificate.
    rt.block_on(d.shutdown());
    let mut cfg = daemon_config(&state, port);
    cfg.api.tls = "on".into();
    let d = rt.block_on(common::idle_daemon(cfg)).unwrap();
    assert_eq!(
        eecpp::store::Store::holder_fingerprint(&state.join("store")).as_deref(),
        Some(fingerprint.as_str())
    );
    rt.block_on(d.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_flight_being_flown_is_left_for_the_next_pull_and_logging_carries_on() {
    use eecpp::mission::{MissionEnd, MissionSettings};
    use eecpp::simulate::{SimulationOptions, run};
    let dir = temp_dir("open");
    let store = dir.join("store");
    // Two earlier flights to move while the third is flown.
    fill_store(&store, 2, 0.0);
    let mut config = DaemonConfig::default();
    config.store.dir = store.clone();
    config.sense.sensor = "acs712-30a".into();
    config.api.bind = "127.0.0.1:0".into();
    let opts = SimulationOptions {
        map: concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt").into(),
        cell_m: 10.0,
        start: None,
        settings: MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl },
        truth: eecpp::sim::TruthModel {
            lambda_kj_per_m: 0.10,
            gamma_kj_per_deg: 0.02,
            leg_noise: 0.02,
            idle_w: 0.0,
        },
        time_scale: 25.0,
        config,
        work_dir: dir.clone(),
        seed: 3,
        timeout: Duration::from_secs(240),
        stop_after_s: None,
        cancel: None,
        adc_outage: None,
        battery_monitor: eecpp::sim::BatteryMonitor::default(),
    };
    let flying = std::thread::spawn(move || runtime().block_on(run(opts)));
    // Mid-flight: the flight file is growing and the daemon's API is up.
    let log = store.join("flights/000003.log");
    let t0 = Instant::now();
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 20_000 {
        assert!(t0.elapsed() < Duration::from_secs(90), "no flight started");
        std::thread::sleep(Duration::from_millis(50));
    }
    let base = Store::holder_api(&store).expect("the daemon records its API");
    let drone = eecpp::pull::fleet_file::Drone {
        name: "d1".into(),
        endpoint: eecpp::http_client::Endpoint::parse(&base).unwrap(),
    };
    let fleet = dir.join("ground");
    eecpp::pull::fleet_store::create(&fleet).unwrap();
    let mut pulls = Vec::new();
    for k in 0..5 {
        let s = eecpp::pull::pull_drone(&drone, &fleet, Default::default(), &eecpp::pull::Quiet);
        assert!(s.error.is_none(), "{s:?}");
        assert_eq!(s.open, vec![3], "the flight in progress is listed as open: {s:?}");
        let closed: Vec<u64> = if k == 0 { vec![1, 2] } else { vec![] };
        assert_eq!(s.pulled, closed, "an open flight was taken as complete? {s:?}");
        pulls.push((s.seconds, s.bytes));
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(!fleet.join("d1/store/flights/000003.log").exists());
    let r = flying.join().unwrap().expect("the simulated flight completes");
    let meta = r.flight_meta.expect("the flight closed");
    let t = meta.totals.expect("with totals");
    println!(
        "5 pulls during the flight (s, bytes): {:?}; the flight logged {} samples over {:.0} sim-s ({:.1} scans per sim-s), {} gaps",
        pulls.iter().map(|(s, b)| ((s * 1000.0).round() / 1000.0, b)).collect::<Vec<_>>(),
        t.samples,
        t.duration_s,
        r.scans_per_sim_s,
        r.flight_gaps.len()
    );
    // Logging went on: no gap in the samples while being pulled from.
    assert!(r.flight_gaps.is_empty(), "{:?}", r.flight_gaps);
    assert!(t.samples > 1000, "{t:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
