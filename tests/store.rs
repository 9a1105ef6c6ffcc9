//! The energy log: round trips, recovery from torn tails, unclosed flights
//! and a broken index, retention, schema versions, bad directories, a full
//! disk, and SIGKILL at random moments.

mod common;

use eecpp::energy::EnergyModel;
use eecpp::store::{
    FitRecord, SampleRecord, SegmentRecord, Store, StoreConfig, StoreError, export,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::absent(&format!("store-{name}"))
}

fn sample(k: u64) -> SampleRecord {
    let x = k as f64;
    SampleRecord::new(
        k * 1163,
        [8.0 + (x * 0.01).sin(), 9.0, 10.0 + (x * 0.003).cos(), 7.5],
        22.2 - x * 1e-5,
        0,
    )
}

fn open(dir: &Path) -> Store {
    Store::open(StoreConfig::new(dir)).expect("store opens").0
}

#[test]
fn thirty_minute_flight_round_trips_exactly() {
    let dir = temp_dir("long");
    let store = open(&dir);
    let mut w = store.begin_flight(EnergyModel::PAPER, "long").unwrap();
    // 30 minutes at 860 scans per second.
    let n = 30 * 60 * 860;
    for k in 0..n {
        w.push(sample(k)).unwrap();
    }
    let seg = SegmentRecord {
        seq: 1,
        t_start_us: 0,
        t_end_us: 5_000_000,
        energy_kj: 4.5,
        distance_m: 40.0,
        turn_deg: 90.0,
        speed_m_s: 5.0,
        tag: Some("turn-90".into()),
        source: None,
        climb_m: None,
    };
    w.push_segment(&seg).unwrap();
    let live = *w.totals();
    let meta = w.close(&store).unwrap();
    assert_eq!(meta.totals.unwrap().samples, n);
    drop(store);
    let store = open(&dir);
    let data = store.read_flight(meta.id).unwrap();
    assert_eq!(data.samples.len() as u64, n);
    assert_eq!(data.segments, vec![seg]);
    assert_eq!(data.meta.totals.unwrap(), live);
    // The exported cumulative energy equals the live total.
    let mut csv = Vec::new();
    export::samples_csv(&data.samples, &mut csv).unwrap();
    let last = String::from_utf8(csv).unwrap().lines().last().unwrap().to_string();
    let exported: f64 = last.split(',').nth(7).unwrap().parse().unwrap();
    assert!(
        ((exported - live.energy_kj) / live.energy_kj).abs() < 1e-9,
        "{exported} vs {}",
        live.energy_kj
    );
    let bytes_per_sample = meta.bytes as f64 / n as f64;
    assert!(bytes_per_sample < 16.0, "{bytes_per_sample} B/sample");
}

#[test]
fn torn_tail_and_unclosed_flight_are_repaired() {
    let dir = temp_dir("torn");
    let store = open(&dir);
    let mut w = store.begin_flight(EnergyModel::PAPER, "").unwrap();
    for k in 0..5000 {
        w.push(sample(k)).unwrap();
    }
    w.flush().unwrap();
    let durable = *w.totals();
    let id = w.id();
    // Crash: the writer vanishes without closing, leaving half a frame behind.
    std::mem::forget(w);
    drop(store);
    let path = dir.join("flights").join(format!("{id:06}.log"));
    let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
    f.write_all(&[2, 200, 0, 0, 0, 1, 2, 3]).unwrap();
    drop(f);
    let (store, report) = Store::open(StoreConfig::new(&dir)).unwrap();
    assert_eq!(report.recovered, vec![id]);
    assert_eq!(report.truncated_bytes, 8);
    let m = &store.flights().unwrap()[0];
    assert!(m.recovered);
    assert_eq!(m.totals.unwrap(), durable);
    // Reopening again changes nothing.
    drop(store);
    let (store, report) = Store::open(StoreConfig::new(&dir)).unwrap();
    assert!(report.recovered.is_empty() && report.truncated_bytes == 0);
    assert_eq!(store.read_flight(id).unwrap().samples.len(), 5000);
}

#[test]
fn a_broken_index_is_rebuilt_from_the_logs() {
    let dir = temp_dir("index");
    let store = open(&dir);
    for f in 0..3 {
        let mut w = store.begin_flight(EnergyModel::PAPER, &format!("flight {f}")).unwrap();
        for k in 0..1000 {
            w.push(sample(k)).unwrap();
        }
        w.close(&store).unwrap();
    }
    store
        .record_fit(&FitRecord {
            unix_ms: 1,
            lambda_kj_per_m: 0.1,
            gamma_kj_per_deg: 0.02,
            lambda_se: 0.001,
            gamma_se: 0.001,
            segments: 40,
            adopted: true,
            note: String::new(),
        })
        .unwrap();
    let before = store.flights().unwrap();
    drop(store);
    // Wreck every file of the sled index.
    for e in walk(&dir.join("index")) {
        std::fs::write(&e, b"garbage that is not a sled database").unwrap();
    }
    let (store, report) = Store::open(StoreConfig::new(&dir)).unwrap();
    assert!(report.index_rebuilt, "{report:?}");
    assert_eq!(store.flights().unwrap(), before);
    assert_eq!(store.fits().unwrap().len(), 1);
    assert!(
        std::fs::read_dir(&dir).unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("index.broken-"))
    );
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() { out.extend(walk(&p)) } else { out.push(p) }
    }
    out
}

#[test]
fn retention_keeps_the_newest_flights() {
    let dir = temp_dir("retention");
    let mut cfg = StoreConfig::new(&dir);
    cfg.max_flights = Some(3);
    let (store, _) = Store::open(cfg).unwrap();
    for _ in 0..5 {
        let mut w = store.begin_flight(EnergyModel::PAPER, "").unwrap();
        w.push(sample(0)).unwrap();
        w.close(&store).unwrap();
    }
    let ids: Vec<u64> = store.flights().unwrap().iter().map(|m| m.id).collect();
    assert_eq!(ids, vec![3, 4, 5]);
    assert_eq!(std::fs::read_dir(dir.join("flights")).unwrap().count(), 3);
}

#[test]
fn refusals_are_clear() {
    // A second opener while the first holds it.
    let dir = temp_dir("busy");
    let first = open(&dir);
    let e = Store::open(StoreConfig::new(&dir)).err().unwrap();
    assert!(matches!(e, StoreError::Busy { .. }), "{e}");
    assert!(e.to_string().contains("in use by another process"));
    drop(first);
    // A store written by a newer build.
    std::fs::write(dir.join("store.json"), r#"{"schema": 7}"#).unwrap();
    let e = Store::open(StoreConfig::new(&dir)).err().unwrap();
    assert!(e.to_string().contains("newer eecpp (schema 7"), "{e}");
    // A path that cannot be a directory.
    let file = common::TestFile::new("store-file", "not-a-dir", "x");
    let e = Store::open(StoreConfig::new(file.join("store"))).err().unwrap();
    assert!(matches!(e, StoreError::NotWritable { .. }), "{e}");
    // A flight that is not there.
    let other = temp_dir("nosuch");
    let s = open(&other);
    assert!(s.read_flight(42).unwrap_err().to_string().contains("no flight 42"));
}

fn writer(dir: &Path, seconds: f64, extra: &[&str]) -> std::process::Child {
    common::eecpp()
        .args([
            "logs",
            "--store",
            dir.to_str().unwrap(),
            "__writer",
            "--seconds",
            &seconds.to_string(),
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns the writer")
}

#[test]
fn sigkill_at_random_moments_loses_at_most_a_second() {
    let mut rng = ChaCha8Rng::seed_from_u64(20261214);
    for trial in 0..20 {
        let dir = temp_dir(&format!("kill{trial}"));
        let mut child = writer(&dir, 60.0, &[]);
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        assert!(line.starts_with("started"), "{line}");
        let t0 = Instant::now();
        std::thread::sleep(Duration::from_millis(rng.random_range(100..1600)));
        child.kill().unwrap(); // SIGKILL
        let killed_at = t0.elapsed();
        child.wait().unwrap();
        let (store, report) = Store::open(StoreConfig::new(&dir))
            .unwrap_or_else(|e| panic!("trial {trial}: reopen failed: {e}"));
        assert_eq!(report.recovered.len(), 1, "trial {trial}: {report:?}");
        let data = store.read_flight(report.recovered[0]).unwrap();
        let last_s = data.samples.last().map_or(0.0, |s| s.t_us as f64 / 1e6);
        let lost = killed_at.as_secs_f64() - last_s;
        assert!(
            lost <= 1.0,
            "trial {trial}: killed at {killed_at:?}, last durable sample at {last_s} s: lost {lost:.3} s"
        );
        // What survived is whole: the writer counts samples on channel 4, none may be missing.
        for (k, s) in data.samples.iter().enumerate() {
            assert_eq!(
                i64::from(s.current_ma[3]),
                k as i64 % 20_000,
                "trial {trial}: sample {k} missing or out of order"
            );
        }
        let mut t = eecpp::store::Totals::default();
        for s in &data.samples {
            t.add(s);
        }
        assert_eq!(data.meta.totals.unwrap(), t);
    }
}

#[test]
fn a_full_disk_keeps_earlier_flights_and_what_fit() {
    let dir = temp_dir("full");
    {
        let store = open(&dir);
        let mut w = store.begin_flight(EnergyModel::PAPER, "before").unwrap();
        for k in 0..2000 {
            w.push(sample(k)).unwrap();
        }
        w.close(&store).unwrap();
    }
    let before = open(&dir).read_flight(1).unwrap();
    // Files may not grow beyond 12 kB: the second flight hits the limit within a second or two.
    let child = writer(&dir, 3.0, &["--fsize-limit", "12000"]);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("write error") && err.contains("File too large"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let store = open(&dir);
    assert_eq!(store.read_flight(1).unwrap().samples, before.samples);
    let second = store.read_flight(2).unwrap();
    assert!(
        !second.samples.is_empty() && (second.meta.bytes as usize) <= 20000,
        "{}",
        second.meta.bytes
    );
}
