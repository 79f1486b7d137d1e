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
use crate::appearance::{Embedder, Embedding};
use crate::core::{Detection, Frame, FrameMeta, InputSize};
use crate::detect::{DetectError, Detector, DetectorOutput};
use crate::motion::MotionCompensator;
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
    /// The detector's wait for a model session other streams were using (part of its call, not
    /// of `detect_time`).
    pub session_wait: Duration,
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
         folder without img1/); use a motion-only tracker ({})",
        crate::track::motion_only()
    )]
    TrackerNeedsPixels,
}

/// Detection stage, camera-motion estimator, embedder and tracker of one stream. State (frame
/// history, the estimator's previous frame, track ids, filters) lives here, per stream.
pub struct Pipeline {
    detect: DetectStage,
    motion: Box<dyn MotionCompensator>,
    /// Appearance of the detections, for trackers that associate by it.
    embedder: Option<Box<dyn Embedder>>,
    tracker: Box<dyn Tracker>,
    /// Index and timestamp of the previous frame: continuity for the estimator and `dt`.
    previous: Option<(u64, Option<f64>)>,
    /// Whether a frame without pixels already said that it runs without compensation.
    warned_no_pixels: bool,
}

impl Pipeline {
    pub fn new(
        detect: DetectStage,
        motion: Box<dyn MotionCompensator>,
        tracker: Box<dyn Tracker>,
    ) -> Self {
        Self {
            detect,
            motion,
            embedder: None,
            tracker,
            previous: None,
            warned_no_pixels: false,
        }
    }

    /// Embeds every frame's detections (frames with pixels) for the tracker.
    pub fn with_embedder(mut self, embedder: Box<dyn Embedder>) -> Self {
        self.embedder = Some(embedder);
        self
    }

    /// Replaces the tracker (its tracks are dropped): a server-side source learns its frame rate
    /// only when it opens, after the stream's pipeline was built.
    pub fn replace_tracker(&mut self, tracker: Box<dyn Tracker>) {
        self.tracker = tracker;
    }

    pub fn detector(&self) -> &dyn Detector {
        self.detect.detector()
    }

    /// Whether the tracker reads pixels (then frames without them cannot be processed). A
    /// camera-motion estimator that reads them estimates nothing on such frames: the identity,
    /// as for any frame it cannot align.
    pub fn needs_pixels(&self) -> bool {
        self.tracker.needs_pixels()
    }

    /// Runs one frame through detection, camera-motion estimation and tracking. The tracker is
    /// updated even when the detector found nothing.
    pub fn process(&mut self, frame: &Frame) -> Result<FrameResult, PipelineError> {
        let detected = self.detect.detect(frame)?;
        Ok(self.track(FrameContext::from_frame(frame), detected))
    }

    /// [`Pipeline::process`] for a frame without pixels: the detector answers from the frame's
    /// place in the stream (replay); a tracker that needs pixels is an error.
    pub fn process_meta(&mut self, frame: &FrameMeta) -> Result<FrameResult, PipelineError> {
        if self.needs_pixels() {
            return Err(PipelineError::TrackerNeedsPixels);
        }
        if self.motion.needs_pixels() && !self.warned_no_pixels {
            self.warned_no_pixels = true;
            tracing::warn!(
                "frames without pixels (detections only): no camera-motion compensation"
            );
        }
        let detected = self.detect.detect_meta(frame)?;
        Ok(self.track(FrameContext::from_meta(frame), detected))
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

    fn track(&mut self, mut ctx: FrameContext<'_>, detected: DetectorOutput) -> FrameResult {
        let previous = self.previous.replace((ctx.index, ctx.timestamp));
        let continues = previous.is_some_and(|(index, _)| index + 1 == ctx.index);
        if !continues {
            // A gap (or the start): the estimator's previous frame is not this one's predecessor.
            self.motion.reset();
        }
        ctx.camera_motion = self.motion.estimate(ctx.frame, &detected.detections);
        ctx.dt = match (previous, ctx.timestamp) {
            (Some((_, Some(before))), Some(now)) if continues => Some(now - before),
            _ => None,
        };
        let embeddings = match (&mut self.embedder, ctx.frame) {
            (Some(embedder), Some(frame)) => Some(embed_above(
                embedder.as_mut(),
                frame,
                &detected.detections,
                self.tracker.appearance_floor(),
            )),
            _ => None,
        };
        let ctx = FrameContext {
            embeddings: embeddings.as_deref(),
            ..ctx
        };
        let start = Instant::now();
        let output = self.tracker.update(&ctx, &detected.detections);
        FrameResult {
            index: ctx.index,
            output,
            detections: detected.detections.len(),
            resize_time: detected.preprocess,
            session_wait: detected.session_wait,
            detect_time: detected
                .elapsed
                .saturating_sub(detected.preprocess + detected.session_wait),
            gflops: detected.gflops,
            input_size: detected.input_size,
            track_time: start.elapsed(),
        }
    }
}

/// One vector per detection: the embedder's for those scoring at least `floor`, zero vectors
/// for the rest.
fn embed_above(
    embedder: &mut dyn Embedder,
    frame: &Frame,
    detections: &[Detection],
    floor: f32,
) -> Vec<Embedding> {
    let boxes: Vec<_> = detections
        .iter()
        .filter(|d| d.score >= floor)
        .map(|d| d.bbox)
        .collect();
    let mut embedded = embedder.embed(frame, &boxes).into_iter();
    detections
        .iter()
        .map(|d| {
            let e = (d.score >= floor).then(|| embedded.next()).flatten();
            e.unwrap_or_else(|| vec![0.0; embedder.dim()])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::core::{Detection, FrameWindow, Pixels};
    use crate::motion::Affine;
    use crate::track::{TargetResult, TrackerOutput};

    /// Embeds each box as `[x]`, counting the boxes it was given.
    struct XEmbedder(usize);

    impl Embedder for XEmbedder {
        fn embed(&mut self, _: &Frame, boxes: &[crate::core::BBox]) -> Vec<Embedding> {
            self.0 += boxes.len();
            boxes.iter().map(|b| vec![b.x as f32]).collect()
        }

        fn dim(&self) -> usize {
            1
        }
    }

    #[test]
    fn only_detections_at_the_trackers_appearance_floor_are_embedded() {
        let frame = Frame::new(0, 8, 8, Pixels::Gray8(vec![0; 64])).unwrap();
        let det = |x: f64, score| {
            Detection::new(crate::core::BBox::from_xywh(x, 0.0, 2.0, 2.0), score, 0)
        };
        let dets = [det(1.0, 0.9), det(2.0, 0.1), det(3.0, 0.5)];
        let mut e = XEmbedder(0);
        let v = embed_above(&mut e, &frame, &dets, 0.5);
        assert_eq!(v, vec![vec![1.0], vec![0.0], vec![3.0]]);
        assert_eq!(e.0, 2, "the low-score box is never embedded");
    }

    /// The same boxes on every frame (none for `Vec::new()`), of class "drone".
    struct FixedBoxes(Vec<String>, Vec<Detection>);

    impl FixedBoxes {
        fn new(boxes: Vec<Detection>) -> Self {
            Self(vec!["drone".into()], boxes)
        }
    }

    impl Detector for FixedBoxes {
        fn class_names(&self) -> &[String] {
            &self.0
        }
        fn native_size(&self) -> Option<InputSize> {
            None
        }
        fn detect(
            &mut self,
            _: FrameWindow<'_>,
            _: Option<InputSize>,
        ) -> Result<DetectorOutput, DetectError> {
            Ok(DetectorOutput {
                detections: self.1.clone(),
                ..DetectorOutput::default()
            })
        }
    }

    /// Answers frames without pixels too (a replay detector's place in the stream).
    struct MetaBoxes(FixedBoxes);

    impl Detector for MetaBoxes {
        fn class_names(&self) -> &[String] {
            self.0.class_names()
        }
        fn native_size(&self) -> Option<InputSize> {
            None
        }
        fn detect(
            &mut self,
            w: FrameWindow<'_>,
            s: Option<InputSize>,
        ) -> Result<DetectorOutput, DetectError> {
            self.0.detect(w, s)
        }
        fn detect_meta(&mut self, _: &FrameMeta) -> Result<DetectorOutput, DetectError> {
            Ok(DetectorOutput::default())
        }
    }

    #[test]
    fn frames_without_pixels_run_with_compensation_off_but_not_a_pixel_tracker() {
        let meta = |index| FrameMeta {
            index,
            width: 64,
            height: 48,
            timestamp: None,
        };
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stage = DetectStage::new(Box::new(MetaBoxes(FixedBoxes::new(Vec::new()))), None, 1.0);
        let gmc = crate::motion::build(crate::motion::GmcMethod::SparseOptFlow);
        let mut p = Pipeline::new(stage, gmc, Box::new(Probe(Arc::clone(&seen))));
        for i in 0..3 {
            p.process_meta(&meta(i)).unwrap();
        }
        assert!(p.warned_no_pixels);
        assert!(
            seen.lock().unwrap().iter().all(|s| !s.1),
            "no camera motion"
        );
        // A tracker that reads pixels still refuses them.
        let stage = DetectStage::new(Box::new(MetaBoxes(FixedBoxes::new(Vec::new()))), None, 1.0);
        let tracker =
            crate::track::deep::DeepTracker::new(crate::config::Config::defaults().deepsort);
        let mut p = Pipeline::new(stage, Box::new(crate::motion::NoMotion), Box::new(tracker));
        assert!(matches!(
            p.process_meta(&meta(0)),
            Err(PipelineError::TrackerNeedsPixels)
        ));
    }

    /// A shift of one pixel per frame; counts resets.
    struct Panning(Arc<Mutex<u32>>);

    impl MotionCompensator for Panning {
        fn estimate(&mut self, _: Option<&Frame>, _: &[Detection]) -> Option<Affine> {
            Some([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
        }
        fn reset(&mut self) {
            *self.0.lock().unwrap() += 1;
        }
        fn needs_pixels(&self) -> bool {
            false
        }
    }

    /// Per frame: the context's `dt` and whether it carried camera motion.
    type Seen = Arc<Mutex<Vec<(Option<f64>, bool)>>>;

    /// Records what each frame's context carried.
    struct Probe(Seen);

    impl Tracker for Probe {
        fn update(&mut self, ctx: &FrameContext<'_>, _: &[Detection]) -> TrackerOutput {
            self.0
                .lock()
                .unwrap()
                .push((ctx.dt, ctx.camera_motion.is_some()));
            TrackerOutput::Single(TargetResult::absent())
        }
        fn needs_pixels(&self) -> bool {
            false
        }
    }

    #[test]
    fn the_tracker_gets_dt_and_camera_motion_and_gaps_reset_the_estimator() {
        let resets = Arc::new(Mutex::new(0));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stage = DetectStage::new(Box::new(FixedBoxes::new(Vec::new())), None, 1.0);
        let mut p = Pipeline::new(
            stage,
            Box::new(Panning(Arc::clone(&resets))),
            Box::new(Probe(Arc::clone(&seen))),
        );
        let frame = |i: u64, t: f64| {
            Frame::new(i, 2, 2, Pixels::Gray8(vec![0; 4]))
                .unwrap()
                .with_timestamp(t)
        };
        for (i, t) in [(0, 0.0), (1, 0.04), (2, 0.08), (5, 0.2)] {
            p.process(&frame(i, t)).unwrap();
        }
        let seen = seen.lock().unwrap();
        let dts: Vec<Option<f64>> = seen
            .iter()
            .map(|s| s.0.map(|d| (d * 100.0).round()))
            .collect();
        assert_eq!(
            dts,
            [None, Some(4.0), Some(4.0), None],
            "no dt across the gap"
        );
        assert!(seen.iter().all(|s| s.1));
        assert_eq!(*resets.lock().unwrap(), 2, "at the start and after the gap");
    }

    /// Per frame: (vectors, their length) the context carried, if any.
    type SeenEmbeddings = Arc<Mutex<Vec<Option<(usize, usize)>>>>;

    struct EmbeddingProbe(SeenEmbeddings);

    impl Tracker for EmbeddingProbe {
        fn update(&mut self, ctx: &FrameContext<'_>, dets: &[Detection]) -> TrackerOutput {
            let seen = ctx.embeddings.map(|e| {
                assert_eq!(e.len(), dets.len(), "one vector per detection");
                (e.len(), e[0].len())
            });
            self.0.lock().unwrap().push(seen);
            TrackerOutput::Single(TargetResult::absent())
        }
        fn needs_pixels(&self) -> bool {
            false
        }
    }

    #[test]
    fn the_stream_embedder_describes_every_detection_for_the_tracker() {
        let frame = || {
            let px = (0..16 * 8).map(|i| (i * 7 % 251) as u8).collect();
            Frame::new(0, 16, 8, Pixels::Gray8(px)).unwrap()
        };
        let pipeline = |embedder: Option<crate::appearance::GreyPatch>| {
            let seen = SeenEmbeddings::default();
            let b = |x| Detection::new(crate::core::BBox::from_xywh(x, 1.0, 4.0, 4.0), 0.9, 0);
            let two = FixedBoxes::new(vec![b(1.0), b(9.0)]);
            let stage = DetectStage::new(Box::new(two), None, 1.0);
            let mut p = Pipeline::new(
                stage,
                Box::new(crate::motion::NoMotion),
                Box::new(EmbeddingProbe(Arc::clone(&seen))),
            );
            if let Some(e) = embedder {
                p = p.with_embedder(Box::new(e));
            }
            p.process(&frame()).unwrap();
            seen.lock().unwrap().clone()
        };
        let patch = crate::appearance::GreyPatch {
            width: 4,
            height: 2,
        };
        assert_eq!(pipeline(Some(patch)), [Some((2, 8))]);
        assert_eq!(pipeline(None), [None]);
    }
}
