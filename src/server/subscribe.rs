//! Event WebSockets: `GET /v1/streams/{id}/events[?since=SEQ]` and `GET /v1/events`.
//!
//! Each subscriber has its own task and its own position in a broadcast channel, so a slow one
//! never blocks ingest or other subscribers: when it falls behind, it skips messages, the skip is
//! counted (`uavtrack_ws_lagged_messages_total`) and it is sent `{"type": "lagged", "missed": N}`.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::extract::ws::{CloseFrame, Message as WsMessage, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use tokio::sync::broadcast::{self, error::RecvError};

use super::error::{ApiError, ErrorCode};
use super::events::{Message, Notice};
use super::streams::Stream;
use super::{App, Phase, SocketGuard};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventsQuery {
    pub since: Option<u64>,
    /// Accepted here so it is not an unknown parameter (auth reads it).
    #[allow(dead_code)]
    access_token: Option<String>,
}

type WsUpgrade = Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>;

/// Takes one of `max` places in `count`, before upgrading, so the limit holds under concurrent
/// connects; 429 when none is left.
fn reserve(count: &std::sync::atomic::AtomicUsize, max: usize, what: &str) -> Result<(), ApiError> {
    count
        .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
            (n < max).then_some(n + 1)
        })
        .map(|_| ())
        .map_err(|_| too_many(what, max))
}

fn too_many(what: &str, max: usize) -> ApiError {
    ApiError::new(
        StatusCode::TOO_MANY_REQUESTS,
        ErrorCode::TooManySubscribers,
        format!("{what} has {max} subscribers (server.limits.subscribers_per_stream)"),
    )
    .with_retry_after(5)
}

/// `GET /v1/streams/{id}/events`.
pub async fn stream_events(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
    query: Result<Query<EventsQuery>, axum::extract::rejection::QueryRejection>,
    ws: WsUpgrade,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::bad_request(ErrorCode::BadQuery, e.body_text()))?;
    let ws = ws.map_err(|e| ApiError::bad_request(ErrorCode::NotWebsocket, e.body_text()))?;
    let stream = app.stream(&id)?;
    let max = app.config.server.limits.subscribers_per_stream;
    reserve(&stream.subscribers, max, &format!("stream `{id}`"))?;
    app.metrics.subscribers.with_label_values(&[&id]).inc();
    let sub = stream.events.subscribe(q.since);
    Ok(ws.on_upgrade(move |socket| async move {
        let _guard = SocketGuard::new(&app);
        let mut first = vec![
            Notice::Hello {
                stream: Some(&id),
                next_seq: Some(sub.next_seq),
            }
            .to_json(),
        ];
        if let Some((from, to)) = sub.gap {
            first.push(Notice::gap(&id, from, to).to_json());
        }
        first.extend(sub.backlog.iter().map(|m| m.json.as_str().to_string()));
        pump(&app, Some(&stream), &id, first, sub.rx, socket).await;
        stream.subscribers.fetch_sub(1, Ordering::SeqCst);
        app.metrics.subscribers.with_label_values(&[&id]).dec();
    }))
}

/// `GET /v1/events`: every stream's messages (each with its stream's own `seq`).
pub async fn all_events(
    State(app): State<Arc<App>>,
    query: Result<Query<EventsQuery>, axum::extract::rejection::QueryRejection>,
    ws: WsUpgrade,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::bad_request(ErrorCode::BadQuery, e.body_text()))?;
    if q.since.is_some() {
        return Err(ApiError::bad_request(
            ErrorCode::BadQuery,
            "since= is per stream: use /v1/streams/{id}/events?since=SEQ",
        ));
    }
    let ws = ws.map_err(|e| ApiError::bad_request(ErrorCode::NotWebsocket, e.body_text()))?;
    let max = app.config.server.limits.subscribers_per_stream;
    reserve(&app.global_subscribers, max, "/v1/events")?;
    app.metrics.subscribers.with_label_values(&["_all"]).inc();
    let rx = app.global.subscribe();
    Ok(ws.on_upgrade(move |socket| async move {
        let _guard = SocketGuard::new(&app);
        pump(
            &app,
            None,
            "_all",
            vec![
                Notice::Hello {
                    stream: None,
                    next_seq: None,
                }
                .to_json(),
            ],
            rx,
            socket,
        )
        .await;
        app.global_subscribers.fetch_sub(1, Ordering::SeqCst);
        app.metrics.subscribers.with_label_values(&["_all"]).dec();
    }))
}

/// Sends `first`, then live messages until the client leaves, the stream ends or the service
/// closes; then flushes what is already queued and sends a close frame.
async fn pump(
    app: &Arc<App>,
    stream: Option<&Arc<Stream>>,
    label: &str,
    first: Vec<String>,
    mut rx: broadcast::Receiver<Arc<Message>>,
    socket: WebSocket,
) {
    let (mut sink, mut source) = socket.split();
    for text in first {
        if sink.send(WsMessage::Text(text.into())).await.is_err() {
            return;
        }
    }
    let mut phase = app.phase.subscribe();
    let mut ended = stream.map(|s| s.ended.subscribe());
    let lagged = app.metrics.lagged_messages.with_label_values(&[label]);
    let stream_name = stream.map(|s| s.id().to_string());
    let send_lag = |n: u64| {
        lagged.inc_by(n);
        Notice::Lagged {
            stream: stream_name.as_deref(),
            missed: n,
        }
        .to_json()
    };
    let reason = loop {
        let ended_fut = async {
            match ended.as_mut() {
                Some(e) => {
                    let _ = e.wait_for(|v| *v).await;
                }
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            biased;
            m = rx.recv() => {
                let text = match m {
                    Ok(msg) => WsMessage::Text(msg.json.clone()),
                    Err(RecvError::Lagged(n)) => WsMessage::Text(send_lag(n).into()),
                    Err(RecvError::Closed) => break "closed",
                };
                if sink.send(text).await.is_err() {
                    return;
                }
            }
            _ = ended_fut => break if app.phase() == Phase::Running { "stream ended" } else { "server shutting down" },
            _ = super::wait_until(&mut phase, |p| *p == Phase::Closing) => break "server shutting down",
            incoming = source.next() => match incoming {
                Some(Ok(WsMessage::Close(_))) | None | Some(Err(_)) => return,
                _ => {}
            },
        }
    };
    // Flush what was published before the end (bounded by the channel's capacity).
    loop {
        let text = match rx.try_recv() {
            Ok(msg) => WsMessage::Text(msg.json.clone()),
            Err(broadcast::error::TryRecvError::Lagged(n)) => WsMessage::Text(send_lag(n).into()),
            Err(_) => break,
        };
        if sink.send(text).await.is_err() {
            return;
        }
    }
    let code = if reason == "server shutting down" {
        1001
    } else {
        1000
    };
    let _ = sink
        .send(WsMessage::Close(Some(CloseFrame {
            code,
            reason: reason.into(),
        })))
        .await;
    let _ = sink.close().await;
}
