//! From raw ADC counts to a stored sample: counts → ADC volts → sensor volts
//! (undoing any divider) → amps against the zero offsets; saturation flagged
//! at the sensor's rails or the ADC's full scale; the battery voltage from
//! the autopilot when known, else the configured nominal.

use super::acs712::Acs712;
use super::config::SenseConfig;
use super::zero::ZeroOffsets;
use crate::store::{SampleRecord, flag};

#[derive(Clone, Debug)]
pub struct Converter {
    sensor: Acs712,
    volts_per_count: f64,
    zero: ZeroOffsets,
    nominal_battery_v: f64,
}

impl Converter {
    pub fn new(cfg: &SenseConfig, zero: Option<ZeroOffsets>) -> Self {
        let sensor = cfg.sensor();
        Converter {
            sensor,
            volts_per_count: cfg.full_scale_v / 32768.0 / cfg.divider,
            zero: zero.unwrap_or_else(|| ZeroOffsets::nominal(&sensor)),
            nominal_battery_v: cfg.nominal_battery_v,
        }
    }

    pub fn sensor(&self) -> &Acs712 {
        &self.sensor
    }
    pub fn zero(&self) -> &ZeroOffsets {
        &self.zero
    }
    pub fn set_zero(&mut self, z: ZeroOffsets) {
        self.zero = z;
    }

    /// Sensor output volts for a raw count.
    pub fn sensor_volts(&self, raw: i16) -> f64 {
        f64::from(raw) * self.volts_per_count
    }

    /// Amps of each channel for one scan.
    pub fn amps(&self, raw: [i16; 4]) -> [f64; 4] {
        std::array::from_fn(|k| {
            self.sensor.amps(self.sensor_volts(raw[k]), self.zero.volts[k], None)
        })
    }

    /// The stored sample for one scan.
    pub fn record(
        &self,
        t_us: u64,
        raw: [i16; 4],
        battery_v: Option<f64>,
        gap_before: bool,
    ) -> SampleRecord {
        let mut flags = 0u8;
        for (k, &r) in raw.iter().enumerate() {
            if r == i16::MAX || r == i16::MIN || self.sensor.saturated(self.sensor_volts(r), None) {
                flags |= 1 << k;
            }
        }
        if battery_v.is_some() {
            flags |= flag::VOLTS_MEASURED;
        }
        if gap_before {
            flags |= flag::GAP_BEFORE;
        }
        SampleRecord::new(t_us, self.amps(raw), battery_v.unwrap_or(self.nominal_battery_v), flags)
    }
}
