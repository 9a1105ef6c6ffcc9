//! Zero calibration: with the drone disarmed and the motors idle, each
//! channel's mean output over a window becomes its zero-current offset —
//! unless the channel is too noisy to be idle, or its offset moved further
//! from the previous calibration than a real sensor drifts.

use super::acs712::Acs712;
use super::config::ZeroConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Duration;

/// Zero-current sensor outputs, volts, per channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ZeroOffsets {
    pub volts: [f64; 4],
    /// Standard deviation during calibration, amps.
    pub noise_a: [f64; 4],
    pub scans: u32,
    pub unix_ms: u64,
    /// The measured sensor supply during calibration, volts (`None` when
    /// there is no supply ADC); offsets scale with it.
    #[serde(default)]
    pub supply_v: Option<f64>,
}

impl ZeroOffsets {
    /// Offsets at the sensor's nominal mid-supply, before any calibration.
    pub fn nominal(sensor: &Acs712) -> Self {
        ZeroOffsets {
            volts: [sensor.nominal_zero_v(); 4],
            noise_a: [0.0; 4],
            scans: 0,
            unix_ms: 0,
            supply_v: None,
        }
    }

    /// Reads offsets saved by [`save`](Self::save); `None` if there are none yet.
    pub fn load(path: &Path) -> Result<Option<Self>, String> {
        match std::fs::read_to_string(path) {
            Ok(t) => serde_json::from_str(&t)
                .map(Some)
                .map_err(|e| format!("{}: not zero offsets: {e}", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    /// Saves atomically (write aside, then rename).
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let text = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        crate::store::write_atomically(path, &text)
    }
}

/// Why a calibration was not accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ZeroError {
    #[error(
        "channel {channel} is too noisy to be idle ({noise_a:.3} A rms, limit {max_a} A): are the motors spinning?"
    )]
    TooNoisy { channel: usize, noise_a: f64, max_a: f64 },
    #[error(
        "channel {channel} offset moved {shift_a:.3} A since the last calibration (limit {max_a} A): check the sensor and its supply"
    )]
    Shifted { channel: usize, shift_a: f64, max_a: f64 },
    #[error("only {0} scans in the calibration window")]
    TooFewScans(u32),
}

/// Accumulates one calibration window.
pub struct ZeroCalibrator {
    cfg: ZeroConfig,
    sensor: Acs712,
    previous: Option<([f64; 4], Option<f64>)>,
    start: Option<Duration>,
    n: u32,
    sum: [f64; 4],
    sum_sq: [f64; 4],
    /// Sum of the measured supply, while every scan had one.
    supply_sum: Option<f64>,
}

impl ZeroCalibrator {
    pub fn new(cfg: ZeroConfig, sensor: Acs712, previous: Option<&ZeroOffsets>) -> Self {
        ZeroCalibrator {
            cfg,
            sensor,
            previous: previous.filter(|p| p.scans > 0).map(|p| (p.volts, p.supply_v)),
            start: None,
            n: 0,
            sum: [0.0; 4],
            sum_sq: [0.0; 4],
            supply_sum: Some(0.0),
        }
    }

    /// Adds one scan of sensor-output volts taken at `t` (with the measured
    /// supply, if any); once the window is full, the verdict.
    pub fn push(
        &mut self,
        t: Duration,
        volts: [f64; 4],
        supply_v: Option<f64>,
        unix_ms: u64,
    ) -> Option<Result<ZeroOffsets, ZeroError>> {
        let start = *self.start.get_or_insert(t);
        self.supply_sum = self.supply_sum.zip(supply_v).map(|(a, b)| a + b);
        for (k, v) in volts.iter().enumerate() {
            self.sum[k] += v;
            self.sum_sq[k] += v * v;
        }
        self.n += 1;
        if t.saturating_sub(start).as_secs_f64() < self.cfg.window_s {
            return None;
        }
        Some(self.finish(unix_ms))
    }

    fn finish(&self, unix_ms: u64) -> Result<ZeroOffsets, ZeroError> {
        if self.n < 10 {
            return Err(ZeroError::TooFewScans(self.n));
        }
        let n = f64::from(self.n);
        let supply_v = self.supply_sum.map(|s| s / n);
        let per_amp = self.sensor.sensitivity_5v * supply_v.unwrap_or(self.sensor.supply_v) / 5.0;
        let mut volts = [0.0; 4];
        let mut noise_a = [0.0; 4];
        for k in 0..4 {
            let mean = self.sum[k] / n;
            let var = (self.sum_sq[k] / n - mean * mean).max(0.0);
            volts[k] = mean;
            noise_a[k] = var.sqrt() / per_amp;
            if noise_a[k] > self.cfg.max_noise_a {
                return Err(ZeroError::TooNoisy {
                    channel: k + 1,
                    noise_a: noise_a[k],
                    max_a: self.cfg.max_noise_a,
                });
            }
            if let Some((prev, prev_supply)) = self.previous {
                // Compare at today's supply when both were measured.
                let was = match (supply_v, prev_supply) {
                    (Some(now), Some(then)) if then > 0.0 => prev[k] * now / then,
                    _ => prev[k],
                };
                let shift_a = (mean - was).abs() / per_amp;
                if shift_a > self.cfg.max_shift_a {
                    return Err(ZeroError::Shifted {
                        channel: k + 1,
                        shift_a,
                        max_a: self.cfg.max_shift_a,
                    });
                }
            }
        }
        Ok(ZeroOffsets { volts, noise_a, scans: self.n, unix_ms, supply_v })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor() -> Acs712 {
        Acs712 { sensitivity_5v: 0.1, supply_v: 5.0 }
    }

    fn run(
        cal: &mut ZeroCalibrator,
        f: impl Fn(u32) -> [f64; 4],
    ) -> Result<ZeroOffsets, ZeroError> {
        for i in 0..10_000u32 {
            if let Some(r) = cal.push(Duration::from_millis(u64::from(i) * 5), f(i), None, 0) {
                return r;
            }
        }
        panic!("window never closed");
    }

    #[test]
    fn accepts_quiet_channels_and_rejects_noise_and_jumps() {
        let cfg = ZeroConfig { window_s: 1.0, max_noise_a: 0.2, max_shift_a: 1.0 };
        let quiet = |i: u32| {
            let d = if i.is_multiple_of(2) { 0.001 } else { -0.001 };
            [2.50 + d, 2.51 + d, 2.49 + d, 2.505 + d]
        };
        let z = run(&mut ZeroCalibrator::new(cfg.clone(), sensor(), None), quiet).unwrap();
        assert!((z.volts[1] - 2.51).abs() < 1e-4 && z.scans >= 200);
        assert!(z.noise_a[0] < 0.02);
        // Motors spinning: 0.05 V swings are 0.5 A of noise.
        let noisy = |i: u32| if i.is_multiple_of(2) { [2.55; 4] } else { [2.45; 4] };
        let e = run(&mut ZeroCalibrator::new(cfg.clone(), sensor(), None), noisy).unwrap_err();
        assert!(matches!(e, ZeroError::TooNoisy { channel: 1, .. }), "{e}");
        // A 0.2 V jump since last time is 2 A: not believable.
        let prev = ZeroOffsets {
            volts: [2.5, 2.51, 2.29, 2.505],
            noise_a: [0.0; 4],
            scans: 400,
            unix_ms: 0,
            supply_v: None,
        };
        let e = run(&mut ZeroCalibrator::new(cfg, sensor(), Some(&prev)), quiet).unwrap_err();
        assert!(matches!(e, ZeroError::Shifted { channel: 3, .. }), "{e}");
        assert!(e.to_string().contains("channel 3 offset moved"));
    }
}
