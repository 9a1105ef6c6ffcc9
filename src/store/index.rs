//! The index of the energy log, on `sled`: flight metadata, segment and fit
//! summaries, the schema version. It only ever holds what the append-only
//! files already hold, so a store whose index will not open is rebuilt from
//! the files (sled 0.34 has known reports of stores that do not reopen after
//! an abrupt stop). This is the only file that touches sled.

use super::StoreError;
use super::record::{FitRecord, FlightMeta};
use std::path::Path;

pub struct Index {
    db: sled::Db,
    flights: sled::Tree,
    fits: sled::Tree,
}

fn err(what: &str, e: impl std::fmt::Display) -> StoreError {
    StoreError::Index(format!("{what}: {e}"))
}

impl Index {
    /// Opens (or creates) the index at `path`, flushing in the background every second.
    pub fn open(path: &Path) -> Result<Index, StoreError> {
        let db = sled::Config::new()
            .path(path)
            .flush_every_ms(Some(1000))
            .open()
            .map_err(|e| err("cannot open the index", e))?;
        let flights = db.open_tree("flights").map_err(|e| err("index tree flights", e))?;
        let fits = db.open_tree("fits").map_err(|e| err("index tree fits", e))?;
        Ok(Index { db, flights, fits })
    }

    pub fn schema(&self) -> Result<Option<u32>, StoreError> {
        let v = self.db.get("schema").map_err(|e| err("read schema", e))?;
        Ok(v.and_then(|b| <[u8; 4]>::try_from(b.as_ref()).ok()).map(u32::from_le_bytes))
    }

    pub fn set_schema(&self, v: u32) -> Result<(), StoreError> {
        self.db.insert("schema", &v.to_le_bytes()).map_err(|e| err("write schema", e))?;
        Ok(())
    }

    pub fn put_flight(&self, m: &FlightMeta) -> Result<(), StoreError> {
        let v = serde_json::to_vec(m).map_err(|e| err("encode flight", e))?;
        self.flights.insert(m.id.to_be_bytes(), v).map_err(|e| err("write flight", e))?;
        Ok(())
    }

    pub fn remove_flight(&self, id: u64) -> Result<(), StoreError> {
        self.flights.remove(id.to_be_bytes()).map_err(|e| err("remove flight", e))?;
        Ok(())
    }

    /// Flights by id; entries that fail to decode are skipped (the files rebuild them).
    pub fn flights(&self) -> Result<Vec<FlightMeta>, StoreError> {
        let mut out = Vec::new();
        for kv in self.flights.iter() {
            let (_, v) = kv.map_err(|e| err("read flights", e))?;
            if let Ok(m) = serde_json::from_slice::<FlightMeta>(&v) {
                out.push(m);
            }
        }
        Ok(out)
    }

    pub fn put_fit(&self, seq: u64, f: &FitRecord) -> Result<(), StoreError> {
        let v = serde_json::to_vec(f).map_err(|e| err("encode fit", e))?;
        self.fits.insert(seq.to_be_bytes(), v).map_err(|e| err("write fit", e))?;
        Ok(())
    }

    pub fn clear_fits(&self) -> Result<(), StoreError> {
        self.fits.clear().map_err(|e| err("clear fits", e))
    }

    pub fn fits(&self) -> Result<Vec<FitRecord>, StoreError> {
        let mut out = Vec::new();
        for kv in self.fits.iter() {
            let (_, v) = kv.map_err(|e| err("read fits", e))?;
            if let Ok(f) = serde_json::from_slice::<FitRecord>(&v) {
                out.push(f);
            }
        }
        Ok(out)
    }

    pub fn flush(&self) -> Result<(), StoreError> {
        self.db.flush().map_err(|e| err("flush", e))?;
        Ok(())
    }

    /// Bytes the index takes on disk.
    pub fn size_on_disk(&self) -> u64 {
        self.db.size_on_disk().unwrap_or(0)
    }
}
