//! Helpers shared by the integration tests: random maps from a seed, how
//! to start the `eecpp` binary, an idle daemon.

#![allow(dead_code)]

use eecpp::area::{CellId, Grid, Neighbourhood};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod test_dir;
#[allow(unused_imports)]
pub use test_dir::{TestDir, TestFile};

/// A random grid with obstacles, reduced to the free component holding the
/// most cells (everything else becomes obstacle), plus a start cell in it.
pub fn random_map(
    seed: u64,
    rows: u32,
    cols: u32,
    obstacle_pct: u32,
    nb: Neighbourhood,
) -> (Grid, CellId) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let free: Vec<bool> =
        (0..rows * cols).map(|_| rng.random_range(0..100) >= obstacle_pct).collect();
    let g = Grid::new(rows, cols, 10.0, free.clone()).with_neighbourhood(nb);
    let comps = g.components(g.free_mask());
    let mut keep = vec![false; free.len()];
    let main = comps.first().cloned().unwrap_or_default();
    for &c in &main {
        keep[c as usize] = true;
    }
    let g = Grid::new(rows, cols, 10.0, keep).with_neighbourhood(nb);
    let start = if main.is_empty() { 0 } else { main[rng.random_range(0..main.len())] };
    (g, start)
}

/// A deterministic shuffle.
pub fn shuffled(seed: u64, mut v: Vec<CellId>) -> Vec<CellId> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
    v
}

/// A command running the built `eecpp`; under `cross/test.sh` through the
/// emulator named by `EECPP_TEST_RUNNER` (cargo's runner only wraps the
/// test executables, not the programs they start).
pub fn eecpp() -> std::process::Command {
    let exe = env!("CARGO_BIN_EXE_eecpp");
    match std::env::var("EECPP_TEST_RUNNER") {
        Ok(r) if !r.trim().is_empty() => {
            let mut parts = r.split_whitespace();
            let mut c = std::process::Command::new(parts.next().unwrap_or("env"));
            c.args(parts).arg(exe);
            c
        }
        _ => std::process::Command::new(exe),
    }
}

/// A daemon on the real clock whose simulated ADS1115 reads a steady 2.5 V
/// (motors idle) — for tests of everything but the flight.
pub async fn idle_daemon(
    cfg: eecpp::daemon::DaemonConfig,
) -> Result<eecpp::daemon::Daemon, String> {
    use eecpp::sense::{SimAds1115, SimFaults};
    use std::sync::Arc;
    let clock = eecpp::clock::MonotonicClock::new();
    let signal: eecpp::sense::Signal = Arc::new(|_, _| 2.5);
    let faults = Arc::new(SimFaults::default());
    let c = clock.clone();
    let open = move || {
        Ok::<_, String>(SimAds1115::new(0x48, signal.clone(), c.clone(), faults.clone(), 1))
    };
    eecpp::daemon::Daemon::start(cfg, open, clock, std::time::Duration::from_micros(200)).await
}

/// A fresh directory for one test, removed when it passes.
pub fn temp_dir(name: &str) -> TestDir {
    TestDir::new(name)
}

/// Every `.rs` file under `dir`, sorted (for the tests that read the source).
pub fn rust_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("src is readable") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    walk(dir, &mut files);
    files.sort();
    files
}
