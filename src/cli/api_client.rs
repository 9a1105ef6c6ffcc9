//! A small blocking client of the daemon's control API, for `eecpp status`,
//! `replan`, `assign`, `calibrate fly` and for `eecpp logs` while the daemon
//! holds the store. Over HTTPS the drone's certificate is pinned: the
//! fingerprint given (`--fingerprint` or `EECPP_FINGERPRINT`), else — on the
//! drone itself — that of the daemon's own certificate file.

use anyhow::{Result, anyhow};
use eecpp::http_client::{Endpoint, Scheme, block_on};
use eecpp::tls_pin::Fingerprint;
use std::path::Path;
use std::time::Duration;

/// Where the daemon keeps the certificate it made (its state directory).
pub const DEFAULT_CERT: &str = "/var/lib/eecpp/api-cert.pem";

/// Where the API is and how to authenticate.
#[derive(Clone, Debug)]
pub struct ApiClient {
    endpoint: Endpoint,
}

impl ApiClient {
    /// A client of the API at `base`; `fingerprint` pins its certificate
    /// over HTTPS (none: `EECPP_FINGERPRINT`, then the local daemon's own
    /// certificate file, if readable).
    pub fn new(base: &str, token: Option<String>, fingerprint: Option<&str>) -> Result<ApiClient> {
        let mut endpoint = Endpoint::parse(base).map_err(|e| anyhow!("the daemon's API {e}"))?;
        endpoint.token = token;
        if endpoint.scheme == Scheme::Https {
            let given =
                fingerprint.map(str::to_string).or_else(|| std::env::var("EECPP_FINGERPRINT").ok());
            endpoint.pin = match given {
                Some(f) => Some(Fingerprint::parse(&f).map_err(|e| anyhow!("--fingerprint: {e}"))?),
                None => certificate_fingerprint(Path::new(DEFAULT_CERT)).ok(),
            };
        }
        Ok(ApiClient { endpoint })
    }

    /// The API's address.
    pub fn base(&self) -> String {
        self.endpoint.url()
    }

    fn explain(&self, e: String) -> String {
        if e.contains("cannot connect") {
            format!("{e} (is `eecpp daemon` running? see api.bind)")
        } else if e.contains("no certificate fingerprint pinned") {
            format!(
                "{e}: check it against `eecpp status` on the drone, then give --fingerprint or EECPP_FINGERPRINT"
            )
        } else {
            e
        }
    }

    fn wrap(&self, r: std::result::Result<String, String>) -> Result<String> {
        r.map_err(|e| anyhow!(self.explain(e)))
    }

    /// GETs `path` and returns the body.
    pub fn get(&self, path: &str) -> Result<String> {
        let r = block_on(self.endpoint.get_text(path, Duration::from_secs(35)))
            .map_err(|e| anyhow!(e))?;
        self.wrap(r)
    }

    /// GETs `path`: the body and the answer's headers.
    pub fn get_with_headers(&self, path: &str) -> Result<(String, hyper::HeaderMap)> {
        let r = block_on(self.endpoint.get_with_headers(path, Duration::from_secs(35)))
            .map_err(|e| anyhow!(e))?;
        r.map_err(|e| anyhow!(self.explain(e)))
    }

    /// POSTs a JSON body to `path` and returns the body (waits up to 90 s).
    pub fn post_json(&self, path: &str, body: &serde_json::Value) -> Result<String> {
        let r = block_on(self.endpoint.post_json(path, body.to_string(), Duration::from_secs(90)))
            .map_err(|e| anyhow!(e))?;
        self.wrap(r)
    }

    /// POSTs an empty JSON object to `path` and returns the body.
    pub fn post(&self, path: &str) -> Result<String> {
        self.post_json(path, &serde_json::json!({}))
    }
}

/// The SHA-256 fingerprint of the first certificate in a PEM file.
pub fn certificate_fingerprint(path: &Path) -> Result<Fingerprint> {
    use rustls::pki_types::CertificateDer;
    use rustls::pki_types::pem::PemObject as _;
    let pem = std::fs::read(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let cert = CertificateDer::from_pem_slice(&pem)
        .map_err(|e| anyhow!("{}: no PEM certificate in it ({e})", path.display()))?;
    Ok(Fingerprint::of(&cert))
}
