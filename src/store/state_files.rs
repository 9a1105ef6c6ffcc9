//! Small files beside the store (zero offsets, `calibration.json`, a sent
//! assignment) written so that a power cut leaves the old or the new one,
//! and the UTC time text the store's listings use.

use super::flightfile;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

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
