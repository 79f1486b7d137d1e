//! The per-stream pipeline shared by the CLI and the server:
//! frame -> detection stage (frame history, input size, detector) -> tracker -> result, with
//! per-stage timings.
//! Frames without pixels (detections-only MOTChallenge sequences) take the same path: the
//! detector answers from the frame's index (replay) and the tracker sees no pixels.

pub mod detect;
pub mod history;

use std::time::{Duration, Instant};

use thiserror::Error;

pub use self::detect::DetectStage;
pub use self::history::FrameHistory;
use crate::core::{Frame, FrameMeta, InputSize};
use crate::detect::{DetectError, Detector, DetectorOutput};
use crate::source::StreamFrame;
use crate::track::{FrameContext, Tracker, TrackerOutput};

/// One frame's result.
#[derive(Debug, Clone)]
pub struct FrameResult {
    pub index: u64,
    pub output: TrackerOutput,
    /// Detections the detector returned (before any tracker filtering).
    pub detections: usize,
    /// The detector's resize/normalisation of the frame (part of its call, not of `detect_time`).
    pub resize_time: Duration,
    /// The rest of the detector's call: inference and decoding.
    pub detect_time: Duration,
    /// Compute the detector spent, when it knows it.
    pub gflops: Option<f64>,
    /// The detector's input size for this frame, when it resizes.
    pub input_size: Option<InputSize>,
    pub track_time: Duration,
}

#[derive(Debug, Error)]
pub enum PipelineError {
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// A frame without pixels for a tracker that reads them (MDTC's NCC verification).
    #[error(
        "the tracker needs pixels, but this sequence has none (a detections-only MOTChallenge \
         folder without img1/); use a motion-only tracker (sort, bytetrack, ocsort, botsort, oada)"
    )]
    TrackerNeedsPixels,
}

/// Detection stage and tracker of one stream. State (frame history, track ids, filters) lives
/// here, per stream.
pub struct Pipeline {
    detect: DetectStage,
    tracker: Box<dyn Tracker>,
}

impl Pipeline {
    pub fn new(detect: DetectStage, tracker: Box<dyn Tracker>) -> Self {
        Self { detect, tracker }
    }

    pub fn detector(&self) -> &dyn Detector {
        self.detect.detector()
    }

    /// Whether the tracker reads pixels (then frames without them cannot be processed).
    pub fn needs_pixels(&self) -> bool {
        self.tracker.needs_pixels()
    }

    /// Runs one frame through detection and tracking. The tracker is updated even when the
    /// detector found nothing.
    pub fn process(&mut self, frame: &Frame) -> Result<FrameResult, PipelineError> {
        let detected = self.detect.detect(frame)?;
        Ok(self.track(&FrameContext::from_frame(frame), detected))
    }

    /// [`Pipeline::process`] for a frame without pixels: the detector answers from the frame's
    /// place in the stream (replay); a tracker that needs pixels is an error.
    pub fn process_meta(&mut self, frame: &FrameMeta) -> Result<FrameResult, PipelineError> {
        if self.tracker.needs_pixels() {
            return Err(PipelineError::TrackerNeedsPixels);
        }
        let detected = self.detect.detect_meta(frame)?;
        Ok(self.track(&FrameContext::from_meta(frame), detected))
    }

    /// Either of the above, for whatever a [`crate::source::Stream`] yields.
    pub fn process_stream_frame(
        &mut self,
        frame: &StreamFrame,
    ) -> Result<FrameResult, PipelineError> {
        match frame {
            StreamFrame::Pixels(f) => self.process(f),
            StreamFrame::Blank(m) => self.process_meta(m),
        }
    }

    fn track(&mut self, ctx: &FrameContext<'_>, detected: DetectorOutput) -> FrameResult {
        let start = Instant::now();
        let output = self.tracker.update(ctx, &detected.detections);
        FrameResult {
            index: ctx.index,
            output,
            detections: detected.detections.len(),
            resize_time: detected.preprocess,
            detect_time: detected.elapsed.saturating_sub(detected.preprocess),
            gflops: detected.gflops,
            input_size: detected.input_size,
            track_time: start.elapsed(),
        }
    }
}
