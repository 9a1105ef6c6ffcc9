//! Opening a store after a crash or damage: the index brought in line with
//! the flight files, torn tails kept aside and cut, unclosed flights closed
//! from their samples, unreadable files listed and left alone, `fits.log`
//! read past damage, and the store's schema checked.

use super::lifecycle::append_close;
use super::*;

impl Store {
    /// Brings the index in line with the flight files, repairing torn or unclosed flights.
    pub(super) fn reconcile(&mut self, report: &mut OpenReport) -> Result<(), StoreError> {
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

    pub(super) fn set_unreadable(&mut self, report: &mut OpenReport, path: &Path, reason: String) {
        let u = Unreadable { file: path.to_path_buf(), reason };
        report.unreadable.push(u.clone());
        self.unreadable.push(u);
    }

    /// Keeps the bytes of a torn tail aside (`torn/<file>.<offset>`), then
    /// cuts the file back to its last intact frame. Nothing is cut unless
    /// the bytes were kept.
    pub(super) fn cut_torn_tail(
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
    pub(super) fn repair(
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

    pub(super) fn reconcile_fits(&self, report: &mut OpenReport) -> Result<(), StoreError> {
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
}

pub(super) fn check_schema(dir: &Path) -> Result<(), StoreError> {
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
