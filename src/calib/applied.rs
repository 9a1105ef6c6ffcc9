//! The calibration a user applied (`eecpp calibrate fit --apply`): a small
//! JSON file next to the energy store, `calibration.json`, that the daemon
//! starts from when it is newer than the last fit it adopted itself, and
//! takes up while running as soon as it is disarmed.
//! Written to a temporary file and renamed, so a reader never sees half.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AppliedCalibration {
    pub lambda_kj_per_m: f64,
    pub gamma_kj_per_deg: f64,
    pub lambda_ci95: f64,
    pub gamma_ci95: f64,
    pub unix_ms: u64,
    pub flights: Vec<u64>,
}

/// Where the applied calibration lives for a store directory (its parent:
/// `/var/lib/eecpp/calibration.json` for `/var/lib/eecpp/store`).
pub fn path_for(store_dir: &Path) -> PathBuf {
    crate::store::beside(store_dir, "calibration.json")
}

impl AppliedCalibration {
    /// Reads the file; `Ok(None)` when there is none.
    pub fn load(path: &Path) -> Result<Option<AppliedCalibration>, String> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let c: AppliedCalibration =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if !(c.lambda_kj_per_m > 0.0 && c.gamma_kj_per_deg > 0.0) {
            return Err(format!(
                "{}: λ = {}, γ = {} are not both positive",
                path.display(),
                c.lambda_kj_per_m,
                c.gamma_kj_per_deg
            ));
        }
        Ok(Some(c))
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let text = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        crate::store::write_atomically(path, &text)
    }
}
