//! Reading user files with a size limit, so a wrong path (`/dev/zero`, a
//! video, a disk image) is refused with a clear message instead of eating
//! memory until the process is killed.

use std::io::Read as _;
use std::path::Path;

/// Area files (ASCII maps, GeoJSON, QGroundControl plans): 64 MiB.
pub const AREA_BYTES: u64 = 64 << 20;
/// Missions, leg tables and assignments: 64 MiB.
pub const PLAN_BYTES: u64 = 64 << 20;
/// Configuration files: 1 MiB.
pub const CONFIG_BYTES: u64 = 1 << 20;

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error(
        "it is larger than {limit} bytes, more than any file of this kind should be (is it the right file?)"
    )]
    TooLarge { limit: u64 },
    #[error("it is not UTF-8 text (byte {at})")]
    NotText { at: usize },
}

/// Reads at most `limit` bytes of text from `path`.
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    let f = std::fs::File::open(path)?;
    let mut buf = Vec::new();
    f.take(limit + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    String::from_utf8(buf).map_err(|e| ReadError::NotText { at: e.utf8_error().valid_up_to() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_is_refused_at_the_limit() {
        let e = read_text(Path::new("/dev/zero"), 1000).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { limit: 1000 }), "{e}");
        let e = read_text(Path::new("/nonexistent/x"), 1000).unwrap_err();
        assert!(e.to_string().contains("No such file"), "{e}");
    }
}
