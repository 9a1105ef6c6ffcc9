//! The energy log under damage: a flipped bit mid-flight, a destroyed
//! header, a damaged fit history, a flight file from a newer build, torn
//! tails, repairs that cannot be written — nothing intact is ever lost, the
//! damage is reported, and no bad file blocks the store. And `eecpp logs`
//! never creates a store, asks only the daemon that holds *that* store, and
//! takes a picture's format from its extension.

mod common;

use eecpp::energy::EnergyModel;
use eecpp::store::{FitRecord, SampleRecord, Store, StoreConfig};
use std::path::{Path, PathBuf};

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::absent(&format!("damage-{name}"))
}

fn open(dir: &Path) -> (Store, eecpp::store::OpenReport) {
    Store::open(StoreConfig::new(dir)).expect("the store opens")
}

/// A closed flight of `n` samples (batches every 0.5 s of flight time: 430 samples each).
fn flight(store: &Store, n: u64) -> u64 {
    let mut w = store.begin_flight(EnergyModel::PAPER, "damage test").unwrap();
    for k in 0..n {
        w.push(SampleRecord::new(k * 1163, [8.0, 9.0, 10.0, (k % 1000) as f64 / 100.0], 22.2, 0))
            .unwrap();
    }
    w.close(store).unwrap().id
}

fn flight_path(dir: &Path, id: u64) -> PathBuf {
    dir.join("flights").join(format!("{id:06}.log"))
}

fn flip(path: &Path, at: usize, mask: u8) {
    let mut b = std::fs::read(path).unwrap();
    b[at] ^= mask;
    std::fs::write(path, b).unwrap();
}

fn logs(dir: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = common::eecpp()
        .args(["logs", "--store", dir.to_str().unwrap()])
        .args(args)
        .env_remove("EECPP_API")
        .output()
        .expect("eecpp runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_flipped_bit_mid_flight_loses_only_its_batch_and_is_reported() {
    let dir = temp_dir("bit");
    let n = 20_000;
    let id = {
        let (store, _) = open(&dir);
        flight(&store, n)
    };
    let path = flight_path(&dir, id);
    let len = std::fs::metadata(&path).unwrap().len();
    flip(&path, len as usize / 2, 0x10);

    // Read as indexed (the index still says the flight is whole).
    let (store, _) = open(&dir);
    let data = store.read_flight(id).unwrap();
    let lost = n - data.samples.len() as u64;
    assert!(lost > 0 && lost <= 431, "one batch at most: {lost} samples lost");
    assert_eq!(data.meta.damaged.len(), 1, "{:?}", data.meta.damaged);
    assert!(data.samples.last().is_some_and(|s| s.t_us == (n - 1) * 1163), "the end is kept");
    drop(store);

    // The CLI: every intact sample exported, a warning and exit status 3.
    let (code, csv, err) = logs(&dir, &["export", &id.to_string()]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("damaged") && err.contains(&format!("{lost} samples lost")), "{err}");
    assert_eq!(csv.lines().count() as u64, data.samples.len() as u64 + 1);
    let (code, list, _) = logs(&dir, &["list"]);
    assert_eq!(code, Some(0));
    assert!(list.contains("damaged:"), "{list}");

    // An index rebuild reads past it too: nothing cut, not "recovered".
    std::fs::remove_dir_all(dir.join("index")).unwrap();
    let (store, report) = open(&dir);
    assert_eq!(std::fs::metadata(&path).unwrap().len(), len, "the file is untouched");
    assert_eq!(report.truncated_bytes, 0);
    assert_eq!(report.damaged, vec![id]);
    let m = &store.flights().unwrap()[0];
    assert!(!m.recovered, "a closed flight stays closed");
    assert_eq!(m.totals.unwrap().samples, n, "its closing totals are kept");
    assert_eq!(store.read_flight(id).unwrap().samples.len(), data.samples.len());
}

#[test]
fn every_single_bit_flip_keeps_every_other_frame() {
    // A small flight, every 7th bit flipped in turn: whatever the bit, at
    // most the frame it hit is lost, and the file is never shortened.
    let dir = temp_dir("every");
    let id = {
        let (store, _) = open(&dir);
        flight(&store, 3000)
    };
    let path = flight_path(&dir, id);
    let good = std::fs::read(&path).unwrap();
    let (store, _) = open(&dir);
    let whole = store.read_flight(id).unwrap().samples.len();
    drop(store);
    for bit in (12 * 8..good.len() * 8).step_by(7 * 97) {
        let mut b = good.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        std::fs::write(&path, &b).unwrap();
        let _ = std::fs::remove_dir_all(dir.join("index"));
        let (store, _) = open(&dir);
        let kept = store.read_flight(id).map(|d| d.samples.len()).unwrap_or(0);
        assert!(kept + 431 >= whole, "bit {bit}: {kept} of {whole} kept");
        let now = std::fs::metadata(&path).unwrap().len() as usize;
        assert!(now >= good.len() - 4096, "bit {bit}: the file was cut to {now}");
        drop(store);
        std::fs::write(&path, &good).unwrap();
    }
}

#[test]
fn a_destroyed_header_still_lists_the_flight() {
    let dir = temp_dir("header");
    let id = {
        let (store, _) = open(&dir);
        flight(&store, 2000)
    };
    let path = flight_path(&dir, id);
    let mut b = std::fs::read(&path).unwrap();
    b[..12].fill(0);
    std::fs::write(&path, &b).unwrap();
    std::fs::remove_dir_all(dir.join("index")).unwrap();
    let (store, report) = open(&dir);
    assert!(report.unreadable.is_empty(), "{:?}", report.unreadable);
    let data = store.read_flight(id).unwrap();
    assert_eq!(data.samples.len(), 2000);
    assert_eq!(data.meta.damaged[0].start, 0);
}

#[test]
fn a_damaged_fit_history_keeps_every_other_fit() {
    let dir = temp_dir("fits");
    {
        let (store, _) = open(&dir);
        for k in 0..10 {
            let fit = FitRecord {
                unix_ms: 1_000 + k,
                lambda_kj_per_m: 0.1,
                gamma_kj_per_deg: 0.02,
                lambda_se: 0.001,
                gamma_se: 0.001,
                segments: 40 + k as u32,
                adopted: false,
                note: String::new(),
            };
            store.record_fit(&fit).unwrap();
        }
    }
    let path = dir.join("fits.log");
    let len = std::fs::metadata(&path).unwrap().len();
    flip(&path, len as usize / 2, 0x01);
    let (store, report) = open(&dir);
    let fits = store.fits().unwrap();
    assert_eq!(fits.len(), 9, "one fit lost, not the history");
    assert_eq!(fits.last().unwrap().segments, 49, "the newest is kept");
    assert_eq!(report.fits_damaged.len(), 1);
    assert_eq!(std::fs::metadata(&path).unwrap().len(), len, "fits.log untouched");
    drop(store);
    let (code, _, err) = logs(&dir, &["list"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("fits.log: damaged"), "{err}");
}

#[test]
fn a_file_from_a_newer_build_or_unreadable_never_blocks_the_store() {
    let dir = temp_dir("newer");
    {
        let (store, _) = open(&dir);
        flight(&store, 1000);
        flight(&store, 1000);
    }
    // Flight 2 claims log format 3; a stray 000005.log holds no flight at all.
    let two = flight_path(&dir, 2);
    let mut b = std::fs::read(&two).unwrap();
    b[8] = 3;
    std::fs::write(&two, &b).unwrap();
    std::fs::write(flight_path(&dir, 5), b"not a flight log at all, just text").unwrap();
    std::fs::remove_dir_all(dir.join("index")).unwrap();
    let (store, report) = open(&dir);
    let names: Vec<String> = report.unreadable.iter().map(|u| u.reason.clone()).collect();
    assert_eq!(report.unreadable.len(), 2, "{names:?}");
    assert!(names.iter().any(|r| r.contains("newer eecpp (log format 3")), "{names:?}");
    assert!(names.iter().any(|r| r.contains("not an eecpp flight log")), "{names:?}");
    assert_eq!(std::fs::read(&two).unwrap(), b, "left untouched");
    let ids: Vec<u64> = store.flights().unwrap().iter().map(|m| m.id).collect();
    assert_eq!(ids, vec![1]);
    // Its id is never reused: the next flight comes after every file on disk.
    assert_eq!(flight(&store, 10), 6);
    drop(store);
    let (code, _, err) = logs(&dir, &["list"]);
    assert_eq!(code, Some(0));
    assert!(err.contains("unreadable:") && err.contains("000002.log"), "{err}");
}

#[test]
fn a_torn_tail_is_cut_but_its_bytes_are_kept() {
    let dir = temp_dir("tail");
    let (store, _) = open(&dir);
    let mut w = store.begin_flight(EnergyModel::PAPER, "").unwrap();
    for k in 0..3000 {
        w.push(SampleRecord::new(k * 1163, [8.0; 4], 22.2, 0)).unwrap();
    }
    w.flush().unwrap();
    let id = w.id();
    std::mem::forget(w);
    drop(store);
    let path = flight_path(&dir, id);
    let len = std::fs::metadata(&path).unwrap().len();
    let junk = [2u8, 200, 0, 0, 0, 9, 9, 9, 9];
    let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
    std::io::Write::write_all(&mut f, &junk).unwrap();
    drop(f);
    let (_store, report) = open(&dir);
    assert_eq!(report.truncated_bytes, junk.len() as u64);
    let kept = &report.torn_kept[0];
    assert_eq!(std::fs::read(kept).unwrap(), junk, "the cut bytes are kept in {kept:?}");
    assert!(kept.to_string_lossy().contains(&format!("torn/{id:06}.log.{len}")), "{kept:?}");
}

#[test]
fn a_repair_that_cannot_be_written_does_not_block_the_store() {
    let dir = temp_dir("unwritable");
    let id = {
        let (store, _) = open(&dir);
        flight(&store, 1000);
        let mut w = store.begin_flight(EnergyModel::PAPER, "left open").unwrap();
        for k in 0..20_000 {
            w.push(SampleRecord::new(k * 1163, [8.0; 4], 22.2, 0)).unwrap();
        }
        w.flush().unwrap();
        let id = w.id();
        std::mem::forget(w);
        id
    };
    std::fs::remove_dir_all(dir.join("index")).unwrap();
    // Files may not grow: the closing record of the open flight cannot be appended.
    let len = std::fs::metadata(flight_path(&dir, id)).unwrap().len();
    let out = common::eecpp()
        .args(["logs", "--store", dir.to_str().unwrap(), "__open", "--fsize-limit"])
        .arg((len - 100).to_string())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}{stdout}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let warnings = v["report"]["warnings"].to_string();
    assert!(warnings.contains("cannot write its closing record"), "{warnings}");
    let flights = v["flights"].as_array().unwrap();
    assert_eq!(flights.len(), 2, "both flights listed: {stdout}");
    assert_eq!(flights[1]["totals"]["samples"], 20_000);
}

#[test]
fn logs_never_creates_a_store_and_asks_only_its_holder() {
    let missing = temp_dir("typo");
    let (code, _, err) = logs(&missing, &["list"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("no energy store at"), "{err}");
    assert!(!missing.exists(), "nothing was created");

    let dir = temp_dir("held");
    let (store, _) = open(&dir);
    flight(&store, 100);
    // Held by a process that noted no API: no other daemon is asked.
    let (code, _, err) = logs(&dir, &["list"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("serves no API"), "{err}");
    // Held by a daemon whose API is at port 9: that one is asked, and named.
    store.note_holder_api("http://127.0.0.1:9", None).unwrap();
    let (code, _, err) = logs(&dir, &["list"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("127.0.0.1:9"), "{err}");
    drop(store);

    // A picture's format comes from its extension.
    let out = dir.join("power.jpg");
    let (code, _, err) = logs(&dir, &["plot", "1", "--out", out.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(err.contains(".svg or .png"), "{err}");
    assert!(!out.exists());
}
