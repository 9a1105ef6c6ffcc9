//! What a request to the control API must look like to be served, so that a
//! web page in a browser on the companion computer (or on the field
//! network) cannot drive the vehicle, even on loopback without a token:
//!
//! - `Host` must name this API — an IP literal it is reachable at,
//!   `localhost` when it listens on loopback, or a name listed in
//!   `api.hosts` — with its port (DNS rebinding sends a foreign name);
//! - an `Origin`, when sent, must be the API's own (`http://<Host>`), and
//!   `Sec-Fetch-Site: cross-site` is refused;
//! - a request that changes state (anything but GET/HEAD) must say
//!   `Content-Type: application/json`, which a cross-site page can only
//!   send after a CORS preflight this API never grants.
//!
//! Pure: headers in, a verdict out.

use axum::http::{HeaderMap, Method, StatusCode, header};
use std::net::{IpAddr, SocketAddr};

/// Where the API listens and the extra host names it answers to.
#[derive(Clone, Debug)]
pub struct RequestPolicy {
    pub bind: SocketAddr,
    /// Host names accepted besides IP literals and `localhost`.
    pub hosts: Vec<String>,
}

/// Why a request is refused: the status and a message naming the header.
#[derive(Debug, PartialEq)]
pub struct Refusal {
    pub status: StatusCode,
    pub message: String,
}

fn refuse(status: StatusCode, message: String) -> Refusal {
    Refusal { status, message }
}

/// `host[:port]` split; IPv6 literals in brackets.
fn split_host(authority: &str) -> Option<(&str, Option<u16>)> {
    if let Some(rest) = authority.strip_prefix('[') {
        let (h, after) = rest.split_once(']')?;
        return match after {
            "" => Some((h, None)),
            p => Some((h, Some(p.strip_prefix(':')?.parse().ok()?))),
        };
    }
    match authority.rsplit_once(':') {
        Some((h, p)) => Some((h, Some(p.parse().ok()?))),
        None => Some((authority, None)),
    }
}

impl RequestPolicy {
    /// Whether `name` (without port) is a name this API is reached by.
    fn host_name_ok(&self, name: &str) -> bool {
        let bind_ip = self.bind.ip();
        if let Ok(ip) = name.parse::<IpAddr>() {
            return if bind_ip.is_unspecified() {
                true
            } else if bind_ip.is_loopback() {
                ip.is_loopback()
            } else {
                ip == bind_ip
            };
        }
        if name.eq_ignore_ascii_case("localhost") {
            return bind_ip.is_loopback() || bind_ip.is_unspecified();
        }
        self.hosts.iter().any(|h| h.eq_ignore_ascii_case(name))
    }

    /// Checks one request's headers.
    pub fn check(&self, method: &Method, headers: &HeaderMap) -> Result<(), Refusal> {
        let text = |name: header::HeaderName| {
            headers.get(&name).map(|v| v.to_str().map(str::trim).unwrap_or("\u{fffd}"))
        };
        let Some(host) = text(header::HOST) else {
            return Err(refuse(StatusCode::BAD_REQUEST, "a Host header is required".into()));
        };
        let port = self.bind.port();
        let host_ok = split_host(host)
            .is_some_and(|(name, p)| p.unwrap_or(80) == port && self.host_name_ok(name));
        if !host_ok {
            return Err(refuse(
                StatusCode::MISDIRECTED_REQUEST,
                format!(
                    "Host: {host} is not this API (use its address with port {port}, or list the name in api.hosts)"
                ),
            ));
        }
        if let Some(origin) = text(header::ORIGIN) {
            let own = format!("http://{host}");
            if !origin.eq_ignore_ascii_case(&own) {
                return Err(refuse(
                    StatusCode::FORBIDDEN,
                    format!(
                        "Origin: {origin} is not this API's own ({own}): requests from other web pages are refused"
                    ),
                ));
            }
        }
        if headers
            .get("sec-fetch-site")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.eq_ignore_ascii_case("cross-site"))
        {
            return Err(refuse(
                StatusCode::FORBIDDEN,
                "Sec-Fetch-Site: cross-site: requests from other web sites are refused".into(),
            ));
        }
        if method != Method::GET && method != Method::HEAD {
            let ct = text(header::CONTENT_TYPE).unwrap_or("");
            let mime = ct.split(';').next().unwrap_or("").trim();
            if !mime.eq_ignore_ascii_case("application/json") {
                return Err(refuse(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    format!(
                        "{method} needs Content-Type: application/json (got {})",
                        if ct.is_empty() { "none" } else { ct }
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(header::HeaderName::from_bytes(k.as_bytes()).unwrap(), v.parse().unwrap());
        }
        h
    }

    fn loopback() -> RequestPolicy {
        RequestPolicy { bind: "127.0.0.1:8787".parse().unwrap(), hosts: vec![] }
    }

    #[test]
    fn our_own_clients_pass() {
        let p = loopback();
        let json = [("host", "127.0.0.1:8787"), ("content-type", "application/json")];
        assert_eq!(p.check(&Method::POST, &headers(&json)), Ok(()));
        assert_eq!(p.check(&Method::GET, &headers(&[("host", "localhost:8787")])), Ok(()));
        let own = [("host", "127.0.0.1:8787"), ("origin", "http://127.0.0.1:8787")];
        assert_eq!(p.check(&Method::GET, &headers(&own)), Ok(()));
        let charset = [("host", "[::1]:8787"), ("content-type", "application/json; charset=utf-8")];
        assert_eq!(p.check(&Method::POST, &headers(&charset)), Ok(()));
    }

    #[test]
    fn what_a_web_page_can_send_is_refused() {
        let p = loopback();
        // A simple cross-site form or fetch: text/plain, foreign Origin.
        let simple = [
            ("host", "127.0.0.1:8787"),
            ("origin", "http://evil.example"),
            ("content-type", "text/plain"),
        ];
        assert_eq!(p.check(&Method::POST, &headers(&simple)).unwrap_err().status, 403);
        // Without an Origin (some old clients), still not JSON.
        let plain = [("host", "127.0.0.1:8787"), ("content-type", "text/plain")];
        let r = p.check(&Method::POST, &headers(&plain)).unwrap_err();
        assert_eq!(r.status, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        assert!(r.message.contains("application/json"), "{}", r.message);
        assert_eq!(
            p.check(&Method::POST, &headers(&[("host", "127.0.0.1:8787")])).unwrap_err().status,
            415
        );
        // DNS rebinding: the page's own name resolved to 127.0.0.1.
        let rebound = [("host", "evil.example:8787"), ("content-type", "application/json")];
        let r = p.check(&Method::POST, &headers(&rebound)).unwrap_err();
        assert_eq!(r.status, StatusCode::MISDIRECTED_REQUEST);
        assert!(r.message.contains("evil.example"), "{}", r.message);
        // Reading is refused to a foreign page as well.
        let read = [("host", "localhost:8787"), ("origin", "null")];
        assert_eq!(p.check(&Method::GET, &headers(&read)).unwrap_err().status, 403);
        let fetch = [("host", "localhost:8787"), ("sec-fetch-site", "cross-site")];
        assert_eq!(p.check(&Method::GET, &headers(&fetch)).unwrap_err().status, 403);
        // The wrong port, or no Host at all.
        assert!(p.check(&Method::GET, &headers(&[("host", "127.0.0.1:9999")])).is_err());
        assert!(p.check(&Method::GET, &headers(&[("host", "127.0.0.1")])).is_err());
        assert_eq!(p.check(&Method::GET, &HeaderMap::new()).unwrap_err().status, 400);
    }

    #[test]
    fn beyond_loopback_the_address_or_a_listed_name() {
        let p = RequestPolicy {
            bind: "192.168.1.20:8787".parse().unwrap(),
            hosts: vec!["drone-1.local".into()],
        };
        for ok in ["192.168.1.20:8787", "drone-1.local:8787", "DRONE-1.local:8787"] {
            assert_eq!(p.check(&Method::GET, &headers(&[("host", ok)])), Ok(()), "{ok}");
        }
        for bad in ["localhost:8787", "127.0.0.1:8787", "10.0.0.1:8787", "drone-2.local:8787"] {
            assert!(p.check(&Method::GET, &headers(&[("host", bad)])).is_err(), "{bad}");
        }
        let any = RequestPolicy { bind: "0.0.0.0:8787".parse().unwrap(), hosts: vec![] };
        for ok in ["10.0.0.1:8787", "localhost:8787", "[fe80::1]:8787"] {
            assert_eq!(any.check(&Method::GET, &headers(&[("host", ok)])), Ok(()), "{ok}");
        }
        assert!(any.check(&Method::GET, &headers(&[("host", "evil.example:8787")])).is_err());
    }
}
