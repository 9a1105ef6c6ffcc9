//! One file off a drone, resumable and verified: the bytes go to a part
//! file as they arrive, so a cut link loses nothing already received and
//! the next attempt asks only for the rest (`Range: bytes=N-`); the whole
//! file is then checked against the SHA-256 the daemon served with it, and
//! a copy that does not match is thrown away and fetched again from the
//! start.

use crate::daemon::api_files::{OPEN, SHA256, sha256_hex};
use crate::http_client::{Endpoint, read_body};
use hyper::{Method, StatusCode, header};
use std::io::Write as _;
use std::path::Path;
use std::time::Duration;

/// How long one piece of a body may take to arrive before the link counts as cut.
const STALL: Duration = Duration::from_secs(15);

/// A file fetched whole and verified.
#[derive(Debug)]
pub struct Fetched {
    pub bytes: Vec<u8>,
    /// The daemon was still writing it (a flight in progress).
    pub open: bool,
}

/// Why an attempt did not give a verified file.
#[derive(Debug)]
pub enum FetchError {
    /// The link failed mid-way: what arrived is kept and the next attempt resumes.
    Cut(String),
    /// The copy does not match the daemon's digest: thrown away.
    Corrupt(String),
    /// The daemon answered with an error (no such file, token refused…): no retry.
    Refused { status: u16, msg: String },
}

impl std::fmt::Display for FetchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FetchError::Cut(m) => write!(f, "link cut: {m}"),
            FetchError::Corrupt(m) => write!(f, "corrupt copy: {m}"),
            FetchError::Refused { status, msg } => write!(f, "{status} {msg}"),
        }
    }
}

/// What the retries took.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Retries {
    /// Attempts resumed after a cut.
    pub resumed: u32,
    /// Copies thrown away for a digest mismatch.
    pub corrupt: u32,
}

/// Fetches `path` into `part` (resuming what is there), up to `attempts` times.
pub async fn fetch(
    ep: &Endpoint,
    path: &str,
    part: &Path,
    attempts: u32,
    retries: &mut Retries,
    progress: &mut dyn FnMut(u64),
) -> Result<Fetched, FetchError> {
    let mut last = FetchError::Cut("no attempt made".into());
    for k in 0..attempts.max(1) {
        if k > 0 {
            tokio::time::sleep(Duration::from_millis(200 * u64::from(k))).await;
        }
        match fetch_once(ep, path, part, progress).await {
            Ok(f) => return Ok(f),
            Err(e @ FetchError::Refused { .. }) => return Err(e),
            Err(e) => {
                match &e {
                    FetchError::Cut(_) => retries.resumed += 1,
                    FetchError::Corrupt(_) => retries.corrupt += 1,
                    FetchError::Refused { .. } => {}
                }
                tracing::debug!(path, error = %e, "pull: attempt {} failed", k + 1);
                last = e;
            }
        }
    }
    Err(last)
}

/// A refusal's status and the daemon's own words (its JSON `error`, else the body).
async fn refusal(status: StatusCode, resp: hyper::Response<hyper::body::Incoming>) -> FetchError {
    let mut body = Vec::new();
    let _ = read_body(resp.into_body(), STALL, |b| {
        body.extend_from_slice(b);
        Ok(())
    })
    .await;
    let text = String::from_utf8_lossy(&body);
    let msg = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v["error"].as_str().map(str::to_string))
        .unwrap_or_else(|| text.into_owned());
    FetchError::Refused { status: status.as_u16(), msg }
}

/// Writes the answer's body to the part file (appended to a range
/// answer, else from the start), durably, reporting progress.
async fn write_part(
    resp: hyper::Response<hyper::body::Incoming>,
    part: &Path,
    append: bool,
    progress: &mut dyn FnMut(u64),
) -> Result<(), FetchError> {
    let mut file = std::fs::File::options()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(part)
        .map_err(|e| FetchError::Cut(format!("{}: {e}", part.display())))?;
    let body = read_body(resp.into_body(), STALL, |b| {
        file.write_all(b).map_err(|e| format!("{}: {e}", part.display()))?;
        progress(b.len() as u64);
        Ok(())
    })
    .await;
    file.sync_data().map_err(|e| FetchError::Cut(format!("{}: {e}", part.display())))?;
    drop(file);
    body.map_err(FetchError::Cut)
}

async fn fetch_once(
    ep: &Endpoint,
    path: &str,
    part: &Path,
    progress: &mut dyn FnMut(u64),
) -> Result<Fetched, FetchError> {
    let have = std::fs::metadata(part).map_or(0, |m| m.len());
    let mut headers = Vec::new();
    if have > 0 {
        headers.push((header::RANGE, format!("bytes={have}-")));
    }
    let resp = ep
        .send(Method::GET, path, &headers, Vec::new(), Duration::from_secs(30))
        .await
        .map_err(|e| match e {
            crate::http_client::HttpError::Tls { .. } => {
                FetchError::Refused { status: 0, msg: e.to_string() }
            }
            other => FetchError::Cut(other.to_string()),
        })?;
    let status = resp.status();
    let append = match status {
        StatusCode::OK => false,
        StatusCode::PARTIAL_CONTENT => true,
        StatusCode::RANGE_NOT_SATISFIABLE => {
            // The part is as long as the file or longer: start again.
            let _ = std::fs::remove_file(part);
            return Err(FetchError::Corrupt(format!(
                "{have} bytes kept from before, more than the file holds"
            )));
        }
        other => return Err(refusal(other, resp).await),
    };
    let open = resp.headers().get(&OPEN).is_some_and(|v| v.as_bytes() == b"true");
    let Some(digest) =
        resp.headers().get(&SHA256).and_then(|v| v.to_str().ok()).map(str::to_string)
    else {
        return Err(FetchError::Refused {
            status: status.as_u16(),
            msg: format!(
                "{path}: the answer has no {SHA256} header (a daemon older than eecpp pull?)"
            ),
        });
    };
    if let Some(dir) = part.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| FetchError::Cut(format!("{}: {e}", dir.display())))?;
    }
    write_part(resp, part, append, progress).await?;
    let bytes =
        std::fs::read(part).map_err(|e| FetchError::Cut(format!("{}: {e}", part.display())))?;
    let got = sha256_hex(&bytes);
    if got != digest {
        let _ = std::fs::remove_file(part);
        return Err(FetchError::Corrupt(format!(
            "{path}: {} bytes with SHA-256 {got}, the drone's file has {digest}",
            bytes.len()
        )));
    }
    Ok(Fetched { bytes, open })
}
