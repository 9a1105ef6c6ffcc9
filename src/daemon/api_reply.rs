//! The control API's error replies: `{"error": "…"}` with the status that
//! fits, and the store's errors mapped to one (no such flight → 404).

use crate::store::StoreError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

/// A JSON error reply.
/// A policy failure with the status its kind calls for (409, 422, 500, 502).
pub fn policy_error(e: &super::policy::PolicyError) -> Response {
    let code = StatusCode::from_u16(e.http_status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    error(code, e.to_string())
}

pub fn error(code: StatusCode, msg: impl Into<String>) -> Response {
    (code, axum::Json(json!({"error": msg.into()}))).into_response()
}

/// A store error as a reply.
pub fn store_error(e: StoreError) -> Response {
    match e {
        StoreError::NoSuchFlight(id) => {
            error(StatusCode::NOT_FOUND, format!("no flight {id} in the store"))
        }
        other => error(StatusCode::INTERNAL_SERVER_ERROR, other.to_string()),
    }
}
