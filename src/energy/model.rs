//! λ (kJ/m) and γ (kJ/deg): the two numbers the whole planner optimises with.

use serde::{Deserialize, Serialize};

/// The paper's linear energy model: `E = λ·distance + γ·Σ turn angles`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnergyModel {
    /// Energy per metre of flight, kJ/m (paper: 0.1164).
    pub lambda_kj_per_m: f64,
    /// Energy per degree of exterior turn, kJ/deg (paper: 0.0173).
    pub gamma_kj_per_deg: f64,
}

/// A model parameter that cannot be flown with.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error(
        "{name} = {value} is not valid: it must be a finite number from {lo} to {hi} (the paper's value is {paper})"
    )]
    OutOfRange { name: &'static str, value: f64, lo: f64, hi: f64, paper: f64 },
}

impl EnergyModel {
    /// λ measured on the UB-ANC drone (paper, Fig. 2a).
    pub const PAPER_LAMBDA: f64 = 0.1164;
    /// γ measured on the UB-ANC drone (paper, Fig. 2c).
    pub const PAPER_GAMMA: f64 = 0.0173;

    /// λ a multirotor can have, kJ/m: from a micro drone (1 J/m) to a
    /// heavy lifter ten times the paper's hundred times over.
    pub const LAMBDA_RANGE: (f64, f64) = (1e-3, 10.0);
    /// γ, kJ/deg: a turn from a hundredth of a joule to 1 kJ per degree.
    pub const GAMMA_RANGE: (f64, f64) = (1e-5, 1.0);

    /// The paper's model.
    pub const PAPER: EnergyModel =
        EnergyModel { lambda_kj_per_m: Self::PAPER_LAMBDA, gamma_kj_per_deg: Self::PAPER_GAMMA };

    /// A model from user-supplied numbers, refusing zero, negative and non-finite values.
    pub fn new(lambda_kj_per_m: f64, gamma_kj_per_deg: f64) -> Result<Self, ModelError> {
        check("lambda (kJ/m)", lambda_kj_per_m, Self::LAMBDA_RANGE, Self::PAPER_LAMBDA)?;
        check("gamma (kJ/deg)", gamma_kj_per_deg, Self::GAMMA_RANGE, Self::PAPER_GAMMA)?;
        Ok(EnergyModel { lambda_kj_per_m, gamma_kj_per_deg })
    }

    /// A turn-blind model (γ = 0): the distance-only planner the paper compares against.
    pub fn distance_only(self) -> Self {
        EnergyModel { gamma_kj_per_deg: 0.0, ..self }
    }

    /// Energy of flying `metres` straight, kJ.
    pub fn distance_kj(&self, metres: f64) -> f64 {
        self.lambda_kj_per_m * metres
    }

    /// Energy of one exterior turn of `degrees`, kJ.
    pub fn turn_kj(&self, degrees: f64) -> f64 {
        self.gamma_kj_per_deg * degrees
    }
}

impl Default for EnergyModel {
    fn default() -> Self {
        Self::PAPER
    }
}

fn check(
    name: &'static str,
    value: f64,
    (lo, hi): (f64, f64),
    paper: f64,
) -> Result<(), ModelError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ModelError::OutOfRange { name, value, lo, hi, paper })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_non_positive_and_nan() {
        assert!(EnergyModel::new(0.0, 0.01).is_err());
        assert!(EnergyModel::new(0.1, -0.01).is_err());
        assert!(EnergyModel::new(f64::NAN, 0.01).is_err());
        let err = EnergyModel::new(0.1, f64::INFINITY).unwrap_err().to_string();
        assert!(err.contains("gamma"), "{err}");
        assert_eq!(EnergyModel::new(0.1164, 0.0173), Ok(EnergyModel::PAPER));
        // Values no drone has: refused with the range.
        let err = EnergyModel::new(1e8, 0.0173).unwrap_err().to_string();
        assert!(err.contains("1e-3") || err.contains("0.001"), "{err}");
        assert!(EnergyModel::new(0.1, 1e308).is_err());
    }

    #[test]
    fn energy_is_linear() {
        let m = EnergyModel::PAPER;
        assert!((m.distance_kj(100.0) - 11.64).abs() < 1e-12);
        assert!((m.turn_kj(90.0) - 1.557).abs() < 1e-12);
    }
}
