//! Building a stream's pipeline from its definition, with the per-frame detection limit.

use std::str::FromStr;

use super::StreamSpec;
use crate::core::{Detection, FrameWindow, InputSize};
use crate::detect::{self, DetectError, Detector, DetectorOutput, DetectorSpec};
use crate::pipeline::{DetectStage, Pipeline};
use crate::server::App;
use crate::server::error::{ApiError, ErrorCode};
use crate::track::{self, Tracker};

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

/// The stream's tracker for frames at `frame_rate` (ByteTrack-family buffers follow it; `None`:
/// the trackers' configured `frame_rate`), as the CLI builds it.
pub(super) fn build_tracker(
    spec: &StreamSpec,
    class_names: &[String],
    frame_rate: Option<f64>,
) -> Result<Box<dyn Tracker>, ApiError> {
    let stream = track::StreamInfo { frame_rate };
    track::build_for_stream(&spec.tracker, &spec.config.trackers(), class_names, &stream)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadTracker, e.to_string()))
}

/// Builds a stream's pipeline (on a blocking thread: detectors read files or load models) for
/// frames at `frame_rate`.
pub(super) fn build_pipeline(
    spec: &StreamSpec,
    app: &App,
    frame_rate: Option<f64>,
) -> Result<(Pipeline, Vec<String>), ApiError> {
    let parsed = DetectorSpec::from_str(&spec.detector)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadDetector, e.to_string()))?;
    let det = detect::build(&parsed, &spec.name, &spec.config)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadDetector, e.to_string()))?;
    let names = det.class_names().to_vec();
    let tracker = build_tracker(spec, &names, frame_rate)?;
    let motion = track::motion_for(&spec.tracker, &spec.config.trackers())
        .map_err(|e| ApiError::bad_request(ErrorCode::BadTracker, e.to_string()))?;
    let limited = LimitedDetector {
        inner: det,
        max: spec.config.server.limits.detections_per_frame,
        truncated: app
            .metrics
            .detections_truncated
            .with_label_values(&[spec.id.as_str()]),
    };
    let embedder = track::embedder_for(&spec.tracker, &spec.config)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadTracker, e.to_string()))?;
    let stage = DetectStage::from_config(Box::new(limited), &spec.config)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadConfig, e.to_string()))?;
    let mut pipeline = Pipeline::new(stage, motion, tracker);
    if let Some(embedder) = embedder {
        pipeline = pipeline.with_embedder(embedder);
    }
    Ok((pipeline, names))
}
