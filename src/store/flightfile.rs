//! One flight's log file: an 12-byte header (`EECPPLOG`, format version)
//! then CRC frames — the flight's opening metadata, sample batches (the
//! samples the flight's energy is integrated from, whichever source they
//! came from), the autopilot's own battery samples beside them, segments,
//! gap notes and, when it ended cleanly, its closing totals. Only ever
//! appended to; the file alone is enough to rebuild the flight.
//!
//! Format 2 added autopilot-sourced samples (flag `AUTOPILOT`, another
//! current scale) and the autopilot series: format 1 readers would misread
//! them, so they refuse the file instead.

use super::frame;
use super::record::{
    FlightMeta, SampleRecord, SegmentRecord, SourceComparison, Totals, compare_sources,
    decode_samples,
};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"EECPPLOG";
/// Version of the file layout this build writes (and the newest it reads).
pub const FORMAT: u32 = 2;
pub const HEADER: usize = 12;

pub mod kind {
    pub const OPEN: u8 = 1;
    pub const SAMPLES: u8 = 2;
    pub const SEGMENT: u8 = 3;
    pub const GAP: u8 = 4;
    pub const CLOSE: u8 = 5;
    /// The autopilot's battery samples, recorded beside the samples used.
    pub const AUTOPILOT_SAMPLES: u8 = 6;
}

/// A stretch without samples and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GapRecord {
    pub t_us: u64,
    pub reason: String,
}

/// How a flight ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CloseRecord {
    pub ended_unix_ms: u64,
    pub totals: Totals,
    pub recovered: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot_totals: Option<Totals>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comparison: Option<SourceComparison>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
}

impl CloseRecord {
    /// The closing record of a flight's contents: totals of the samples
    /// used and of the autopilot's series, and both sources compared.
    pub fn from_samples(
        samples: &[SampleRecord],
        autopilot: &[SampleRecord],
        ended_unix_ms: u64,
        recovered: bool,
        ended: Option<String>,
    ) -> CloseRecord {
        let totals = Totals::of(samples);
        let autopilot_totals = (!autopilot.is_empty()).then(|| Totals::of(autopilot));
        CloseRecord {
            ended_unix_ms,
            totals,
            recovered,
            autopilot_totals,
            comparison: compare_sources(samples, autopilot),
            ended,
        }
    }
}

/// Everything intact in a flight file.
#[derive(Clone, Debug, Default)]
pub struct Contents {
    pub meta: Option<FlightMeta>,
    pub samples: Vec<SampleRecord>,
    /// The autopilot's battery series (format 2).
    pub autopilot_samples: Vec<SampleRecord>,
    pub segments: Vec<SegmentRecord>,
    pub gaps: Vec<GapRecord>,
    pub close: Option<CloseRecord>,
    /// Where intact data ends; bytes after it are a torn tail.
    pub valid_end: u64,
    pub file_len: u64,
    /// Frames with a good checksum whose contents could not be decoded (skipped, kept on disk).
    pub bad_frames: u32,
    /// Damaged byte ranges with intact frames after them (read past, kept
    /// on disk); a damaged header is the range from 0.
    pub damaged: Vec<frame::Damage>,
}

/// Frame kinds a reader resynchronises on after damage.
fn known_kind(k: u8) -> bool {
    (kind::OPEN..=kind::AUTOPILOT_SAMPLES).contains(&k)
}

/// Why a flight file cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not an eecpp flight log (bad header)")]
    NotALog,
    #[error(
        "written by a newer eecpp (log format {0}; this build reads format {FORMAT}): upgrade eecpp to read it"
    )]
    Newer(u32),
}

/// Starts a flight file with its header and opening frame, durably.
pub fn create(path: &Path, meta: &FlightMeta) -> std::io::Result<File> {
    let mut buf = Vec::with_capacity(256);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&FORMAT.to_le_bytes());
    let json = serde_json::to_vec(meta).map_err(std::io::Error::other)?;
    frame::encode(kind::OPEN, &json, &mut buf);
    let mut f = File::options().create_new(true).append(true).open(path)?;
    f.write_all(&buf)?;
    f.sync_all()?;
    if let Some(dir) = path.parent() {
        sync_dir(dir);
    }
    Ok(f)
}

/// Makes a new directory entry durable (best effort: not every filesystem allows it).
pub fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Reads every intact frame of a flight file.
pub fn read(path: &Path) -> Result<Contents, FileError> {
    let buf = std::fs::read(path)?;
    parse(&buf)
}

/// Parses flight file bytes (see [`read`]).
pub fn parse(buf: &[u8]) -> Result<Contents, FileError> {
    let mut c = Contents { file_len: buf.len() as u64, ..Contents::default() };
    if buf.len() < HEADER {
        // A file torn before its header was complete holds nothing yet.
        if MAGIC.starts_with(&buf[..buf.len().min(8)]) {
            return Ok(c);
        }
        return Err(FileError::NotALog);
    }
    let start = if &buf[..8] != MAGIC {
        // A destroyed header: the frames may still be there. Without an
        // opening frame it is not a flight log.
        let s = frame::scan(buf, 0, known_kind);
        if !s.frames.iter().any(|f| f.kind == kind::OPEN) {
            return Err(FileError::NotALog);
        }
        0
    } else {
        let version = u32::from_le_bytes([buf[8], buf[9], buf[10], buf[11]]);
        if version > FORMAT && version < 256 {
            return Err(FileError::Newer(version));
        }
        if version == 0 || version > FORMAT {
            // No build wrote that: a damaged version field.
            c.damaged.push(frame::Damage { start: 8, end: HEADER as u64 });
        }
        HEADER
    };
    let scan = frame::scan(buf, start, known_kind);
    c.valid_end = scan.valid_end as u64;
    c.damaged.extend(scan.damaged);
    let frames = scan.frames;
    for f in frames {
        let ok = match f.kind {
            kind::OPEN => serde_json::from_slice(f.payload).map(|m| c.meta = Some(m)).is_ok(),
            kind::SAMPLES => decode_samples(f.payload, &mut c.samples).is_some(),
            kind::AUTOPILOT_SAMPLES => {
                decode_samples(f.payload, &mut c.autopilot_samples).is_some()
            }
            kind::SEGMENT => serde_json::from_slice(f.payload).map(|s| c.segments.push(s)).is_ok(),
            kind::GAP => serde_json::from_slice(f.payload).map(|g| c.gaps.push(g)).is_ok(),
            kind::CLOSE => serde_json::from_slice(f.payload).map(|x| c.close = Some(x)).is_ok(),
            // Frames of kinds added by later builds are skipped.
            _ => true,
        };
        if !ok {
            // A good checksum over contents we cannot decode is not a torn
            // write: skip it, but never truncate data after it.
            c.bad_frames += 1;
        }
    }
    Ok(c)
}
