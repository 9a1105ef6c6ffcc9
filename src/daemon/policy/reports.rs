//! What the policy reports: its status and the reports of each action,
//! as the API serves them.

use super::*;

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
