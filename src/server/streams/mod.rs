//! Streams: one camera each, with its own pipeline (detector + tracker state, track ids), frame
//! queue, event log and statistics. A worker task per stream takes frames from its queue in order
//! and runs them on the shared, bounded worker pool, so a slow stream holds at most one worker.
//!
//! Layout: this file holds the queue and ingest bookkeeping of a [`Stream`]; [`spec`] parses a
//! stream definition, [`view`] is its JSON view, [`pipeline`] builds its pipeline, [`worker`]
//! runs its frames and [`lifecycle`] creates, lists and deletes streams.

mod lifecycle;
mod pipeline;
mod spec;
mod view;
mod worker;

pub use self::lifecycle::{Creation, Resume, create, delete, list};
pub use self::spec::{Pace, STREAM_KEYS, SourceSpec, StreamSpec, parse_spec};

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::http::StatusCode;
use tokio::sync::{Notify, watch};

use super::App;
use super::config::Overflow;
use super::error::{ApiError, ErrorCode};
use super::events::{Event, EventLog, Message};
use crate::core::Frame;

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
    /// Its saved state (`server.state_dir`), if the service keeps one.
    pub persisted: Option<Arc<super::state::Persisted>>,
    pub source_status: Mutex<Option<SourceStatus>>,
    /// The frame rate a server-side source reported when it opened (a video's), for a source
    /// whose definition declares none.
    source_frame_rate: Mutex<Option<f64>>,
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

    /// The stream's frame rate: its source's declared `fps`, else what the source reported when
    /// it opened; `None` for client-posted frames. Realtime pacing and the ByteTrack-family
    /// buffers follow it, as the CLI's do.
    pub fn frame_rate(&self) -> Option<f64> {
        self.spec
            .declared_frame_rate()
            .or(*self.source_frame_rate.lock().expect("rate lock"))
    }

    /// Records the rate a server-side source reported when it opened.
    pub fn set_source_frame_rate(&self, rate: Option<f64>) {
        *self.source_frame_rate.lock().expect("rate lock") = rate;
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
            ErrorCode::QueueFull,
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
        let conflict =
            |m: String| ApiError::new(StatusCode::CONFLICT, ErrorCode::FrameIdConflict, m);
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
                ErrorCode::StreamFailed,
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
                        ErrorCode::FrameIdConflict,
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
                            ErrorCode::Dropped,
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

    fn publish_dropped(&self, app: &App, frame_id: u64, reason: &'static str) {
        app.publish(self, &Event::Dropped { frame_id, reason });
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
}

fn now_unix() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
