//! A small blocking client of the daemon's control API, for `eecpp status`
//! and for `eecpp logs` while the daemon holds the store.

use anyhow::{Result, anyhow, bail};
use std::time::Duration;

/// Where the API is and how to authenticate.
#[derive(Clone, Debug)]
pub struct ApiClient {
    pub base: String,
    pub token: Option<String>,
}

impl ApiClient {
    fn agent() -> ureq::Agent {
        ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(35)))
            .build()
            .into()
    }

    fn finish(
        &self,
        path: &str,
        r: Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Result<String> {
        self.finish_with_headers(path, r).map(|(body, _)| body)
    }

    /// The body (any size: flight exports can be large) and the headers of
    /// a successful answer; an error naming the API otherwise.
    fn finish_with_headers(
        &self,
        path: &str,
        r: Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Result<(String, ureq::http::HeaderMap)> {
        let mut resp = r.map_err(|e| {
            anyhow!("cannot reach the daemon's API at {}: {e} (is `eecpp daemon` running? see api.bind)", self.base)
        })?;
        let status = resp.status();
        let body =
            resp.body_mut().with_config().limit(u64::MAX).read_to_string().map_err(|e| {
                anyhow!("{}{path}: the answer could not be read whole: {e}", self.base)
            })?;
        if status.as_u16() == 401 {
            bail!("{}{path}: the daemon wants a bearer token (--token or EECPP_TOKEN)", self.base);
        }
        if !status.is_success() {
            let msg = serde_json::from_str::<serde_json::Value>(&body)
                .ok()
                .and_then(|v| v["error"].as_str().map(str::to_string))
                .unwrap_or(body);
            bail!("{}{path}: {} {msg}", self.base, status.as_u16());
        }
        Ok((body, resp.headers().clone()))
    }

    /// GETs `path` and returns the body.
    pub fn get(&self, path: &str) -> Result<String> {
        self.get_with_headers(path).map(|(body, _)| body)
    }

    /// GETs `path` and returns the body and the answer's headers.
    pub fn get_with_headers(&self, path: &str) -> Result<(String, ureq::http::HeaderMap)> {
        let mut req = Self::agent().get(format!("{}{path}", self.base));
        if let Some(t) = &self.token {
            req = req.header("Authorization", format!("Bearer {t}"));
        }
        self.finish_with_headers(path, req.call())
    }

    /// POSTs a JSON body to `path` and returns the body (waits up to 90 s).
    pub fn post_json(&self, path: &str, body: &serde_json::Value) -> Result<String> {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(90)))
            .build()
            .into();
        let mut req =
            agent.post(format!("{}{path}", self.base)).header("Content-Type", "application/json");
        if let Some(t) = &self.token {
            req = req.header("Authorization", format!("Bearer {t}"));
        }
        self.finish(path, req.send(body.to_string()))
    }

    /// POSTs an empty JSON object to `path` and returns the body.
    pub fn post(&self, path: &str) -> Result<String> {
        let mut req = Self::agent()
            .post(format!("{}{path}", self.base))
            .header("Content-Type", "application/json");
        if let Some(t) = &self.token {
            req = req.header("Authorization", format!("Bearer {t}"));
        }
        self.finish(path, req.send("{}"))
    }
}
