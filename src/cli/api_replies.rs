//! The control API's replies as the CLI reads them: typed views with the
//! fields it prints, so a reply that lacks one (a daemon of another
//! version) is an error naming the field, not a blank in the output.
//! Fields the daemon may leave out are `Option`s.

use eecpp::energy::EnergyModel;
use serde::Deserialize;

/// `GET /status`.
#[derive(Debug, Deserialize)]
pub struct Status {
    pub version: String,
    pub uptime_s: f64,
    pub link: Link,
    pub energy: Energy,
    pub policy: Policy,
    pub sampler: Sampler,
    pub api: Api,
}

#[derive(Debug, Deserialize)]
pub struct Link {
    pub link: String,
    pub armed: bool,
    pub mode: String,
}

#[derive(Debug, Deserialize)]
pub struct Energy {
    pub source: Option<String>,
    pub adc: Adc,
    pub autopilot_samples: u64,
    pub flight: Option<u64>,
    pub flight_kj: f64,
    pub power_w: f64,
    pub samples: u64,
    pub zero_error: Option<String>,
}

#[derive(Debug, Deserialize)]
pub struct Adc {
    pub state: String,
    pub since_s: f64,
    pub reason: Option<String>,
}

#[derive(Debug, Deserialize)]
pub struct Policy {
    pub model: EnergyModel,
    pub model_source: String,
    pub assignment: Option<String>,
    pub assignment_cells: usize,
    pub covered_cells: usize,
    pub replans: Vec<serde::de::IgnoredAny>,
    pub last_replan_error: Option<String>,
    pub autopilot_scale: AutopilotScale,
}

#[derive(Debug, Deserialize)]
pub struct AutopilotScale {
    pub note: String,
}

#[derive(Debug, Deserialize)]
pub struct Sampler {
    pub scans: u64,
    pub faults: u64,
    pub last_fault: Option<String>,
    pub supply_v: Option<f64>,
    pub supply_faults: u64,
}

#[derive(Debug, Deserialize)]
pub struct Api {
    pub fingerprint_sha256: Option<String>,
    pub read_token: bool,
}

/// `POST /replan`.
pub use eecpp::daemon::policy::ReplanReport as Replan;

/// `POST /assignment`.
#[derive(Debug, Deserialize)]
pub struct Assign {
    pub drone: usize,
    pub cells: usize,
    pub source: String,
    pub path: String,
    pub replan: Option<Replan>,
    pub replan_error: Option<String>,
}

/// `POST /calibration`.
#[derive(Debug, Deserialize)]
pub struct Calibration {
    pub items: usize,
    pub pattern_legs: usize,
    pub note: String,
}

/// Parses a reply of `route`, naming the route and the field that is wrong.
pub fn parse<T: serde::de::DeserializeOwned>(route: &str, body: &str) -> anyhow::Result<T> {
    serde_json::from_str(body).map_err(|e| {
        anyhow::anyhow!("the daemon's reply to {route} is not what this eecpp reads: {e}")
    })
}
