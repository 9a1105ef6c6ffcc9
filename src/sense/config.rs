//! Sensing settings, checked field by field with messages that name the
//! field and what would be valid.

use super::acs712::{Acs712, SensorModel};
use serde::{Deserialize, Serialize};

/// Where a flight's energy comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceMode {
    /// The ADS1115 and its four ACS712s only.
    Ads1115,
    /// The autopilot's battery monitor only (BATTERY_STATUS / SYS_STATUS).
    Autopilot,
    /// The ADC while it answers, the autopilot within a second when it does
    /// not, and the ADC again once it is back.
    #[default]
    Auto,
}

/// With `source = "ads1115"`: what to do when the ADC does not answer at start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MissingAdc {
    /// Refuse to start, saying why (systemd shows it and retries).
    #[default]
    Refuse,
    /// Start and use the autopilot's battery monitor as `auto` would.
    Fallback,
}

/// Where and how the four motor currents are read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SenseConfig {
    /// "ads1115", "autopilot" or "auto".
    pub source: SourceMode,
    /// With source = "ads1115": "refuse" to start without the ADC, or "fallback".
    pub missing_adc: MissingAdc,
    /// I²C bus device.
    pub bus: String,
    /// ADS1115 address: 0x48 (ADDR to GND), 0x49 (VDD), 0x4A (SDA), 0x4B (SCL).
    pub address: u8,
    /// ADS1115 data rate, samples per second: 8, 16, 32, 64, 128, 250, 475 or 860.
    pub data_rate_sps: u32,
    /// ADS1115 full-scale range, volts: 6.144, 4.096, 2.048, 1.024, 0.512 or 0.256.
    /// Inputs must stay below the ADS1115 supply + 0.3 V.
    pub full_scale_v: f64,
    /// acs712-5a, acs712-20a or acs712-30a.
    pub sensor: String,
    /// Overrides the model's sensitivity (V/A at 5 V supply).
    pub sensitivity_v_per_a: Option<f64>,
    /// Sensor supply, volts (ACS712 is ratiometric).
    pub supply_v: f64,
    /// ADC volts per sensor volt (a resistor divider in front of a 3.3 V ADS1115; 1 if none).
    pub divider: f64,
    /// Battery voltage used until the autopilot reports one (6S ≈ 22.2 V).
    pub nominal_battery_v: f64,
    /// Zero calibration.
    pub zero: ZeroConfig,
    /// An optional second ADS1115 on the same bus measuring the sensors'
    /// supply, for the ratiometric correction (`supply_v` is used without it).
    pub supply_adc: Option<SupplyAdcConfig>,
    /// Scans per batch handed to the logger, and batches the queue holds.
    pub batch_scans: usize,
    pub queue_batches: usize,
}

/// Zero calibration while disarmed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZeroConfig {
    /// Averaging window, seconds.
    pub window_s: f64,
    /// Largest standard deviation (A) of a channel that still counts as idle.
    pub max_noise_a: f64,
    /// Largest change (A) from the previous offsets that is believable.
    pub max_shift_a: f64,
}

/// The second ADS1115 that measures the ACS712 supply rail.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupplyAdcConfig {
    /// Its address (0x48–0x4B), different from the current ADC's.
    pub address: u8,
    /// The input (0–3) wired to the supply rail.
    pub channel: u8,
    /// ADC volts per supply volt (e.g. 0.5 with two equal resistors; 1 if none).
    pub divider: f64,
    /// Full-scale range, volts (one of the ADS1115's).
    pub full_scale_v: f64,
    /// Read the supply once every this many current scans (it moves slowly).
    pub every_scans: u32,
}

impl Default for SupplyAdcConfig {
    fn default() -> Self {
        SupplyAdcConfig {
            address: 0x49,
            channel: 0,
            divider: 1.0,
            full_scale_v: 6.144,
            every_scans: 64,
        }
    }
}

/// Supply readings outside this range (volts) are not believed: the ACS712
/// runs from 4.5–5.5 V, so such a reading is a wiring or divider error.
pub const SUPPLY_PLAUSIBLE_V: (f64, f64) = (4.0, 6.0);

impl Default for ZeroConfig {
    fn default() -> Self {
        ZeroConfig { window_s: 2.0, max_noise_a: 0.25, max_shift_a: 1.5 }
    }
}

impl Default for SenseConfig {
    fn default() -> Self {
        SenseConfig {
            source: SourceMode::Auto,
            missing_adc: MissingAdc::Refuse,
            bus: "/dev/i2c-1".into(),
            address: 0x48,
            data_rate_sps: 860,
            full_scale_v: 6.144,
            sensor: "acs712-20a".into(),
            sensitivity_v_per_a: None,
            supply_v: 5.0,
            divider: 1.0,
            nominal_battery_v: 22.2,
            zero: ZeroConfig::default(),
            supply_adc: None,
            batch_scans: 32,
            queue_batches: 256,
        }
    }
}

pub const DATA_RATES: [u32; 8] = [8, 16, 32, 64, 128, 250, 475, 860];
pub const FULL_SCALES: [f64; 6] = [6.144, 4.096, 2.048, 1.024, 0.512, 0.256];

/// A setting that cannot be used, named as in the config file.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("sense.{field} = {value}: {expected}")]
pub struct ConfigError {
    pub field: String,
    pub value: String,
    pub expected: String,
}

fn bad(field: &str, value: impl std::fmt::Display, expected: &str) -> ConfigError {
    ConfigError { field: field.into(), value: value.to_string(), expected: expected.into() }
}

fn positive(field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(bad(field, v, &format!("must be > 0 and ≤ {hi}")))
    }
}

impl SenseConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(0x48..=0x4b).contains(&self.address) {
            return Err(bad(
                "address",
                format!("{:#04x}", self.address),
                "an ADS1115 answers at 0x48, 0x49, 0x4A or 0x4B",
            ));
        }
        if !DATA_RATES.contains(&self.data_rate_sps) {
            return Err(bad(
                "data_rate_sps",
                self.data_rate_sps,
                "one of 8, 16, 32, 64, 128, 250, 475, 860",
            ));
        }
        if !FULL_SCALES.iter().any(|&f| (f - self.full_scale_v).abs() < 1e-9) {
            return Err(bad(
                "full_scale_v",
                self.full_scale_v,
                "one of 6.144, 4.096, 2.048, 1.024, 0.512, 0.256",
            ));
        }
        if self.bus.trim().is_empty() {
            return Err(bad("bus", "\"\"", "an I²C device such as /dev/i2c-1"));
        }
        if self.sensitivity_v_per_a.is_none() {
            SensorModel::parse(&self.sensor).map_err(|m| bad("sensor", &self.sensor, &m))?;
        }
        if let Some(s) = self.sensitivity_v_per_a {
            positive("sensitivity_v_per_a", s, 10.0)?;
        }
        positive("supply_v", self.supply_v, 5.5)?;
        positive("divider", self.divider, 1.0)?;
        positive("nominal_battery_v", self.nominal_battery_v, 100.0)?;
        positive("zero.window_s", self.zero.window_s, 60.0)?;
        positive("zero.max_noise_a", self.zero.max_noise_a, 10.0)?;
        positive("zero.max_shift_a", self.zero.max_shift_a, 30.0)?;
        if self.batch_scans == 0 || self.batch_scans > 4096 {
            return Err(bad("batch_scans", self.batch_scans, "between 1 and 4096"));
        }
        if self.queue_batches == 0 || self.queue_batches > 100_000 {
            return Err(bad("queue_batches", self.queue_batches, "between 1 and 100000"));
        }
        if let Some(sa) = &self.supply_adc {
            sa.validate(self.address, self.supply_v)?;
        }
        // The sensor's swing, after the divider, must fit the ADC range.
        let top = self.supply_v * self.divider;
        if top > self.full_scale_v + 1e-9 {
            return Err(bad(
                "full_scale_v",
                self.full_scale_v,
                &format!(
                    "the sensor swings up to {:.2} V at the ADC ({} V × divider {}): choose a larger range or a divider",
                    top, self.supply_v, self.divider
                ),
            ));
        }
        Ok(())
    }

    /// The sensor conversion for these settings.
    pub fn sensor(&self) -> Acs712 {
        let s = self.sensitivity_v_per_a.unwrap_or_else(|| {
            SensorModel::parse(&self.sensor).map_or(0.1, |m| m.sensitivity_v_per_a())
        });
        Acs712 { sensitivity_5v: s, supply_v: self.supply_v }
    }
}

impl SupplyAdcConfig {
    fn validate(&self, current_address: u8, supply_v: f64) -> Result<(), ConfigError> {
        if !(0x48..=0x4b).contains(&self.address) || self.address == current_address {
            return Err(bad(
                "supply_adc.address",
                format!("{:#04x}", self.address),
                &format!(
                    "0x48, 0x49, 0x4A or 0x4B, and not the current ADC's {current_address:#04x}"
                ),
            ));
        }
        if self.channel > 3 {
            return Err(bad("supply_adc.channel", self.channel, "an input 0, 1, 2 or 3"));
        }
        positive("supply_adc.divider", self.divider, 1.0)?;
        if !FULL_SCALES.iter().any(|&f| (f - self.full_scale_v).abs() < 1e-9) {
            return Err(bad(
                "supply_adc.full_scale_v",
                self.full_scale_v,
                "one of 6.144, 4.096, 2.048, 1.024, 0.512, 0.256",
            ));
        }
        let top = SUPPLY_PLAUSIBLE_V.1.max(supply_v) * self.divider;
        if top > self.full_scale_v + 1e-9 {
            return Err(bad(
                "supply_adc.full_scale_v",
                self.full_scale_v,
                &format!(
                    "a supply of up to {} V reaches {top:.2} V at the ADC through divider {}: choose a larger range or a smaller divider",
                    SUPPLY_PLAUSIBLE_V.1.max(supply_v),
                    self.divider
                ),
            ));
        }
        if self.every_scans == 0 || self.every_scans > 100_000 {
            return Err(bad("supply_adc.every_scans", self.every_scans, "between 1 and 100000"));
        }
        Ok(())
    }

    /// Supply volts for a raw count of its ADC.
    pub fn volts(&self, raw: i16) -> f64 {
        f64::from(raw) * self.full_scale_v / 32768.0 / self.divider
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_the_field() {
        assert_eq!(SenseConfig::default().validate(), Ok(()));
        let e = SenseConfig { address: 0x50, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "address");
        assert!(e.to_string().starts_with("sense.address = 0x50"), "{e}");
        let e = SenseConfig { data_rate_sps: 1000, ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("one of 8, 16"), "{e}");
        let e =
            SenseConfig { sensor: "acs999".into(), ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("unknown sensor model"), "{e}");
        let e = SenseConfig { full_scale_v: 4.096, ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("divider"), "{e}");
        assert_eq!(
            SenseConfig { full_scale_v: 4.096, divider: 0.66, ..Default::default() }.validate(),
            Ok(())
        );
        let e = SenseConfig { nominal_battery_v: f64::NAN, ..Default::default() }
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "nominal_battery_v");
        let with = |sa: SupplyAdcConfig| SenseConfig { supply_adc: Some(sa), ..Default::default() };
        assert_eq!(with(SupplyAdcConfig::default()).validate(), Ok(()));
        let e =
            with(SupplyAdcConfig { address: 0x48, ..Default::default() }).validate().unwrap_err();
        assert!(e.to_string().starts_with("sense.supply_adc.address = 0x48"), "{e}");
        assert!(e.to_string().contains("not the current ADC's 0x48"), "{e}");
        let e = with(SupplyAdcConfig { channel: 4, ..Default::default() }).validate().unwrap_err();
        assert_eq!(e.field, "supply_adc.channel");
        let e = with(SupplyAdcConfig { full_scale_v: 4.096, ..Default::default() })
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("smaller divider"), "{e}");
        assert_eq!(
            with(SupplyAdcConfig { full_scale_v: 4.096, divider: 0.5, ..Default::default() })
                .validate(),
            Ok(())
        );
    }
}
