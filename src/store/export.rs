//! Pulling logs out: samples and segments as CSV (the `csv` crate) or JSON
//! lines, with power and cumulative energy computed exactly as the live
//! totals are. Both time their rows in seconds on one clock (`t_s`,
//! `t_start_s`, `t_end_s`): the daemon's, from its start (or the
//! autopilot's boot clock with `link.clock = "autopilot"`), continued
//! across a daemon restart within a flight.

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

/// One leg as exported and read back (what `calibrate fit` does through
/// the API): times in seconds on the same clock as the samples' `t_s`.
#[derive(Serialize, serde::Deserialize)]
struct SegmentRow {
    seq: u32,
    t_start_s: f64,
    t_end_s: f64,
    energy_kj: f64,
    distance_m: f64,
    turn_deg: f64,
    speed_m_s: f64,
    tag: String,
    source: String,
    climb_m: Option<f64>,
}

fn segment_row(s: &SegmentRecord) -> SegmentRow {
    SegmentRow {
        seq: s.seq,
        t_start_s: s.t_start_us as f64 / 1e6,
        t_end_s: s.t_end_us as f64 / 1e6,
        energy_kj: s.energy_kj,
        distance_m: s.distance_m,
        turn_deg: s.turn_deg,
        speed_m_s: s.speed_m_s,
        tag: s.tag.clone().unwrap_or_default(),
        source: s.source.unwrap_or(super::EnergySource::Ads1115).name().to_string(),
        climb_m: s.climb_m,
    }
}

/// Reads legs written by [`segments_csv`]; the error names the row.
pub fn read_segments_csv(text: &str) -> Result<Vec<SegmentRecord>, String> {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    r.deserialize::<SegmentRow>()
        .enumerate()
        .map(|(k, row)| {
            let row = row.map_err(|e| format!("segments CSV row {}: {e}", k + 1))?;
            let source = match row.source.as_str() {
                "ads1115" => super::EnergySource::Ads1115,
                "autopilot" => super::EnergySource::Autopilot,
                other => {
                    return Err(format!(
                        "segments CSV row {}: source '{other}' is not ads1115 or autopilot",
                        k + 1
                    ));
                }
            };
            Ok(SegmentRecord {
                seq: row.seq,
                t_start_us: (row.t_start_s * 1e6).round() as u64,
                t_end_us: (row.t_end_s * 1e6).round() as u64,
                energy_kj: row.energy_kj,
                distance_m: row.distance_m,
                turn_deg: row.turn_deg,
                speed_m_s: row.speed_m_s,
                tag: (!row.tag.is_empty()).then_some(row.tag),
                source: Some(source),
                climb_m: row.climb_m,
            })
        })
        .collect()
}

/// Segments as CSV with a header row.
pub fn segments_csv<W: Write>(segments: &[SegmentRecord], out: W) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(out);
    for s in segments {
        w.serialize(segment_row(s))?;
    }
    w.flush()?;
    Ok(())
}

/// Segments as JSON lines.
pub fn segments_jsonl<W: Write>(segments: &[SegmentRecord], mut out: W) -> std::io::Result<()> {
    for s in segments {
        serde_json::to_writer(&mut out, &segment_row(s))?;
        out.write_all(b"\n")?;
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_round_trip_through_csv_in_seconds() {
        let legs = vec![
            SegmentRecord {
                seq: 3,
                t_start_us: 12_345_678,
                t_end_us: 19_000_001,
                energy_kj: 1.25,
                distance_m: 40.0,
                turn_deg: 90.0,
                speed_m_s: 5.0,
                tag: Some("turn-90".into()),
                source: Some(crate::store::EnergySource::Autopilot),
                climb_m: None,
            },
            SegmentRecord {
                seq: 4,
                t_start_us: 19_000_001,
                t_end_us: 25_000_000,
                energy_kj: 2.5,
                distance_m: 0.0,
                turn_deg: 0.0,
                speed_m_s: 0.0,
                tag: None,
                source: Some(crate::store::EnergySource::Ads1115),
                climb_m: Some(10.0),
            },
        ];
        let mut out = Vec::new();
        segments_csv(&legs, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.starts_with("seq,t_start_s,t_end_s,energy_kj,distance_m,turn_deg,speed_m_s,tag,source,climb_m\n3,12.345678,19.000001,"),
            "{text}"
        );
        assert_eq!(read_segments_csv(&text).unwrap(), legs);
        let bad = text.replace("autopilot", "battery");
        assert!(read_segments_csv(&bad).unwrap_err().contains("row 1"));
    }
}
