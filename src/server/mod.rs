//! The service: HTTP and WebSocket ingest, live event subscriptions, Prometheus metrics and an
//! embedded web page, all on the one per-stream [`crate::pipeline::Pipeline`].
//!
//! Layout: [`routes`] (router, middleware, REST handlers), [`streams`] (stream state, queue,
//! worker), [`ingest`] (HTTP and WebSocket frame ingest), [`decode`] (frame decoding with limits),
//! [`events`] (messages, sequence numbers, replay ring), [`subscribe`] (event WebSockets),
//! [`sources`] (server-side ffmpeg pulls), [`auth`], [`metrics`], [`web`].

pub mod auth;
pub use crate::config::server as config;
pub mod decode;
pub mod error;
pub mod events;
pub mod ingest;
pub mod metrics;
pub mod policy;
pub mod routes;
pub mod sources;
pub mod state;
pub mod streams;
pub mod subscribe;
pub mod web;

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::Value;
use tokio::sync::{Semaphore, broadcast, watch};

use crate::config::Config;
use events::{Event, Message};
use metrics::Metrics;
use streams::Stream;

/// Where the service is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Running,
    /// Shutdown began: no new frames or streams; accepted frames finish.
    Draining,
    /// Accepted frames are done: subscribers flush their messages and close.
    Closing,
}

/// Whether `server.default_detector` can serve streams: readiness waits for it.
#[derive(Debug, Clone, PartialEq)]
pub enum DefaultDetector {
    /// None configured: streams must name their detector.
    None,
    /// The model is being loaded (on a blocking thread at start).
    Loading,
    /// Loaded; the class names it reports.
    Ready(Vec<String>),
    /// It cannot be built: why (readyz says so; streams naming another detector still work).
    Failed(String),
}

/// State shared by every handler and task.
pub struct App {
    pub config: Config,
    pub streams: RwLock<BTreeMap<String, Arc<Stream>>>,
    /// The shared detection worker pool: one permit per frame in flight, across all streams.
    pub pool: Arc<Semaphore>,
    /// Bounds concurrent frame decodes in request handlers.
    pub decode_pool: Arc<Semaphore>,
    pub workers: usize,
    pub metrics: Metrics,
    pub tokens: Vec<String>,
    /// Every stream's messages, for `/v1/events`.
    pub global: broadcast::Sender<Arc<Message>>,
    pub global_subscribers: AtomicUsize,
    pub next_stream: AtomicU64,
    pub phase: watch::Sender<Phase>,
    pub started: Instant,
    /// Open WebSocket tasks; shutdown waits for them to send their close frames.
    pub sockets: AtomicUsize,
    pub sockets_closed: tokio::sync::Notify,
    pub default_detector: std::sync::Mutex<DefaultDetector>,
    /// What clients may name (sources, detectors, origins).
    pub policy: policy::Policy,
    /// Saved streams (`server.state_dir`), if kept.
    pub state: Option<Arc<state::StateDir>>,
}

/// Counts an open WebSocket while alive.
pub struct SocketGuard(Arc<App>);

impl SocketGuard {
    pub fn new(app: &Arc<App>) -> Self {
        app.sockets
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Self(app.clone())
    }
}

impl Drop for SocketGuard {
    fn drop(&mut self) {
        self.0
            .sockets
            .fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
        self.0.sockets_closed.notify_waiters();
    }
}

impl App {
    /// `Err` when `[server]` allow-lists do not parse.
    pub fn new(config: Config) -> anyhow::Result<Arc<Self>> {
        let policy = policy::Policy::from_config(&config).map_err(anyhow::Error::msg)?;
        let state = match config.server.state_dir.as_str() {
            "" => None,
            dir => Some(Arc::new(
                state::StateDir::open(std::path::Path::new(dir)).with_context(|| {
                    format!("cannot use {dir} for saved streams (server.state_dir)")
                })?,
            )),
        };
        let workers = config.server.worker_count();
        let metrics = Metrics::new();
        metrics.workers.set(workers as i64);
        let (global, _) = broadcast::channel(config.server.subscriber_buffer.max(1));
        metrics.subscribers.with_label_values(&["_all"]);
        metrics.lagged_messages.with_label_values(&["_all"]);
        Ok(Arc::new(Self {
            policy,
            state,
            tokens: config.server.tokens(),
            streams: RwLock::new(BTreeMap::new()),
            pool: Arc::new(Semaphore::new(workers)),
            decode_pool: Arc::new(Semaphore::new(workers.max(2))),
            workers,
            metrics,
            global,
            global_subscribers: AtomicUsize::new(0),
            next_stream: AtomicU64::new(1),
            phase: watch::channel(Phase::Running).0,
            started: Instant::now(),
            sockets: AtomicUsize::new(0),
            sockets_closed: tokio::sync::Notify::new(),
            default_detector: std::sync::Mutex::new(
                match config.server.default_detector.as_str() {
                    "" => DefaultDetector::None,
                    _ => DefaultDetector::Loading,
                },
            ),
            config,
        }))
    }

    /// Loads `server.default_detector` once so the first stream does not wait for the model and
    /// readiness reflects whether it can run. Replay detectors read per-stream files: they are
    /// only checked for a valid spec.
    async fn load_default_detector(self: &Arc<Self>) {
        let spec = self.config.server.default_detector.clone();
        if spec.is_empty() {
            return;
        }
        let config = self.config.clone();
        let loaded = tokio::task::spawn_blocking(move || {
            let parsed: crate::detect::DetectorSpec = spec.parse().map_err(|e| format!("{e}"))?;
            match parsed {
                crate::detect::DetectorSpec::Replay(_) => Ok(Vec::new()),
                onnx => crate::detect::build(&onnx, "default", &config)
                    .map(|d| d.class_names().to_vec())
                    .map_err(|e| e.to_string()),
            }
        })
        .await
        .unwrap_or_else(|_| Err("loading the default detector crashed".into()));
        let state = match loaded {
            Ok(names) => DefaultDetector::Ready(names),
            Err(e) => {
                tracing::error!(
                    error = %e,
                    "server.default_detector cannot be loaded; /readyz answers 503"
                );
                DefaultDetector::Failed(e)
            }
        };
        *self.default_detector.lock().expect("default detector lock") = state;
    }

    pub fn phase(&self) -> Phase {
        *self.phase.borrow()
    }

    /// The stream `id`, or the 404 answer naming it.
    pub fn stream(&self, id: &str) -> Result<Arc<Stream>, error::ApiError> {
        self.streams
            .read()
            .expect("streams lock")
            .get(id)
            .cloned()
            .ok_or_else(|| error::ApiError::unknown_stream(id))
    }

    /// Publishes a stream message (counted by type).
    pub fn publish(&self, stream: &Stream, event: &Event) -> Arc<Message> {
        self.metrics.events.with_label_values(&[event.kind()]).inc();
        stream.events.publish(event)
    }

    /// Graceful shutdown: stop taking frames, finish the accepted ones (up to the grace time),
    /// end the streams, then let subscribers flush and close.
    pub async fn drain(self: &Arc<Self>) {
        self.phase.send_replace(Phase::Draining);
        let grace = Duration::from_secs_f64(self.config.server.shutdown_grace_s);
        let streams = streams::list(self);
        for s in &streams {
            s.close();
        }
        let all_ended = async {
            for s in &streams {
                let mut ended = s.ended.subscribe();
                let _ = ended.wait_for(|e| *e).await;
            }
        };
        if tokio::time::timeout(grace, all_ended).await.is_err() {
            let left: usize = streams.iter().map(|s| s.queue_len()).sum();
            tracing::warn!(
                frames_left = left,
                "shutdown grace time over; frames still queued are dropped"
            );
            for s in &streams {
                let n = s.queue_len() as u64;
                if n > 0 {
                    self.metrics.dropped(s.id(), "shutdown", n);
                }
            }
        }
        self.phase.send_replace(Phase::Closing);
    }
}

/// Creates a stream from its definition (see [`streams::create`]) and starts its server-side
/// source, if it names one. The HTTP API and `uavtrack serve --stream` both come here.
pub async fn create_stream(app: &Arc<App>, body: &Value) -> Result<Arc<Stream>, error::ApiError> {
    create_stream_as(app, body, streams::Creation::default()).await
}

/// [`create_stream`] for the config's own streams and restored ones.
pub async fn create_stream_as(
    app: &Arc<App>,
    body: &Value,
    creation: streams::Creation,
) -> Result<Arc<Stream>, error::ApiError> {
    let stream = streams::create(app, body, creation).await?;
    if stream.spec.source.is_some() {
        tokio::spawn(sources::run(app.clone(), stream.clone()));
    }
    Ok(stream)
}

/// Starts the config's `[[streams]]` (an error stops the start: the operator's config is wrong)
/// and the streams saved in `server.state_dir` (one that cannot be created again is logged and
/// skipped, its file kept). Each continues its seq and track ids from its saved marks.
async fn start_saved_streams(app: &Arc<App>) -> anyhow::Result<()> {
    let saved: BTreeMap<String, state::SavedStream> = app
        .state
        .as_ref()
        .map(|s| s.load_all())
        .unwrap_or_default()
        .into_iter()
        .map(|s| (s.id.clone(), s))
        .collect();
    let resume = |id: &str| {
        saved.get(id).map(|s| streams::Resume {
            next_seq: s.next_seq,
            next_track_id: s.next_track_id,
        })
    };
    let mut declared = std::collections::BTreeSet::new();
    for (i, body) in app.config.streams.iter().enumerate() {
        let id = body.get("id").and_then(Value::as_str).map(str::to_string);
        let creation = streams::Creation {
            declared: true,
            resume: id.as_deref().and_then(resume),
        };
        let stream = create_stream_as(app, body, creation)
            .await
            .map_err(|e| anyhow::anyhow!("streams[{i}] of the config: {}", e.message))?;
        declared.insert(stream.id().to_string());
    }
    let mut highest_auto = 0;
    for (id, s) in &saved {
        if let Some(n) = id.strip_prefix('s').and_then(|n| n.parse::<u64>().ok()) {
            highest_auto = highest_auto.max(n);
        }
        if declared.contains(id) || s.declared {
            // Declared streams come from the config alone (one removed from it stays removed).
            continue;
        }
        let creation = streams::Creation {
            declared: false,
            resume: resume(id),
        };
        match create_stream_as(app, &s.definition, creation).await {
            Ok(_) => tracing::info!(stream = %id, next_seq = s.next_seq, "saved stream restored"),
            Err(e) => tracing::error!(
                stream = %id,
                error = %e,
                "a saved stream cannot be created again (its file is kept); fix the config or delete it"
            ),
        }
    }
    // Generated ids (s1, s2, ...) go on after the restored ones.
    app.next_stream
        .fetch_max(highest_auto + 1, std::sync::atomic::Ordering::SeqCst);
    Ok(())
}

/// Waits until `rx` holds a value for which `f` is true (or its sender is gone).
pub async fn wait_until<T>(rx: &mut watch::Receiver<T>, f: impl FnMut(&T) -> bool) {
    let _ = rx.wait_for(f).await;
}

/// The rustls config of `server.tls`, or `None` for plain HTTP.
async fn load_tls(
    tls: &config::TlsConfig,
) -> anyhow::Result<Option<axum_server::tls_rustls::RustlsConfig>> {
    if tls.cert_path.is_empty() {
        return Ok(None);
    }
    // One process-wide provider; a second install is a harmless error. ring, not rustls's
    // preferred aws-lc-rs (post-quantum key exchange), because aws-lc-rs needs cmake and a
    // longer C build on every machine that builds uavtrack.
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let _ = provider.install_default();
    axum_server::tls_rustls::RustlsConfig::from_pem_file(&tls.cert_path, &tls.key_path)
        .await
        .map(Some)
        .with_context(|| {
            format!(
                "cannot load the TLS certificate {} and key {} (server.tls)",
                tls.cert_path, tls.key_path
            )
        })
}

/// A running service (used by `uavtrack serve` and by tests).
pub struct Server {
    pub addr: SocketAddr,
    pub metrics_addr: Option<SocketAddr>,
    /// Serving HTTPS (`server.tls`).
    pub https: bool,
    pub app: Arc<App>,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Server {
    /// Binds `server.bind` (and `server.metrics_bind`) and starts serving.
    pub async fn start(config: Config) -> anyhow::Result<Self> {
        let bind = config.server.bind.clone();
        let listener = tokio::net::TcpListener::bind(&bind)
            .await
            .with_context(|| format!("cannot listen on {bind} (server.bind)"))?;
        Self::start_on(config, listener).await
    }

    /// Serves on an already bound listener.
    pub async fn start_on(
        config: Config,
        listener: tokio::net::TcpListener,
    ) -> anyhow::Result<Self> {
        let metrics_listener = match config.server.metrics_bind.as_str() {
            "" => None,
            b => Some(
                tokio::net::TcpListener::bind(b)
                    .await
                    .with_context(|| format!("cannot listen on {b} (server.metrics_bind)"))?,
            ),
        };
        let app = App::new(config)?;
        let addr = listener.local_addr()?;
        if app.tokens.is_empty() {
            if !addr.ip().is_loopback() && !app.config.server.auth.allow_public_bind_without_tokens
            {
                anyhow::bail!(
                    "refusing to serve on {addr} without bearer tokens: anyone who can reach it could \
                     create streams and read every track. Set server.auth.tokens or the {} variable, \
                     bind a loopback address, or set server.auth.allow_public_bind_without_tokens = true",
                    if app.config.server.auth.tokens_env.is_empty() {
                        "tokens_env"
                    } else {
                        app.config.server.auth.tokens_env.as_str()
                    }
                );
            }
            tracing::warn!(
                "no bearer tokens configured (server.auth): /v1 is open to anyone who can connect"
            );
        }
        let metrics_addr = metrics_listener
            .as_ref()
            .map(|l| l.local_addr())
            .transpose()?;
        let tls = load_tls(&app.config.server.tls).await?;
        let https = tls.is_some();
        start_saved_streams(&app).await?;
        let (stop, stop_rx) = watch::channel(false);
        let loader = app.clone();
        tokio::spawn(async move { loader.load_default_detector().await });
        let router = routes::router(app.clone());
        let app2 = app.clone();
        let mut stop_main = stop_rx.clone();
        let task = tokio::spawn(async move {
            if let Some(ml) = metrics_listener {
                let mrouter = routes::metrics_router(app2.clone());
                let mut stop_m = stop_rx.clone();
                tokio::spawn(async move {
                    let _ = axum::serve(ml, mrouter)
                        .with_graceful_shutdown(async move {
                            let _ = stop_m.wait_for(|s| *s).await;
                        })
                        .await;
                });
            }
            let app3 = app2.clone();
            // New frames are refused from here; accepted ones finish, then the listener
            // closes and open requests finish.
            let drained = async move {
                let _ = stop_main.wait_for(|s| *s).await;
                app3.drain().await;
            };
            let service = router.into_make_service_with_connect_info::<SocketAddr>();
            match tls {
                None => axum::serve(listener, service)
                    .with_graceful_shutdown(drained)
                    .await
                    .context("server failed")?,
                Some(tls) => {
                    let handle = axum_server::Handle::new();
                    let h = handle.clone();
                    let grace = Duration::from_secs_f64(app2.config.server.shutdown_grace_s);
                    tokio::spawn(async move {
                        drained.await;
                        h.graceful_shutdown(Some(grace));
                    });
                    axum_server::from_tcp_rustls(listener.into_std()?, tls)?
                        .handle(handle)
                        .serve(service)
                        .await
                        .context("server failed")?
                }
            }
            // Upgraded sockets run outside the server's connection tracking: wait for their
            // close frames (bounded).
            let wait = async {
                loop {
                    let n = app2.sockets_closed.notified();
                    if app2.sockets.load(std::sync::atomic::Ordering::SeqCst) == 0 {
                        break;
                    }
                    n.await;
                }
            };
            let _ = tokio::time::timeout(Duration::from_secs(5), wait).await;
            Ok(())
        });
        tracing::info!(%addr, workers = app.workers, "uavtrack service listening");
        Ok(Self {
            addr,
            metrics_addr,
            https,
            app,
            stop,
            task,
        })
    }

    /// Graceful shutdown, waiting until every connection has closed.
    pub async fn shutdown(self) -> anyhow::Result<()> {
        self.stop.send_replace(true);
        let grace = Duration::from_secs_f64(self.app.config.server.shutdown_grace_s);
        match tokio::time::timeout(grace * 2 + Duration::from_secs(5), self.task).await {
            Ok(joined) => joined.context("server task")?,
            Err(_) => {
                tracing::warn!("connections still open after the grace time; stopping anyway");
                Ok(())
            }
        }
    }

    pub fn url(&self) -> String {
        let scheme = if self.https { "https" } else { "http" };
        format!("{scheme}://{}", self.addr)
    }
}
