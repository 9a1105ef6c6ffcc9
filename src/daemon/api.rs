//! The control API (HTTP/JSON, axum). Reading: `GET /status`, `/flights`,
//! `/flights/{id}/samples.csv`, `/flights/{id}/segments.csv`, `/fit`, and
//! the raw files for `eecpp pull` ([`super::api_files`]): `/flights/{id}/log`,
//! `/fits.log`, `/calibration`. Control: `POST /replan`, `/assignment`,
//! `/calibration`; a refusal says why with the status of its kind (409 not
//! now, 422 invalid, 502 the autopilot refused, 500 the daemon failed; 503
//! busy, 504 no answer in time — see `policy::PolicyError`). It binds to
//! loopback unless configured otherwise; beyond
//! loopback the config must name a bearer token and the API is served over
//! TLS ([`super::api_tls`]). When a token is set every request must carry
//! it (`Authorization: Bearer …`), or gets 401; a read-only token
//! (`api.read_token`) may GET but gets 403 on every POST. Before that,
//! every request passes [`super::api_guard`] (no browser page can drive
//! it) and its body must arrive within the server's limits
//! ([`super::api_server`]).

use super::Shutdown;
use super::api_guard::RequestPolicy;
use super::api_reply::{error, policy_error, store_error};
use super::api_server::Limits;
use super::ingest::EnergyStatus;
use super::policy::Request;
use super::reports::PolicyStatus;
use crate::mav::Link;
use crate::sense::SamplerStats;
use crate::store::{Store, export};
use axum::Router;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, Request as HttpRequest, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::json;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot, watch};

#[derive(Clone)]
pub struct ApiState {
    pub store: Arc<Store>,
    pub energy: watch::Receiver<EnergyStatus>,
    pub policy: watch::Receiver<PolicyStatus>,
    pub link: Link,
    pub sampler: Arc<SamplerStats>,
    pub requests: mpsc::Sender<Request>,
    /// The control token: everything.
    pub token: Option<Arc<str>>,
    /// The read-only token: GET only.
    pub read_token: Option<Arc<str>>,
    /// The served certificate's fingerprint, over TLS.
    pub tls_fingerprint: Option<String>,
    /// The applied calibration's file.
    pub calibration_path: std::path::PathBuf,
    pub started: Instant,
    pub guard: Arc<RequestPolicy>,
    pub limits: Limits,
}

/// Response header of a flight export whose log has damaged byte ranges
/// (`start-end,…`): the body holds every intact frame.
pub static DAMAGED: header::HeaderName = header::HeaderName::from_static("x-eecpp-damaged");

/// Largest request body accepted (a calibration plan with its leg table).
const MAX_BODY: usize = 4 << 20;

/// The router with every route and the token check.
pub fn router(state: ApiState) -> Router {
    Router::new()
        .route("/status", get(status))
        .route("/flights", get(flights))
        .route("/flights/{id}/samples.csv", get(samples_csv))
        .route("/flights/{id}/segments.csv", get(segments_csv))
        .route("/flights/{id}/log", get(flight_log))
        .route("/fits.log", get(fits_log))
        .route("/fit", get(fit))
        .route("/replan", post(replan))
        .route("/calibration", post(calibration).get(calibration_file))
        .route("/assignment", post(assignment))
        .fallback(not_found)
        .layer(middleware::from_fn_with_state(state.clone(), authorise))
        .with_state(state)
}

/// Serves until shutdown.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: ApiState,
    tls: Option<tokio_rustls::TlsAcceptor>,
    mut shutdown: Shutdown,
) {
    let limits = state.limits;
    let app = router(state);
    super::api_server::serve(listener, app, limits, tls, async move { shutdown.wait().await })
        .await;
}

fn same(a: &[u8], b: &[u8]) -> bool {
    // Length leaks, content does not.
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn authorise(
    State(s): State<ApiState>,
    headers: HeaderMap,
    req: HttpRequest<Body>,
    next: Next,
) -> Response {
    if let Err(r) = s.guard.check(req.method(), &headers) {
        return error(r.status, r.message);
    }
    if let Some(token) = &s.token {
        let given = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .unwrap_or("")
            .trim();
        let control = same(given.as_bytes(), token.as_bytes());
        let reader = s.read_token.as_ref().is_some_and(|r| same(given.as_bytes(), r.as_bytes()));
        if reader && !control && req.method() != axum::http::Method::GET {
            return error(
                StatusCode::FORBIDDEN,
                format!(
                    "{} {}: this token may only read (GET); replanning, assigning and flying need the control token (api.token)",
                    req.method(),
                    req.uri().path()
                ),
            );
        }
        if !(control || reader) {
            return (
                StatusCode::UNAUTHORIZED,
                [(header::WWW_AUTHENTICATE, "Bearer")],
                axum::Json(
                    json!({"error": "a valid bearer token is required (Authorization: Bearer …)"}),
                ),
            )
                .into_response();
        }
    }
    // The whole body, within the time limit, before any handler sees it.
    let (parts, body) = req.into_parts();
    let bytes =
        match tokio::time::timeout(s.limits.body, axum::body::to_bytes(body, MAX_BODY)).await {
            Ok(Ok(b)) => b,
            Ok(Err(e)) => {
                return error(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    format!("the body could not be read whole (at most {MAX_BODY} bytes): {e}"),
                );
            }
            Err(_) => {
                return error(
                    StatusCode::REQUEST_TIMEOUT,
                    format!("the body did not arrive within {:?}", s.limits.body),
                );
            }
        };
    next.run(HttpRequest::from_parts(parts, Body::from(bytes))).await
}

async fn not_found() -> Response {
    error(
        StatusCode::NOT_FOUND,
        "no such endpoint: GET /status, /flights, /flights/{id}/samples.csv, /flights/{id}/segments.csv, /flights/{id}/log, /fits.log, /fit, /calibration; POST /replan, /assignment, /calibration",
    )
}

async fn status(State(s): State<ApiState>) -> Response {
    let telemetry = s.link.telemetry().borrow().clone();
    let energy = s.energy.borrow().clone();
    let policy = s.policy.borrow().clone();
    let store = s.store.clone();
    let (flights, damaged, bytes, unreadable) = tokio::task::spawn_blocking(move || {
        let f = store.flights().unwrap_or_default();
        let damaged: Vec<u64> = f.iter().filter(|m| !m.damaged.is_empty()).map(|m| m.id).collect();
        (f.len(), damaged, store.bytes_on_disk(), store.unreadable().to_vec())
    })
    .await
    .unwrap_or_default();
    axum::Json(json!({
        "version": env!("CARGO_PKG_VERSION"),
        "uptime_s": s.started.elapsed().as_secs_f64(),
        "link": telemetry,
        "link_stats": s.link.stats(),
        "energy": energy,
        "policy": policy,
        "sampler": s.sampler.report(),
        "api": {
            "tls": s.tls_fingerprint.is_some(),
            "fingerprint_sha256": s.tls_fingerprint,
            "read_token": s.read_token.is_some(),
        },
        "store": {
            "flights": flights,
            "bytes": bytes,
            "damaged_flights": damaged,
            "unreadable": unreadable,
        },
    }))
    .into_response()
}

async fn flights(State(s): State<ApiState>) -> Response {
    let store = s.store.clone();
    match tokio::task::spawn_blocking(move || store.flights()).await {
        Ok(Ok(f)) => axum::Json(f).into_response(),
        Ok(Err(e)) => store_error(e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

fn parse_id(id: &str) -> Result<u64, Response> {
    id.parse().map_err(|_| error(StatusCode::BAD_REQUEST, format!("'{id}' is not a flight number")))
}

async fn flight_csv(s: ApiState, id: String, segments: bool) -> Response {
    let id = match parse_id(&id) {
        Ok(i) => i,
        Err(r) => return r,
    };
    let store = s.store.clone();
    let out = tokio::task::spawn_blocking(move || -> Result<(Vec<u8>, String), Response> {
        let data = store.read_flight(id).map_err(store_error)?;
        let mut buf = Vec::new();
        let r = if segments {
            export::segments_csv(&data.segments, &mut buf)
        } else {
            export::samples_csv(&data.samples, &mut buf)
        };
        r.map_err(|e| error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
        let damaged = data
            .meta
            .damaged
            .iter()
            .map(|d| format!("{}-{}", d.start, d.end))
            .collect::<Vec<_>>()
            .join(",");
        Ok((buf, damaged))
    })
    .await;
    match out {
        Ok(Ok((buf, damaged))) if damaged.is_empty() => {
            ([(header::CONTENT_TYPE, "text/csv")], buf).into_response()
        }
        // Every intact frame, and which byte ranges of the log were damaged.
        Ok(Ok((buf, damaged))) => {
            ([(header::CONTENT_TYPE, "text/csv".to_string()), (DAMAGED.clone(), damaged)], buf)
                .into_response()
        }
        Ok(Err(r)) => r,
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

async fn samples_csv(State(s): State<ApiState>, Path(id): Path<String>) -> Response {
    flight_csv(s, id, false).await
}

async fn segments_csv(State(s): State<ApiState>, Path(id): Path<String>) -> Response {
    flight_csv(s, id, true).await
}

async fn flight_log(
    State(s): State<ApiState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Response {
    match parse_id(&id) {
        Ok(id) => super::api_files::flight_log(s.store.clone(), id, headers).await,
        Err(r) => r,
    }
}

async fn fits_log(State(s): State<ApiState>, headers: HeaderMap) -> Response {
    super::api_files::fits_log(s.store.clone(), headers).await
}

async fn calibration_file(State(s): State<ApiState>, headers: HeaderMap) -> Response {
    super::api_files::calibration_file(s.calibration_path.clone(), headers).await
}

async fn fit(State(s): State<ApiState>) -> Response {
    let policy = s.policy.borrow().clone();
    let store = s.store.clone();
    let history = tokio::task::spawn_blocking(move || store.fits()).await;
    let history = match history {
        Ok(Ok(h)) => h,
        Ok(Err(e)) => return store_error(e),
        Err(e) => return error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    };
    axum::Json(json!({
        "model": policy.model,
        "model_source": policy.model_source,
        "last_fit": policy.last_fit,
        "window_segments": policy.window_segments,
        "history": history,
    }))
    .into_response()
}

async fn replan(State(s): State<ApiState>) -> Response {
    let (tx, rx) = oneshot::channel();
    if s.requests.try_send(Request::Replan { reply: tx }).is_err() {
        return error(StatusCode::SERVICE_UNAVAILABLE, "the planner is busy; try again");
    }
    match tokio::time::timeout(Duration::from_secs(30), rx).await {
        Ok(Ok(Ok(report))) => axum::Json(report).into_response(),
        Ok(Ok(Err(why))) => policy_error(&why),
        _ => error(StatusCode::GATEWAY_TIMEOUT, "the planner did not answer within 30 s"),
    }
}

/// `POST /assignment`: the body is a `drone-<k>.assignment.json` from
/// `eecpp plan --out`; checked here, kept and switched to by the policy.
async fn assignment(State(s): State<ApiState>, body: String) -> Response {
    if let Err(e) = crate::plan::Assignment::parse("the uploaded assignment", &body) {
        return error(StatusCode::BAD_REQUEST, e.to_string());
    }
    let (tx, rx) = oneshot::channel();
    if s.requests.try_send(Request::Assign { text: body, reply: tx }).is_err() {
        return error(StatusCode::SERVICE_UNAVAILABLE, "the planner is busy; try again");
    }
    match tokio::time::timeout(Duration::from_secs(30), rx).await {
        Ok(Ok(Ok(report))) => axum::Json(report).into_response(),
        Ok(Ok(Err(why))) => policy_error(&why),
        _ => error(StatusCode::GATEWAY_TIMEOUT, "the daemon did not answer within 30 s"),
    }
}

/// `POST /calibration`: `{"plan": <QGC .plan>, "legs": <leg table>, "start": false}`.
async fn calibration(State(s): State<ApiState>, body: String) -> Response {
    #[derive(serde::Deserialize)]
    struct Body {
        plan: serde_json::Value,
        legs: crate::calib::LegTable,
        #[serde(default)]
        start: bool,
    }
    let b: Body = match serde_json::from_str(&body) {
        Ok(b) => b,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                format!(
                    "the body must be {{\"plan\": <QGC .plan>, \"legs\": <legs.json>, \"start\": bool}}: {e}"
                ),
            );
        }
    };
    let mission = match crate::mission::read_qgc_plan(&b.plan.to_string()) {
        Ok(m) => m,
        Err(e) => return error(StatusCode::BAD_REQUEST, format!("plan: {e}")),
    };
    let (tx, rx) = oneshot::channel();
    let req = Request::Calibrate { mission, table: b.legs, start: b.start, reply: tx };
    if s.requests.try_send(req).is_err() {
        return error(StatusCode::SERVICE_UNAVAILABLE, "the planner is busy; try again");
    }
    match tokio::time::timeout(Duration::from_secs(80), rx).await {
        Ok(Ok(Ok(report))) => axum::Json(report).into_response(),
        Ok(Ok(Err(why))) => policy_error(&why),
        _ => error(StatusCode::GATEWAY_TIMEOUT, "the daemon did not answer within 80 s"),
    }
}
