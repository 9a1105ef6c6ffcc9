//! What the policy publishes and reports — its status, the report of each
//! action, the autopilot monitor's scale — as the API, the GCS display and
//! the monitor read them. Plain data, shared without importing the policy.

use super::reserve::ReserveCheck;
use crate::area::Cell;
use crate::energy::EnergyModel;
use crate::energy::fit::{Fit, Verdict};
use crate::store::FlightMeta;
use serde::Serialize;

/// What `POST /assignment` did.
#[derive(Clone, Debug, Serialize)]
pub struct AssignReport {
    pub drone: usize,
    pub cells: usize,
    pub source: String,
    /// Where the daemon keeps it.
    pub path: String,
    /// The replan made because the drone was flying.
    pub replan: Option<ReplanReport>,
    pub replan_error: Option<String>,
}

/// What `POST /calibration` did.
#[derive(Clone, Debug, Serialize)]
pub struct CalibrationReport {
    pub items: usize,
    pub pattern_legs: usize,
    pub started: bool,
    pub note: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct FitReport {
    pub fit: Fit,
    pub verdict: Verdict,
    pub unix_ms: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct ReplanReport {
    pub trigger: String,
    /// Daemon clock, seconds.
    pub at_s: f64,
    pub anchor_seq: u16,
    pub anchor_cell: Cell,
    pub cells: usize,
    pub waypoints: usize,
    pub items: usize,
    pub model: EnergyModel,
    /// Model energy of the remaining flight (drone → anchor → path → home → down), kJ.
    pub predicted_kj: f64,
    /// Logged energy of the flight when the plan was made, kJ.
    pub flight_kj_at: f64,
    pub plan_ms: f64,
    pub upload_ms: f64,
    pub dropped_cells: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct ReserveReport {
    pub check: ReserveCheck,
    pub action: Option<String>,
    pub at_s: f64,
}

/// How the last flight went against the last plan's prediction.
#[derive(Clone, Debug, Serialize)]
pub struct FlightReport {
    pub id: u64,
    pub energy_kj: f64,
    pub segments: usize,
    pub replans: usize,
    pub predicted_remainder_kj: Option<f64>,
    pub logged_remainder_kj: Option<f64>,
    /// (logged − predicted) / logged.
    pub prediction_error: Option<f64>,
    pub dropped_cells: Vec<Cell>,
    pub covered_cells: usize,
    /// The whole flight's energy predicted at take-off, and (logged − predicted) / logged.
    pub predicted_flight_kj: Option<f64>,
    pub flight_prediction_error: Option<f64>,
    /// How the flight ended.
    pub ended: Option<String>,
}

/// What the policy publishes.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PolicyStatus {
    pub model: EnergyModel,
    pub model_source: String,
    /// The model the present mission was planned with (γ/λ decides the route).
    pub plan_model: Option<EnergyModel>,
    pub last_fit: Option<FitReport>,
    pub fits: u64,
    pub adopted_fits: u64,
    pub window_segments: usize,
    pub assignment: Option<String>,
    pub assignment_cells: usize,
    pub covered_cells: usize,
    pub replans: Vec<ReplanReport>,
    pub last_replan_error: Option<String>,
    pub reserve: Option<ReserveReport>,
    pub dropped_cells: Vec<Cell>,
    pub mission_items: usize,
    pub flight: Option<u64>,
    pub last_flight: Option<FlightReport>,
    /// How take-off and landing are charged now.
    pub vertical: Option<crate::daemon::vertical::VerticalTerms>,
    /// The ratio the fit applies to legs measured by the autopilot's battery monitor.
    pub autopilot_scale: AutopilotScale,
    /// Each source's scatter in the last fit and the weights it led to.
    pub source_scatter: Option<SourceScatter>,
    /// The open flight's energy predicted at take-off (model over the
    /// mission, take-off and landing included), kJ.
    pub predicted_flight_kj: Option<f64>,
}

/// How the autopilot's battery monitor reads against the ADC, from the
/// latest flight that had both long enough: its legs enter fits scaled by
/// `factor` (ADC-equivalent energy per autopilot energy).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AutopilotScale {
    pub factor: f64,
    /// The autopilot's energy per ADC energy, when measured.
    pub ratio: Option<f64>,
    pub from_flight: Option<u64>,
    pub overlap_s: f64,
    pub note: String,
}

impl Default for AutopilotScale {
    fn default() -> Self {
        AutopilotScale {
            factor: 1.0,
            ratio: None,
            from_flight: None,
            overlap_s: 0.0,
            note: "no flight with both the ADC and the autopilot's battery monitor yet: autopilot legs enter fits as measured".into(),
        }
    }
}

/// Both sources must have measured together this long for their ratio to count (s).
const SCALE_MIN_OVERLAP_S: f64 = 30.0;

impl AutopilotScale {
    /// From a closed flight, when it had both sources long enough.
    pub fn from_flight(meta: &FlightMeta) -> Option<AutopilotScale> {
        let c = meta.comparison?;
        let ratio = c.ratio().filter(|r| r.is_finite() && *r > 0.5 && *r < 2.0)?;
        (c.overlap_s >= SCALE_MIN_OVERLAP_S).then(|| AutopilotScale {
            factor: 1.0 / ratio,
            ratio: Some(ratio),
            from_flight: Some(meta.id),
            overlap_s: c.overlap_s,
            note: format!(
                "the autopilot's battery monitor read {:+.1} % against the ADC over {:.0} s of flight {}: its legs enter fits × {:.4}",
                (ratio - 1.0) * 100.0,
                c.overlap_s,
                meta.id,
                1.0 / ratio
            ),
        })
    }
}

/// How each energy source's legs scattered in the last fit.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SourceScatter {
    /// Relative RMS residual of the ADC's legs and of the autopilot's, and how many.
    pub ads1115: Option<f64>,
    pub autopilot: Option<f64>,
    pub ads1115_legs: usize,
    pub autopilot_legs: usize,
    /// Weight of an autopilot leg against an ADC leg in the fit (1 / noise²).
    pub autopilot_weight: f64,
}

/// Legs of a source needed before its scatter is trusted for weighting.
pub(super) const SCATTER_MIN_LEGS: usize = 5;
