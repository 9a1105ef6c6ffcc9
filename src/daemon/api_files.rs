//! The energy log's files as they are on disk, for copying off the drone
//! (`eecpp pull`): a flight's log byte for byte, the fit history and the
//! applied calibration. Each answer carries the SHA-256 of the whole file
//! (`x-eecpp-sha256`, hex) so a copy is checked end to end, and honours
//! `Range: bytes=N-` so a cut transfer resumes where it stopped. A flight
//! still open is served as far as it is written, marked `x-eecpp-open:
//! true` — never to be kept as a complete copy. Files are read on the
//! blocking pool: serving them never holds up logging.

use super::api_reply::{error, store_error};
use crate::store::Store;
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::json;
use sha2::{Digest, Sha256};
use std::path::PathBuf;
use std::sync::Arc;

/// The whole file's SHA-256, hex.
pub static SHA256: HeaderName = HeaderName::from_static("x-eecpp-sha256");
/// `true` while the flight is being written.
pub static OPEN: HeaderName = HeaderName::from_static("x-eecpp-open");

/// Hex of a SHA-256 digest.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// `GET /flights/{id}/log`.
pub async fn flight_log(store: Arc<Store>, id: u64, headers: HeaderMap) -> Response {
    match tokio::task::spawn_blocking(move || store.flight_log_bytes(id)).await {
        Ok(Ok((bytes, open))) => ranged(bytes, &headers, open),
        Ok(Err(e)) => store_error(e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// `GET /fits.log`.
pub async fn fits_log(store: Arc<Store>, headers: HeaderMap) -> Response {
    match tokio::task::spawn_blocking(move || store.fits_log_bytes()).await {
        Ok(Ok(bytes)) => ranged(bytes, &headers, false),
        Ok(Err(e)) => store_error(e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// `GET /calibration`: the applied calibration (`calibration.json`), 404 when none.
pub async fn calibration_file(path: PathBuf, headers: HeaderMap) -> Response {
    match tokio::task::spawn_blocking(move || std::fs::read(&path)).await {
        Ok(Ok(bytes)) => ranged(bytes, &headers, false),
        Ok(Err(e)) if e.kind() == std::io::ErrorKind::NotFound => {
            error(StatusCode::NOT_FOUND, "no calibration applied on this drone")
        }
        Ok(Err(e)) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// Where a `Range` header asks to start, if it asks: `bytes=N-` or `bytes=N-M`
/// (the end is ignored: a pull always wants the rest).
fn range_start(headers: &HeaderMap) -> Result<Option<usize>, String> {
    let Some(v) = headers.get(header::RANGE) else { return Ok(None) };
    let text = v.to_str().map_err(|_| "the Range header is not text".to_string())?;
    let spec = text
        .trim()
        .strip_prefix("bytes=")
        .ok_or_else(|| format!("Range '{text}': only bytes=N- is served"))?;
    let (start, _) =
        spec.split_once('-').ok_or_else(|| format!("Range '{text}': expected bytes=N-"))?;
    start.trim().parse().map(Some).map_err(|_| format!("Range '{text}': expected bytes=N-"))
}

fn ranged(bytes: Vec<u8>, headers: &HeaderMap, open: bool) -> Response {
    let digest = sha256_hex(&bytes);
    let len = bytes.len();
    let start = match range_start(headers) {
        Ok(s) => s,
        Err(msg) => return error(StatusCode::BAD_REQUEST, msg),
    };
    let mut out = HeaderMap::new();
    out.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/octet-stream"));
    out.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    out.insert(OPEN.clone(), HeaderValue::from_static(if open { "true" } else { "false" }));
    if let Ok(v) = HeaderValue::from_str(&digest) {
        out.insert(SHA256.clone(), v);
    }
    match start {
        None => (StatusCode::OK, out, bytes).into_response(),
        Some(s) if s < len => {
            if let Ok(v) = HeaderValue::from_str(&format!("bytes {s}-{}/{len}", len - 1)) {
                out.insert(header::CONTENT_RANGE, v);
            }
            let rest = bytes.get(s..).unwrap_or_default().to_vec();
            (StatusCode::PARTIAL_CONTENT, out, rest).into_response()
        }
        Some(s) => {
            if let Ok(v) = HeaderValue::from_str(&format!("bytes */{len}")) {
                out.insert(header::CONTENT_RANGE, v);
            }
            let msg = format!("the file is {len} bytes long; a range from byte {s} holds nothing");
            (StatusCode::RANGE_NOT_SATISFIABLE, out, axum::Json(json!({"error": msg})))
                .into_response()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_range(r: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::RANGE, HeaderValue::from_str(r).unwrap());
        h
    }

    #[test]
    fn ranges_serve_the_rest_with_the_whole_files_digest() {
        let file = b"0123456789".to_vec();
        let whole = ranged(file.clone(), &HeaderMap::new(), false);
        assert_eq!(whole.status(), StatusCode::OK);
        let part = ranged(file.clone(), &with_range("bytes=4-"), true);
        assert_eq!(part.status(), StatusCode::PARTIAL_CONTENT);
        assert_eq!(part.headers()[header::CONTENT_RANGE], "bytes 4-9/10");
        assert_eq!(part.headers()[&OPEN], "true");
        assert_eq!(part.headers()[&SHA256], whole.headers()[&SHA256]);
        assert_eq!(part.headers()[&SHA256].to_str().unwrap(), sha256_hex(&file));
        assert_eq!(
            ranged(file.clone(), &with_range("bytes=10-"), false).status(),
            StatusCode::RANGE_NOT_SATISFIABLE
        );
        assert_eq!(ranged(file, &with_range("lines=1-"), false).status(), StatusCode::BAD_REQUEST);
    }
}
