//! ACS712 hall-effect current sensors: output volts to amps.
//!
//! The sensor idles at half its supply and moves by its sensitivity per amp;
//! both scale with the supply (it is ratiometric), and the datasheet figures
//! are at 5 V. I = (V − V_zero) / (sensitivity · Vcc / 5 V).

use serde::{Deserialize, Serialize};

/// A sensor part, by its current range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorModel {
    /// ±5 A, 185 mV/A.
    Acs712_5a,
    /// ±20 A, 100 mV/A.
    Acs712_20a,
    /// ±30 A, 66 mV/A.
    Acs712_30a,
}

impl SensorModel {
    /// Sensitivity at a 5 V supply, V/A.
    pub fn sensitivity_v_per_a(self) -> f64 {
        match self {
            SensorModel::Acs712_5a => 0.185,
            SensorModel::Acs712_20a => 0.100,
            SensorModel::Acs712_30a => 0.066,
        }
    }

    /// Parses the config spelling (`acs712-20a`, …).
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "acs712-5a" => Ok(SensorModel::Acs712_5a),
            "acs712-20a" => Ok(SensorModel::Acs712_20a),
            "acs712-30a" => Ok(SensorModel::Acs712_30a),
            other => Err(format!(
                "unknown sensor model '{other}': use acs712-5a, acs712-20a, acs712-30a, or give sensitivity_v_per_a"
            )),
        }
    }
}

/// Converts one channel's sensor volts to amps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Acs712 {
    /// V/A at 5 V.
    pub sensitivity_5v: f64,
    /// Nominal sensor supply, volts.
    pub supply_v: f64,
}

/// Volts from a rail within which the ACS712 output is no longer linear.
const RAIL_MARGIN_V: f64 = 0.3;

impl Acs712 {
    /// Amps for `volts` at the sensor output with zero offset `zero_v`; the
    /// measured supply, when known, replaces the nominal one.
    pub fn amps(&self, volts: f64, zero_v: f64, measured_supply_v: Option<f64>) -> f64 {
        let vcc = measured_supply_v.unwrap_or(self.supply_v);
        (volts - zero_v) / (self.sensitivity_5v * vcc / 5.0)
    }

    /// The output is at the edge of its swing: the current reads low.
    pub fn saturated(&self, volts: f64, measured_supply_v: Option<f64>) -> bool {
        let vcc = measured_supply_v.unwrap_or(self.supply_v);
        volts <= RAIL_MARGIN_V || volts >= vcc - RAIL_MARGIN_V
    }

    /// Where the output sits at zero current before calibration.
    pub fn nominal_zero_v(&self) -> f64 {
        self.supply_v / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datasheet_sensitivities_and_ratiometry() {
        let s =
            Acs712 { sensitivity_5v: SensorModel::Acs712_20a.sensitivity_v_per_a(), supply_v: 5.0 };
        assert!((s.amps(3.5, 2.5, None) - 10.0).abs() < 1e-12);
        assert!((s.amps(1.5, 2.5, None) + 10.0).abs() < 1e-12);
        // At 4.8 V supply the sensitivity drops by 4 %.
        assert!((s.amps(2.4 + 0.96, 2.4, Some(4.8)) - 10.0).abs() < 1e-9);
        assert!(s.saturated(4.8, None) && s.saturated(0.1, None) && !s.saturated(2.5, None));
        assert_eq!(SensorModel::parse("ACS712-30A"), Ok(SensorModel::Acs712_30a));
        assert!(
            SensorModel::parse("acs758").unwrap_err().contains("unknown sensor model 'acs758'")
        );
        assert!((SensorModel::Acs712_5a.sensitivity_v_per_a() - 0.185).abs() < 1e-12);
    }
}
