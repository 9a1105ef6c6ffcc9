//! Fuzzing that stays in the default suite: every parser of outside input —
//! ASCII maps, GeoJSON and QGC plan areas, QGC plan and WPL missions,
//! assignment files, the daemon's config, flight log bytes — fed arbitrary
//! bytes and mutated valid inputs. None may panic or hang; each either
//! parses or says what is wrong. 1,000 arbitrary and 1,000 mutated cases per
//! parser (proptest, fixed seed so a failure reproduces); the MAVLink
//! stream into the link is fuzzed in `tests/mav.rs`.

#[path = "common/test_dir.rs"]
mod test_dir;

use eecpp::area::{Neighbourhood, parse_ascii, parse_geojson, parse_qgc_plan};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

fn example(name: &str) -> Vec<u8> {
    std::fs::read(format!("{}/config/examples/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// A valid flight log: two batches of samples, a segment and a close.
fn flight_log() -> Vec<u8> {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("eecpp-fuzz-store-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (store, _) = eecpp::store::Store::open(eecpp::store::StoreConfig::new(&dir)).unwrap();
    let mut w = store.begin_flight(eecpp::energy::EnergyModel::PAPER, "fuzz").unwrap();
    for k in 0..900u64 {
        w.push(eecpp::store::SampleRecord::new(k * 1163, [8.0, 9.0, 10.0, 7.0], 22.2, 0)).unwrap();
    }
    let id = w.close(&store).unwrap().id;
    let b = std::fs::read(dir.join("flights").join(format!("{id:06}.log"))).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    b
}

/// A parser by name, a valid input for it, and the parser on raw bytes.
type Case = (&'static str, Vec<u8>, fn(&[u8]));

/// Every input parser, by name, on raw bytes (text parsers see them lossily decoded).
fn parsers() -> Vec<Case> {
    fn text(b: &[u8]) -> String {
        String::from_utf8_lossy(b).into_owned()
    }
    let assignment = {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let dir = test_dir::TestDir::absent(&format!("fuzz-plan-{n}"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_eecpp"))
            .args(["plan", "--map"])
            .arg(format!("{}/config/examples/rect3x6.txt", env!("CARGO_MANIFEST_DIR")))
            .args(["--origin", "43.0,-78.79", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        dir
    };
    let read = |name: &str| std::fs::read(assignment.join(name)).unwrap();
    let cases: Vec<Case> = vec![
        ("ascii map", example("area4.txt"), |b| {
            let _ = parse_ascii("fuzz", &text(b), 10.0, Neighbourhood::Eight);
        }),
        ("geojson area", example("field.geojson"), |b| {
            let _ = parse_geojson("fuzz", &text(b));
        }),
        ("qgc plan area", example("field.plan"), |b| {
            let _ = parse_qgc_plan("fuzz", &text(b));
        }),
        ("qgc plan mission", read("drone-1.plan"), |b| {
            let _ = eecpp::mission::read_qgc_plan(&text(b));
        }),
        ("wpl mission", read("drone-1.waypoints"), |b| {
            let _ = eecpp::mission::read_wpl(&text(b));
        }),
        ("assignment", read("drone-1.assignment.json"), |b| {
            let _ = eecpp::plan::Assignment::parse("fuzz", &text(b));
        }),
        ("daemon config", example("../eecpp.toml"), |b| {
            let _ = eecpp::daemon::DaemonConfig::parse(&text(b));
        }),
        ("flight log", flight_log(), |b| {
            let _ = eecpp::store::parse_flight_log(b);
        }),
    ];
    drop(assignment);
    cases
}

/// A valid input with a few random edits: bytes flipped, inserted, removed, cut.
fn mutate(valid: &[u8], edits: &[(u8, usize, u8)]) -> Vec<u8> {
    let mut b = valid.to_vec();
    for &(op, at, byte) in edits {
        if b.is_empty() {
            b.push(byte);
            continue;
        }
        let i = at % b.len();
        match op % 5 {
            0 => b[i] ^= byte | 1,
            1 => b.insert(i, byte),
            2 => {
                b.remove(i);
            }
            3 => b.truncate(i),
            // Digits matter most to number parsers: a digit, a sign or a dot.
            _ => b[i] = b"0123456789-.e"[usize::from(byte) % 13],
        }
    }
    b
}

fn runner() -> TestRunner {
    TestRunner::new_with_rng(
        Config { cases: 1000, failure_persistence: None, ..Config::default() },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    )
}

#[test]
fn arbitrary_bytes_never_panic_any_parser() {
    for (name, _, parse) in parsers() {
        runner()
            .run(&proptest::collection::vec(any::<u8>(), 0..2048), |b| {
                parse(&b);
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn mutated_valid_inputs_never_panic_any_parser() {
    for (name, valid, parse) in parsers() {
        let edits = proptest::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8);
        runner()
            .run(&edits, |e| {
                parse(&mutate(&valid, &e));
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}
