//! `eecpp pull`: copies every closed flight a drone's daemon holds that the
//! ground's fleet store lacks — its log byte for byte, checked against the
//! daemon's SHA-256 and parsed frame by frame (every CRC, a closing record)
//! before it counts — then the fit history and the applied calibration.
//! Transfers resume after a cut link ([`transfer`]); flights still being
//! flown are listed and left for the next pull; a drone whose flight
//! numbers restarted (its store was reset) never overwrites what was pulled
//! before. Each drone is pulled on a thread of its own.

pub mod fleet_file;
pub mod fleet_store;
pub mod transfer;

use crate::http_client::{Endpoint, block_on};
use crate::store::{FlightMeta, Store, StoreConfig};
use fleet_file::Drone;
use serde::Serialize;
use std::path::Path;
use std::time::{Duration, Instant};
use transfer::{FetchError, Retries, fetch};

/// How a pull reports its progress (a progress bar, or nothing).
pub trait Progress: Send + Sync {
    /// The bytes this drone's pull will move.
    fn begin(&self, total_bytes: u64);
    fn advance(&self, bytes: u64);
    fn note(&self, msg: &str);
}

/// A progress report that shows nothing.
pub struct Quiet;

impl Progress for Quiet {
    fn begin(&self, _: u64) {}
    fn advance(&self, _: u64) {}
    fn note(&self, _: &str) {}
}

/// Settings of a pull.
#[derive(Clone, Copy, Debug)]
pub struct PullOptions {
    /// Attempts per file (resumes after a cut; refetches after a bad digest).
    pub attempts: u32,
}

impl Default for PullOptions {
    fn default() -> Self {
        PullOptions { attempts: 4 }
    }
}

/// A flight that could not be pulled, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Failed {
    pub flight: u64,
    pub reason: String,
}

/// What a pull from one drone did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DroneSummary {
    pub name: String,
    pub api: String,
    /// Flights copied and verified now.
    pub pulled: Vec<u64>,
    /// Flights already in the fleet store, unchanged.
    pub already: usize,
    /// Flights still open on the drone (in flight): not copied.
    pub open: Vec<u64>,
    pub failed: Vec<Failed>,
    /// Bytes received (flight logs, fits, calibration).
    pub bytes: u64,
    pub retries: Retries,
    /// Fits in the drone's history now held.
    pub fits: usize,
    /// The drone's applied calibration was copied.
    pub calibration: bool,
    pub seconds: f64,
    /// The pull could not be made at all (drone unreachable, token refused…).
    pub error: Option<String>,
    pub warnings: Vec<String>,
}

impl DroneSummary {
    /// Everything the drone had (closed) is now on the ground.
    pub fn complete(&self) -> bool {
        self.error.is_none() && self.failed.is_empty()
    }
}

/// Pulls one drone into the fleet store at `fleet_dir` (which must exist:
/// [`fleet_store::create`]). Never fails as a whole: what went wrong is in the summary.
pub fn pull_drone(
    drone: &Drone,
    fleet_dir: &Path,
    opts: PullOptions,
    progress: &dyn Progress,
) -> DroneSummary {
    let t0 = Instant::now();
    let mut s = DroneSummary {
        name: drone.name.clone(),
        api: drone.endpoint.url(),
        ..DroneSummary::default()
    };
    let r = block_on(pull_into(drone, fleet_dir, opts, progress, &mut s)).and_then(|r| r);
    if let Err(e) = r {
        s.error = Some(e);
    }
    s.seconds = t0.elapsed().as_secs_f64();
    s
}

async fn pull_into(
    drone: &Drone,
    fleet_dir: &Path,
    opts: PullOptions,
    progress: &dyn Progress,
    s: &mut DroneSummary,
) -> Result<(), String> {
    let ep = &drone.endpoint;
    let here = fleet_store::drone_dir(fleet_dir, &drone.name);
    let incoming = here.join("incoming");
    let (mut store, _) =
        Store::open(StoreConfig::new(fleet_store::drone_store(fleet_dir, &drone.name)))
            .map_err(|e| e.to_string())?;
    let listing = ep.get_text("/flights", Duration::from_secs(30)).await.map_err(explain_tls)?;
    let remote: Vec<FlightMeta> = serde_json::from_str(&listing)
        .map_err(|e| format!("{}/flights: not a flight list ({e})", ep.url()))?;
    let local = store.flights().map_err(|e| e.to_string())?;
    let mut todo = Vec::new();
    for m in &remote {
        if m.totals.is_none() {
            s.open.push(m.id);
            continue;
        }
        match local.iter().find(|l| l.id == m.id) {
            Some(l) if l.started_unix_ms != m.started_unix_ms => s.failed.push(Failed {
                flight: m.id,
                reason: format!(
                    "the drone's flight {} started at {} ms, the one pulled before at {} ms: its flight numbers restarted (store reset?); pull it into another fleet store",
                    m.id, m.started_unix_ms, l.started_unix_ms
                ),
            }),
            Some(l) if l.bytes == m.bytes && l.totals.is_some() => s.already += 1,
            _ => todo.push(m.clone()),
        }
    }
    progress.begin(todo.iter().map(|m| m.bytes).sum());
    for m in &todo {
        progress.note(&format!("flight {}", m.id));
        let part = incoming.join(format!("{}.log.part", m.id));
        let mut moved = 0u64;
        let got = fetch(
            ep,
            &format!("/flights/{}/log", m.id),
            &part,
            opts.attempts,
            &mut s.retries,
            &mut |n| {
                moved += n;
                progress.advance(n);
            },
        )
        .await;
        s.bytes += moved;
        let kept = got.map_err(|e| e.to_string()).and_then(|f| keep_flight(&store, m.id, f));
        if kept.is_ok() || std::fs::metadata(&part).is_ok_and(|p| p.len() >= m.bytes) {
            // Kept, or whole but unusable: a resumed attempt would only repeat it.
            let _ = std::fs::remove_file(&part);
        }
        match kept {
            Ok(()) => s.pulled.push(m.id),
            Err(reason) => s.failed.push(Failed { flight: m.id, reason }),
        }
    }
    progress.note("fits");
    pull_fits(ep, &store, &incoming, opts, s).await?;
    pull_calibration(ep, &here, &incoming, opts, s).await?;
    let report = store.rescan().map_err(|e| e.to_string())?;
    s.warnings.extend(report.warnings);
    for u in report.unreadable {
        s.warnings.push(format!("{}: {}", u.file.display(), u.reason));
    }
    s.fits = store.fits().map_or(0, |f| f.len());
    let _ = std::fs::remove_dir(&incoming);
    Ok(())
}

fn explain_tls(e: String) -> String {
    if e.contains("no certificate fingerprint pinned") || e.contains("is not the pinned one") {
        format!(
            "{e}: compare with `eecpp status` on the drone and give its fingerprint (fleet file or --fingerprint)"
        )
    } else {
        e
    }
}

/// Checks a verified copy frame by frame and puts it in the store's
/// flights directory (the store's index is brought up to date at the end).
fn keep_flight(store: &Store, id: u64, f: transfer::Fetched) -> Result<(), String> {
    if f.open {
        return Err(
            "the drone reopened it while it was being pulled; left for the next pull".into()
        );
    }
    let c = crate::store::parse_flight_log(&f.bytes)?;
    if c.close.is_none() {
        return Err("the copy has no closing record although the drone listed it closed".into());
    }
    let path = store.dir().join("flights").join(format!("{id:06}.log"));
    crate::store::write_atomically(&path, &f.bytes)
}

/// Fetches a small file whole (no part kept between pulls): `/fits.log`, `/calibration`.
async fn fetch_whole(
    ep: &Endpoint,
    path: &str,
    incoming: &Path,
    opts: PullOptions,
    s: &mut DroneSummary,
) -> Result<transfer::Fetched, FetchError> {
    let part = incoming.join(format!("{}.part", path.trim_start_matches('/')));
    let _ = std::fs::remove_file(&part);
    let mut moved = 0u64;
    let got = fetch(ep, path, &part, opts.attempts, &mut s.retries, &mut |n| moved += n).await;
    s.bytes += moved;
    let _ = std::fs::remove_file(&part);
    got
}

async fn pull_fits(
    ep: &Endpoint,
    store: &Store,
    incoming: &Path,
    opts: PullOptions,
    s: &mut DroneSummary,
) -> Result<(), String> {
    let remote = fetch_whole(ep, "/fits.log", incoming, opts, s)
        .await
        .map_err(|e| format!("fits.log: {e}"))?
        .bytes;
    let path = store.dir().join("fits.log");
    let local = std::fs::read(&path).unwrap_or_default();
    if remote.starts_with(&local) {
        if remote.len() > local.len() {
            crate::store::write_atomically(&path, &remote)?;
        }
    } else {
        let aside = path.with_extension("log.drone");
        s.warnings.push(format!(
            "fits.log: the drone's fit history does not continue the one pulled before (its store was reset?); kept the earlier one, the drone's is in {}",
            aside.display()
        ));
        crate::store::write_atomically(&aside, &remote)?;
    }
    Ok(())
}

async fn pull_calibration(
    ep: &Endpoint,
    here: &Path,
    incoming: &Path,
    opts: PullOptions,
    s: &mut DroneSummary,
) -> Result<(), String> {
    match fetch_whole(ep, "/calibration", incoming, opts, s).await {
        Ok(f) => {
            let path = crate::calib::applied::path_for(&here.join("store"));
            crate::store::write_atomically(&path, &f.bytes)?;
            s.calibration = true;
            Ok(())
        }
        Err(FetchError::Refused { status: 404, .. }) => Ok(()),
        Err(e) => Err(format!("calibration: {e}")),
    }
}
