//! What a pilot reads in `journalctl -u eecpp`: the story of a simulated
//! flight in the journal's format (no colours, no timestamps, structured
//! fields), and an unplugged ADC logged once at its onset and once at its
//! recovery however many reads fail in between.

mod common;

use eecpp::clock::{Clock, MonotonicClock};
use eecpp::sense::{Sampler, SenseConfig, SimAds1115, SimFaults};
use std::io::Write;
use std::process::Stdio;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Finds `wanted` in order in `text`, each on a later line than the one before.
fn in_order(text: &str, wanted: &[&str]) -> Result<(), String> {
    let lines: Vec<&str> = text.lines().collect();
    let mut from = 0;
    for w in wanted {
        match lines[from..].iter().position(|l| l.contains(w)) {
            Some(i) => from += i + 1,
            None => return Err(format!("{w:?} missing after line {from} of:\n{text}")),
        }
    }
    Ok(())
}

#[test]
fn the_journal_tells_the_story_of_a_simulated_flight() {
    let dir = common::temp_dir("journal");
    let out = common::eecpp()
        .args(["simulate", "--time-scale", "25", "--store"])
        .arg(dir.join("store"))
        .arg("--map")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/config/examples/area4.txt"))
        .env("JOURNAL_STREAM", "8:12345")
        .env("EECPP_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("eecpp simulate runs");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    in_order(
        &log,
        &[
            "link up: autopilot on the link",
            "flight opened at arming flight=1",
            "flight{id=1}: fit adopted lambda_kj_per_m=",
            "flight{id=1}:replan{trigger=\"refit\"}: mission uploaded items=",
            "flight{id=1}:replan{trigger=\"refit\"}: replanned and uploaded cells=",
            "flight closed flight=1 why=\"disarmed\" energy_kj=",
        ],
    )
    .unwrap();
    assert!(log.contains("plan_ms="), "the replan says how long it planned");
    assert!(!log.contains('\u{1b}'), "no colour codes in the journal");
    // The journal stamps lines itself: ours start with the level.
    assert!(log.lines().all(|l| l.trim_start().starts_with(['I', 'W', 'E', 'D', 'T'])), "{log}");
}

/// A writer into a shared buffer, for a subscriber of this test binary.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Ok(mut v) = self.0.lock() {
            v.extend_from_slice(b);
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn an_unplugged_adc_is_logged_at_onset_and_recovery_not_per_read() {
    let captured = Captured::default();
    let sink = captured.clone();
    tracing_subscriber::fmt()
        .with_ansi(false)
        .without_time()
        .with_writer(move || sink.clone())
        .try_init()
        .expect("the only subscriber of this binary");
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let faults = Arc::new(SimFaults::default());
    let f2 = faults.clone();
    let c2 = clock.clone();
    let open = move || {
        Ok::<_, String>(SimAds1115::new(0x48, Arc::new(|_, _| 2.5), c2.clone(), f2.clone(), 1))
    };
    let s = Sampler::spawn(open, SenseConfig::default(), clock, Duration::from_micros(100))
        .expect("sampler");
    let drain = |ms: u64| {
        let end = Instant::now() + Duration::from_millis(ms);
        while Instant::now() < end {
            let _ = s.rx.recv_timeout(Duration::from_millis(10));
        }
    };
    drain(100);
    faults.absent.store(true, Ordering::SeqCst);
    drain(1500);
    let failed = s.stats.report().faults;
    faults.absent.store(false, Ordering::SeqCst);
    drain(1500);
    s.stop();
    let text = String::from_utf8_lossy(&captured.0.lock().map(|v| v.clone()).unwrap_or_default())
        .to_string();
    assert!(failed >= 3, "the outage made several faults ({failed})");
    in_order(
        &text,
        &[
            "ADC fault: samples are missing from now on device=\"ADS1115\" error=",
            "ADC answering again; the outage is a gap in the log device=\"ADS1115\" faults=",
        ],
    )
    .unwrap();
    assert_eq!(text.matches("ADC fault:").count(), 1, "{text}");
    assert_eq!(text.matches("ADC still failing").count(), 0, "within 30 s: {text}");
}
