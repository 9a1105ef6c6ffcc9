//! From raw ADC counts to a stored sample: counts → ADC volts → sensor volts
//! (undoing any divider) → amps against the zero offsets; saturation flagged
//! at the sensor's rails or the ADC's full scale; the battery voltage from
//! the autopilot when known, else the configured nominal. With a measured
//! supply both the sensitivity and the zero offsets (taken at the supply of
//! their calibration) scale with it — the ACS712 is ratiometric.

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

    /// The zero offset of channel `k` at supply `supply_v`.
    fn zero_at(&self, k: usize, supply_v: Option<f64>) -> f64 {
        match (supply_v, self.zero.supply_v) {
            (Some(now), Some(then)) if then > 0.0 => self.zero.volts[k] * now / then,
            _ => self.zero.volts[k],
        }
    }

    /// Amps of each channel for one scan; `supply_v` is the measured
    /// sensor supply, if any.
    pub fn amps(&self, raw: [i16; 4], supply_v: Option<f64>) -> [f64; 4] {
        std::array::from_fn(|k| {
            self.sensor.amps(self.sensor_volts(raw[k]), self.zero_at(k, supply_v), supply_v)
        })
    }

    /// The stored sample for one scan; `marks` are what the sampler noted
    /// before it ([`flag::GAP_BEFORE`], [`flag::STALL_BEFORE`], see
    /// [`RawScan::marks`](super::RawScan::marks)).
    pub fn record(
        &self,
        t_us: u64,
        raw: [i16; 4],
        supply_v: Option<f64>,
        battery_v: Option<f64>,
        marks: u8,
    ) -> SampleRecord {
        let mut flags = marks & (flag::GAP_BEFORE | flag::STALL_BEFORE);
        for (k, &r) in raw.iter().enumerate() {
            if r == i16::MAX
                || r == i16::MIN
                || self.sensor.saturated(self.sensor_volts(r), supply_v)
            {
                flags |= 1 << k;
            }
        }
        if battery_v.is_some() {
            flags |= flag::VOLTS_MEASURED;
        }
        SampleRecord::new(
            t_us,
            self.amps(raw, supply_v),
            battery_v.unwrap_or(self.nominal_battery_v),
            flags,
        )
    }
}
