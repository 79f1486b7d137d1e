//! Frame ingest: `POST /v1/streams/{id}/frames` (one frame per request, synchronous or
//! `?async=true`) and the WebSocket `GET /v1/streams/{id}/ingest` (binary messages are frames,
//! an optional JSON text message before one describes it; text replies are results).

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::ws::{CloseFrame, Message as WsMessage, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use serde_json::json;
use tokio::sync::{mpsc, watch};

use super::config::Overflow;
use super::decode::{self, FrameDesc, FrameFormat, FrameLimits};
use super::error::{ApiError, ErrorCode};
use super::events::Notice;
use super::streams::{IdCheck, Incoming, Outcome, Stream};
use super::{App, Phase, SocketGuard};
use crate::core::Frame;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameQuery {
    #[serde(rename = "async", default)]
    pub is_async: Option<String>,
    /// Read by the auth layer; accepted here so it is not an unknown parameter.
    #[allow(dead_code)]
    access_token: Option<String>,
}

pub fn limits(app: &App) -> FrameLimits {
    let l = &app.config.server.limits;
    FrameLimits {
        max_width: l.frame_width,
        max_height: l.frame_height,
        max_pixels: l.frame_pixels,
    }
}

fn header<'a>(h: &'a HeaderMap, name: &str) -> Result<Option<&'a str>, ApiError> {
    h.get(name)
        .map(|v| {
            v.to_str().map_err(|_| {
                ApiError::bad_request(ErrorCode::BadHeader, format!("header {name} is not text"))
            })
        })
        .transpose()
}

fn decode_error(e: decode::DecodeError) -> ApiError {
    use decode::DecodeError as D;
    let (status, code) = match &e {
        D::ContentType(_) => (
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ErrorCode::UnsupportedMediaType,
        ),
        D::Header { .. } => (StatusCode::BAD_REQUEST, ErrorCode::BadHeader),
        D::TooLarge { .. } => (StatusCode::PAYLOAD_TOO_LARGE, ErrorCode::FrameTooLarge),
        D::RawSize { .. } => (StatusCode::BAD_REQUEST, ErrorCode::BadFrameSize),
        D::Image { .. } | D::Empty => (StatusCode::BAD_REQUEST, ErrorCode::BadFrame),
    };
    ApiError::new(status, code, e.to_string())
}

fn frame_hash(desc: &FrameDesc, body: &[u8]) -> u64 {
    let mut h = DefaultHasher::new();
    desc.format.name().hash(&mut h);
    desc.width.hash(&mut h);
    desc.height.hash(&mut h);
    body.hash(&mut h);
    h.finish()
}

/// Decodes on a blocking thread, bounded by the decode pool; returns the frame and decode time.
pub async fn decode_frame(
    app: &Arc<App>,
    desc: FrameDesc,
    body: Bytes,
    timestamp: Option<f64>,
) -> Result<(Frame, Duration), ApiError> {
    let _permit = app
        .decode_pool
        .clone()
        .acquire_owned()
        .await
        .map_err(|_| ApiError::unavailable("shutting down"))?;
    let lim = limits(app);
    let color = app.config.source.video_pixel_format;
    let joined = tokio::task::spawn_blocking(move || {
        let t = Instant::now();
        decode::decode(&desc, &body, &lim, color, 0).map(|f| (f, t.elapsed()))
    })
    .await
    .map_err(|_| ApiError::bad_request(ErrorCode::BadFrame, "the decoder failed on this frame"))?;
    let (frame, took) = joined.map_err(decode_error)?;
    Ok((
        match timestamp {
            Some(t) => frame.with_timestamp(t),
            None => frame,
        },
        took,
    ))
}

/// Waits for a frame's outcome.
pub async fn outcome(mut rx: watch::Receiver<Option<Outcome>>) -> Outcome {
    match rx.wait_for(Option::is_some).await {
        Ok(v) => v.clone().expect("waited for Some"),
        Err(_) => Err(ApiError::unavailable(
            "the stream ended before this frame was processed",
        )),
    }
}

fn outcome_response(o: Outcome, retry: bool) -> Response {
    match o {
        Ok(msg) => {
            let mut r = (
                StatusCode::OK,
                [(axum::http::header::CONTENT_TYPE, "application/json")],
                msg.json.as_str().to_string(),
            )
                .into_response();
            if retry {
                r.headers_mut().insert(
                    "x-frame-retry",
                    axum::http::HeaderValue::from_static("true"),
                );
            }
            r
        }
        Err(e) => e.into_response(),
    }
}

fn parse_bool(v: Option<&str>) -> Result<bool, ApiError> {
    match v {
        None | Some("false") | Some("0") => Ok(false),
        Some("") | Some("true") | Some("1") => Ok(true),
        Some(other) => Err(ApiError::bad_request(
            ErrorCode::BadQuery,
            format!("async must be true or false, not `{other}`"),
        )),
    }
}

/// `POST /v1/streams/{id}/frames`.
pub async fn post_frame(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    query: Result<Query<FrameQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let received = Instant::now();
    let Query(query) =
        query.map_err(|e| ApiError::bad_request(ErrorCode::BadQuery, e.body_text()))?;
    let is_async = parse_bool(query.is_async.as_deref())?;
    let stream = app.stream(&id)?;
    if app.phase() != Phase::Running {
        return Err(ApiError::unavailable(
            "the service is shutting down; no new frames",
        ));
    }
    app.metrics.frames_received.with_label_values(&[&id]).inc();
    let result = ingest_one(&app, &stream, &headers, body, received).await;
    let (check, rx) = match result {
        Ok(v) => v,
        Err(e) => {
            if e.code.refuses_the_frame() {
                app.metrics.dropped(&id, "decode_error", 1);
            }
            return Err(e);
        }
    };
    match check {
        Accepted::Retry => {
            if is_async {
                Ok((
                    StatusCode::ACCEPTED,
                    axum::Json(json!({"stream": id, "status": "duplicate"})),
                )
                    .into_response())
            } else {
                Ok(outcome_response(outcome(rx).await, true))
            }
        }
        Accepted::New(frame_id) => {
            if is_async {
                Ok((
                    StatusCode::ACCEPTED,
                    axum::Json(json!({"stream": id, "frame_id": frame_id, "status": "queued"})),
                )
                    .into_response())
            } else {
                Ok(outcome_response(outcome(rx).await, false))
            }
        }
    }
}

enum Accepted {
    New(u64),
    Retry,
}

async fn ingest_one(
    app: &Arc<App>,
    stream: &Arc<Stream>,
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    received: Instant,
) -> Result<(Accepted, watch::Receiver<Option<Outcome>>), ApiError> {
    let body = body.map_err(super::error::body_error)?;
    let desc = decode::describe(
        header(headers, "content-type")?,
        header(headers, "x-frame-format")?,
        header(headers, "x-frame-width")?,
        header(headers, "x-frame-height")?,
    )
    .map_err(decode_error)?;
    let frame_id = header(headers, "x-frame-id")?
        .map(|v| {
            v.trim().parse::<u64>().map_err(|_| {
                ApiError::bad_request(
                    ErrorCode::BadHeader,
                    format!("X-Frame-Id `{v}` is not a non-negative integer"),
                )
            })
        })
        .transpose()?;
    let timestamp = header(headers, "x-frame-timestamp")?
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|t| t.is_finite())
                .ok_or_else(|| {
                    ApiError::bad_request(
                        ErrorCode::BadHeader,
                        format!("X-Frame-Timestamp `{v}` is not a number (seconds)"),
                    )
                })
        })
        .transpose()?;
    let hash = frame_hash(&desc, &body);
    if let IdCheck::Retry(rx) = stream.check_id(frame_id, hash)? {
        return Ok((Accepted::Retry, rx));
    }
    // Refuse before decoding when the queue (with the frames being decoded) is full: overload
    // costs no decode work, and bodies held for decoding are bounded by the queue depth.
    let Some(_room) = stream.reserve() else {
        app.metrics.dropped(stream.id(), "queue_full", 1);
        return Err(stream.queue_full_error());
    };
    let (frame, took) = decode_frame(app, desc, body, timestamp).await?;
    let (id, rx) = stream.accept(
        app,
        Incoming {
            frame_id,
            hash,
            frame,
            received,
            decode: took,
            keep_index: false,
        },
        None,
    )?;
    Ok((Accepted::New(id), rx))
}

/// The JSON text message that may precede a binary frame on the ingest WebSocket.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WsFrameHeader {
    pub format: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub frame_id: Option<u64>,
    pub timestamp: Option<f64>,
}

/// `GET /v1/streams/{id}/ingest` (WebSocket).
pub async fn ws_ingest(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let ws = ws.map_err(|e| ApiError::bad_request(ErrorCode::NotWebsocket, e.body_text()))?;
    let stream = app.stream(&id)?;
    if app.phase() != Phase::Running {
        return Err(ApiError::unavailable("the service is shutting down"));
    }
    let max = app.config.server.limits.body_bytes;
    Ok(ws
        .max_message_size(max)
        .max_frame_size(max)
        .on_upgrade(move |socket| run_ingest(app, stream, socket)))
}

enum Reply {
    Now(String),
    Later(watch::Receiver<Option<Outcome>>, u64),
}

fn error_reply(frame_id: Option<u64>, e: &ApiError) -> String {
    Notice::Error { frame_id, error: e }.to_json()
}

async fn run_ingest(app: Arc<App>, stream: Arc<Stream>, socket: WebSocket) {
    let _guard = SocketGuard::new(&app);
    let (mut sink, mut source) = socket.split();
    let depth = app.config.server.limits.queue_depth;
    let (tx, mut rx) = mpsc::channel::<Reply>(depth * 2 + 4);
    let writer = tokio::spawn(async move {
        while let Some(reply) = rx.recv().await {
            let text = match reply {
                Reply::Now(t) => t,
                Reply::Later(done, frame_id) => match outcome(done).await {
                    Ok(msg) => msg.json.as_str().to_string(),
                    Err(e) => error_reply(Some(frame_id), &e),
                },
            };
            if sink.send(WsMessage::Text(text.into())).await.is_err() {
                return;
            }
        }
        let _ = sink
            .send(WsMessage::Close(Some(CloseFrame {
                code: 1000,
                reason: "done".into(),
            })))
            .await;
    });
    let overflow: Overflow = app.config.server.limits.overflow;
    let mut pending: Option<WsFrameHeader> = None;
    let mut phase = app.phase.subscribe();
    let mut ended = stream.ended.subscribe();
    loop {
        let msg = tokio::select! {
            m = source.next() => m,
            _ = super::wait_until(&mut phase, |p| *p != Phase::Running) => break,
            _ = super::wait_until(&mut ended, |e| *e) => break,
        };
        let Some(Ok(msg)) = msg else { break };
        let reply = match msg {
            WsMessage::Text(t) => match serde_json::from_str::<WsFrameHeader>(t.as_str()) {
                Ok(h) => {
                    pending = Some(h);
                    continue;
                }
                Err(e) => Reply::Now(error_reply(
                    None,
                    &ApiError::bad_request(ErrorCode::BadJson, format!("frame header: {e}")),
                )),
            },
            WsMessage::Binary(bytes) => {
                let received = Instant::now();
                app.metrics
                    .frames_received
                    .with_label_values(&[stream.id()])
                    .inc();
                let header = pending.take();
                match ws_frame(&app, &stream, header, bytes, received, overflow).await {
                    Ok((id, done)) => Reply::Later(done, id),
                    Err((id, e)) => {
                        if e.code != ErrorCode::QueueFull {
                            app.metrics.dropped(stream.id(), "decode_error", 1);
                        }
                        Reply::Now(error_reply(id, &e))
                    }
                }
            }
            WsMessage::Close(_) => break,
            _ => continue,
        };
        if tx.send(reply).await.is_err() {
            break;
        }
    }
    drop(tx);
    let _ = writer.await;
}

async fn ws_frame(
    app: &Arc<App>,
    stream: &Arc<Stream>,
    header: Option<WsFrameHeader>,
    bytes: Bytes,
    received: Instant,
    overflow: Overflow,
) -> Result<(u64, watch::Receiver<Option<Outcome>>), (Option<u64>, ApiError)> {
    let h = header.unwrap_or(WsFrameHeader {
        format: None,
        width: None,
        height: None,
        frame_id: None,
        timestamp: None,
    });
    let fid = h.frame_id;
    let fail = |e: ApiError| (fid, e);
    let format = match h.format.as_deref() {
        Some(f) => FrameFormat::parse(f).ok_or_else(|| {
            fail(ApiError::bad_request(ErrorCode::BadHeader, format!("format `{f}` is not jpeg, png, gray8 or gray16le")))
        })?,
        None => FrameFormat::sniff(&bytes).ok_or_else(|| {
            fail(ApiError::bad_request(
                ErrorCode::BadHeader,
                "not a JPEG or PNG; send a JSON header {\"format\", \"width\", \"height\"} before raw frames",
            ))
        })?,
    };
    let desc = FrameDesc {
        format,
        width: h.width,
        height: h.height,
    };
    if matches!(format, FrameFormat::Gray8 | FrameFormat::Gray16Le)
        && (h.width.is_none() || h.height.is_none())
    {
        return Err(fail(ApiError::bad_request(
            ErrorCode::BadHeader,
            "raw frames need width and height in the header",
        )));
    }
    if let Some(t) = h.timestamp.filter(|t| !t.is_finite()) {
        return Err(fail(ApiError::bad_request(
            ErrorCode::BadHeader,
            format!("timestamp {t} is not finite"),
        )));
    }
    let hash = frame_hash(&desc, &bytes);
    if let IdCheck::Retry(rx) = stream.check_id(fid, hash).map_err(fail)? {
        return Ok((fid.unwrap_or(0), rx));
    }
    let (frame, took) = decode_frame(app, desc, bytes, h.timestamp)
        .await
        .map_err(fail)?;
    stream
        .accept(
            app,
            Incoming {
                frame_id: fid,
                hash,
                frame,
                received,
                decode: took,
                keep_index: false,
            },
            Some(overflow),
        )
        .map_err(fail)
}
