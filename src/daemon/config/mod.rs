//! The daemon's configuration file (TOML): every section and field with its
//! default, and the checks that refuse a value with a message naming the
//! field and what would be valid. `config/eecpp.toml` documents each field.

use crate::energy::EnergyModel;
use crate::energy::fit::{FitOptions, Weighting};
use crate::sense::SenseConfig;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

mod sections;
mod validate;

pub use sections::*;
pub use validate::FieldError;

/// Why a configuration cannot be used: the file, its TOML, a field's value
/// or a token; each message names the file or field and what would do.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    #[error("{}: cannot read the config: {error}", path.display())]
    Unreadable { path: PathBuf, error: String },
    /// Not TOML, an unknown field, a value of the wrong type (toml's words).
    #[error("{0}")]
    Syntax(String),
    #[error(transparent)]
    Field(#[from] FieldError),
    /// A token that cannot be read or is too short (`from`: the field, or the file).
    #[error("{from}: {why}")]
    Token { from: String, why: String },
    /// Any of the above in a file.
    #[error("{}: {error}", path.display())]
    InFile { path: PathBuf, error: Box<ConfigError> },
}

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

/// A token given inline (`field`) or in a file (`field_file`, first line),
/// at least 16 characters either way.
fn token_from(
    field: &str,
    inline: &Option<String>,
    file: &Option<PathBuf>,
) -> Result<Option<String>, ConfigError> {
    let (t, from) = match (inline, file) {
        (Some(t), _) => (t.trim().to_string(), field.to_string()),
        (None, Some(p)) => {
            let text = std::fs::read_to_string(p).map_err(|e| ConfigError::Token {
                from: format!("{field}_file {}", p.display()),
                why: format!("cannot read: {e}"),
            })?;
            (
                text.lines().next().unwrap_or("").trim().to_string(),
                format!("{field}_file {}", p.display()),
            )
        }
        (None, None) => return Ok(None),
    };
    if t.len() < 16 {
        return Err(ConfigError::Token {
            from,
            why: "the token must be at least 16 characters".into(),
        });
    }
    Ok(Some(t))
}

impl DaemonConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<DaemonConfig, ConfigError> {
        let text = crate::limited::read_text(path, crate::limited::CONFIG_BYTES).map_err(|e| {
            ConfigError::Unreadable { path: path.to_path_buf(), error: e.to_string() }
        })?;
        Self::parse(&text)
            .map_err(|e| ConfigError::InFile { path: path.to_path_buf(), error: Box::new(e) })
    }

    /// Parses and checks config text.
    pub fn parse(text: &str) -> Result<DaemonConfig, ConfigError> {
        let cfg: DaemonConfig =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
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
    pub fn api_read_token(&self) -> Result<Option<String>, ConfigError> {
        token_from("api.read_token", &self.api.read_token, &self.api.read_token_file)
    }

    /// The bearer token, read from `api.token` or `api.token_file`.
    pub fn api_token(&self) -> Result<Option<String>, ConfigError> {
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
        let parse_err = |text: &str| DaemonConfig::parse(text).unwrap_err().to_string();
        let e = parse_err("[fit]\nmin_segments = 1\n");
        assert!(e.contains("fit.min_segments = 1"), "{e}");
        let e = parse_err("[api]\nbind = \"0.0.0.0:8787\"\n");
        assert!(e.contains("api.bind") && e.contains("token"), "{e}");
        let e = parse_err("[sense]\ndata_rate_sps = 900\n");
        assert!(e.contains("sense.data_rate_sps = 900"), "{e}");
        let e = parse_err("[replan]\nratio = 0.1\n");
        assert!(e.contains("unknown field") && e.contains("ratio"), "{e}");
        let e = parse_err("[link]\naddress = \"carrier-pigeon\"\n");
        assert!(e.contains("link.address"), "{e}");
        let e = parse_err("[reserve]\naction = \"panic\"\n");
        assert!(e.contains("drop-cells"), "{e}");
        let ok = DaemonConfig::parse(
            "[api]\nbind = \"0.0.0.0:8787\"\ntoken = \"0123456789abcdef0123\"\n",
        );
        assert!(ok.is_ok());
    }
}
