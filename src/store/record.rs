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
    /// Samples are missing just before this one (a sensor fault, or a
    /// change of energy source: the energy in between is not bridged).
    pub const GAP_BEFORE: u8 = 0x20;
    /// The autopilot's battery monitor measured this sample (BATTERY_STATUS
    /// or SYS_STATUS), not the motor-current ADC: channel 1 holds the pack
    /// current in 10 mA units (±327 A), the other channels are zero.
    pub const AUTOPILOT: u8 = 0x40;
    /// The sampler was held up for a while just before this sample (a busy
    /// or frozen computer): the energy in between is bridged (trapezoid),
    /// but the legs across it are not fitted.
    pub const STALL_BEFORE: u8 = 0x80;
}

/// Where a sample's current came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnergySource {
    /// The four ACS712 motor-current sensors read by the ADS1115.
    Ads1115,
    /// The autopilot's battery monitor (power module).
    Autopilot,
}

impl EnergySource {
    pub fn name(self) -> &'static str {
        match self {
            EnergySource::Ads1115 => "ads1115",
            EnergySource::Autopilot => "autopilot",
        }
    }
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

    /// A sample of the autopilot's battery monitor: the pack current and
    /// voltage (flagged [`flag::AUTOPILOT`] and [`flag::VOLTS_MEASURED`]).
    pub fn autopilot(t_us: u64, amps: f64, volts: f64, mut flags: u8) -> Self {
        flags |= flag::AUTOPILOT | flag::VOLTS_MEASURED;
        let ca = (amps * 100.0).round();
        if !(f64::from(i16::MIN)..=f64::from(i16::MAX)).contains(&ca) || !ca.is_finite() {
            flags |= 1;
        }
        let c0 = if ca.is_finite() {
            ca.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        } else {
            0
        };
        let mut s = SampleRecord::new(t_us, [0.0; 4], volts, flags);
        s.current_ma = [c0, 0, 0, 0];
        s
    }

    pub fn source(&self) -> EnergySource {
        if self.flags & flag::AUTOPILOT != 0 {
            EnergySource::Autopilot
        } else {
            EnergySource::Ads1115
        }
    }

    /// The currents, amps: the four motor leads, or the pack current in
    /// the first place for an autopilot sample.
    pub fn amps(&self) -> [f64; 4] {
        if self.flags & flag::AUTOPILOT != 0 {
            return [f64::from(self.current_ma[0]) / 100.0, 0.0, 0.0, 0.0];
        }
        self.current_ma.map(|m| f64::from(m) / 1000.0)
    }
    pub fn total_amps(&self) -> f64 {
        if self.flags & flag::AUTOPILOT != 0 {
            return f64::from(self.current_ma[0]) / 100.0;
        }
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
    pub fn stalled_before(&self) -> bool {
        self.flags & flag::STALL_BEFORE != 0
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
    /// The totals of a series of samples.
    pub fn of(samples: &[SampleRecord]) -> Totals {
        let mut t = Totals::default();
        for s in samples {
            t.add(s);
        }
        t
    }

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
    /// The autopilot's battery monitor over the whole flight, when it
    /// reported one (kept beside the samples used, whichever source they are).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot_totals: Option<Totals>,
    /// Both sources over the stretches the ADC was used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comparison: Option<SourceComparison>,
    /// How the flight ended ("disarmed", "autopilot rebooted", …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
    /// Damaged byte ranges found in its file (read past; kept on disk).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub damaged: Vec<super::frame::Damage>,
}

impl FlightMeta {
    /// Bytes of its file found damaged.
    pub fn damaged_bytes(&self) -> u64 {
        self.damaged.iter().map(|d| d.len()).sum()
    }

    /// Takes what a closing record says.
    pub fn apply_close(&mut self, c: &crate::store::CloseRecord) {
        self.ended_unix_ms = Some(c.ended_unix_ms);
        self.totals = Some(c.totals);
        self.recovered = c.recovered;
        self.autopilot_totals = c.autopilot_totals;
        self.comparison = c.comparison;
        self.ended = c.ended.clone();
    }
}

/// The ADC and the autopilot's battery monitor measured over the same time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceComparison {
    /// Seconds both measured.
    pub overlap_s: f64,
    pub adc_kj: f64,
    pub autopilot_kj: f64,
}

impl SourceComparison {
    /// The autopilot's energy per ADC energy (a power module reading 3 %
    /// high gives 1.03).
    pub fn ratio(&self) -> Option<f64> {
        (self.adc_kj > 0.0).then(|| self.autopilot_kj / self.adc_kj)
    }
}

/// Compares the ADC stretches of a flight's samples with the autopilot's
/// series over the same time: ADC energy by the trapezoid rule between
/// consecutive ADC samples, the autopilot's power interpolated linearly
/// between its own samples (never across its gaps) over exactly those
/// intervals. `None` without any overlap.
pub fn compare_sources(
    used: &[SampleRecord],
    autopilot: &[SampleRecord],
) -> Option<SourceComparison> {
    if autopilot.len() < 2 {
        return None;
    }
    let power_at = |t: u64| -> Option<f64> {
        let k = autopilot.partition_point(|s| s.t_us <= t);
        if k == 0 || k == autopilot.len() {
            return None;
        }
        let (a, b) = (&autopilot[k - 1], &autopilot[k]);
        if b.gap_before() {
            return None;
        }
        let f = (t - a.t_us) as f64 / (b.t_us - a.t_us).max(1) as f64;
        Some(a.power_w() + f * (b.power_w() - a.power_w()))
    };
    let (mut adc_j, mut ap_j, mut overlap) = (0.0, 0.0, 0.0);
    for w in used.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.source() != EnergySource::Ads1115
            || b.source() != EnergySource::Ads1115
            || b.gap_before()
        {
            continue;
        }
        let (Some(pa), Some(pb)) = (power_at(a.t_us), power_at(b.t_us)) else { continue };
        let dt = b.t_us.saturating_sub(a.t_us) as f64 / 1e6;
        adc_j += 0.5 * (a.power_w() + b.power_w()) * dt;
        ap_j += 0.5 * (pa + pb) * dt;
        overlap += dt;
    }
    (overlap > 0.0).then_some(SourceComparison {
        overlap_s: overlap,
        adc_kj: adc_j / 1000.0,
        autopilot_kj: ap_j / 1000.0,
    })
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
    /// The energy source of the leg's samples (none: the ADS1115, as
    /// before sources were recorded).
    #[serde(default)]
    pub source: Option<EnergySource>,
    /// Height gained over it, m (the `climb` and `landing` records).
    #[serde(default)]
    pub climb_m: Option<f64>,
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
    fn autopilot_samples_carry_the_pack_current() {
        let s = SampleRecord::autopilot(7, 28.12, 12.6, 0);
        assert_eq!(s.source(), EnergySource::Autopilot);
        assert!((s.total_amps() - 28.12).abs() < 1e-9);
        assert!((s.power_w() - 12.6 * 28.12).abs() < 1e-9);
        assert_eq!(s.amps()[1..], [0.0; 3]);
        assert!(
            SampleRecord::autopilot(7, 400.0, 50.0, 0).flags & 1 != 0,
            "beyond ±327 A is flagged"
        );
    }

    #[test]
    fn sources_are_compared_over_the_adc_stretches_only() {
        // ADC: 100 W from 0 to 10 s, then gone; autopilot: 103 W throughout to 20 s.
        let adc: Vec<SampleRecord> = (0..=100)
            .map(|k| SampleRecord::new(k * 100_000, [100.0 / 10.0 / 4.0; 4], 10.0, 0))
            .collect();
        let ap: Vec<SampleRecord> =
            (0..=20).map(|k| SampleRecord::autopilot(k * 1_000_000, 10.3, 10.0, 0)).collect();
        let mut used = adc.clone();
        used.extend(ap.iter().skip(11).map(|s| {
            let mut s = *s;
            s.flags |= flag::GAP_BEFORE * u8::from(s.t_us == 11_000_000);
            s
        }));
        let c = compare_sources(&used, &ap).unwrap();
        assert!((c.overlap_s - 10.0).abs() < 1e-9, "{c:?}");
        assert!((c.adc_kj - 1.0).abs() < 1e-9);
        assert!((c.ratio().unwrap() - 1.03).abs() < 1e-9);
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
