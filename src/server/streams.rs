//! Streams: one camera each, with its own pipeline (detector + tracker state, track ids), frame
//! queue, event log and statistics. A worker task per stream takes frames from its queue in order
//! and runs them on the shared, bounded worker pool, so a slow stream holds at most one worker.

use std::collections::{BTreeMap, VecDeque};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::http::StatusCode;
use serde_json::{Map, Value, json};
use tokio::sync::{Notify, watch};

use super::App;
use super::config::Overflow;
use super::error::ApiError;
use super::events::{EventLog, EventState, Message};
use crate::config::{Config, ConfigError};
use crate::core::{Detection, Frame, FrameWindow, InputSize};
use crate::detect::{self, DetectError, Detector, DetectorOutput, DetectorSpec};
use crate::pipeline::{DetectStage, Pipeline};
use crate::track;

/// A frame's outcome as its sender waits for it: the published `frame` message, or why not.
pub type Outcome = Result<Arc<Message>, ApiError>;

/// One accepted frame waiting in a stream's queue.
pub struct Job {
    pub frame: Frame,
    pub frame_id: u64,
    pub received: Instant,
    pub decode: Duration,
    pub done: watch::Sender<Option<Outcome>>,
}

/// A decoded frame offered to a stream.
pub struct Incoming {
    /// The client's `X-Frame-Id`; `None` = the next id.
    pub frame_id: Option<u64>,
    /// Hash of the encoded frame (exact retries are recognised by it).
    pub hash: u64,
    pub frame: Frame,
    pub received: Instant,
    pub decode: Duration,
    /// Keep `frame.index` (a source's own position) instead of setting it to the frame id.
    pub keep_index: bool,
}

/// Keys a stream definition may have.
pub const STREAM_KEYS: &[&str] = &[
    "id",
    "name",
    "tracker",
    "detector",
    "input_size",
    "target_classes",
    "config",
    "source",
    "pace",
    "loop",
    "fps",
];

/// How a server-side source is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// At the source's frame rate; a full queue follows `server.limits.overflow`.
    Realtime,
    /// As fast as the pipeline takes frames; a full queue makes the source wait (nothing dropped).
    Max,
}

#[derive(Debug, Clone)]
pub struct SourceSpec {
    pub url: String,
    pub pace: Pace,
    pub looped: bool,
    pub fps: Option<f64>,
}

/// What a stream was created with, resolved against the config.
#[derive(Debug, Clone)]
pub struct StreamSpec {
    pub id: String,
    pub name: String,
    pub tracker: String,
    pub detector: String,
    pub config: Config,
    pub source: Option<SourceSpec>,
}

/// Frame-id bookkeeping of HTTP and WebSocket ingest.
#[derive(Default)]
pub struct IngestState {
    /// The id the next frame gets (and must have, when it names one); `None` before the first.
    next_id: Option<u64>,
    last: Option<LastFrame>,
}

struct LastFrame {
    id: u64,
    hash: u64,
    done: watch::Receiver<Option<Outcome>>,
}

/// What an incoming frame id means.
pub enum IdCheck {
    New(u64),
    /// An exact retry of the last frame: its outcome (pending or known).
    Retry(watch::Receiver<Option<Outcome>>),
}

/// Room held in a stream's queue while a frame decodes (see [`Stream::reserve`]).
pub struct Reservation<'a>(&'a Stream);

impl Drop for Reservation<'_> {
    fn drop(&mut self) {
        self.0.decoding.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Source status shown in the stream's state.
#[derive(Debug, Clone, Default)]
pub struct SourceStatus {
    pub status: &'static str,
    pub message: Option<String>,
    pub attempts: u32,
    pub frames: u64,
}

pub struct Stream {
    pub spec: StreamSpec,
    pub created_at: f64,
    queue: Mutex<VecDeque<Job>>,
    queued: Notify,
    space: Notify,
    depth: usize,
    /// HTTP/WebSocket frames past the queue check and being decoded: they count against `depth`,
    /// so a burst cannot pile decodes (and bodies held for them) beyond the queue's room.
    decoding: AtomicUsize,
    closed: AtomicBool,
    busy: AtomicBool,
    idle: Notify,
    pub ingest: Mutex<IngestState>,
    pub events: EventLog,
    pub source_status: Mutex<Option<SourceStatus>>,
    pub latest: Mutex<Option<Arc<Frame>>>,
    pub last_frame_id: AtomicU64,
    pub target_present: Mutex<Option<bool>>,
    pub failed: Mutex<Option<String>>,
    pub subscribers: AtomicUsize,
    /// Set once the stream is deleted (or the server is closing): subscribers flush and close.
    pub ended: watch::Sender<bool>,
    fps: Mutex<VecDeque<Instant>>,
}

impl Stream {
    pub fn id(&self) -> &str {
        &self.spec.id
    }

    /// Frames waiting.
    pub fn queue_len(&self) -> usize {
        self.queue.lock().expect("queue lock").len()
    }

    /// Reserves room for a frame about to be decoded, or `None` when the waiting and decoding
    /// frames already fill the queue (refused before any decode work). The room is given back
    /// when the reservation drops, after `accept` queued the frame (or decoding failed).
    pub fn reserve(&self) -> Option<Reservation<'_>> {
        let q = self.queue.lock().expect("queue lock");
        let decoding = self.decoding.load(Ordering::SeqCst);
        if q.len() + decoding >= self.depth {
            return None;
        }
        self.decoding.fetch_add(1, Ordering::SeqCst);
        Some(Reservation(self))
    }

    /// The 429 answer of a full queue.
    pub fn queue_full_error(&self) -> ApiError {
        ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "queue_full",
            format!(
                "stream `{}` has {} frames waiting (server.limits.queue_depth); retry later",
                self.id(),
                self.depth
            ),
        )
        .with_retry_after(1)
    }

    /// Checks an incoming frame id (`None` = the server numbers it) against the last one.
    pub fn check_id(&self, frame_id: Option<u64>, hash: u64) -> Result<IdCheck, ApiError> {
        let st = self.ingest.lock().expect("ingest lock");
        let conflict = |m: String| ApiError::new(StatusCode::CONFLICT, "frame_id_conflict", m);
        let Some(id) = frame_id else {
            return Ok(IdCheck::New(st.next_id.unwrap_or(0)));
        };
        if let Some(last) = &st.last
            && last.id == id
        {
            return if last.hash == hash {
                Ok(IdCheck::Retry(last.done.clone()))
            } else {
                Err(conflict(format!(
                    "frame {id} was already received with different content"
                )))
            };
        }
        match st.next_id {
            None => Ok(IdCheck::New(id)),
            Some(next) if id == next => Ok(IdCheck::New(id)),
            Some(next) if id < next => Err(conflict(format!(
                "frame {id} is older than the last frame received ({})",
                next - 1
            ))),
            Some(next) => Err(conflict(format!(
                "frame id {id} skips {next}..{}: frame ids must be contiguous",
                id - 1
            ))),
        }
    }

    /// The 503 answer of a stream whose pipeline could not be rebuilt after a failure.
    fn failed_error(&self) -> Option<ApiError> {
        let failed = self.failed.lock().expect("failed lock");
        failed.as_ref().map(|why| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "stream_failed",
                format!(
                    "stream `{}` cannot process frames: {why}; delete it and create it again",
                    self.id()
                ),
            )
        })
    }

    /// Accepts a decoded frame: re-checks its id under the lock, queues it with `overflow`
    /// (`None` = answer 429 when full) and records it as the last frame. A failed stream
    /// accepts nothing.
    pub fn accept(
        &self,
        app: &App,
        incoming: Incoming,
        overflow: Option<Overflow>,
    ) -> Result<(u64, watch::Receiver<Option<Outcome>>), ApiError> {
        if let Some(err) = self.failed_error() {
            return Err(err);
        }
        let Incoming {
            frame_id,
            hash,
            mut frame,
            received,
            decode,
            keep_index,
        } = incoming;
        let mut st = self.ingest.lock().expect("ingest lock");
        let id = match frame_id {
            Some(id) => {
                if st.next_id.is_some_and(|n| n != id) {
                    return Err(ApiError::new(
                        StatusCode::CONFLICT,
                        "frame_id_conflict",
                        format!(
                            "frame id {id} is not the next one ({})",
                            st.next_id.unwrap_or(0)
                        ),
                    ));
                }
                id
            }
            None => st.next_id.unwrap_or(0),
        };
        if !keep_index {
            frame.index = id;
        }
        let (tx, rx) = watch::channel(None);
        let job = Job {
            frame,
            frame_id: id,
            received,
            decode,
            done: tx,
        };
        self.push(app, job, overflow)?;
        st.next_id = Some(id + 1);
        st.last = Some(LastFrame {
            id,
            hash,
            done: rx.clone(),
        });
        Ok((id, rx))
    }

    /// Queues a job. `None`: 429 when full. `Reject`: the new frame is dropped (counted).
    /// `DropOldest`: the oldest waiting frame is dropped (counted) to make room.
    fn push(&self, app: &App, job: Job, overflow: Option<Overflow>) -> Result<(), ApiError> {
        if self.closed.load(Ordering::SeqCst) {
            return Err(ApiError::unknown_stream(self.id()));
        }
        let mut q = self.queue.lock().expect("queue lock");
        let mut dropped_oldest = None;
        if q.len() >= self.depth {
            match overflow {
                None | Some(Overflow::Reject) => {
                    let reason = "queue_full";
                    app.metrics.dropped(self.id(), reason, 1);
                    if overflow.is_some() {
                        drop(q);
                        self.publish_dropped(app, job.frame_id, reason);
                    }
                    return Err(self.queue_full_error());
                }
                Some(Overflow::DropOldest) => {
                    if let Some(old) = q.pop_front() {
                        app.metrics.dropped(self.id(), "queue_full_oldest", 1);
                        old.done.send_replace(Some(Err(ApiError::new(
                            StatusCode::SERVICE_UNAVAILABLE,
                            "dropped",
                            "dropped from a full queue for a newer frame (overflow = drop_oldest)",
                        ))));
                        dropped_oldest = Some(old.frame_id);
                    }
                }
            }
        }
        q.push_back(job);
        let n = q.len();
        drop(q);
        app.metrics
            .queue_depth
            .with_label_values(&[self.id()])
            .set(n as i64);
        if let Some(old_id) = dropped_oldest {
            self.publish_dropped(app, old_id, "queue_full_oldest");
        }
        self.queued.notify_one();
        Ok(())
    }

    /// Waits until the queue has room (pace = max sources); false if the stream closed.
    pub async fn wait_for_room(&self) -> bool {
        loop {
            let notified = self.space.notified();
            if self.closed.load(Ordering::SeqCst) {
                return false;
            }
            if self.queue_len() < self.depth {
                return true;
            }
            notified.await;
        }
    }

    fn publish_dropped(&self, app: &App, frame_id: u64, reason: &str) {
        let mut m = Map::new();
        m.insert("frame_id".into(), frame_id.into());
        m.insert("reason".into(), reason.into());
        app.publish(self, "dropped", m);
    }

    async fn pop(&self) -> Option<Job> {
        loop {
            let notified = self.queued.notified();
            {
                let mut q = self.queue.lock().expect("queue lock");
                if let Some(job) = q.pop_front() {
                    self.busy.store(true, Ordering::SeqCst);
                    drop(q);
                    self.space.notify_waiters();
                    return Some(job);
                }
                if self.closed.load(Ordering::SeqCst) {
                    return None;
                }
            }
            self.busy.store(false, Ordering::SeqCst);
            self.idle.notify_waiters();
            notified.await;
        }
    }

    /// Whether nothing is queued or running.
    pub fn is_idle(&self) -> bool {
        self.queue_len() == 0 && !self.busy.load(Ordering::SeqCst)
    }

    /// Waits until the stream's queue is empty and no frame is running.
    pub async fn wait_idle(&self) {
        loop {
            let notified = self.idle.notified();
            if self.is_idle() {
                return;
            }
            notified.await;
        }
    }

    /// Stops taking frames; the worker finishes what is queued, then ends the stream.
    pub fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        self.queued.notify_one();
        self.space.notify_waiters();
    }

    pub fn is_closed(&self) -> bool {
        self.closed.load(Ordering::SeqCst)
    }

    fn fps_tick(&self, now: Instant) -> f64 {
        let mut f = self.fps.lock().expect("fps lock");
        f.push_back(now);
        while f.len() > 2
            && now.duration_since(*f.front().expect("non-empty")) > Duration::from_secs(2)
        {
            f.pop_front();
        }
        while f.len() > 256 {
            f.pop_front();
        }
        let span = now
            .duration_since(*f.front().expect("non-empty"))
            .as_secs_f64();
        if f.len() < 2 || span <= 0.0 {
            0.0
        } else {
            (f.len() - 1) as f64 / span
        }
    }

    pub fn fps(&self) -> f64 {
        let f = self.fps.lock().expect("fps lock");
        match (f.front(), f.back()) {
            (Some(a), Some(b))
                if f.len() >= 2 && Instant::now().duration_since(*b) < Duration::from_secs(3) =>
            {
                let span = b.duration_since(*a).as_secs_f64();
                if span > 0.0 {
                    (f.len() - 1) as f64 / span
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    }

    /// The stream as `GET /v1/streams/{id}` shows it.
    pub fn describe(&self, app: &App) -> Value {
        let id = self.id();
        let m = &app.metrics;
        let dropped: Map<String, Value> = super::metrics::DROP_REASONS
            .iter()
            .map(|r| {
                (
                    r.to_string(),
                    m.frames_dropped.with_label_values(&[id, r]).get().into(),
                )
            })
            .collect();
        let source = self.spec.source.as_ref().map(|s| {
            let st = self
                .source_status
                .lock()
                .expect("source lock")
                .clone()
                .unwrap_or_default();
            json!({
                "url": s.url,
                "pace": if s.pace == Pace::Max { "max" } else { "realtime" },
                "loop": s.looped,
                "status": if st.status.is_empty() { "starting" } else { st.status },
                "message": st.message,
                "attempts": st.attempts,
                "frames": st.frames,
            })
        });
        let state = if self.failed.lock().expect("failed lock").is_some() {
            "failed"
        } else if self.is_closed() {
            "closing"
        } else {
            "running"
        };
        let target = match *self.target_present.lock().expect("target lock") {
            Some(true) => "present",
            Some(false) => "absent",
            None => "unknown",
        };
        let c = &self.spec.config;
        let last = self.last_frame_id.load(Ordering::SeqCst);
        json!({
            "id": id,
            "name": self.spec.name,
            "tracker": self.spec.tracker,
            "detector": self.spec.detector,
            "input_size": c.detector.input_size,
            "target_classes": c.mdtc.target_classes,
            "created_at": self.created_at,
            "state": state,
            "error": self.failed.lock().expect("failed lock").clone(),
            "target": target,
            "source": source,
            "config": {"pipeline": c.pipeline, "detector": c.detector, "mdtc": c.mdtc, "source": c.source},
            "stats": {
                "received": m.frames_received.with_label_values(&[id]).get(),
                "processed": m.frames_processed.with_label_values(&[id]).get(),
                "dropped": dropped,
                "queued": self.queue_len(),
                "fps": (self.fps() * 100.0).round() / 100.0,
                "last_frame_id": if last == u64::MAX { Value::Null } else { last.into() },
                "subscribers": self.subscribers.load(Ordering::SeqCst),
                "next_seq": self.events.next_seq(),
            },
        })
    }
}

/// Keeps at most `max` detections (highest scores): the `server.limits.detections_per_frame`
/// limit, applied before the tracker sees them.
struct LimitedDetector {
    inner: Box<dyn Detector>,
    max: usize,
    truncated: prometheus::IntCounter,
}

impl Detector for LimitedDetector {
    fn class_names(&self) -> &[String] {
        self.inner.class_names()
    }

    fn native_size(&self) -> Option<InputSize> {
        self.inner.native_size()
    }

    fn history(&self) -> usize {
        self.inner.history()
    }

    fn detect(
        &mut self,
        window: FrameWindow<'_>,
        input_size: Option<InputSize>,
    ) -> Result<DetectorOutput, DetectError> {
        let mut out = self.inner.detect(window, input_size)?;
        if out.detections.len() > self.max {
            let extra = out.detections.len() - self.max;
            out.detections
                .sort_by(|a: &Detection, b: &Detection| b.score.total_cmp(&a.score));
            out.detections.truncate(self.max);
            self.truncated.inc_by(extra as u64);
        }
        Ok(out)
    }
}

/// Builds a stream's pipeline (on a blocking thread: detectors read files or load models).
fn build_pipeline(spec: &StreamSpec, app: &App) -> Result<(Pipeline, Vec<String>), ApiError> {
    let parsed = DetectorSpec::from_str(&spec.detector)
        .map_err(|e| ApiError::bad_request("bad_detector", e.to_string()))?;
    let det = detect::build(&parsed, &spec.name, &spec.config)
        .map_err(|e| ApiError::bad_request("bad_detector", e.to_string()))?;
    let names = det.class_names().to_vec();
    // As the CLI does: ByteTrack-family buffers follow the source's declared frame rate.
    let stream = track::StreamInfo {
        frame_rate: spec.source.as_ref().and_then(|s| s.fps),
    };
    let tracker = track::build_for_stream(&spec.tracker, &spec.config.trackers(), &names, &stream)
        .map_err(|e| ApiError::bad_request("bad_tracker", e.to_string()))?;
    let motion = track::motion_for(&spec.tracker, &spec.config.trackers())
        .map_err(|e| ApiError::bad_request("bad_tracker", e.to_string()))?;
    let limited = LimitedDetector {
        inner: det,
        max: spec.config.server.limits.detections_per_frame,
        truncated: app
            .metrics
            .detections_truncated
            .with_label_values(&[spec.id.as_str()]),
    };
    Ok((
        Pipeline::new(
            DetectStage::from_config(Box::new(limited), &spec.config),
            motion,
            tracker,
        ),
        names,
    ))
}

fn valid_id(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Parses and checks a stream definition (`POST /v1/streams` body) against the base config.
pub fn parse_spec(app: &App, body: &Value) -> Result<StreamSpec, ApiError> {
    let obj = body
        .as_object()
        .ok_or_else(|| ApiError::bad_request("bad_json", "a stream definition is a JSON object"))?;
    let mut unknown: Vec<String> = obj
        .keys()
        .filter(|k| !STREAM_KEYS.contains(&k.as_str()))
        .cloned()
        .collect();
    let string = |key: &str| -> Result<Option<String>, ApiError> {
        match obj.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.clone())),
            Some(_) => Err(ApiError::bad_request(
                "bad_field",
                format!("`{key}` must be a string"),
            )),
        }
    };
    let id = match string("id")? {
        Some(id) if !valid_id(&id) => {
            return Err(ApiError::bad_request(
                "bad_field",
                "`id` must be 1-64 characters of A-Z a-z 0-9 - _ .",
            ));
        }
        Some(id) => id,
        None => format!("s{}", app.next_stream.fetch_add(1, Ordering::SeqCst)),
    };
    let name = string("name")?.unwrap_or_else(|| id.clone());
    // Overrides: `config` (sections or dotted keys), then the shorthand fields.
    let mut overrides = toml::Table::new();
    match obj.get("config") {
        None | Some(Value::Null) => {}
        Some(Value::Object(map)) => {
            for (k, v) in map {
                if k == "server" || k.starts_with("server.") {
                    return Err(ApiError::bad_request(
                        "bad_field",
                        "`config.server` cannot be set per stream (it is the service's own config)",
                    ));
                }
                let v = toml::Value::try_from(v).map_err(|e| {
                    ApiError::bad_request(
                        "bad_field",
                        format!("config `{k}`: {e} (null is not a value)"),
                    )
                })?;
                overrides.insert(k.clone(), v);
            }
        }
        Some(_) => {
            return Err(ApiError::bad_request(
                "bad_field",
                "`config` must be an object of config sections, e.g. {\"mdtc\": {\"det_thresh\": 0.3}}",
            ));
        }
    }
    if let Some(t) = string("tracker")? {
        overrides.insert("pipeline.tracker".into(), toml::Value::String(t));
    }
    if let Some(s) = string("input_size")? {
        overrides.insert("detector.input_size".into(), toml::Value::String(s));
    }
    match obj.get("target_classes") {
        None | Some(Value::Null) => {}
        Some(Value::Array(a)) if a.iter().all(Value::is_string) => {
            let v = toml::Value::try_from(a).expect("strings convert");
            overrides.insert("mdtc.target_classes".into(), v);
        }
        Some(_) => {
            return Err(ApiError::bad_request(
                "bad_field",
                "`target_classes` must be an array of class names",
            ));
        }
    }
    let config = match app.config.with_overrides(&overrides) {
        Ok(c) => Some(c),
        Err(ConfigError::UnknownKeys(keys)) => {
            unknown.extend(keys.into_iter().map(|k| format!("config.{k}")));
            None
        }
        Err(e) => return Err(ApiError::bad_request("bad_config", e.to_string())),
    };
    if !unknown.is_empty() {
        return Err(ApiError::bad_request(
            "unknown_keys",
            format!(
                "unknown keys: {} (stream keys: {})",
                unknown.join(", "),
                STREAM_KEYS.join(", ")
            ),
        ));
    }
    let config = config.expect("no unknown keys means a config");
    let tracker = config.pipeline.tracker.clone();
    if let Err(e) = track::entry(&tracker) {
        return Err(ApiError::bad_request("bad_tracker", e.to_string()));
    }
    let detector = string("detector")?
        .filter(|d| !d.is_empty())
        .or_else(|| Some(app.config.server.default_detector.clone()).filter(|d| !d.is_empty()))
        .ok_or_else(|| {
            ApiError::bad_request(
                "bad_detector",
                "`detector` is required (no server.default_detector is configured), e.g. \"replay:DIR\"",
            )
        })?;
    DetectorSpec::from_str(&detector)
        .map_err(|e| ApiError::bad_request("bad_detector", e.to_string()))?;
    let source = match string("source")? {
        None => {
            for k in ["pace", "loop", "fps"] {
                if obj.get(k).is_some_and(|v| !v.is_null()) {
                    return Err(ApiError::bad_request(
                        "bad_field",
                        format!("`{k}` applies only to a stream with a `source`"),
                    ));
                }
            }
            None
        }
        Some(url) => {
            let pace = match string("pace")?.as_deref() {
                None | Some("realtime") => Pace::Realtime,
                Some("max") => Pace::Max,
                Some(other) => {
                    return Err(ApiError::bad_request(
                        "bad_field",
                        format!("`pace` is realtime or max, not `{other}`"),
                    ));
                }
            };
            let looped = match obj.get("loop") {
                None | Some(Value::Null) => false,
                Some(Value::Bool(b)) => *b,
                Some(_) => {
                    return Err(ApiError::bad_request(
                        "bad_field",
                        "`loop` must be true or false",
                    ));
                }
            };
            let fps = match obj.get("fps") {
                None | Some(Value::Null) => None,
                Some(v) => Some(
                    v.as_f64()
                        .filter(|f| f.is_finite() && *f > 0.0)
                        .ok_or_else(|| {
                            ApiError::bad_request("bad_field", "`fps` must be a positive number")
                        })?,
                ),
            };
            super::sources::check_url(&url)?;
            Some(SourceSpec {
                url,
                pace,
                looped,
                fps,
            })
        }
    };
    Ok(StreamSpec {
        id,
        name,
        tracker,
        detector,
        config,
        source,
    })
}

fn now_unix() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Creates a stream: builds its pipeline, registers it and starts its worker (and source).
pub async fn create(app: &Arc<App>, body: &Value) -> Result<Arc<Stream>, ApiError> {
    let spec = parse_spec(app, body)?;
    let (pipeline, names) = {
        let (app2, spec2) = (app.clone(), spec.clone());
        tokio::task::spawn_blocking(move || build_pipeline(&spec2, &app2))
            .await
            .map_err(|e| {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string())
            })??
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
        ),
        source_status: Mutex::new(None),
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
        if app.phase() != super::Phase::Running {
            return Err(ApiError::unavailable("the service is shutting down"));
        }
        if streams.contains_key(stream.id()) {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "stream_exists",
                format!("stream `{}` exists already", stream.id()),
            ));
        }
        if streams.len() >= limits.streams {
            return Err(ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "too_many_streams",
                format!(
                    "{} streams exist (server.limits.streams); delete one first",
                    streams.len()
                ),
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
        EventState::new(names),
    ));
    if stream.spec.source.is_some() {
        tokio::spawn(super::sources::run(app.clone(), stream.clone()));
    }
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
    stream.close();
    // The worker publishes the end messages and sets `ended` once the queue has drained.
    let mut ended = stream.ended.subscribe();
    let _ = ended.wait_for(|e| *e).await;
    app.metrics.remove_stream(id);
    tracing::info!(stream = id, "stream deleted");
    Ok(())
}

/// The per-stream worker: frames in order, each on a pooled worker; then the stream's end.
async fn run_worker(app: Arc<App>, stream: Arc<Stream>, pipeline: Pipeline, mut conv: EventState) {
    let id = stream.id().to_string();
    let mut pipeline = Some(pipeline);
    while let Some(job) = stream.pop().await {
        app.metrics
            .queue_depth
            .with_label_values(&[&id])
            .set(stream.queue_len() as i64);
        let Ok(permit) = app.pool.clone().acquire_owned().await else {
            break;
        };
        // Receipt to worker start, less the decode (which happens before the frame is queued).
        let queued = job.received.elapsed().saturating_sub(job.decode);
        app.metrics.workers_busy.inc();
        let Job {
            frame,
            frame_id,
            received,
            decode,
            done,
        } = job;
        let frame = Arc::new(frame);
        let p = pipeline.take();
        let f2 = frame.clone();
        let joined = tokio::task::spawn_blocking(move || {
            let mut p = p?;
            let r = p.process(&f2);
            Some((p, r))
        })
        .await;
        app.metrics.workers_busy.dec();
        drop(permit);
        let outcome = match joined {
            Ok(Some((p, Ok(result)))) => {
                pipeline = Some(p);
                let t0 = Instant::now();
                let conv_out = conv.convert(&result.output);
                *stream.target_present.lock().expect("target lock") =
                    Some(conv_out.active_tracks > 0);
                for (kind, body) in conv_out.transitions {
                    let mut body = body;
                    body.insert("frame_id".into(), frame_id.into());
                    body.insert("timestamp".into(), json!(frame.timestamp));
                    app.publish(&stream, kind, body);
                }
                let now = Instant::now();
                let fps = stream.fps_tick(now);
                // The size the detector used; a detector that does not resize (replay) sees the
                // frame as it is.
                let (iw, ih) = result
                    .input_size
                    .map_or((i64::from(frame.width()), i64::from(frame.height())), |s| {
                        (i64::from(s.width), i64::from(s.height))
                    });
                let m = &app.metrics;
                if let Some(g) = result.gflops {
                    m.detector_gflops.with_label_values(&[&id]).inc_by(g);
                }
                m.detector_input_pixels
                    .with_label_values(&[&id, "width"])
                    .set(iw);
                m.detector_input_pixels
                    .with_label_values(&[&id, "height"])
                    .set(ih);
                m.active_tracks
                    .with_label_values(&[&id])
                    .set(conv_out.active_tracks as i64);
                m.stream_fps.with_label_values(&[&id]).set(fps);
                let total = received.elapsed();
                let ms = |d: Duration| (d.as_secs_f64() * 1e6).round() / 1000.0;
                let mut body = Map::new();
                body.insert("frame_id".into(), frame_id.into());
                body.insert("timestamp".into(), json!(frame.timestamp));
                body.insert(
                    "server_time".into(),
                    json!((now_unix() * 1000.0).round() / 1000.0),
                );
                body.insert("width".into(), frame.width().into());
                body.insert("height".into(), frame.height().into());
                let mut fields = conv_out.fields;
                body.append(&mut fields);
                body.insert("detections".into(), result.detections.into());
                body.insert("input_size".into(), json!([iw, ih]));
                body.insert(
                    "latency_ms".into(),
                    json!({
                        "queue": ms(queued),
                        "decode": ms(decode),
                        "resize": ms(result.resize_time),
                        "session_wait": ms(result.session_wait),
                        "detect": ms(result.detect_time),
                        "track": ms(result.track_time),
                        "total": ms(total),
                    }),
                );
                body.insert("fps".into(), json!((fps * 100.0).round() / 100.0));
                let msg = app.publish(&stream, "frame", body);
                let events_time = t0.elapsed();
                for (stage, d) in [
                    ("queue", queued),
                    ("decode", decode),
                    ("resize", result.resize_time),
                    ("session_wait", result.session_wait),
                    ("detect", result.detect_time),
                    ("track", result.track_time),
                    ("events", events_time),
                    ("total", received.elapsed()),
                ] {
                    m.stage_seconds
                        .with_label_values(&[stage])
                        .observe(d.as_secs_f64());
                }
                m.frames_processed.with_label_values(&[&id]).inc();
                stream.last_frame_id.store(frame_id, Ordering::SeqCst);
                *stream.latest.lock().expect("latest lock") = Some(frame);
                Ok(msg)
            }
            Ok(Some((p, Err(e)))) => {
                pipeline = Some(p);
                app.metrics.dropped(&id, "pipeline_error", 1);
                let err = ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "pipeline_error",
                    e.to_string(),
                );
                let mut body = Map::new();
                body.insert("frame_id".into(), frame_id.into());
                body.insert("error".into(), err.json());
                app.publish(&stream, "error", body);
                Err(err)
            }
            Ok(None) => {
                // No pipeline: an earlier rebuild failed and the stream is marked failed (frames
                // queued before that are answered, not retried).
                app.metrics.dropped(&id, "pipeline_error", 1);
                Err(stream.failed_error().unwrap_or_else(|| {
                    ApiError::new(
                        StatusCode::SERVICE_UNAVAILABLE,
                        "stream_failed",
                        "the stream has no pipeline",
                    )
                }))
            }
            Err(_) => {
                // The detector or tracker panicked: this frame is lost (counted); the pipeline is
                // rebuilt from the stream's definition so the stream keeps working.
                app.metrics.dropped(&id, "pipeline_error", 1);
                let err = ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "pipeline_panic",
                    "the pipeline failed on this frame and was restarted (tracks restart too)",
                );
                let mut body = Map::new();
                body.insert("frame_id".into(), frame_id.into());
                body.insert("error".into(), err.json());
                app.publish(&stream, "error", body);
                for (kind, body) in conv.finish("pipeline_restarted") {
                    app.publish(&stream, kind, body);
                }
                let (app2, spec2) = (app.clone(), stream.spec.clone());
                match tokio::task::spawn_blocking(move || build_pipeline(&spec2, &app2)).await {
                    Ok(Ok((p, names))) => {
                        pipeline = Some(p);
                        conv = EventState::new(names);
                        *stream.failed.lock().expect("failed lock") = None;
                    }
                    _ => {
                        *stream.failed.lock().expect("failed lock") =
                            Some("the pipeline could not be rebuilt".into());
                    }
                }
                Err(err)
            }
        };
        done.send_replace(Some(outcome));
    }
    // Closed and drained: end what is reported, then tell subscribers to close.
    let reason = if app.phase() == super::Phase::Running {
        "stream_deleted"
    } else {
        "shutdown"
    };
    for (kind, mut body) in conv.finish(reason) {
        body.insert(
            "frame_id".into(),
            json!(stream.last_frame_id.load(Ordering::SeqCst)),
        );
        app.publish(&stream, kind, body);
    }
    let mut body = Map::new();
    body.insert("reason".into(), reason.into());
    app.publish(&stream, "stream_end", body);
    stream.busy.store(false, Ordering::SeqCst);
    stream.idle.notify_waiters();
    stream.ended.send_replace(true);
}

/// Streams sorted by id.
pub fn list(app: &App) -> Vec<Arc<Stream>> {
    let streams: std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Stream>>> =
        app.streams.read().expect("streams lock");
    streams.values().cloned().collect()
}
