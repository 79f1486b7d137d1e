//! A stream's detection stage: its detector, the frame history a temporal detector sees, the
//! resolution policy that picks the input size per frame, and the optional deblurring of
//! blurred frames before the detector. The CLI's `track`, `detect` and `eval detect` and the server all detect
//! through it, so every ingest path feeds a temporal model the same way.

use super::history::FrameHistory;
use crate::config::Config;
use crate::core::{Frame, FrameMeta, FrameWindow, InputSize};
use crate::deblur::{DeblurStats, Deblurrer};
use crate::detect::{DetectError, Detector, DetectorOutput};
use crate::soar::{self, FixedResolution, ResolutionPolicy, SoarError};

pub struct DetectStage {
    detector: Box<dyn Detector>,
    history: FrameHistory,
    resolution: Box<dyn ResolutionPolicy>,
    /// Every frame stands alone (a source of unrelated still images).
    stills: bool,
    deblur: Option<Deblurrer>,
}

impl DetectStage {
    /// History as deep as the detector asks, restarted after pauses longer than `max_gap_s`;
    /// `input_size` on every frame ([`FixedResolution`]).
    pub fn new(detector: Box<dyn Detector>, input_size: Option<InputSize>, max_gap_s: f64) -> Self {
        Self::with_policy(detector, Box::new(FixedResolution(input_size)), max_gap_s)
    }

    /// [`DetectStage::new`] with a resolution policy of its own.
    pub fn with_policy(
        detector: Box<dyn Detector>,
        resolution: Box<dyn ResolutionPolicy>,
        max_gap_s: f64,
    ) -> Self {
        let history = FrameHistory::new(detector.history(), max_gap_s);
        Self {
            detector,
            history,
            resolution,
            stills: false,
            deblur: None,
        }
    }

    /// Restores the frames `[deblur]` calls blurred before they reach the detector (and the
    /// history); `None` = never.
    pub fn with_deblur(mut self, deblur: Option<Deblurrer>) -> Self {
        self.deblur = deblur;
        self
    }

    /// What the deblurring did, when it is on.
    pub fn deblur_stats(&self) -> Option<DeblurStats> {
        self.deblur.as_ref().map(Deblurrer::stats)
    }

    /// Whether the stream's frames are unrelated stills ([`crate::source::SourceInfo::stills`]):
    /// then [`DetectStage::detect`] treats each as [`DetectStage::detect_still`] does.
    pub fn with_stills(mut self, stills: bool) -> Self {
        self.stills = stills;
        self
    }

    /// The config's resolution policy (`[soar]`; `fixed` = `detector.input_size`), history gap
    /// and deblurring.
    pub fn from_config(detector: Box<dyn Detector>, config: &Config) -> Result<Self, SoarError> {
        let policy = soar::build(&config.soar, config.input_size(), &config.onnx)?;
        Ok(
            Self::with_policy(detector, policy, config.detector.history_max_gap_s)
                .with_deblur(Deblurrer::from_config(&config.deblur)),
        )
    }

    pub fn detector(&self) -> &dyn Detector {
        self.detector.as_ref()
    }

    /// Detects in the next frame of the stream, with the history that leads up to it.
    pub fn detect(&mut self, frame: &Frame) -> Result<DetectorOutput, DetectError> {
        if self.stills {
            return self.detect_still(frame);
        }
        if self.history.restarts_at(frame) {
            self.restart();
        }
        let restored = self.deblur.as_mut().and_then(|d| d.process(frame));
        let frame = restored.as_ref().unwrap_or(frame);
        let size = self.resolution.input_size();
        let out = self.detector.detect(self.history.window(frame), size);
        self.history.push(frame);
        self.observed(frame, out)
    }

    /// The stream starts afresh: what the policy and the deblurring learnt of it is dropped.
    fn restart(&mut self) {
        self.resolution.reset();
        if let Some(d) = &mut self.deblur {
            d.reset();
        }
    }

    fn observed(
        &mut self,
        frame: &Frame,
        out: Result<DetectorOutput, DetectError>,
    ) -> Result<DetectorOutput, DetectError> {
        if let Ok(o) = &out {
            self.resolution.observe(frame, o);
        }
        out
    }

    /// Detects in a frame that stands alone (a still image): no history before it, and the
    /// stream's history starts afresh after it.
    pub fn detect_still(&mut self, frame: &Frame) -> Result<DetectorOutput, DetectError> {
        self.history.clear();
        self.restart();
        let size = self.resolution.input_size();
        let out = self.detector.detect(FrameWindow::still(frame), size);
        self.observed(frame, out)
    }

    /// A frame without pixels (replay detectors answer from its index); it breaks the history.
    pub fn detect_meta(&mut self, frame: &FrameMeta) -> Result<DetectorOutput, DetectError> {
        self.history.clear();
        self.detector.detect_meta(frame)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::core::Pixels;

    /// A temporal detector that records how many history frames each call saw.
    struct Temporal {
        seen: Arc<Mutex<Vec<usize>>>,
        names: Vec<String>,
    }

    impl Detector for Temporal {
        fn class_names(&self) -> &[String] {
            &self.names
        }
        fn native_size(&self) -> Option<InputSize> {
            None
        }
        fn history(&self) -> usize {
            2
        }
        fn detect(
            &mut self,
            window: FrameWindow<'_>,
            _: Option<InputSize>,
        ) -> Result<DetectorOutput, DetectError> {
            self.seen.lock().unwrap().push(window.previous.len());
            Ok(DetectorOutput::default())
        }
    }

    #[test]
    fn streams_build_history_and_stills_see_none() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let probe = Temporal {
            seen: Arc::clone(&seen),
            names: vec!["drone".into()],
        };
        let frame = |i| Frame::new(i, 2, 2, Pixels::Gray8(vec![0; 4])).unwrap();
        let mut stage = DetectStage::new(Box::new(probe), None, 1.0);
        for i in 0..4 {
            stage.detect(&frame(i)).unwrap();
        }
        stage.detect_still(&frame(4)).unwrap();
        // After a still, the stream's history restarts.
        stage.detect(&frame(5)).unwrap();
        stage.detect(&frame(6)).unwrap();
        assert_eq!(*seen.lock().unwrap(), [0, 1, 2, 2, 0, 0, 1]);
        seen.lock().unwrap().clear();
        let probe = Temporal {
            seen: Arc::clone(&seen),
            names: vec!["drone".into()],
        };
        let mut stills = DetectStage::new(Box::new(probe), None, 1.0).with_stills(true);
        for i in 0..3 {
            stills.detect(&frame(i)).unwrap();
        }
        assert_eq!(*seen.lock().unwrap(), [0, 0, 0]);
    }

    /// A policy that answers a new width per call and logs what the stage tells it.
    struct Logging(Arc<Mutex<Vec<String>>>, u32);

    impl ResolutionPolicy for Logging {
        fn input_size(&mut self) -> Option<InputSize> {
            self.1 += 32;
            Some(InputSize {
                width: self.1,
                height: 32,
            })
        }
        fn observe(&mut self, _: &Frame, output: &DetectorOutput) {
            let w = output.input_size.map_or(0, |s| s.width);
            self.0.lock().unwrap().push(format!("saw {w}"));
        }
        fn reset(&mut self) {
            self.0.lock().unwrap().push("reset".into());
        }
    }

    /// Returns the input size it was asked for.
    struct EchoSize(Vec<String>);

    impl Detector for EchoSize {
        fn class_names(&self) -> &[String] {
            &self.0
        }
        fn native_size(&self) -> Option<InputSize> {
            None
        }
        fn detect(
            &mut self,
            _: FrameWindow<'_>,
            input_size: Option<InputSize>,
        ) -> Result<DetectorOutput, DetectError> {
            Ok(DetectorOutput {
                input_size,
                ..DetectorOutput::default()
            })
        }
    }

    #[test]
    fn the_resolution_policy_picks_each_size_and_restarts_with_the_stream() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let policy = Box::new(Logging(Arc::clone(&log), 0));
        let detector = Box::new(EchoSize(vec!["drone".into()]));
        let mut stage = DetectStage::with_policy(detector, policy, 1.0);
        let frame = |i| Frame::new(i, 4, 4, Pixels::Gray8(vec![0; 16])).unwrap();
        for i in [0, 1, 5] {
            stage.detect(&frame(i)).unwrap();
        }
        stage.detect_still(&frame(6)).unwrap();
        assert_eq!(
            *log.lock().unwrap(),
            [
                "reset", "saw 32", "saw 64", "reset", "saw 96", "reset", "saw 128"
            ]
        );
    }
}
