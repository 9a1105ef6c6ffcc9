//! What the energy log holds: samples (compact binary), flight metadata and
//! totals, segments and fits (JSON), and the energy integral every total is
//! computed with — the same arithmetic live and on re-reading, so exported
//! energy equals the live total exactly.

use crate::energy::EnergyModel;
use serde::{Deserialize, Serialize};

/// One scan of the four motor currents with the battery voltage, quantised
/// as stored: 1 mA and 10 mV steps (±32.767 A per channel, 0–655 V).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Monotonic time since the flight opened, µs.
    pub t_us: u64,
    pub current_ma: [i16; 4],
    /// Battery voltage, 10 mV units.
    pub volts_cv: u16,
    pub flags: u8,
}

/// Flag bits of [`SampleRecord::flags`].
pub mod flag {
    /// Channel `k` (bit k, 0..=3) was at the edge of the sensor or ADC range.
    pub const SATURATED_MASK: u8 = 0x0f;
    /// The voltage came from the autopilot (else the configured nominal).
    pub const VOLTS_MEASURED: u8 = 0x10;
    /// Samples are missing just before this one (a sensor fault).
    pub const GAP_BEFORE: u8 = 0x20;
}

/// Bytes per stored sample inside a samples frame.
pub const SAMPLE_BYTES: usize = 15;

impl SampleRecord {
    /// Quantises a measurement; values beyond the stored range are clamped
    /// and flagged as saturated.
    pub fn new(t_us: u64, amps: [f64; 4], volts: f64, mut flags: u8) -> Self {
        let mut current_ma = [0i16; 4];
        for k in 0..4 {
            let ma = (amps[k] * 1000.0).round();
            if !(f64::from(i16::MIN)..=f64::from(i16::MAX)).contains(&ma) || !ma.is_finite() {
                flags |= 1 << k;
            }
            current_ma[k] = if ma.is_finite() {
                ma.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
            } else {
                0
            };
        }
        let cv = (volts * 100.0).round();
        let volts_cv = if cv.is_finite() { cv.clamp(0.0, f64::from(u16::MAX)) as u16 } else { 0 };
        SampleRecord { t_us, current_ma, volts_cv, flags }
    }

    pub fn amps(&self) -> [f64; 4] {
        self.current_ma.map(|m| f64::from(m) / 1000.0)
    }
    pub fn total_amps(&self) -> f64 {
        self.current_ma.iter().map(|&m| f64::from(m)).sum::<f64>() / 1000.0
    }
    pub fn volts(&self) -> f64 {
        f64::from(self.volts_cv) / 100.0
    }
    /// Electrical power P = V · Σ I, watts.
    pub fn power_w(&self) -> f64 {
        self.volts() * self.total_amps()
    }
    pub fn gap_before(&self) -> bool {
        self.flags & flag::GAP_BEFORE != 0
    }
}

/// Encodes samples as one frame payload: first time, count, then per sample
/// the time step (u32 µs), four i16 currents, u16 volts, u8 flags.
/// `samples` must be time-ordered with steps below 2³² µs.
pub fn encode_samples(samples: &[SampleRecord], out: &mut Vec<u8>) {
    let first = samples.first().map_or(0, |s| s.t_us);
    out.extend_from_slice(&first.to_le_bytes());
    out.extend_from_slice(&(samples.len() as u32).to_le_bytes());
    let mut prev = first;
    for s in samples {
        let dt = (s.t_us - prev) as u32;
        prev = s.t_us;
        out.extend_from_slice(&dt.to_le_bytes());
        for c in s.current_ma {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&s.volts_cv.to_le_bytes());
        out.push(s.flags);
    }
}

/// Decodes a samples payload; `None` if its length does not match its count.
pub fn decode_samples(p: &[u8], out: &mut Vec<SampleRecord>) -> Option<()> {
    let first = u64::from_le_bytes(p.get(0..8)?.try_into().ok()?);
    let count = u32::from_le_bytes(p.get(8..12)?.try_into().ok()?) as usize;
    if p.len() != 12 + count * SAMPLE_BYTES {
        return None;
    }
    let mut t = first;
    for k in 0..count {
        let r = &p[12 + k * SAMPLE_BYTES..12 + (k + 1) * SAMPLE_BYTES];
        t += u64::from(u32::from_le_bytes([r[0], r[1], r[2], r[3]]));
        let c = |i: usize| i16::from_le_bytes([r[4 + 2 * i], r[5 + 2 * i]]);
        out.push(SampleRecord {
            t_us: t,
            current_ma: [c(0), c(1), c(2), c(3)],
            volts_cv: u16::from_le_bytes([r[12], r[13]]),
            flags: r[14],
        });
    }
    Some(())
}

/// Running totals of a flight, built sample by sample: E = ∫ P dt by the
/// trapezoid rule, not across gaps (the energy flown blind is unknown and
/// left out; the gap time is counted instead).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Totals {
    pub samples: u64,
    pub energy_kj: f64,
    pub duration_s: f64,
    pub gaps: u32,
    pub gap_s: f64,
    pub max_power_w: f64,
    #[serde(skip)]
    energy_j: f64,
    #[serde(skip)]
    first_us: Option<u64>,
    #[serde(skip)]
    last: Option<(u64, f64)>,
}

/// Totals compare by what they report, not by the running integration state.
impl PartialEq for Totals {
    fn eq(&self, o: &Self) -> bool {
        self.samples == o.samples
            && self.energy_kj == o.energy_kj
            && self.duration_s == o.duration_s
            && self.gaps == o.gaps
            && self.gap_s == o.gap_s
            && self.max_power_w == o.max_power_w
    }
}

impl Totals {
    pub fn add(&mut self, s: &SampleRecord) {
        let p = s.power_w();
        match self.last {
            Some((t, lp)) => {
                let dt = s.t_us.saturating_sub(t) as f64 / 1e6;
                if s.gap_before() {
                    self.gaps += 1;
                    self.gap_s += dt;
                } else {
                    self.energy_j += 0.5 * (lp + p) * dt;
                }
            }
            None => self.first_us = Some(s.t_us),
        }
        self.last = Some((s.t_us, p));
        self.samples += 1;
        self.max_power_w = self.max_power_w.max(p);
        self.energy_kj = self.energy_j / 1000.0;
        self.duration_s = self.first_us.map_or(0.0, |f| (s.t_us - f) as f64 / 1e6);
    }

    /// Energy in joules at full precision.
    pub fn energy_j(&self) -> f64 {
        self.energy_j
    }
}

/// A flight as the index and `logs list` see it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightMeta {
    pub id: u64,
    /// Wall-clock start, Unix ms (as good as the companion's clock).
    pub started_unix_ms: u64,
    pub ended_unix_ms: Option<u64>,
    /// The energy model the flight was planned with.
    pub model: EnergyModel,
    /// Set when the flight is closed.
    pub totals: Option<Totals>,
    /// Closed on reopening after a crash, totals recomputed from the samples.
    #[serde(default)]
    pub recovered: bool,
    /// Size of its log file, bytes.
    #[serde(default)]
    pub bytes: u64,
    /// Free text (e.g. "calibration", mission name).
    #[serde(default)]
    pub note: String,
}

/// One leg of a flight between two mission waypoints (filled by the daemon).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentRecord {
    pub seq: u32,
    pub t_start_us: u64,
    pub t_end_us: u64,
    pub energy_kj: f64,
    pub distance_m: f64,
    /// Exterior turn at the leg's start waypoint, degrees.
    pub turn_deg: f64,
    pub speed_m_s: f64,
    /// Calibration pattern or other label.
    #[serde(default)]
    pub tag: Option<String>,
}

/// One refit of λ and γ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitRecord {
    pub unix_ms: u64,
    pub lambda_kj_per_m: f64,
    pub gamma_kj_per_deg: f64,
    pub lambda_se: f64,
    pub gamma_se: f64,
    pub segments: u32,
    /// Whether it replaced the model used for planning.
    pub adopted: bool,
    #[serde(default)]
    pub note: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_and_flags() {
        let s = SampleRecord::new(5, [1.2344, -0.5, 40.0, f64::NAN], 22.204, 0);
        assert_eq!(s.current_ma, [1234, -500, i16::MAX, 0]);
        assert_eq!(s.flags & flag::SATURATED_MASK, 0b1100);
        assert_eq!(s.volts_cv, 2220);
        assert!((s.power_w() - 22.2 * (1.234 - 0.5 + 32.767)).abs() < 1e-9);
    }

    #[test]
    fn samples_round_trip() {
        let v: Vec<SampleRecord> = (0..100)
            .map(|k| {
                SampleRecord::new(
                    1000 + k * 1163,
                    [k as f64 * 0.01, 1.0, 2.0, 3.0],
                    22.0,
                    (k % 64) as u8,
                )
            })
            .collect();
        let mut buf = Vec::new();
        encode_samples(&v, &mut buf);
        assert_eq!(buf.len(), 12 + 100 * SAMPLE_BYTES);
        let mut back = Vec::new();
        decode_samples(&buf, &mut back).unwrap();
        assert_eq!(back, v);
        assert!(decode_samples(&buf[..buf.len() - 1], &mut Vec::new()).is_none());
    }

    #[test]
    fn trapezoid_skips_gaps() {
        let mut t = Totals::default();
        // 100 W for 1 s, then a gap of 2 s, then 200 W for 1 s.
        for (us, w, gap) in [
            (0, 100.0, false),
            (1_000_000, 100.0, false),
            (3_000_000, 200.0, true),
            (4_000_000, 200.0, false),
        ] {
            let s = SampleRecord::new(
                us,
                [w / 10.0 / 4.0; 4],
                10.0,
                if gap { flag::GAP_BEFORE } else { 0 },
            );
            t.add(&s);
        }
        assert!((t.energy_j() - 300.0).abs() < 1e-9, "{}", t.energy_j());
        assert_eq!(t.gaps, 1);
        assert!((t.gap_s - 2.0).abs() < 1e-12);
        assert!((t.duration_s - 4.0).abs() < 1e-12);
    }
}
