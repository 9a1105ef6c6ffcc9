//! Pulling logs out: samples and segments as CSV (the `csv` crate) or JSON
//! lines, with power and cumulative energy computed exactly as the live
//! totals are.

use super::record::{SampleRecord, SegmentRecord, Totals};
use serde::Serialize;
use std::io::Write;

#[derive(Serialize)]
struct SampleRow {
    t_s: f64,
    i1_a: f64,
    i2_a: f64,
    i3_a: f64,
    i4_a: f64,
    volts: f64,
    power_w: f64,
    energy_kj: f64,
    saturated: u8,
    volts_measured: bool,
    gap_before: bool,
    /// "ads1115" (i1…i4 the motor currents) or "autopilot" (i1 the pack current).
    source: &'static str,
}

fn rows(samples: &[SampleRecord]) -> impl Iterator<Item = SampleRow> + '_ {
    let mut totals = Totals::default();
    samples.iter().map(move |s| {
        totals.add(s);
        let a = s.amps();
        SampleRow {
            t_s: s.t_us as f64 / 1e6,
            i1_a: a[0],
            i2_a: a[1],
            i3_a: a[2],
            i4_a: a[3],
            volts: s.volts(),
            power_w: s.power_w(),
            energy_kj: totals.energy_kj,
            saturated: s.flags & super::flag::SATURATED_MASK,
            volts_measured: s.flags & super::flag::VOLTS_MEASURED != 0,
            gap_before: s.gap_before(),
            source: s.source().name(),
        }
    })
}

/// Samples as CSV with a header row.
pub fn samples_csv<W: Write>(samples: &[SampleRecord], out: W) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(out);
    for r in rows(samples) {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

/// Samples as JSON lines.
pub fn samples_jsonl<W: Write>(samples: &[SampleRecord], mut out: W) -> std::io::Result<()> {
    for r in rows(samples) {
        serde_json::to_writer(&mut out, &r)?;
        out.write_all(b"\n")?;
    }
    out.flush()
}

/// Segments as CSV with a header row.
pub fn segments_csv<W: Write>(segments: &[SegmentRecord], out: W) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(out);
    for s in segments {
        w.serialize(s)?;
    }
    w.flush()?;
    Ok(())
}

/// Segments as JSON lines.
pub fn segments_jsonl<W: Write>(segments: &[SegmentRecord], mut out: W) -> std::io::Result<()> {
    for s in segments {
        serde_json::to_writer(&mut out, s)?;
        out.write_all(b"\n")?;
    }
    out.flush()
}
