//! The embedded web page: static files compiled into the binary (no build step), and the latest
//! frame of a stream as JPEG for it to draw under the boxes.

use std::sync::Arc;

use axum::Router;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

use super::App;
use super::decode::encode_jpeg;
use super::error::{ApiError, ErrorCode};

const INDEX_HTML: &str = include_str!("web/index.html");
const APP_JS: &str = include_str!("web/app.js");
const STYLE_CSS: &str = include_str!("web/style.css");
/// The API description, served as written in `api/`.
pub const OPENAPI_YAML: &str = include_str!("../../api/openapi.yaml");

pub fn router() -> Router<Arc<App>> {
    let file = |body: &'static str, ct: &'static str| {
        move || async move {
            (
                [
                    (header::CONTENT_TYPE, ct),
                    (header::CACHE_CONTROL, "no-cache"),
                ],
                body,
            )
        }
    };
    Router::new()
        .route("/", get(file(INDEX_HTML, "text/html; charset=utf-8")))
        .route(
            "/ui/app.js",
            get(file(APP_JS, "text/javascript; charset=utf-8")),
        )
        .route(
            "/ui/style.css",
            get(file(STYLE_CSS, "text/css; charset=utf-8")),
        )
        .route("/openapi.yaml", get(file(OPENAPI_YAML, "application/yaml")))
}

/// `GET /v1/streams/{id}/frame.jpg`: the last processed frame (404 before the first).
pub async fn latest_frame(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let stream = app.stream(&id)?;
    let frame = stream
        .latest
        .lock()
        .expect("latest lock")
        .clone()
        .ok_or_else(|| ApiError::not_found(format!("stream `{id}` has no frame yet")))?;
    let jpeg =
        tokio::task::spawn_blocking(move || encode_jpeg(&frame, 80).map(|j| (j, frame.index)))
            .await
            .map_err(|e| {
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    ErrorCode::Internal,
                    e.to_string(),
                )
            })?
            .map_err(|e| {
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    ErrorCode::EncodeFailed,
                    e,
                )
            })?;
    let (bytes, index) = jpeg;
    Ok((
        [
            (header::CONTENT_TYPE, "image/jpeg".to_string()),
            (header::CACHE_CONTROL, "no-store".to_string()),
            (
                header::HeaderName::from_static("x-frame-index"),
                index.to_string(),
            ),
        ],
        bytes,
    )
        .into_response())
}
