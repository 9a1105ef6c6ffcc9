//! The checks that refuse a setting, each naming the field as in the file
//! and what would be valid; the first that fails is reported.

use super::*;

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
    /// Checks every field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_link_sense_store()?;
        self.validate_model_fit()?;
        self.validate_replan_reserve_gcs()?;
        if self.api.enabled {
            self.validate_api()?;
        }
        Ok(())
    }

    fn validate_link_sense_store(&self) -> Result<(), FieldError> {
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
        Ok(())
    }

    fn validate_model_fit(&self) -> Result<(), FieldError> {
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
        Ok(())
    }

    fn validate_replan_reserve_gcs(&self) -> Result<(), FieldError> {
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
        Ok(())
    }

    fn validate_api(&self) -> Result<(), FieldError> {
        within("api.request_timeout_s", self.api.request_timeout_s, 0.2, 300.0)?;
        if !(1..=1024).contains(&self.api.max_connections) {
            return Err(bad("api.max_connections", self.api.max_connections, "use 1..=1024"));
        }
        let addr: SocketAddr =
            self.api.bind.parse().map_err(|_| {
                bad("api.bind", &self.api.bind, "must be IP:PORT, e.g. 127.0.0.1:8787")
            })?;
        if !addr.ip().is_loopback() && self.api.token.is_none() && self.api.token_file.is_none() {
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
            (Err(e), _) => Err(bad(field, "(hidden)", &e.to_string())),
            (Ok(r), Ok(c)) if r.is_some() && r == c => {
                Err(bad(field, "(hidden)", "must differ from the control token"))
            }
            _ => Ok(()),
        }
    }
}
