//! Prometheus metrics of the service. Label values stay bounded: stream ids (at most
//! `server.limits.streams` at once, removed when a stream is deleted), route templates (never raw
//! paths), fixed stage and reason names.

use prometheus::{
    Encoder, Gauge, GaugeVec, HistogramOpts, HistogramVec, IntCounterVec, IntGauge, IntGaugeVec,
    Opts, Registry, TextEncoder,
};

/// Stages timed per frame.
pub const STAGES: &[&str] = &[
    "queue",
    "decode",
    "resize",
    "session_wait",
    "detect",
    "track",
    "events",
    "total",
];

/// Why a frame was dropped.
pub const DROP_REASONS: &[&str] = &[
    "queue_full",
    "queue_full_oldest",
    "decode_error",
    "pipeline_error",
    "stream_deleted",
    "shutdown",
];

pub struct Metrics {
    pub registry: Registry,
    pub frames_received: IntCounterVec,
    pub frames_processed: IntCounterVec,
    pub frames_dropped: IntCounterVec,
    pub stream_fps: GaugeVec,
    pub queue_depth: IntGaugeVec,
    pub stage_seconds: HistogramVec,
    pub detector_input_pixels: IntGaugeVec,
    pub detector_gflops: prometheus::CounterVec,
    pub detector_gflops_saved: prometheus::CounterVec,
    pub detections_truncated: IntCounterVec,
    pub active_tracks: IntGaugeVec,
    pub subscribers: IntGaugeVec,
    pub lagged_messages: IntCounterVec,
    pub events: IntCounterVec,
    pub http_requests: IntCounterVec,
    pub http_seconds: HistogramVec,
    pub streams: IntGauge,
    pub workers: IntGauge,
    pub workers_busy: IntGauge,
    pub source_restarts: IntCounterVec,
    pub up_seconds: Gauge,
}

fn latency_buckets() -> Vec<f64> {
    vec![
        0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
        5.0,
    ]
}

impl Metrics {
    pub fn new() -> Self {
        let registry = Registry::new();
        macro_rules! reg {
            ($m:expr) => {{
                let m = $m.expect("valid metric definition");
                registry
                    .register(Box::new(m.clone()))
                    .expect("metric names are unique");
                m
            }};
        }
        let counter = |name: &str, help: &str, labels: &[&str]| {
            IntCounterVec::new(Opts::new(name, help), labels)
        };
        let metrics = Self {
            frames_received: reg!(counter(
                "uavtrack_frames_received_total",
                "Frames received per stream (accepted into its queue or not).",
                &["stream"]
            )),
            frames_processed: reg!(counter(
                "uavtrack_frames_processed_total",
                "Frames that went through the pipeline per stream.",
                &["stream"]
            )),
            frames_dropped: reg!(counter(
                "uavtrack_frames_dropped_total",
                "Frames not processed, per stream and reason.",
                &["stream", "reason"]
            )),
            stream_fps: reg!(GaugeVec::new(
                Opts::new(
                    "uavtrack_stream_fps",
                    "Processing rate per stream (frames/s, smoothed over about 2 s)."
                ),
                &["stream"]
            )),
            queue_depth: reg!(IntGaugeVec::new(
                Opts::new("uavtrack_queue_depth", "Frames waiting per stream."),
                &["stream"]
            )),
            stage_seconds: reg!(HistogramVec::new(
                HistogramOpts::new(
                    "uavtrack_stage_seconds",
                    "Per-frame latency by stage: queue wait, decode, resize, session wait, detect, track, events, total (receipt to result)."
                )
                .buckets(latency_buckets()),
                &["stage"]
            )),
            detector_input_pixels: reg!(IntGaugeVec::new(
                Opts::new(
                    "uavtrack_detector_input_size",
                    "Detector input size of the last frame per stream (dim = width or height)."
                ),
                &["stream", "dim"]
            )),
            detector_gflops: reg!(prometheus::CounterVec::new(
                Opts::new(
                    "uavtrack_detector_gflops_total",
                    "Detector compute spent per stream, in GFLOPs (0 for detectors that do not report it)."
                ),
                &["stream"]
            )),
            detector_gflops_saved: reg!(prometheus::CounterVec::new(
                Opts::new(
                    "uavtrack_detector_gflops_saved_total",
                    "Detector compute an adaptive-resolution stream (soar.policy) did not spend against running every frame at the largest of soar.sizes, in GFLOPs."
                ),
                &["stream"]
            )),
            detections_truncated: reg!(counter(
                "uavtrack_detections_truncated_total",
                "Detections beyond server.limits.detections_per_frame, discarded before tracking.",
                &["stream"]
            )),
            active_tracks: reg!(IntGaugeVec::new(
                Opts::new("uavtrack_active_tracks", "Tracks currently reported per stream."),
                &["stream"]
            )),
            subscribers: reg!(IntGaugeVec::new(
                Opts::new(
                    "uavtrack_ws_subscribers",
                    "Event WebSocket subscribers per stream (stream=\"_all\" for /v1/events)."
                ),
                &["stream"]
            )),
            lagged_messages: reg!(counter(
                "uavtrack_ws_lagged_messages_total",
                "Event messages skipped for subscribers that fell behind, per stream (\"_all\" for /v1/events).",
                &["stream"]
            )),
            events: reg!(counter(
                "uavtrack_events_total",
                "Stream messages published, by type.",
                &["type"]
            )),
            http_requests: reg!(counter(
                "uavtrack_http_requests_total",
                "HTTP requests by route template, method and status.",
                &["route", "method", "status"]
            )),
            http_seconds: reg!(HistogramVec::new(
                HistogramOpts::new(
                    "uavtrack_http_request_seconds",
                    "HTTP request latency by route template."
                )
                .buckets(latency_buckets()),
                &["route"]
            )),
            streams: reg!(IntGauge::new("uavtrack_streams", "Streams that exist.")),
            workers: reg!(IntGauge::new(
                "uavtrack_workers",
                "Size of the shared detection worker pool."
            )),
            workers_busy: reg!(IntGauge::new(
                "uavtrack_workers_busy",
                "Workers running a frame now."
            )),
            source_restarts: reg!(counter(
                "uavtrack_source_restarts_total",
                "Restarts of server-side sources after a failure or an end, per stream.",
                &["stream"]
            )),
            up_seconds: reg!(Gauge::new(
                "uavtrack_uptime_seconds",
                "Seconds since the service started."
            )),
            registry,
        };
        #[cfg(target_os = "linux")]
        {
            let pc = prometheus::process_collector::ProcessCollector::for_self();
            let _ = metrics.registry.register(Box::new(pc));
        }
        metrics
    }

    /// Creates a stream's series (at zero), so a scrape shows every metric as soon as the stream exists.
    pub fn add_stream(&self, stream: &str) {
        self.frames_received.with_label_values(&[stream]);
        self.frames_processed.with_label_values(&[stream]);
        for reason in DROP_REASONS {
            self.frames_dropped.with_label_values(&[stream, reason]);
        }
        self.stream_fps.with_label_values(&[stream]);
        self.queue_depth.with_label_values(&[stream]);
        self.detector_gflops.with_label_values(&[stream]);
        self.detector_gflops_saved.with_label_values(&[stream]);
        self.detections_truncated.with_label_values(&[stream]);
        self.active_tracks.with_label_values(&[stream]);
        self.subscribers.with_label_values(&[stream]);
        self.lagged_messages.with_label_values(&[stream]);
        self.source_restarts.with_label_values(&[stream]);
        for dim in ["width", "height"] {
            self.detector_input_pixels.with_label_values(&[stream, dim]);
        }
    }

    /// Removes a deleted stream's series, so labels stay bounded by the live streams.
    pub fn remove_stream(&self, stream: &str) {
        let _ = self.frames_received.remove_label_values(&[stream]);
        let _ = self.frames_processed.remove_label_values(&[stream]);
        for reason in DROP_REASONS {
            let _ = self.frames_dropped.remove_label_values(&[stream, reason]);
        }
        let _ = self.stream_fps.remove_label_values(&[stream]);
        let _ = self.queue_depth.remove_label_values(&[stream]);
        let _ = self.detector_gflops.remove_label_values(&[stream]);
        let _ = self.detector_gflops_saved.remove_label_values(&[stream]);
        let _ = self.detections_truncated.remove_label_values(&[stream]);
        let _ = self.active_tracks.remove_label_values(&[stream]);
        let _ = self.subscribers.remove_label_values(&[stream]);
        let _ = self.lagged_messages.remove_label_values(&[stream]);
        let _ = self.source_restarts.remove_label_values(&[stream]);
        for dim in ["width", "height"] {
            let _ = self
                .detector_input_pixels
                .remove_label_values(&[stream, dim]);
        }
    }

    pub fn dropped(&self, stream: &str, reason: &str, n: u64) {
        debug_assert!(DROP_REASONS.contains(&reason));
        self.frames_dropped
            .with_label_values(&[stream, reason])
            .inc_by(n);
    }

    /// The text exposition format.
    pub fn render(&self) -> String {
        let mut buf = Vec::new();
        TextEncoder::new()
            .encode(&self.registry.gather(), &mut buf)
            .expect("text encoding of gathered metrics");
        String::from_utf8(buf).expect("metrics text is UTF-8")
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}
