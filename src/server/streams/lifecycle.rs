//! Creating, listing and deleting streams.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize};
use std::sync::{Arc, Mutex};

use axum::http::StatusCode;
use serde_json::Value;
use tokio::sync::{Notify, watch};

use super::pipeline::build_pipeline;
use super::spec::parse_spec;
use super::worker::run_worker;
use super::{IngestState, Stream, now_unix};
use crate::server::App;
use crate::server::error::{ApiError, ErrorCode};
use crate::server::events::{EventLog, EventState};
use crate::server::state::{Persisted, SavedStream};

/// Who defines a stream, and where its numbers continue from.
#[derive(Debug, Clone, Copy, Default)]
pub struct Creation {
    /// `[[streams]]` of the config: the operator's, not restricted by the allow-lists.
    pub declared: bool,
    /// Restored from `server.state_dir`: its first `seq` and the id its track ids start after.
    pub resume: Option<Resume>,
}

#[derive(Debug, Clone, Copy)]
pub struct Resume {
    pub next_seq: u64,
    pub next_track_id: u64,
}

/// Creates a stream: builds its pipeline, registers it, saves it (with `server.state_dir`) and
/// starts its worker (its server-side source, if any, is started by
/// [`crate::server::create_stream`]).
pub async fn create(
    app: &Arc<App>,
    body: &Value,
    creation: Creation,
) -> Result<Arc<Stream>, ApiError> {
    let spec = parse_spec(app, body, creation.declared)?;
    let (pipeline, names) = {
        let (app2, spec2) = (app.clone(), spec.clone());
        tokio::task::spawn_blocking(move || {
            build_pipeline(&spec2, &app2, spec2.declared_frame_rate())
        })
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                ErrorCode::Internal,
                e.to_string(),
            )
        })??
    };
    let (first_seq, id_base) = creation
        .resume
        .map_or((1, 0), |r| (r.next_seq, r.next_track_id.saturating_sub(1)));
    let persisted = match &app.state {
        None => None,
        Some(store) => {
            // Saved with its id, so a restart brings back the same stream.
            let mut definition = body.clone();
            if let Some(obj) = definition.as_object_mut() {
                obj.insert("id".into(), spec.id.clone().into());
            }
            let record = SavedStream {
                version: crate::server::state::VERSION,
                id: spec.id.clone(),
                definition,
                declared: creation.declared,
                next_seq: first_seq,
                next_track_id: id_base + 1,
            };
            Some(Arc::new(Persisted::new(store.clone(), record)))
        }
    };
    let limits = &app.config.server.limits;
    let stream = Arc::new(Stream {
        created_at: now_unix(),
        queue: Mutex::new(VecDeque::new()),
        queued: Notify::new(),
        space: Notify::new(),
        depth: limits.queue_depth,
        decoding: AtomicUsize::new(0),
        closed: AtomicBool::new(false),
        busy: AtomicBool::new(false),
        idle: Notify::new(),
        ingest: Mutex::new(IngestState::default()),
        events: EventLog::new(
            &spec.id,
            app.config.server.replay_buffer,
            app.config.server.subscriber_buffer,
            app.global.clone(),
            first_seq,
            persisted.clone(),
        ),
        persisted,
        source_status: Mutex::new(None),
        source_frame_rate: Mutex::new(None),
        latest: Mutex::new(None),
        last_frame_id: AtomicU64::new(u64::MAX),
        target_present: Mutex::new(None),
        failed: Mutex::new(None),
        subscribers: AtomicUsize::new(0),
        ended: watch::channel(false).0,
        fps: Mutex::new(VecDeque::new()),
        spec,
    });
    {
        let mut streams = app.streams.write().expect("streams lock");
        if app.phase() != crate::server::Phase::Running {
            return Err(ApiError::unavailable("the service is shutting down"));
        }
        if streams.contains_key(stream.id()) {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                ErrorCode::StreamExists,
                format!("stream `{}` exists already", stream.id()),
            ));
        }
        if streams.len() >= limits.streams {
            return Err(ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                ErrorCode::TooManyStreams,
                format!(
                    "{} streams exist (server.limits.streams); delete one first",
                    streams.len()
                ),
            ));
        }
        // Durable before it is announced; the id is taken (checked above), so no other
        // stream's file is overwritten.
        if let Some(p) = &stream.persisted
            && let Err(e) = p.save()
        {
            tracing::error!(stream = stream.id(), error = %e, "cannot save the stream's state");
            return Err(ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                ErrorCode::StateUnavailable,
                "the stream cannot be saved (server.state_dir); see the server log",
            ));
        }
        app.metrics.add_stream(stream.id());
        streams.insert(stream.id().to_string(), stream.clone());
        app.metrics.streams.set(streams.len() as i64);
    }
    tokio::spawn(run_worker(
        app.clone(),
        stream.clone(),
        pipeline,
        EventState::new(names, id_base),
    ));
    tracing::info!(stream = stream.id(), "stream created");
    Ok(stream)
}

/// Deletes a stream: no new frames, the queued ones finish, its tracks end, subscribers are closed.
pub async fn delete(app: &Arc<App>, id: &str) -> Result<(), ApiError> {
    let stream = app
        .streams
        .write()
        .expect("streams lock")
        .remove(id)
        .ok_or_else(|| ApiError::unknown_stream(id))?;
    app.metrics
        .streams
        .set(app.streams.read().expect("streams lock").len() as i64);
    if let Some(p) = &stream.persisted {
        p.remove();
    }
    stream.close();
    // The worker publishes the end messages and sets `ended` once the queue has drained.
    let mut ended = stream.ended.subscribe();
    let _ = ended.wait_for(|e| *e).await;
    app.metrics.remove_stream(id);
    tracing::info!(stream = id, "stream deleted");
    Ok(())
}

/// Streams sorted by id.
pub fn list(app: &App) -> Vec<Arc<Stream>> {
    let streams: std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Stream>>> =
        app.streams.read().expect("streams lock");
    streams.values().cloned().collect()
}
