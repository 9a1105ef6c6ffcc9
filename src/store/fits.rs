//! `fits.log`: every refit of λ and γ, appended as CRC frames next to the
//! flight files (the index keeps a copy; the file is the truth).

use super::*;

impl Store {
    pub(super) fn fits_path(&self) -> PathBuf {
        self.cfg.dir.join("fits.log")
    }

    /// The fit history as in `fits.log`: every intact fit, the damaged
    /// ranges read past, where intact data ends, and the file's length.
    pub(super) fn read_fits_file(
        &self,
    ) -> Result<(Vec<FitRecord>, Vec<Damage>, u64, u64), StoreError> {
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

    /// The fit history file as it is on disk (empty when no fit was made yet).
    pub fn fits_log_bytes(&self) -> Result<Vec<u8>, StoreError> {
        let path = self.fits_path();
        match std::fs::read(&path) {
            Ok(b) => Ok(b),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(StoreError::Io { path, source: e }),
        }
    }
}
