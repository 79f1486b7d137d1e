//! Server-side sources: a stream created with a `source` (a video file, an image folder, or an
//! `rtsp://`/`http://`... URL) is pulled by an ffmpeg child process on a blocking thread, paced in
//! real time (`pace: realtime`, a full queue follows `server.limits.overflow`) or as fast as the
//! pipeline takes frames (`pace: max`, the source waits: nothing is dropped). A source that fails
//! or ends is reported in the stream's state and in a `source` message; live URLs are retried
//! with exponential backoff. A live URL that stops sending ends its pass after
//! `source.network_timeout_s` (ffmpeg's I/O timeout) and is retried like any failure; deleting
//! the stream or stopping the service kills its ffmpeg at once (a watchdog per pass), so a reader
//! blocked on a stalled source never holds either up. Nothing here can take the process down.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::events::Event;
use super::events::message::SourceReport;
use super::policy::is_live;
use super::streams::{Incoming, Pace, SourceStatus, Stream};
use super::{App, Phase};
use crate::source::{self, FrameSource, KillHandle, VideoSource};

/// How often a pass's watchdog checks whether its stream or the service has stopped.
const WATCHDOG_PERIOD: Duration = Duration::from_millis(100);

fn open(url: &str, app: &App, kill: &KillHandle) -> Result<Box<dyn FrameSource>, String> {
    let cfg = &app.config.source;
    if is_live(url) {
        return VideoSource::open_url(url, cfg, kill.clone())
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
            .map_err(|e| e.to_string());
    }
    let path = Path::new(url.strip_prefix("file://").unwrap_or(url));
    let seqs = source::discover(&[path.to_path_buf()]).map_err(|e| e.to_string())?;
    match seqs.as_slice() {
        [seq] => source::open(seq, cfg).map_err(|e| e.to_string()),
        _ => Err(format!(
            "{} holds {} sequences; name one video or image folder",
            path.display(),
            seqs.len()
        )),
    }
}

fn stopped(app: &App, stream: &Stream) -> bool {
    stream.is_closed() || app.phase() != Phase::Running
}

/// Sleeps up to `d`, waking early when the stream or the service stops; false if stopped.
fn sleep_while_running(app: &App, stream: &Stream, d: Duration) -> bool {
    let end = Instant::now() + d;
    loop {
        if stopped(app, stream) {
            return false;
        }
        let now = Instant::now();
        if now >= end {
            return true;
        }
        std::thread::sleep((end - now).min(Duration::from_millis(50)));
    }
}

enum PassEnd {
    Ended(u64),
    Stopped,
    Failed(u64, String),
}

/// Kills a pass's ffprobe/ffmpeg once the stream or the service stops, for as long as it lives:
/// the reader may be blocked in ffprobe or in `next()` on a source that sends nothing.
struct Watchdog {
    _done: tokio::sync::oneshot::Sender<()>,
}

impl Watchdog {
    fn start(
        app: &Arc<App>,
        stream: &Arc<Stream>,
        handle: &tokio::runtime::Handle,
        kill: KillHandle,
    ) -> Self {
        let (done, mut done_rx) = tokio::sync::oneshot::channel::<()>();
        let (app, stream) = (app.clone(), stream.clone());
        handle.spawn(async move {
            let mut tick = tokio::time::interval(WATCHDOG_PERIOD);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tokio::select! {
                    // The pass ended (its guard dropped): nothing to watch.
                    _ = &mut done_rx => return,
                    _ = tick.tick() => {
                        if stopped(&app, &stream) {
                            kill.kill();
                            return;
                        }
                    }
                }
            }
        });
        Self { _done: done }
    }
}

/// One pass over the source: open it, push its frames until it ends, fails or is stopped.
fn pass(app: &Arc<App>, stream: &Arc<Stream>, handle: &tokio::runtime::Handle) -> PassEnd {
    let spec = stream.spec.source.as_ref().expect("a stream with a source");
    let kill = KillHandle::new();
    let _watchdog = Watchdog::start(app, stream, handle, kill.clone());
    let mut src = match open(&spec.open_as, app, &kill) {
        Ok(s) => s,
        // Killed by the watchdog while probing.
        Err(_) if stopped(app, stream) => return PassEnd::Stopped,
        Err(e) => return PassEnd::Failed(0, e),
    };
    set_status(app, stream, "running", None, Extra::None);
    if spec.fps.is_none() {
        stream.set_source_frame_rate(src.info().fps);
    }
    let fps = stream.frame_rate().unwrap_or(25.0);
    let overflow = app.config.server.limits.overflow;
    let start = Instant::now();
    let mut n: u64 = 0;
    loop {
        if stopped(app, stream) {
            return PassEnd::Stopped;
        }
        let t = Instant::now();
        let frame = match src.next() {
            // Killed by the watchdog (or ended just as the stream stopped): not a failure.
            None | Some(Err(_)) if stopped(app, stream) => return PassEnd::Stopped,
            None => return PassEnd::Ended(n),
            Some(Err(e)) => return PassEnd::Failed(n, e.to_string()),
            Some(Ok(f)) => f,
        };
        let decode = t.elapsed();
        if spec.pace == Pace::Realtime {
            let due = start + Duration::from_secs_f64(n as f64 / fps);
            if let Some(wait) = due.checked_duration_since(Instant::now())
                && !sleep_while_running(app, stream, wait)
            {
                return PassEnd::Stopped;
            }
        }
        let received = Instant::now();
        app.metrics
            .frames_received
            .with_label_values(&[stream.id()])
            .inc();
        let policy = match spec.pace {
            Pace::Max => {
                if !handle.block_on(stream.wait_for_room()) {
                    return PassEnd::Stopped;
                }
                super::config::Overflow::Reject
            }
            Pace::Realtime => overflow,
        };
        // A full queue is counted and reported by `accept`; the source goes on with the next frame.
        let _ = stream.accept(
            app,
            Incoming {
                frame_id: None,
                hash: 0,
                frame,
                received,
                decode,
                keep_index: true,
            },
            Some(policy),
        );
        n += 1;
        if let Some(st) = stream.source_status.lock().expect("source lock").as_mut() {
            st.frames += 1;
        }
    }
}

/// What a status report adds to the status itself.
#[derive(Clone, Copy)]
enum Extra {
    None,
    /// `ended`: frames of the pass.
    Frames(u64),
    /// `retrying`: seconds until the next attempt.
    RetryIn(f64),
}

fn set_status(
    app: &App,
    stream: &Stream,
    status: &'static str,
    message: Option<String>,
    extra: Extra,
) {
    let attempts = {
        let mut st = stream.source_status.lock().expect("source lock");
        let s = st.get_or_insert_with(SourceStatus::default);
        if status == "running" {
            s.attempts += 1;
        }
        s.status = status;
        s.message = message.clone();
        s.attempts
    };
    let report = SourceReport {
        status,
        url: stream.spec.source.as_ref().map(|s| s.url.clone()),
        message,
        attempt: attempts,
        retry_in_s: match extra {
            Extra::RetryIn(s) => Some(s),
            _ => None,
        },
        frames: match extra {
            Extra::Frames(n) => Some(n),
            _ => None,
        },
    };
    // After the stream's end message nothing more is published.
    if !*stream.ended.borrow() {
        app.publish(stream, &Event::Source(report));
    }
}

/// Runs a stream's source until it ends for good or the stream/service stops.
pub async fn run(app: Arc<App>, stream: Arc<Stream>) {
    let handle = tokio::runtime::Handle::current();
    let (a, s) = (app.clone(), stream.clone());
    let joined = tokio::task::spawn_blocking(move || supervise(&a, &s, &handle)).await;
    if joined.is_err() {
        // A panic in a decoder must not take the service down; report it as a failed source.
        set_status(
            &app,
            &stream,
            "failed",
            Some("the source reader crashed".into()),
            Extra::None,
        );
    }
}

fn supervise(app: &Arc<App>, stream: &Arc<Stream>, handle: &tokio::runtime::Handle) {
    let spec = stream.spec.source.clone().expect("a stream with a source");
    let live = is_live(&spec.url);
    let cfg = &app.config.server.sources;
    let mut backoff = cfg.backoff_initial_s;
    let mut failures: u32 = 0;
    loop {
        let end = pass(app, stream, handle);
        if stopped(app, stream) {
            set_status(app, stream, "stopped", None, Extra::None);
            return;
        }
        let (frames, message) = match end {
            PassEnd::Stopped => {
                set_status(app, stream, "stopped", None, Extra::None);
                return;
            }
            PassEnd::Ended(n) => (n, None),
            PassEnd::Failed(n, m) => (n, Some(m)),
        };
        if !live {
            match (&message, spec.looped) {
                (None, true) if frames > 0 => {
                    app.metrics
                        .source_restarts
                        .with_label_values(&[stream.id()])
                        .inc();
                    continue;
                }
                (None, _) => set_status(app, stream, "ended", None, Extra::Frames(frames)),
                (Some(m), _) => set_status(app, stream, "failed", Some(m.clone()), Extra::None),
            }
            return;
        }
        if frames > 0 {
            backoff = cfg.backoff_initial_s;
            failures = 0;
        }
        failures += 1;
        if cfg.max_retries > 0 && failures > cfg.max_retries {
            set_status(
                app,
                stream,
                "failed",
                message.or(Some("the live source ended".into())),
                Extra::None,
            );
            return;
        }
        set_status(
            app,
            stream,
            "retrying",
            message.or(Some("the live source ended".into())),
            Extra::RetryIn(backoff),
        );
        app.metrics
            .source_restarts
            .with_label_values(&[stream.id()])
            .inc();
        if !sleep_while_running(app, stream, Duration::from_secs_f64(backoff)) {
            set_status(app, stream, "stopped", None, Extra::None);
            return;
        }
        backoff = (backoff * 2.0).min(cfg.backoff_max_s);
    }
}
