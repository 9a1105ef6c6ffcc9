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
mod flightfile;
mod frame;
mod index;
mod record;

pub use flightfile::{CloseRecord, Contents, GapRecord};
pub use frame::Damage;
pub use record::{
    EnergySource, FitRecord, FlightMeta, SAMPLE_BYTES, SampleRecord, SegmentRecord,
    SourceComparison, Totals, compare_sources, flag,
};

use crate::energy::EnergyModel;
use flightfile::kind;
use index::Index;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A file of the daemon's state directory, beside the store directory
/// (`/var/lib/eecpp/<name>` for `/var/lib/eecpp/store`).
pub fn beside(store_dir: &Path, name: &str) -> PathBuf {
    match store_dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(name),
        _ => PathBuf::from(name),
    }
}

/// Writes `bytes` so that a reader finds the old file or the new one, never
/// half of it, and so that it survives a power cut once this returns:
/// written aside (`<name>.tmp`) and fsync'd, renamed over `path`, then the
/// directory fsync'd. The error names the file.
pub fn write_atomically(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), String> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes.as_ref())?;
        f.sync_all()
    });
    written.map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        flightfile::sync_dir(dir);
    }
    Ok(())
}

/// Parses the bytes of a flight log file: every intact frame, the damaged
/// ranges read past, where a torn tail begins (for tools and tests).
pub fn parse_flight_log(buf: &[u8]) -> Result<Contents, String> {
    flightfile::parse(buf).map_err(|e| e.to_string())
}

/// The frame kind of a fit in `fits.log`.
const FIT_KIND: u8 = 1;

/// Version of the store layout (`store.json`, index contents).
pub const SCHEMA: u32 = 1;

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

/// A Unix time in ms as `YYYY-MM-DD HH:MM:SS` (UTC).
pub fn utc_text(ms: u64) -> String {
    let s = ms / 1000;
    let (days, rem) = (s / 86_400, s % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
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
        match lock.try_lock() {
            // Whatever an earlier holder recorded there is stale now.
            Ok(()) => lock.set_len(0).map_err(not_writable)?,
            Err(std::fs::TryLockError::WouldBlock) => return Err(StoreError::Busy { dir }),
            Err(std::fs::TryLockError::Error(e)) => return Err(not_writable(e)),
        }
        check_schema(&dir)?;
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

    /// Brings the index in line with the flight files, repairing torn or unclosed flights.
    fn reconcile(&mut self, report: &mut OpenReport) -> Result<(), StoreError> {
        let known: std::collections::HashMap<u64, FlightMeta> =
            self.index.flights()?.into_iter().map(|m| (m.id, m)).collect();
        let dir = self.flights_dir();
        let mut on_disk = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let entry = entry.map_err(io(&dir))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let id = name.strip_suffix(".log").and_then(|s| s.parse::<u64>().ok());
            match id {
                Some(id) => on_disk.push((id, entry.path())),
                None => report.skipped.push(name),
            }
        }
        on_disk.sort();
        self.max_id_on_disk = on_disk.last().map_or(0, |(id, _)| *id);
        for (id, path) in &on_disk {
            let len = match std::fs::metadata(path) {
                Ok(m) => m.len(),
                Err(e) => {
                    self.set_unreadable(report, path, format!("cannot read it: {e}"));
                    continue;
                }
            };
            if let Some(m) = known.get(id)
                && m.totals.is_some()
                && m.bytes == len
            {
                report.flights += 1;
                if !m.damaged.is_empty() {
                    report.damaged.push(*id);
                }
                continue;
            }
            match self.repair(*id, path, report) {
                Ok(Some(meta)) => {
                    if !meta.damaged.is_empty() {
                        report.damaged.push(*id);
                    }
                    self.index.put_flight(&meta)?;
                    report.flights += 1;
                }
                Ok(None) => {}
                Err(reason) => self.set_unreadable(report, path, reason),
            }
        }
        for id in known.keys() {
            let readable = on_disk.iter().any(|(d, _)| d == id)
                && !self.unreadable.iter().any(|u| u.file.ends_with(flight_name(*id)));
            if !readable {
                self.index.remove_flight(*id)?;
            }
        }
        self.reconcile_fits(report)?;
        Ok(())
    }

    fn set_unreadable(&mut self, report: &mut OpenReport, path: &Path, reason: String) {
        let u = Unreadable { file: path.to_path_buf(), reason };
        report.unreadable.push(u.clone());
        self.unreadable.push(u);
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

    /// Keeps the bytes of a torn tail aside (`torn/<file>.<offset>`), then
    /// cuts the file back to its last intact frame. Nothing is cut unless
    /// the bytes were kept.
    fn cut_torn_tail(
        &self,
        path: &Path,
        valid_end: u64,
        report: &mut OpenReport,
    ) -> Result<(), String> {
        let buf = std::fs::read(path).map_err(|e| format!("cannot read it: {e}"))?;
        let tail = buf.get(valid_end as usize..).unwrap_or_default();
        if tail.is_empty() {
            return Ok(());
        }
        let name = path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy());
        let aside_dir = self.cfg.dir.join("torn");
        let aside = aside_dir.join(format!("{name}.{valid_end}"));
        std::fs::create_dir_all(&aside_dir)
            .and_then(|_| std::fs::write(&aside, tail))
            .and_then(|_| File::open(&aside)?.sync_all())
            .map_err(|e| format!("cannot keep its torn tail in {}: {e}", aside.display()))?;
        flightfile::sync_dir(&aside_dir);
        File::options()
            .write(true)
            .open(path)
            .and_then(|f| {
                f.set_len(valid_end)?;
                f.sync_all()
            })
            .map_err(|e| format!("cannot cut its torn tail: {e}"))?;
        report.truncated_bytes += tail.len() as u64;
        report.torn_kept.push(aside);
        Ok(())
    }

    /// Reads one flight file, cuts a torn tail (kept aside), closes it if it
    /// was left open. `Err` says why the file cannot be read (it is then
    /// left untouched); repairs that cannot be written become warnings.
    fn repair(
        &self,
        id: u64,
        path: &Path,
        report: &mut OpenReport,
    ) -> Result<Option<FlightMeta>, String> {
        let c = flightfile::read(path).map_err(|e| e.to_string())?;
        let mut meta = match c.meta.clone() {
            Some(m) => m,
            // Torn before its first frame was written: it never held a sample.
            None if c.samples.is_empty() && c.file_len <= flightfile::HEADER as u64 => {
                std::fs::remove_file(path).map_err(|e| format!("cannot remove it: {e}"))?;
                return Ok(None);
            }
            None if c.samples.is_empty() && c.close.is_none() => {
                return Err("its opening record is damaged and it holds no samples".into());
            }
            // The opening record is damaged but the flight is there: its
            // start is worked out from its samples, its planning model is lost.
            None => FlightMeta {
                id,
                started_unix_ms: c.close.as_ref().map_or(0, |x| {
                    x.ended_unix_ms.saturating_sub((x.totals.duration_s * 1000.0) as u64)
                }),
                ended_unix_ms: None,
                model: EnergyModel::PAPER,
                totals: None,
                recovered: false,
                bytes: 0,
                note: "(opening record damaged: planning model unknown)".into(),
                autopilot_totals: None,
                comparison: None,
                ended: None,
                damaged: Vec::new(),
            },
        };
        if c.valid_end < c.file_len
            && let Err(e) = self.cut_torn_tail(path, c.valid_end, report)
        {
            report.warnings.push(format!("{}: {e}", path.display()));
        }
        meta.id = id;
        meta.damaged = c.damaged.clone();
        let len_now = std::fs::metadata(path).map_or(c.file_len, |m| m.len());
        let close = match c.close {
            Some(close) => close,
            None if self.cfg.keep_open == Some(id) => {
                report.kept_open = Some(id);
                meta.bytes = len_now;
                return Ok(Some(meta));
            }
            None => {
                let close = CloseRecord::from_samples(
                    &c.samples,
                    &c.autopilot_samples,
                    unix_ms(),
                    true,
                    Some(
                        "interrupted (closed from its samples when the store was next opened)"
                            .into(),
                    ),
                );
                match append_close(path, &close) {
                    Ok(()) => report.recovered.push(id),
                    Err(e) => report.warnings.push(format!(
                        "{}: cannot write its closing record ({e}); closed in the index only",
                        path.display()
                    )),
                }
                close
            }
        };
        meta.apply_close(&close);
        meta.bytes = std::fs::metadata(path).map_or(len_now, |m| m.len());
        Ok(Some(meta))
    }

    fn fits_path(&self) -> PathBuf {
        self.cfg.dir.join("fits.log")
    }

    fn reconcile_fits(&self, report: &mut OpenReport) -> Result<(), StoreError> {
        let (from_file, damaged, valid_end, len) = self.read_fits_file()?;
        report.fits_damaged = damaged;
        if valid_end < len {
            let path = self.fits_path();
            if let Err(e) = self.cut_torn_tail(&path, valid_end, report) {
                report.warnings.push(format!("{}: {e}", path.display()));
            }
        }
        if self.index.fits()?.len() != from_file.len() {
            self.index.clear_fits()?;
            for (seq, f) in from_file.iter().enumerate() {
                self.index.put_fit(seq as u64, f)?;
            }
        }
        Ok(())
    }

    /// The fit history as in `fits.log`: every intact fit, the damaged
    /// ranges read past, where intact data ends, and the file's length.
    fn read_fits_file(&self) -> Result<(Vec<FitRecord>, Vec<Damage>, u64, u64), StoreError> {
        let path = self.fits_path();
        let buf = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok((Vec::new(), Vec::new(), 0, 0));
            }
            Err(e) => return Err(StoreError::Io { path, source: e }),
        };
        let scan = frame::scan(&buf, 0, |k| k == FIT_KIND);
        let fits =
            scan.frames.iter().filter_map(|f| serde_json::from_slice(f.payload).ok()).collect();
        Ok((fits, scan.damaged, scan.valid_end as u64, buf.len() as u64))
    }

    /// Appends a fit to the history.
    pub fn record_fit(&self, fit: &FitRecord) -> Result<(), StoreError> {
        let path = self.fits_path();
        let seq = self.index.fits()?.len() as u64;
        let mut buf = Vec::new();
        frame::encode(
            FIT_KIND,
            &serde_json::to_vec(fit).map_err(|e| StoreError::Index(e.to_string()))?,
            &mut buf,
        );
        let mut f = File::options().create(true).append(true).open(&path).map_err(io(&path))?;
        f.write_all(&buf).map_err(io(&path))?;
        f.sync_data().map_err(io(&path))?;
        self.index.put_fit(seq, fit)
    }

    /// The fit history, oldest first.
    pub fn fits(&self) -> Result<Vec<FitRecord>, StoreError> {
        self.index.fits()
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

    /// The fit history file as it is on disk (empty when no fit was made yet).
    pub fn fits_log_bytes(&self) -> Result<Vec<u8>, StoreError> {
        let path = self.fits_path();
        match std::fs::read(&path) {
            Ok(b) => Ok(b),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(StoreError::Io { path, source: e }),
        }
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

    /// Deletes oldest flights until a new one fits the retention limits.
    fn enforce_retention(&self) -> Result<Vec<u64>, StoreError> {
        let mut flights = self.flights()?;
        flights.sort_by_key(|m| m.id);
        let mut deleted = Vec::new();
        loop {
            let count = flights.len();
            let bytes: u64 = flights.iter().map(|m| m.bytes).sum();
            let over_count = self.cfg.max_flights.is_some_and(|n| count + 1 > n.max(1));
            let over_bytes = self.cfg.max_bytes.is_some_and(|b| bytes > b);
            if !(over_count || over_bytes) || flights.is_empty() {
                break;
            }
            let old = flights.remove(0);
            if old.totals.is_none() {
                // Never the flight being carried on.
                continue;
            }
            let path = self.flight_path(old.id);
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(StoreError::Io { path, source: e }),
            }
            self.index.remove_flight(old.id)?;
            deleted.push(old.id);
        }
        Ok(deleted)
    }

    /// Opens a new flight (retention applied first); samples go to the returned writer.
    pub fn begin_flight(&self, model: EnergyModel, note: &str) -> Result<FlightWriter, StoreError> {
        self.enforce_retention()?;
        let newest = self.flights()?.iter().map(|m| m.id).max().unwrap_or(0);
        let id = newest.max(self.max_id_on_disk) + 1;
        let meta = FlightMeta {
            id,
            started_unix_ms: unix_ms(),
            ended_unix_ms: None,
            model,
            totals: None,
            recovered: false,
            bytes: 0,
            note: note.to_string(),
            autopilot_totals: None,
            comparison: None,
            ended: None,
            damaged: Vec::new(),
        };
        let path = self.flight_path(id);
        let file = flightfile::create(&path, &meta).map_err(io(&path))?;
        let good_len = file.metadata().map_err(io(&path))?.len();
        let mut m = meta.clone();
        m.bytes = good_len;
        self.index.put_flight(&m)?;
        Ok(FlightWriter {
            meta,
            path,
            file,
            good_len,
            buf: Vec::with_capacity(1024),
            autopilot_buf: Vec::new(),
            pending: Vec::new(),
            totals: Totals::default(),
            last_flush_us: 0,
            flush_us: self.cfg.flush_interval.as_micros().max(1) as u64,
            dropped: 0,
            shift_us: 0,
            last_written_us: 0,
        })
    }

    pub fn flush_index(&self) -> Result<(), StoreError> {
        self.index.flush()
    }

    /// Carries on with a flight that was left open: appends to its file,
    /// totals rebuilt from its samples. Times written from now on are
    /// shifted by `shift_us` (the new process's clock started again), so the
    /// flight's time goes on from where it was.
    pub fn resume_flight(&self, id: u64, shift_us: i64) -> Result<FlightWriter, StoreError> {
        let path = self.flight_path(id);
        let c = flightfile::read(&path)
            .map_err(|e| StoreError::Corrupt { path: path.clone(), msg: e.to_string() })?;
        if c.close.is_some() {
            return Err(StoreError::Corrupt { path, msg: "the flight is already closed".into() });
        }
        let meta = c.meta.clone().ok_or_else(|| StoreError::Corrupt {
            path: path.clone(),
            msg: "no opening record".into(),
        })?;
        let file = File::options().append(true).open(&path).map_err(io(&path))?;
        let good_len = file.metadata().map_err(io(&path))?.len();
        let last = c.samples.last().map_or(0, |s| s.t_us);
        Ok(FlightWriter {
            meta,
            path,
            file,
            good_len,
            buf: Vec::with_capacity(1024),
            autopilot_buf: Vec::new(),
            pending: Vec::new(),
            totals: Totals::of(&c.samples),
            last_flush_us: last,
            flush_us: self.cfg.flush_interval.as_micros().max(1) as u64,
            dropped: 0,
            shift_us,
            last_written_us: last,
        })
    }

    /// The time (µs, as written) of a flight's last sample.
    pub fn last_sample_us(&self, id: u64) -> Result<Option<u64>, StoreError> {
        let path = self.flight_path(id);
        let c = flightfile::read(&path)
            .map_err(|e| StoreError::Corrupt { path: path.clone(), msg: e.to_string() })?;
        Ok(c.samples.last().map(|s| s.t_us))
    }

    /// Closes a flight left open that will not be carried on, from its samples.
    pub fn close_interrupted(&self, id: u64, ended: &str) -> Result<FlightMeta, StoreError> {
        let path = self.flight_path(id);
        let c = flightfile::read(&path)
            .map_err(|e| StoreError::Corrupt { path: path.clone(), msg: e.to_string() })?;
        let mut meta = c.meta.clone().ok_or_else(|| StoreError::Corrupt {
            path: path.clone(),
            msg: "no opening record".into(),
        })?;
        let close = match c.close {
            Some(close) => close,
            None => {
                let close = CloseRecord::from_samples(
                    &c.samples,
                    &c.autopilot_samples,
                    unix_ms(),
                    true,
                    Some(ended.to_string()),
                );
                append_close(&path, &close).map_err(io(&path))?;
                close
            }
        };
        meta.damaged = c.damaged;
        meta.id = id;
        meta.apply_close(&close);
        meta.bytes = std::fs::metadata(&path).map_err(io(&path))?.len();
        self.index.put_flight(&meta)?;
        self.index.flush()?;
        Ok(meta)
    }
}

/// Appends a closing record to a flight file, durably.
fn append_close(path: &Path, close: &CloseRecord) -> std::io::Result<()> {
    let mut buf = Vec::new();
    frame::encode(
        kind::CLOSE,
        &serde_json::to_vec(close).map_err(std::io::Error::other)?,
        &mut buf,
    );
    let mut f = File::options().append(true).open(path)?;
    f.write_all(&buf)?;
    f.sync_data()
}

fn check_schema(dir: &Path) -> Result<(), StoreError> {
    let path = dir.join("store.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let f: StoreFile = serde_json::from_str(&text).map_err(|e| StoreError::Corrupt {
                path: path.clone(),
                msg: format!("not a store description: {e}"),
            })?;
            if f.schema > SCHEMA {
                return Err(StoreError::Newer {
                    what: format!("the store {}", dir.display()),
                    found: f.schema,
                    supported: SCHEMA,
                });
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let text = serde_json::to_string(&StoreFile { schema: SCHEMA })
                .map_err(|e| StoreError::Index(e.to_string()))?;
            write_atomically(&path, &(text + "\n"))
                .map_err(|msg| StoreError::Corrupt { path: path.clone(), msg })
        }
        Err(e) => Err(StoreError::Io { path, source: e }),
    }
}

/// Appends one flight. Samples are buffered and written as one frame (then
/// fdatasync'd) every flush interval of flight time; a write that fails (a
/// full disk) is cut back to the last whole frame and retried at the next
/// flush, so the file never holds a torn frame in its middle.
pub struct FlightWriter {
    meta: FlightMeta,
    path: PathBuf,
    file: File,
    good_len: u64,
    buf: Vec<SampleRecord>,
    pending: Vec<u8>,
    /// The autopilot's battery samples not yet written.
    autopilot_buf: Vec<SampleRecord>,
    totals: Totals,
    last_flush_us: u64,
    flush_us: u64,
    dropped: u64,
    /// Added to every time written (a flight carried on by a new process).
    shift_us: i64,
    /// The newest sample time written (shifted).
    last_written_us: u64,
}

/// Most bytes kept in memory while the disk refuses writes (≈ 9 min at 860 Hz).
const MAX_PENDING: usize = 8 << 20;

impl FlightWriter {
    pub fn id(&self) -> u64 {
        self.meta.id
    }

    /// Totals of everything pushed so far.
    pub fn totals(&self) -> &Totals {
        &self.totals
    }

    /// Samples dropped because the disk refused them for too long.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// This process's time `t_us` as the flight's time (shifted).
    fn shifted(&self, t_us: u64) -> u64 {
        (t_us as i64).saturating_add(self.shift_us).max(0) as u64
    }

    /// Adds a sample (time-ordered); writes a batch when one is due.
    pub fn push(&mut self, mut s: SampleRecord) -> Result<(), StoreError> {
        s.t_us = self.shifted(s.t_us);
        if s.t_us < self.last_written_us && self.totals.samples > 0 {
            // Never behind the flight's time (a flight carried on after a restart).
            return Ok(());
        }
        self.last_written_us = s.t_us;
        if let Some(last) = self.buf.last()
            && (s.t_us < last.t_us || s.t_us - last.t_us > u64::from(u32::MAX))
        {
            self.flush()?;
        }
        self.totals.add(&s);
        self.buf.push(s);
        if s.t_us.saturating_sub(self.last_flush_us) >= self.flush_us || self.buf.len() >= 16_384 {
            self.last_flush_us = s.t_us;
            self.flush()?;
        }
        Ok(())
    }

    /// Adds a sample of the autopilot's battery monitor to the series kept
    /// beside the samples used (written with the next batch).
    pub fn push_autopilot(&mut self, mut s: SampleRecord) {
        s.t_us = self.shifted(s.t_us);
        if self.autopilot_buf.last().is_some_and(|l| s.t_us <= l.t_us) {
            return;
        }
        self.autopilot_buf.push(s);
    }

    /// Records a segment (written at once).
    pub fn push_segment(&mut self, seg: &SegmentRecord) -> Result<(), StoreError> {
        self.stage_samples();
        let mut seg = seg.clone();
        seg.t_start_us = self.shifted(seg.t_start_us);
        seg.t_end_us = self.shifted(seg.t_end_us);
        let json = serde_json::to_vec(&seg).map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::SEGMENT, &json, &mut self.pending);
        self.write_pending()
    }

    /// Notes a stretch without samples (sensor fault).
    pub fn mark_gap(&mut self, t_us: u64, reason: &str) -> Result<(), StoreError> {
        self.stage_samples();
        let t_us = self.shifted(t_us);
        let json = serde_json::to_vec(&GapRecord { t_us, reason: reason.to_string() })
            .map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::GAP, &json, &mut self.pending);
        self.write_pending()
    }

    fn stage_samples(&mut self) {
        if !self.buf.is_empty() {
            let mut payload = Vec::with_capacity(12 + self.buf.len() * SAMPLE_BYTES);
            record::encode_samples(&self.buf, &mut payload);
            frame::encode(kind::SAMPLES, &payload, &mut self.pending);
            self.buf.clear();
        }
        if !self.autopilot_buf.is_empty() {
            let mut payload = Vec::with_capacity(12 + self.autopilot_buf.len() * SAMPLE_BYTES);
            record::encode_samples(&self.autopilot_buf, &mut payload);
            frame::encode(kind::AUTOPILOT_SAMPLES, &payload, &mut self.pending);
            self.autopilot_buf.clear();
        }
    }

    /// Writes buffered samples and makes them durable.
    pub fn flush(&mut self) -> Result<(), StoreError> {
        self.stage_samples();
        self.write_pending()
    }

    fn write_pending(&mut self) -> Result<(), StoreError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let result = self.file.write_all(&self.pending).and_then(|_| self.file.sync_data());
        match result {
            Ok(()) => {
                self.good_len += self.pending.len() as u64;
                self.pending.clear();
                Ok(())
            }
            Err(e) => {
                // Cut any partial frame so later appends stay readable.
                let _ = self.file.set_len(self.good_len);
                if self.pending.len() > MAX_PENDING {
                    self.dropped += (self.pending.len() / SAMPLE_BYTES) as u64;
                    self.pending.clear();
                }
                Err(StoreError::Io { path: self.path.clone(), source: e })
            }
        }
    }

    /// Writes the remaining samples and the closing totals; updates the index.
    pub fn close(self, store: &Store) -> Result<FlightMeta, StoreError> {
        self.close_as(store, None)
    }

    /// [`FlightWriter::close`], saying how the flight ended. The autopilot's
    /// totals and the comparison of both sources are worked out from the
    /// file itself, as a recovery would.
    pub fn close_as(
        mut self,
        store: &Store,
        ended: Option<&str>,
    ) -> Result<FlightMeta, StoreError> {
        self.flush()?;
        let c = flightfile::read(&self.path)
            .map_err(|e| StoreError::Corrupt { path: self.path.clone(), msg: e.to_string() })?;
        let mut close = CloseRecord::from_samples(
            &c.samples,
            &c.autopilot_samples,
            unix_ms(),
            false,
            ended.map(str::to_string),
        );
        // The live integral is the one reported: the same arithmetic, one definition.
        close.totals = self.totals;
        let json = serde_json::to_vec(&close).map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::CLOSE, &json, &mut self.pending);
        self.write_pending()?;
        let mut meta = self.meta.clone();
        meta.apply_close(&close);
        meta.bytes = self.good_len;
        store.index.put_flight(&meta)?;
        store.index.flush()?;
        Ok(meta)
    }
}
