//! QGC WPL 110 text missions: a header line, then one tab-separated item per
//! line (seq, current, frame, command, param1–4, lat, lon, alt, autocontinue).
//! Line 0 is the home position.

use super::{Mission, MissionError, MissionItem, cmd, frame};
use crate::area::LatLon;
use std::fmt::Write as _;

/// WPL has no "unset": an unset parameter (NaN) is written as 0, as Mission Planner does.
fn fmt_num(x: f64) -> String {
    if x.is_nan() { "0".to_string() } else { format!("{x}") }
}

/// The mission as QGC WPL 110 text.
pub fn write_wpl(m: &Mission) -> String {
    let mut out = String::from("QGC WPL 110\n");
    let home = MissionItem {
        command: cmd::NAV_WAYPOINT,
        frame: frame::GLOBAL,
        params: [0.0; 4],
        lat: m.home.lat,
        lon: m.home.lon,
        alt: m.home_alt_m,
        autocontinue: true,
    };
    for (seq, it) in std::iter::once(&home).chain(m.items.iter()).enumerate() {
        let _ = writeln!(
            out,
            "{seq}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t{}\t{}",
            u8::from(seq == 0),
            it.frame,
            it.command,
            fmt_num(it.params[0]),
            fmt_num(it.params[1]),
            fmt_num(it.params[2]),
            fmt_num(it.params[3]),
            it.lat,
            it.lon,
            fmt_num(it.alt),
            u8::from(it.autocontinue)
        );
    }
    out
}

/// Reads QGC WPL 110 text; line 0 becomes the home position.
pub fn read_wpl(text: &str) -> Result<Mission, MissionError> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, h)) if h.trim_start().starts_with("QGC WPL") => {}
        _ => {
            return Err(MissionError::new(
                "line 1: not a QGC WPL file (the first line must be \"QGC WPL 110\")",
            ));
        }
    }
    let mut rows: Vec<MissionItem> = Vec::new();
    for (idx, line) in lines {
        let n = idx + 1;
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 12 {
            return Err(MissionError::new(format!(
                "line {n}: {} fields, a WPL item has 12",
                f.len()
            )));
        }
        let num = |i: usize, what: &str| -> Result<f64, MissionError> {
            f[i].parse::<f64>().map_err(|_| {
                MissionError::new(format!("line {n}: {what} '{}' is not a number", f[i]))
            })
        };
        let int = |i: usize, what: &str| -> Result<u64, MissionError> {
            f[i].parse::<u64>().map_err(|_| {
                MissionError::new(format!("line {n}: {what} '{}' is not a whole number", f[i]))
            })
        };
        let seq = int(0, "sequence number")?;
        if seq != rows.len() as u64 {
            return Err(MissionError::new(format!(
                "line {n}: sequence number {seq}, expected {}",
                rows.len()
            )));
        }
        rows.push(MissionItem {
            frame: u8::try_from(int(2, "frame")?)
                .map_err(|_| MissionError::new(format!("line {n}: frame out of range")))?,
            command: u16::try_from(int(3, "command")?)
                .map_err(|_| MissionError::new(format!("line {n}: command out of range")))?,
            params: [num(4, "param1")?, num(5, "param2")?, num(6, "param3")?, num(7, "param4")?],
            lat: num(8, "latitude")?,
            lon: num(9, "longitude")?,
            alt: num(10, "altitude")?,
            autocontinue: int(11, "autocontinue")? != 0,
        });
    }
    let Some(home) = rows.first().copied() else {
        return Err(MissionError::new("the file has no items; line 0 must be the home position"));
    };
    let home_pos = LatLon::new(home.lat, home.lon)
        .map_err(|m| MissionError::new(format!("home (item 0): {m}")))?;
    let items: Vec<MissionItem> = rows[1..].to_vec();
    let speed_m_s =
        items.iter().find(|i| i.command == cmd::DO_CHANGE_SPEED).map_or(0.0, |i| i.params[1]);
    Ok(Mission { home: home_pos, home_alt_m: home.alt, items, speed_m_s })
}
