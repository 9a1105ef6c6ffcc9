//! The daemon's configuration file (TOML): every section and field with its
//! default, and the checks that refuse a value with a message naming the
//! field and what would be valid. `config/eecpp.toml` documents each field.

use crate::energy::EnergyModel;
use crate::energy::fit::{FitOptions, Weighting};
use crate::sense::SenseConfig;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonConfig {
    pub link: LinkSection,
    pub sense: SenseConfig,
    pub store: StoreSection,
    pub model: ModelSection,
    pub fit: FitSection,
    pub replan: ReplanSection,
    pub reserve: ReserveSection,
    pub gcs: GcsSection,
    pub api: ApiSection,
}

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
    pub vertical: super::vertical::VerticalMode,
}

impl Default for ModelSection {
    fn default() -> Self {
        ModelSection {
            lambda_kj_per_m: EnergyModel::PAPER_LAMBDA,
            gamma_kj_per_deg: EnergyModel::PAPER_GAMMA,
            resume: true,
            vertical: super::vertical::VerticalMode::Lambda,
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

/// A token given inline (`field`) or in a file (`field_file`, first line),
/// at least 16 characters either way.
fn token_from(
    field: &str,
    inline: &Option<String>,
    file: &Option<PathBuf>,
) -> Result<Option<String>, String> {
    let (t, from) = match (inline, file) {
        (Some(t), _) => (t.trim().to_string(), field.to_string()),
        (None, Some(p)) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("{field}_file {}: cannot read: {e}", p.display()))?;
            (
                text.lines().next().unwrap_or("").trim().to_string(),
                format!("{field}_file {}", p.display()),
            )
        }
        (None, None) => return Ok(None),
    };
    if t.len() < 16 {
        return Err(format!("{from}: the token must be at least 16 characters"));
    }
    Ok(Some(t))
}

/// A setting that cannot be used, named as in the file.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{field} = {value}: {expected}")]
pub struct FieldError {
    pub field: String,
    pub value: String,
    pub expected: String,
}

fn bad(field: &str, value: impl std::fmt::Display, expected: &str) -> FieldError {
    FieldError { field: field.into(), value: value.to_string(), expected: expected.into() }
}

fn within(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(bad(field, v, &format!("must be between {lo} and {hi}")))
    }
}

impl DaemonConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<DaemonConfig, String> {
        let text = crate::limited::read_text(path, crate::limited::CONFIG_BYTES)
            .map_err(|e| format!("{}: cannot read the config: {e}", path.display()))?;
        Self::parse(&text).map_err(|m| format!("{}: {m}", path.display()))
    }

    /// Parses and checks config text.
    pub fn parse(text: &str) -> Result<DaemonConfig, String> {
        let cfg: DaemonConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        cfg.validate().map_err(|e| e.to_string())?;
        Ok(cfg)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), FieldError> {
        crate::mav::parse_address(&self.link.address)
            .map_err(|m| bad("link.address", &self.link.address, &m))?;
        within("link.heartbeat_timeout_s", self.link.heartbeat_timeout_s, 0.5, 60.0)?;
        if self.link.component_id == 0 {
            return Err(bad("link.component_id", 0, "must be 1..=255 (191 = onboard computer)"));
        }
        self.sense.validate().map_err(|e| FieldError {
            field: format!("sense.{}", e.field),
            value: e.value,
            expected: e.expected,
        })?;
        if self.store.dir.as_os_str().is_empty() {
            return Err(bad("store.dir", "\"\"", "must name a directory"));
        }
        if !(10..=60_000).contains(&self.store.flush_interval_ms) {
            return Err(bad(
                "store.flush_interval_ms",
                self.store.flush_interval_ms,
                "must be between 10 and 60000",
            ));
        }
        if let Err(crate::energy::ModelError::OutOfRange { name, value, lo, hi, paper }) =
            EnergyModel::new(self.model.lambda_kj_per_m, self.model.gamma_kj_per_deg)
        {
            let field = if name.starts_with("lambda") {
                "model.lambda_kj_per_m"
            } else {
                "model.gamma_kj_per_deg"
            };
            return Err(bad(
                field,
                value,
                &format!(
                    "must be a finite number from {lo} to {hi} (the paper's value is {paper})"
                ),
            ));
        }
        if self.fit.window_flights == 0 {
            return Err(bad("fit.window_flights", 0, "must be at least 1"));
        }
        if self.fit.window_segments < 3 {
            return Err(bad("fit.window_segments", self.fit.window_segments, "must be at least 3"));
        }
        if self.fit.min_segments < 3 {
            return Err(bad("fit.min_segments", self.fit.min_segments, "must be at least 3"));
        }
        within("fit.outlier_k", self.fit.outlier_k, 1.0, 1e9)?;
        within("fit.min_change", self.fit.min_change, 0.0, 1.0)?;
        within("replan.ratio_change", self.replan.ratio_change, 0.0, 10.0)?;
        if !(1..=10_000).contains(&self.replan.time_ms) {
            return Err(bad("replan.time_ms", self.replan.time_ms, "must be between 1 and 10000"));
        }
        within("replan.kicks_per_cell", self.replan.kicks_per_cell, 0.0, 100.0)?;
        within("replan.coverage_min_alt_m", self.replan.coverage_min_alt_m, 0.0, 500.0)?;
        within("reserve.capacity_wh", self.reserve.capacity_wh, 1.0, 100_000.0)?;
        within("reserve.margin", self.reserve.margin, 0.0, 0.9)?;
        if self.gcs.battery_id == 0 {
            return Err(bad(
                "gcs.battery_id",
                0,
                "0 is the autopilot's own battery: use 1..=255 (e.g. 7)",
            ));
        }
        within("gcs.rate_hz", self.gcs.rate_hz, 0.1, 50.0)?;
        if self.api.enabled {
            within("api.request_timeout_s", self.api.request_timeout_s, 0.2, 300.0)?;
            if !(1..=1024).contains(&self.api.max_connections) {
                return Err(bad("api.max_connections", self.api.max_connections, "use 1..=1024"));
            }
            let addr: SocketAddr = self.api.bind.parse().map_err(|_| {
                bad("api.bind", &self.api.bind, "must be IP:PORT, e.g. 127.0.0.1:8787")
            })?;
            if !addr.ip().is_loopback() && self.api.token.is_none() && self.api.token_file.is_none()
            {
                return Err(bad(
                    "api.bind",
                    &self.api.bind,
                    "binding beyond loopback needs api.token or api.token_file (a bearer token clients must send)",
                ));
            }
            if let Some(t) = &self.api.token
                && t.trim().len() < 16
            {
                return Err(bad("api.token", "(hidden)", "must be at least 16 characters"));
            }
            if let Some(p) = &self.api.token_file
                && self.api.token.is_none()
                && let Err(e) = self.api_token()
            {
                return Err(bad(
                    "api.token_file",
                    p.display(),
                    &format!("{e} (a readable file whose first line is the token)"),
                ));
            }
            self.validate_read_token()?;
            if !["auto", "on"].contains(&self.api.tls.as_str()) {
                return Err(bad(
                    "api.tls",
                    &self.api.tls,
                    "use \"auto\" (TLS beyond loopback) or \"on\" (always)",
                ));
            }
            if self.api.tls_cert.is_some() != self.api.tls_key.is_some() {
                return Err(bad(
                    "api.tls_cert",
                    self.api.tls_cert.as_deref().unwrap_or(Path::new("(none)")).display(),
                    "give api.tls_cert and api.tls_key together (or neither: a certificate is made at first start)",
                ));
            }
        }
        Ok(())
    }

    fn validate_read_token(&self) -> Result<(), FieldError> {
        if self.api.read_token.is_none() && self.api.read_token_file.is_none() {
            return Ok(());
        }
        if self.api.token.is_none() && self.api.token_file.is_none() {
            return Err(bad(
                "api.read_token",
                "(hidden)",
                "a read-only token needs a control token beside it (api.token or api.token_file)",
            ));
        }
        let field =
            if self.api.read_token.is_some() { "api.read_token" } else { "api.read_token_file" };
        match (self.api_read_token(), self.api_token()) {
            (Err(e), _) => Err(bad(field, "(hidden)", &e)),
            (Ok(r), Ok(c)) if r.is_some() && r == c => {
                Err(bad(field, "(hidden)", "must differ from the control token"))
            }
            _ => Ok(()),
        }
    }

    /// Whether the API is served over TLS.
    pub fn api_tls(&self) -> bool {
        let beyond = self.api.bind.parse::<SocketAddr>().is_ok_and(|a| !a.ip().is_loopback());
        self.api.tls == "on" || beyond
    }

    /// The API's certificate and key files, and whether they are the
    /// daemon's own (made at first start when missing).
    pub fn api_tls_files(&self) -> (PathBuf, PathBuf, bool) {
        match (&self.api.tls_cert, &self.api.tls_key) {
            (Some(c), Some(k)) => (c.clone(), k.clone(), false),
            _ => (
                crate::store::beside(&self.store.dir, "api-cert.pem"),
                crate::store::beside(&self.store.dir, "api-key.pem"),
                true,
            ),
        }
    }

    /// The read-only token, from `api.read_token` or `api.read_token_file`.
    pub fn api_read_token(&self) -> Result<Option<String>, String> {
        token_from("api.read_token", &self.api.read_token, &self.api.read_token_file)
    }

    /// The bearer token, read from `api.token` or `api.token_file`.
    pub fn api_token(&self) -> Result<Option<String>, String> {
        token_from("api.token", &self.api.token, &self.api.token_file)
    }

    /// The starting model from the file.
    pub fn model(&self) -> EnergyModel {
        EnergyModel {
            lambda_kj_per_m: self.model.lambda_kj_per_m,
            gamma_kj_per_deg: self.model.gamma_kj_per_deg,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = DaemonConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(DaemonConfig::parse(&text).unwrap(), c);
    }

    /// Every key the daemon reads is in the shipped config file, and the file parses.
    #[test]
    fn the_shipped_file_documents_every_field() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/eecpp.toml");
        let text = std::fs::read_to_string(path).unwrap();
        DaemonConfig::parse(&text).unwrap();
        // Uncomment the optional keys too, then compare key sets with the defaults.
        let all: String = text
            .lines()
            .map(|l| match l.strip_prefix("# ") {
                Some(rest)
                    if rest
                        .split_once(" = ")
                        .is_some_and(|(k, _)| !k.is_empty() && !k.contains(' ')) =>
                {
                    rest
                }
                _ => l,
            })
            .collect::<Vec<_>>()
            .join("\n");
        let file: toml::Table = toml::from_str(&all).unwrap();
        let defaults: toml::Table =
            toml::from_str(&toml::to_string(&DaemonConfig::default()).unwrap()).unwrap();
        fn keys(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
            for (k, v) in t {
                let name = format!("{prefix}{k}");
                match v {
                    toml::Value::Table(sub) => keys(sub, &format!("{name}."), out),
                    _ => out.push(name),
                }
            }
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        keys(&file, "", &mut a);
        keys(&defaults, "", &mut b);
        for k in &b {
            assert!(a.contains(k), "config/eecpp.toml does not document {k}");
        }
    }

    /// The commented-out supply ADC example is a working configuration.
    #[test]
    fn the_shipped_supply_adc_example_parses() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/eecpp.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let mut left = 0;
        let enabled: Vec<&str> = text
            .lines()
            .map(|l| {
                if l == "# [sense.supply_adc]" {
                    left = 6;
                }
                if left > 0 {
                    left -= 1;
                    l.strip_prefix("# ").unwrap_or(l)
                } else {
                    l
                }
            })
            .collect();
        let c = DaemonConfig::parse(&enabled.join("\n")).unwrap();
        assert_eq!(c.sense.supply_adc, Some(crate::sense::SupplyAdcConfig::default()));
    }

    #[test]
    fn errors_name_the_field() {
        let e = DaemonConfig::parse("[fit]\nmin_segments = 1\n").unwrap_err();
        assert!(e.contains("fit.min_segments = 1"), "{e}");
        let e = DaemonConfig::parse("[api]\nbind = \"0.0.0.0:8787\"\n").unwrap_err();
        assert!(e.contains("api.bind") && e.contains("token"), "{e}");
        let e = DaemonConfig::parse("[sense]\ndata_rate_sps = 900\n").unwrap_err();
        assert!(e.contains("sense.data_rate_sps = 900"), "{e}");
        let e = DaemonConfig::parse("[replan]\nratio = 0.1\n").unwrap_err();
        assert!(e.contains("unknown field") && e.contains("ratio"), "{e}");
        let e = DaemonConfig::parse("[link]\naddress = \"carrier-pigeon\"\n").unwrap_err();
        assert!(e.contains("link.address"), "{e}");
        let e = DaemonConfig::parse("[reserve]\naction = \"panic\"\n").unwrap_err();
        assert!(e.contains("drop-cells"), "{e}");
        let ok = DaemonConfig::parse(
            "[api]\nbind = \"0.0.0.0:8787\"\ntoken = \"0123456789abcdef0123\"\n",
        );
        assert!(ok.is_ok());
    }
}
