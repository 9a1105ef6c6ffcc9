//! Requests to a daemon's control API: plain HTTP on loopback, HTTPS with
//! the drone's certificate pinned ([`crate::tls_pin`]) beyond it. One
//! connection per request (a pull makes a handful per flight), hyper's
//! HTTP/1.1 client over tokio-rustls, every wait bounded: connecting and the
//! TLS handshake, the answer's headers, and each piece of its body.

use crate::tls_pin::{Fingerprint, PinnedVerifier};
use bytes::Bytes;
use http_body_util::{BodyExt as _, Full};
use hyper::body::Incoming;
use hyper::{Method, Request, Response, StatusCode, header};
use hyper_util::rt::TokioIo;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpStream;

/// How long connecting (and the TLS handshake) may take.
const CONNECT: Duration = Duration::from_secs(10);

/// Whether the API is spoken in the clear or over TLS.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    Http,
    Https,
}

/// One daemon's API: where it is, the token to send, the certificate to trust.
#[derive(Clone, Debug)]
pub struct Endpoint {
    pub scheme: Scheme,
    /// Host as written (a name, an IPv4 address, or an IPv6 one without brackets).
    pub host: String,
    pub port: u16,
    pub token: Option<String>,
    /// The certificate trusted over HTTPS (none: every certificate refused).
    pub pin: Option<Fingerprint>,
}

/// Why a request got no answer.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    #[error("cannot connect to {url}: {msg}")]
    Connect { url: String, msg: String },
    #[error("{url}: TLS: {msg}")]
    Tls { url: String, msg: String, seen: Option<Fingerprint> },
    #[error("{url}: no answer within {0:?}", .after)]
    Timeout { url: String, after: Duration },
    #[error("{url}: {msg}")]
    Protocol { url: String, msg: String },
}

impl Endpoint {
    /// Reads `http://host:port` or `https://host:port` (a trailing `/` is
    /// fine; the port defaults to the daemon's 8787). The error names the
    /// address and what is expected.
    pub fn parse(url: &str) -> Result<Endpoint, String> {
        let bad = |why: &str| {
            format!(
                "'{url}': {why} (expected http://HOST:PORT or https://HOST:PORT, e.g. https://192.168.4.11:8787)"
            )
        };
        let (scheme, rest) = if let Some(r) = url.strip_prefix("https://") {
            (Scheme::Https, r)
        } else if let Some(r) = url.strip_prefix("http://") {
            (Scheme::Http, r)
        } else {
            return Err(bad("no http:// or https://"));
        };
        let rest = rest.trim_end_matches('/');
        if rest.contains('/') {
            return Err(bad("a path is not part of the API's address"));
        }
        let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
            let (h, after) = v6.split_once(']').ok_or_else(|| bad("an unclosed '['"))?;
            (h.to_string(), after.strip_prefix(':'))
        } else {
            match rest.rsplit_once(':') {
                Some((h, p)) => (h.to_string(), Some(p)),
                None => (rest.to_string(), None),
            }
        };
        if host.is_empty() {
            return Err(bad("no host"));
        }
        let port = match port {
            Some(p) => p.parse::<u16>().map_err(|_| bad(&format!("'{p}' is not a port")))?,
            None => 8787,
        };
        Ok(Endpoint { scheme, host, port, token: None, pin: None })
    }

    /// The base address, as a user would write it.
    pub fn url(&self) -> String {
        let s = match self.scheme {
            Scheme::Http => "http",
            Scheme::Https => "https",
        };
        if self.host.contains(':') {
            format!("{s}://[{}]:{}", self.host, self.port)
        } else {
            format!("{s}://{}:{}", self.host, self.port)
        }
    }

    fn authority(&self) -> String {
        self.url().split_once("://").map(|(_, a)| a.to_string()).unwrap_or_default()
    }

    /// Sends one request and returns the answer's head with its body still
    /// to read ([`read_body`]). `wait` bounds the time to the answer's headers.
    pub async fn send(
        &self,
        method: Method,
        path: &str,
        headers: &[(header::HeaderName, String)],
        body: Vec<u8>,
        wait: Duration,
    ) -> Result<Response<Incoming>, HttpError> {
        let url = format!("{}{path}", self.url());
        let mut req =
            Request::builder().method(method).uri(path).header(header::HOST, self.authority());
        if let Some(t) = &self.token {
            req = req.header(header::AUTHORIZATION, format!("Bearer {t}"));
        }
        if !body.is_empty() {
            req = req.header(header::CONTENT_TYPE, "application/json");
        }
        for (name, value) in headers {
            req = req.header(name, value);
        }
        let req = req
            .body(Full::new(Bytes::from(body)))
            .map_err(|e| HttpError::Protocol { url: url.clone(), msg: e.to_string() })?;
        let tcp =
            tokio::time::timeout(CONNECT, TcpStream::connect((self.host.as_str(), self.port)))
                .await
                .map_err(|_| HttpError::Timeout { url: url.clone(), after: CONNECT })?
                .map_err(|e| HttpError::Connect { url: url.clone(), msg: e.to_string() })?;
        let _ = tcp.set_nodelay(true);
        match self.scheme {
            Scheme::Http => exchange(TokioIo::new(tcp), req, &url, wait).await,
            Scheme::Https => {
                let verifier = PinnedVerifier::new(self.pin);
                let config = verifier.client_config().map_err(|msg| HttpError::Tls {
                    url: url.clone(),
                    msg,
                    seen: None,
                })?;
                let name =
                    rustls::pki_types::ServerName::try_from(self.host.clone()).map_err(|e| {
                        HttpError::Connect {
                            url: url.clone(),
                            msg: format!("host '{}': {e}", self.host),
                        }
                    })?;
                let connector = tokio_rustls::TlsConnector::from(Arc::new(config));
                let tls = tokio::time::timeout(CONNECT, connector.connect(name, tcp))
                    .await
                    .map_err(|_| HttpError::Timeout { url: url.clone(), after: CONNECT })?
                    .map_err(|e| HttpError::Tls {
                        url: url.clone(),
                        msg: e.to_string(),
                        seen: verifier.seen(),
                    })?;
                exchange(TokioIo::new(tls), req, &url, wait).await
            }
        }
    }

    /// GET `path`, the whole body as text; a failure status is an error
    /// carrying the API's own message.
    pub async fn get_text(&self, path: &str, wait: Duration) -> Result<String, String> {
        self.get_with_headers(path, wait).await.map(|(text, _)| text)
    }

    /// GET `path`: the whole body as text and the answer's headers.
    pub async fn get_with_headers(
        &self,
        path: &str,
        wait: Duration,
    ) -> Result<(String, header::HeaderMap), String> {
        let resp =
            self.send(Method::GET, path, &[], Vec::new(), wait).await.map_err(|e| e.to_string())?;
        self.text_of(path, resp).await
    }

    /// POST a JSON body to `path`, the whole answer as text.
    pub async fn post_json(
        &self,
        path: &str,
        body: String,
        wait: Duration,
    ) -> Result<String, String> {
        let resp = self
            .send(Method::POST, path, &[], body.into_bytes(), wait)
            .await
            .map_err(|e| e.to_string())?;
        self.text_of(path, resp).await.map(|(text, _)| text)
    }

    async fn text_of(
        &self,
        path: &str,
        resp: Response<Incoming>,
    ) -> Result<(String, header::HeaderMap), String> {
        let status = resp.status();
        let headers = resp.headers().clone();
        let mut body = Vec::new();
        read_body(resp.into_body(), Duration::from_secs(30), |b| {
            body.extend_from_slice(b);
            Ok(())
        })
        .await
        .map_err(|e| format!("{}{path}: the answer could not be read whole: {e}", self.url()))?;
        let text = String::from_utf8_lossy(&body).into_owned();
        if status == StatusCode::UNAUTHORIZED {
            return Err(format!(
                "{}{path}: the daemon wants a bearer token (--token or EECPP_TOKEN)",
                self.url()
            ));
        }
        if !status.is_success() {
            let msg = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v["error"].as_str().map(str::to_string))
                .unwrap_or(text);
            return Err(format!("{}{path}: {} {msg}", self.url(), status.as_u16()));
        }
        Ok((text, headers))
    }
}

async fn exchange<IO>(
    io: TokioIo<IO>,
    req: Request<Full<Bytes>>,
    url: &str,
    wait: Duration,
) -> Result<Response<Incoming>, HttpError>
where
    IO: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let protocol =
        |e: hyper::Error| HttpError::Protocol { url: url.to_string(), msg: e.to_string() };
    let (mut sender, conn) = hyper::client::conn::http1::handshake(io).await.map_err(protocol)?;
    // The connection is driven beside the request and ends with its body.
    tokio::spawn(async move {
        let _ = conn.await;
    });
    tokio::time::timeout(wait, sender.send_request(req))
        .await
        .map_err(|_| HttpError::Timeout { url: url.to_string(), after: wait })?
        .map_err(protocol)
}

/// Reads a body piece by piece into `sink`; fails when a piece takes
/// longer than `stall` (a cut link) or the sink refuses one.
pub async fn read_body(
    mut body: Incoming,
    stall: Duration,
    mut sink: impl FnMut(&[u8]) -> Result<(), String>,
) -> Result<(), String> {
    loop {
        let frame = match tokio::time::timeout(stall, body.frame()).await {
            Err(_) => return Err(format!("nothing arrived for {stall:?}")),
            Ok(None) => return Ok(()),
            Ok(Some(Err(e))) => return Err(e.to_string()),
            Ok(Some(Ok(f))) => f,
        };
        if let Ok(data) = frame.into_data() {
            sink(&data)?;
        }
    }
}

/// Runs a future to completion on a runtime of its own (for the blocking CLI).
pub fn block_on<F: std::future::Future>(f: F) -> Result<F::Output, String> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))?;
    Ok(rt.block_on(f))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_with_their_defaults_and_bad_ones_say_why() {
        let e = Endpoint::parse("https://192.168.4.11:8787/").unwrap();
        assert_eq!((e.scheme, e.host.as_str(), e.port), (Scheme::Https, "192.168.4.11", 8787));
        let e = Endpoint::parse("http://drone-2").unwrap();
        assert_eq!((e.scheme, e.host.as_str(), e.port), (Scheme::Http, "drone-2", 8787));
        let e = Endpoint::parse("https://[fe80::1]:9000").unwrap();
        assert_eq!((e.host.as_str(), e.port), ("fe80::1", 9000));
        assert_eq!(e.url(), "https://[fe80::1]:9000");
        for (bad, why) in [
            ("192.168.4.11:8787", "no http"),
            ("http://h:port", "'port' is not a port"),
            ("http://h:1/status", "a path"),
            ("https://", "no host"),
        ] {
            let msg = Endpoint::parse(bad).unwrap_err();
            assert!(msg.contains(why) && msg.contains(bad), "{bad}: {msg}");
        }
    }
}
