//! The router: routes, middleware (auth, limits, timeouts, JSON errors, request metrics and
//! logs) and the REST handlers for streams, health and metrics.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, MatchedPath, Path, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::{Value, json};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

use super::error::{ApiError, ErrorCode, code_for_status};
use super::{App, DefaultDetector, Phase, auth, ingest, streams, subscribe, web};

/// Every route the service serves (method, path template); `api/openapi.yaml` documents exactly
/// these (checked by a test).
pub const ROUTES: &[(&str, &str)] = &[
    ("GET", "/"),
    ("GET", "/ui/app.js"),
    ("GET", "/ui/style.css"),
    ("GET", "/openapi.yaml"),
    ("GET", "/healthz"),
    ("GET", "/readyz"),
    ("GET", "/metrics"),
    ("GET", "/v1/streams"),
    ("POST", "/v1/streams"),
    ("GET", "/v1/streams/{id}"),
    ("DELETE", "/v1/streams/{id}"),
    ("POST", "/v1/streams/{id}/frames"),
    ("GET", "/v1/streams/{id}/frame.jpg"),
    ("GET", "/v1/streams/{id}/ingest"),
    ("GET", "/v1/streams/{id}/events"),
    ("GET", "/v1/events"),
];

/// The service's routes (`/metrics` too unless `server.metrics_bind` moves it).
pub fn router(app: Arc<App>) -> Router {
    let cfg = &app.config.server;
    let v1 = Router::new()
        .route("/v1/streams", get(list_streams).post(create_stream))
        .route("/v1/streams/{id}", get(get_stream).delete(delete_stream))
        .route("/v1/streams/{id}/frames", post(ingest::post_frame))
        .route("/v1/streams/{id}/frame.jpg", get(web::latest_frame))
        .route("/v1/streams/{id}/ingest", get(ingest::ws_ingest))
        .route("/v1/streams/{id}/events", get(subscribe::stream_events))
        .route("/v1/events", get(subscribe::all_events))
        .route_layer(middleware::from_fn_with_state(app.clone(), auth::require));
    let mut health = Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz));
    if !cfg.auth.open_health {
        health = health.route_layer(middleware::from_fn_with_state(app.clone(), auth::require));
    }
    let mut router = Router::new().merge(v1).merge(health).merge(web::router());
    if cfg.metrics_bind.is_empty() {
        router = router.merge(metrics_routes(&app));
    }
    let timeout = Duration::from_secs_f64(cfg.request_timeout_s);
    router
        .fallback(fallback)
        .layer(DefaultBodyLimit::max(cfg.limits.body_bytes))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            timeout,
        ))
        .layer(middleware::from_fn(json_errors))
        .layer(middleware::from_fn_with_state(app.clone(), check_origin))
        .layer(middleware::from_fn_with_state(app.clone(), track_requests))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            // The path only: a query may hold an access token, which must never be logged.
            tracing::info_span!("http", method = %req.method(), path = %req.uri().path())
        }))
        .layer(cors(&app))
        .with_state(app)
}

/// CORS answers (preflights included) for `server.allowed_origins`; no CORS headers for any
/// other origin, so browsers keep other sites' pages from reading the API.
fn cors(app: &App) -> tower_http::cors::CorsLayer {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    let origins: Vec<HeaderValue> = app
        .policy
        .cross_origins()
        .iter()
        .filter_map(|o| HeaderValue::from_str(o).ok())
        .collect();
    CorsLayer::new()
        .allow_origin(AllowOrigin::list(origins))
        .allow_methods([
            axum::http::Method::GET,
            axum::http::Method::POST,
            axum::http::Method::DELETE,
        ])
        .allow_headers(tower_http::cors::Any)
        .expose_headers([header::LOCATION, header::RETRY_AFTER])
}

/// Refuses (403) a request whose `Origin` is neither the service's own page nor one of
/// `server.allowed_origins`: a web page of another site must not drive the API or subscribe
/// to tracks through the operator's browser (WebSocket handshakes are not covered by CORS).
/// With auth off, a request for a host name the operator did not allow is refused too: a page
/// whose own name was made to resolve to this machine is same-origin with it (DNS rebinding).
async fn check_origin(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok());
    if app.tokens.is_empty() && host.is_some_and(|h| !app.policy.host_allowed(h)) {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            ErrorCode::HostNotAllowed,
            "with auth off this service answers only to its IP addresses, localhost and \
             server.allowed_hosts",
        )
        .into_response();
    }
    let Some(origin) = req.headers().get(header::ORIGIN) else {
        return next.run(req).await;
    };
    let allowed = origin
        .to_str()
        .is_ok_and(|o| app.policy.origin_allowed(o, host));
    if allowed {
        next.run(req).await
    } else {
        ApiError::new(
            StatusCode::FORBIDDEN,
            ErrorCode::OriginNotAllowed,
            "requests from this page's origin are not allowed (server.allowed_origins)",
        )
        .into_response()
    }
}

fn metrics_routes(app: &Arc<App>) -> Router<Arc<App>> {
    let mut r = Router::new().route("/metrics", get(metrics));
    if !app.config.server.auth.open_metrics {
        r = r.route_layer(middleware::from_fn_with_state(app.clone(), auth::require));
    }
    r
}

/// The separate `/metrics` listener (`server.metrics_bind`).
pub fn metrics_router(app: Arc<App>) -> Router {
    metrics_routes(&app)
        .fallback(fallback)
        .layer(middleware::from_fn(json_errors))
        .with_state(app)
}

async fn fallback() -> ApiError {
    ApiError::not_found("no such route (see /openapi.yaml)")
}

/// Gives every error answer the JSON shape, whichever layer produced it (405 from the router,
/// 408 from the timeout, 413 from the body limit...).
async fn json_errors(req: Request, next: Next) -> Response {
    let response = next.run(req).await;
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if status.as_u16() < 400 || is_json {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text).trim().to_string();
    let message = if text.is_empty() {
        status.canonical_reason().unwrap_or("error").to_string()
    } else {
        text
    };
    let mut out = ApiError::new(status, code_for_status(status), message).into_response();
    for (name, value) in parts.headers.iter() {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            out.headers_mut().insert(name.clone(), value.clone());
        }
    }
    out
}

/// Counts requests by route template (bounded: never the raw path), method and status.
async fn track_requests(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("unmatched", |p| p.as_str())
        .to_string();
    let method = match req.method().as_str() {
        m @ ("GET" | "POST" | "DELETE" | "PUT" | "PATCH" | "HEAD" | "OPTIONS") => m.to_string(),
        _ => "other".to_string(),
    };
    let start = Instant::now();
    let response = next.run(req).await;
    let m = &app.metrics;
    m.http_requests
        .with_label_values(&[&route, &method, response.status().as_str()])
        .inc();
    m.http_seconds
        .with_label_values(&[&route])
        .observe(start.elapsed().as_secs_f64());
    response
}

/// The body of a JSON request, with body-limit and JSON errors answered as JSON.
pub fn json_body(body: Result<Bytes, BytesRejection>) -> Result<Value, ApiError> {
    let bytes = body.map_err(super::error::body_error)?;
    serde_json::from_slice(&bytes).map_err(|e| {
        ApiError::bad_request(ErrorCode::BadJson, format!("body is not valid JSON: {e}"))
    })
}

async fn list_streams(State(app): State<Arc<App>>) -> Response {
    let list: Vec<Value> = streams::list(&app)
        .iter()
        .map(|s| s.describe(&app))
        .collect();
    axum::Json(json!({"streams": list})).into_response()
}

async fn create_stream(
    State(app): State<Arc<App>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if app.phase() != Phase::Running {
        return Err(ApiError::unavailable("the service is shutting down"));
    }
    let value = json_body(body)?;
    let stream = super::create_stream(&app, &value).await?;
    let mut response = (StatusCode::CREATED, axum::Json(stream.describe(&app))).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/streams/{}", stream.id())) {
        response.headers_mut().insert(header::LOCATION, v);
    }
    Ok(response)
}

async fn get_stream(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let stream = app.stream(&id)?;
    Ok(axum::Json(stream.describe(&app)).into_response())
}

async fn delete_stream(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    streams::delete(&app, &id).await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

async fn healthz() -> Response {
    axum::Json(json!({"status": "ok"})).into_response()
}

/// Ready = the worker pool is up and the service is not shutting down. Detectors load per
/// stream at creation (a stream whose model fails to load is never created).
async fn readyz(State(app): State<Arc<App>>) -> Response {
    let phase = app.phase();
    let default = app
        .default_detector
        .lock()
        .expect("default detector lock")
        .clone();
    let spec = &app.config.server.default_detector;
    let detector = match &default {
        DefaultDetector::None => json!({"spec": spec, "status": "none"}),
        DefaultDetector::Loading => json!({"spec": spec, "status": "loading"}),
        DefaultDetector::Ready(classes) => {
            json!({"spec": spec, "status": "ready", "classes": classes})
        }
        DefaultDetector::Failed(e) => json!({"spec": spec, "status": "failed", "error": e}),
    };
    let detector_ok = matches!(default, DefaultDetector::None | DefaultDetector::Ready(_));
    let ready = phase == Phase::Running && !app.pool.is_closed() && app.workers > 0 && detector_ok;
    let body = json!({
        "ready": ready,
        "default_detector": detector,
        "phase": match phase { Phase::Running => "running", Phase::Draining => "draining", Phase::Closing => "closing" },
        "workers": app.workers,
        "streams": app.streams.read().expect("streams lock").len(),
    });
    let status = if ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, axum::Json(body)).into_response()
}

async fn metrics(State(app): State<Arc<App>>) -> Response {
    app.metrics
        .up_seconds
        .set(app.started.elapsed().as_secs_f64());
    for s in streams::list(&app) {
        app.metrics
            .stream_fps
            .with_label_values(&[s.id()])
            .set(s.fps());
    }
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        Body::from(app.metrics.render()),
    )
        .into_response()
}
