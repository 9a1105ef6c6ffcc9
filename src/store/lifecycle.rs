//! A flight's life in the store: begun (with retention applied first),
//! resumed after a restart, or closed after an interruption from its
//! samples; the flight file is written first, the index after.

use super::flightfile::{self, kind};
use super::frame;
use super::{CloseRecord, FlightMeta, FlightWriter, Store, StoreError, Totals, io, unix_ms};
use crate::energy::EnergyModel;
use std::fs::File;
use std::io::Write;
use std::path::Path;

impl Store {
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
        Ok(FlightWriter::open(meta, path, file, good_len, self.flush_us()))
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
        let mut w = FlightWriter::open(meta, path, file, good_len, self.flush_us());
        w.totals = Totals::of(&c.samples);
        (w.last_flush_us, w.last_written_us, w.shift_us) = (last, last, shift_us);
        Ok(w)
    }

    fn flush_us(&self) -> u64 {
        self.cfg.flush_interval.as_micros().max(1) as u64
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
pub(super) fn append_close(path: &Path, close: &CloseRecord) -> std::io::Result<()> {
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
