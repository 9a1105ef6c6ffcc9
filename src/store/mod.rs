//! The energy log. Each flight is an append-only file of CRC-framed records
//! (`flights/<id>.log`): its metadata, sample batches, segments, gap notes
//! and closing totals. Fits go to `fits.log` the same way. A `sled` database
//! (`index/`) indexes them for fast listing — the user's choice of engine,
//! kept behind `index` and never the only copy of anything: if it will
//! not open it is set aside and rebuilt from the files, so earlier flights
//! are never lost with it.
//!
//! Promises: samples reach the disk (fdatasync) at least once per
//! `flush_interval` of flight time (default 0.5 s), so a power cut loses at
//! most about a second; on opening after a crash, torn tails are cut off at the last
//! intact frame and interrupted flights are closed with totals recomputed
//! from their samples. One process at a time holds the store (a lock file).

pub mod export;
mod fits;
mod flightfile;
mod frame;
mod index;
mod lifecycle;
mod record;
mod repair;
mod state_files;
mod writer;

pub use flightfile::{CloseRecord, Contents, GapRecord};
pub use frame::Damage;
pub use record::{
    EnergySource, FitRecord, FlightMeta, SAMPLE_BYTES, SampleRecord, SegmentRecord,
    SourceComparison, Totals, compare_sources, flag,
};
pub use state_files::{beside, utc_text, write_atomically};
pub use writer::FlightWriter;

use crate::energy::EnergyModel;
use flightfile::kind;
use index::Index;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Parses the bytes of a flight log file: every intact frame, the damaged
/// ranges read past, where a torn tail begins (for tools and tests).
pub fn parse_flight_log(buf: &[u8]) -> Result<Contents, String> {
    flightfile::parse(buf).map_err(|e| e.to_string())
}

/// The frame kind of a fit in `fits.log`.
const FIT_KIND: u8 = 1;

/// Version of the store layout (`store.json`, index contents).
pub const SCHEMA: u32 = 1;

/// How long a held lock is waited for before the store counts as busy.
const LOCK_PATIENCE: Duration = Duration::from_millis(500);

/// Why the store cannot do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(
        "cannot use {dir} as the energy store: {source} (it must be a writable directory; check the path and permissions)"
    )]
    NotWritable { dir: PathBuf, source: std::io::Error },
    #[error(
        "the energy store {dir} is in use by another process (the eecpp daemon?); use the daemon's API or stop it first"
    )]
    Busy { dir: PathBuf },
    #[error(
        "{what} was written by a newer eecpp (schema {found}; this build understands {supported}): upgrade eecpp, or move the store aside"
    )]
    Newer { what: String, found: u32, supported: u32 },
    #[error("energy store index: {0}")]
    Index(String),
    #[error("no flight {0} in the store (see `eecpp logs list`)")]
    NoSuchFlight(u64),
    #[error("{path}: {msg}")]
    Corrupt { path: PathBuf, msg: String },
    #[error(
        "no energy store at {dir} (no store.json there): check the path (the daemon's is [store] dir in its config, /var/lib/eecpp/store by default)"
    )]
    Missing { dir: PathBuf },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_path_buf(), source }
}

/// Where the store lives and how much it keeps.
#[derive(Clone, Debug)]
pub struct StoreConfig {
    pub dir: PathBuf,
    /// Keep at most this many flights (oldest deleted first, never the current one).
    pub max_flights: Option<usize>,
    /// Keep at most this many bytes of flight logs.
    pub max_bytes: Option<u64>,
    /// Samples are made durable at least this often (flight time).
    pub flush_interval: Duration,
    /// A flight left open (the daemon stopped while the vehicle flew) that
    /// is not to be closed on opening: the daemon may carry on with it.
    pub keep_open: Option<u64>,
    /// Create the store when the folder holds none (the daemon); readers
    /// (`eecpp logs`) open only an existing store.
    pub create: bool,
}

impl StoreConfig {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        // Half a second leaves room for a slow fdatasync within the one-second promise.
        StoreConfig {
            dir: dir.into(),
            max_flights: None,
            max_bytes: None,
            flush_interval: Duration::from_millis(500),
            keep_open: None,
            create: true,
        }
    }
}

/// What opening found and repaired.
#[derive(Clone, Debug, Default, Serialize)]
pub struct OpenReport {
    pub flights: usize,
    /// Flights that had not been closed (crash or power cut) and were closed now.
    pub recovered: Vec<u64>,
    /// Bytes of torn tails cut off.
    pub truncated_bytes: u64,
    /// The index could not be opened and was rebuilt from the flight files.
    pub index_rebuilt: bool,
    /// Files that are not flight logs (left alone).
    pub skipped: Vec<String>,
    /// Repairs that could not be written (e.g. a full disk); the data is intact and indexed.
    pub warnings: Vec<String>,
    /// The flight asked for by `keep_open`, left open (torn tail cut).
    pub kept_open: Option<u64>,
    /// Flight files that cannot be read, left untouched and out of the index.
    pub unreadable: Vec<Unreadable>,
    /// Flights with damaged ranges (read past; every intact frame kept).
    pub damaged: Vec<u64>,
    /// Where the bytes of cut torn tails were kept.
    pub torn_kept: Vec<PathBuf>,
    /// Damaged ranges of the fit history (read past; kept on disk).
    pub fits_damaged: Vec<Damage>,
}

/// A flight file the store cannot read: left as it is (never deleted or
/// rewritten), listed, and its id never reused.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Unreadable {
    pub file: PathBuf,
    pub reason: String,
}

#[derive(Serialize, Deserialize)]
struct StoreFile {
    schema: u32,
}

/// A flight read back in full.
#[derive(Clone, Debug)]
pub struct FlightData {
    pub meta: FlightMeta,
    pub samples: Vec<SampleRecord>,
    /// The autopilot's battery series recorded beside the samples.
    pub autopilot_samples: Vec<SampleRecord>,
    pub segments: Vec<SegmentRecord>,
    pub gaps: Vec<GapRecord>,
}

pub struct Store {
    cfg: StoreConfig,
    index: Index,
    lock: File,
    /// Flight files found unreadable when the store was opened.
    unreadable: Vec<Unreadable>,
    /// The highest flight id on disk, readable or not (never reused).
    max_id_on_disk: u64,
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn flight_name(id: u64) -> String {
    format!("{id:06}.log")
}

impl Store {
    fn flights_dir(&self) -> PathBuf {
        self.cfg.dir.join("flights")
    }
    fn flight_path(&self, id: u64) -> PathBuf {
        self.flights_dir().join(flight_name(id))
    }

    /// Opens (creating if needed) the store, repairing what a crash left.
    pub fn open(cfg: StoreConfig) -> Result<(Store, OpenReport), StoreError> {
        let dir = cfg.dir.clone();
        let not_writable = |source| StoreError::NotWritable { dir: dir.clone(), source };
        if !cfg.create && !dir.join("store.json").is_file() {
            return Err(StoreError::Missing { dir });
        }
        std::fs::create_dir_all(dir.join("flights")).map_err(not_writable)?;
        let lock = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(dir.join("store.lock"))
            .map_err(not_writable)?;
        // A lock released a moment ago may still be held for a moment: a
        // child process spawned at that instant keeps a copy of every
        // descriptor until its exec closes them. Only a holder that stays is one.
        let waited = std::time::Instant::now();
        loop {
            match lock.try_lock() {
                // Whatever an earlier holder recorded there is stale now.
                Ok(()) => break lock.set_len(0).map_err(not_writable)?,
                Err(std::fs::TryLockError::WouldBlock) if waited.elapsed() < LOCK_PATIENCE => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                Err(std::fs::TryLockError::WouldBlock) => return Err(StoreError::Busy { dir }),
                Err(std::fs::TryLockError::Error(e)) => return Err(not_writable(e)),
            }
        }
        repair::check_schema(&dir)?;
        let mut report = OpenReport::default();
        let index_path = dir.join("index");
        let index = match Index::open(&index_path) {
            Ok(i) => i,
            Err(first) => {
                // The files hold everything: set the broken index aside and rebuild.
                let aside = dir.join(format!("index.broken-{}", unix_ms()));
                std::fs::rename(&index_path, &aside).map_err(io(&index_path))?;
                report.index_rebuilt = true;
                Index::open(&index_path).map_err(|e| {
                    StoreError::Index(format!("{e} (after setting aside a broken index: {first})"))
                })?
            }
        };
        if let Some(v) = index.schema()?
            && v > SCHEMA
        {
            return Err(StoreError::Newer {
                what: format!("the index in {}", dir.display()),
                found: v,
                supported: SCHEMA,
            });
        }
        let mut store = Store { cfg, index, lock, unreadable: Vec::new(), max_id_on_disk: 0 };
        store.reconcile(&mut report)?;
        store.index.set_schema(SCHEMA)?;
        store.index.flush()?;
        Ok((store, report))
    }

    /// Records in the store's lock file the API address of the process
    /// holding it, so `eecpp logs` asks that process and no other.
    /// Over HTTPS its certificate's fingerprint is recorded too.
    pub fn note_holder_api(
        &self,
        base_url: &str,
        fingerprint: Option<&str>,
    ) -> Result<(), StoreError> {
        use std::os::unix::fs::FileExt as _;
        let path = self.cfg.dir.join("store.lock");
        let mut text = format!("api={base_url}\n");
        if let Some(f) = fingerprint {
            text.push_str(&format!("fingerprint={f}\n"));
        }
        self.lock
            .set_len(0)
            .and_then(|_| self.lock.write_all_at(text.as_bytes(), 0))
            .map_err(io(&path))
    }

    /// The API address the holder of the store in `dir` recorded, if any.
    pub fn holder_api(dir: &Path) -> Option<String> {
        let text = std::fs::read_to_string(dir.join("store.lock")).ok()?;
        text.lines().find_map(|l| l.strip_prefix("api=")).map(|a| a.trim().to_string())
    }

    /// The API certificate fingerprint the holder of the store in `dir` recorded, if any.
    pub fn holder_fingerprint(dir: &Path) -> Option<String> {
        let text = std::fs::read_to_string(dir.join("store.lock")).ok()?;
        text.lines().find_map(|l| l.strip_prefix("fingerprint=")).map(|a| a.trim().to_string())
    }

    /// Flight files that could not be read when the store was opened (left untouched).
    pub fn unreadable(&self) -> &[Unreadable] {
        &self.unreadable
    }

    /// Every flight, oldest first.
    pub fn flights(&self) -> Result<Vec<FlightMeta>, StoreError> {
        self.index.flights()
    }

    /// Reads a flight's samples, segments and gaps: every intact frame of
    /// its file. Damage found that the index did not know of (bit rot since
    /// it was indexed) is recorded in the index.
    pub fn read_flight(&self, id: u64) -> Result<FlightData, StoreError> {
        let mut meta =
            self.flights()?.into_iter().find(|m| m.id == id).ok_or(StoreError::NoSuchFlight(id))?;
        let path = self.flight_path(id);
        let c = flightfile::read(&path)
            .map_err(|e| StoreError::Corrupt { path: path.clone(), msg: e.to_string() })?;
        if c.damaged != meta.damaged {
            meta.damaged = c.damaged.clone();
            self.index.put_flight(&meta)?;
        }
        Ok(FlightData {
            meta,
            samples: c.samples,
            autopilot_samples: c.autopilot_samples,
            segments: c.segments,
            gaps: c.gaps,
        })
    }

    /// A flight's log file as it is on disk now, and whether the flight is
    /// still open (its file still growing): for copying the log elsewhere
    /// byte for byte (`eecpp pull`).
    pub fn flight_log_bytes(&self, id: u64) -> Result<(Vec<u8>, bool), StoreError> {
        let meta =
            self.flights()?.into_iter().find(|m| m.id == id).ok_or(StoreError::NoSuchFlight(id))?;
        let path = self.flight_path(id);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        Ok((bytes, meta.totals.is_none()))
    }

    /// The store's directory.
    pub fn dir(&self) -> &Path {
        &self.cfg.dir
    }

    /// Brings the index in line with the flight files again (after files
    /// were added beside it, as `eecpp pull` does), repairing as opening does.
    pub fn rescan(&mut self) -> Result<OpenReport, StoreError> {
        let mut report = OpenReport::default();
        self.unreadable.clear();
        self.reconcile(&mut report)?;
        self.index.flush()?;
        Ok(report)
    }

    /// Bytes of flight logs and index on disk.
    pub fn bytes_on_disk(&self) -> u64 {
        let logs: u64 = self.flights().map(|v| v.iter().map(|m| m.bytes).sum()).unwrap_or(0);
        logs + self.index.size_on_disk()
    }

    pub fn flush_index(&self) -> Result<(), StoreError> {
        self.index.flush()
    }
}
