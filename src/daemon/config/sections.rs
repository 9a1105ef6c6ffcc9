//! The config file's sections, each field with its default.

use super::*;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkSection {
    /// serial:/dev/serial0:921600, udpin:0.0.0.0:14550, tcpout:127.0.0.1:5760, …
    pub address: String,
    /// Seconds of autopilot silence before the link counts as lost.
    pub heartbeat_timeout_s: f64,
    /// Our MAVLink component id (191 = onboard computer).
    pub component_id: u8,
    /// The daemon's time base: "system" (this computer's monotonic clock)
    /// or "autopilot" (the autopilot's boot clock, for SITL run faster than
    /// real time; on a real vehicle the two agree).
    pub clock: ClockSource,
}

/// Which clock times samples, positions and legs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockSource {
    #[default]
    System,
    Autopilot,
}

impl Default for LinkSection {
    fn default() -> Self {
        LinkSection {
            address: "tcpout:127.0.0.1:5760".into(),
            heartbeat_timeout_s: 4.0,
            component_id: 191,
            clock: ClockSource::System,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StoreSection {
    pub dir: PathBuf,
    /// Keep at most this many flights (0 = no limit).
    pub max_flights: usize,
    /// Keep at most this many MiB of flight logs (0 = no limit).
    pub max_mib: u64,
    /// Samples reach the disk at least this often, milliseconds.
    pub flush_interval_ms: u64,
}

impl Default for StoreSection {
    fn default() -> Self {
        StoreSection {
            dir: "/var/lib/eecpp/store".into(),
            max_flights: 1000,
            max_mib: 2048,
            flush_interval_ms: 500,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelSection {
    pub lambda_kj_per_m: f64,
    pub gamma_kj_per_deg: f64,
    /// Start from the last adopted fit in the store instead of the numbers above.
    pub resume: bool,
    /// How take-off and landing are charged in predictions: "lambda" (the
    /// paper's λ per metre) or "measured" (learned from recent flights).
    pub vertical: super::super::vertical::VerticalMode,
}

impl Default for ModelSection {
    fn default() -> Self {
        ModelSection {
            lambda_kj_per_m: EnergyModel::PAPER_LAMBDA,
            gamma_kj_per_deg: EnergyModel::PAPER_GAMMA,
            resume: true,
            vertical: super::super::vertical::VerticalMode::Lambda,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitSection {
    /// Segments of this many most recent flights (this one included) enter a fit.
    pub window_flights: usize,
    /// At most this many most recent segments enter a fit.
    pub window_segments: usize,
    pub min_segments: usize,
    pub outlier_k: f64,
    pub min_change: f64,
    /// `relative` (weights 1/Ê², the default) or `uniform` (plain least squares).
    pub weighting: Weighting,
}

impl Default for FitSection {
    fn default() -> Self {
        let o = FitOptions::default();
        FitSection {
            window_flights: 5,
            window_segments: 400,
            min_segments: o.min_segments,
            outlier_k: o.outlier_k,
            min_change: o.min_change,
            weighting: o.weighting,
        }
    }
}

impl FitSection {
    pub fn options(&self) -> FitOptions {
        FitOptions {
            min_segments: self.min_segments,
            outlier_k: self.outlier_k,
            min_change: self.min_change,
            weighting: self.weighting,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplanSection {
    /// Replan the remaining cells in flight.
    pub enabled: bool,
    /// The drone's assignment (`drone-<k>.assignment.json` from `eecpp plan --out`).
    pub assignment: Option<PathBuf>,
    /// Replan when an adopted model changes γ/λ (the only ratio a plan depends on) by this share.
    pub ratio_change: f64,
    /// LKH-D time budget onboard, milliseconds.
    pub time_ms: u64,
    /// LKH-D kicks per remaining cell (the time budget stops it earlier on a slow computer).
    pub kicks_per_cell: f64,
    pub seed: u64,
    /// Positions below this height above home do not cover cells, metres.
    pub coverage_min_alt_m: f64,
}

impl Default for ReplanSection {
    fn default() -> Self {
        ReplanSection {
            enabled: true,
            assignment: None,
            ratio_change: 0.10,
            time_ms: 15,
            kicks_per_cell: 1.0,
            seed: 1,
            coverage_min_alt_m: 2.0,
        }
    }
}

/// What to do when the battery will not last.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReserveAction {
    /// Drop the cells farthest from home from this flight (reported uncovered), then RTL if still short.
    DropCells,
    /// Command return to launch.
    Rtl,
    /// Only log and report.
    Warn,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReserveSection {
    pub enabled: bool,
    /// Usable battery energy at take-off, watt-hours.
    pub capacity_wh: f64,
    /// Share of the capacity that must be left at landing.
    pub margin: f64,
    pub action: ReserveAction,
    /// Also believe the autopilot's remaining % when it is lower than ours.
    pub use_autopilot_remaining: bool,
}

impl Default for ReserveSection {
    fn default() -> Self {
        ReserveSection {
            enabled: true,
            capacity_wh: 222.0,
            margin: 0.20,
            action: ReserveAction::DropCells,
            use_autopilot_remaining: false,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GcsSection {
    pub enabled: bool,
    /// BATTERY_STATUS id our energy is published under (autopilots use 0..).
    pub battery_id: u8,
    pub rate_hz: f64,
}

impl Default for GcsSection {
    fn default() -> Self {
        GcsSection { enabled: true, battery_id: 7, rate_hz: 1.0 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ApiSection {
    pub enabled: bool,
    pub bind: String,
    /// Bearer token; required when `bind` is not a loopback address.
    pub token: Option<String>,
    /// Or read the token from this file (first line).
    pub token_file: Option<PathBuf>,
    /// A second, read-only token (for `eecpp pull` and dashboards): it may
    /// GET status, flights, logs and fits, but not replan, assign or fly.
    pub read_token: Option<String>,
    /// Or read the read-only token from this file (first line).
    pub read_token_file: Option<PathBuf>,
    /// `auto`: TLS when `bind` is not a loopback address; `on`: always.
    pub tls: String,
    /// The certificate (PEM) to serve; none: one made at first start and
    /// kept beside the store (`api-cert.pem`, `api-key.pem`).
    pub tls_cert: Option<PathBuf>,
    /// Its private key (PEM, PKCS#8, RSA or SEC1).
    pub tls_key: Option<PathBuf>,
    /// Host names clients may use to reach the API (the `Host` header),
    /// besides its IP addresses and, on loopback, `localhost`.
    pub hosts: Vec<String>,
    /// Connections served at once; more are closed as they arrive.
    pub max_connections: usize,
    /// Seconds a request's headers, and then its body, may take to arrive
    /// (an idle keep-alive connection is closed after this too).
    pub request_timeout_s: f64,
}

impl Default for ApiSection {
    fn default() -> Self {
        ApiSection {
            enabled: true,
            bind: "127.0.0.1:8787".into(),
            token: None,
            token_file: None,
            read_token: None,
            read_token_file: None,
            tls: "auto".into(),
            tls_cert: None,
            tls_key: None,
            hosts: Vec::new(),
            max_connections: 32,
            request_timeout_s: 10.0,
        }
    }
}
