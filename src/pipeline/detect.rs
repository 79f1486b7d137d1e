//! A stream's detection stage: its detector, the frame history a temporal detector sees, and
//! the input size. The CLI's `track`, `detect` and `eval detect` and the server all detect
//! through it, so every ingest path feeds a temporal model the same way.

use super::history::FrameHistory;
use crate::config::Config;
use crate::core::{Frame, FrameMeta, FrameWindow, InputSize};
use crate::detect::{DetectError, Detector, DetectorOutput};

pub struct DetectStage {
    detector: Box<dyn Detector>,
    history: FrameHistory,
    input_size: Option<InputSize>,
    /// Every frame stands alone (a source of unrelated still images).
    stills: bool,
}

impl DetectStage {
    /// History as deep as the detector asks, restarted after pauses longer than `max_gap_s`.
    pub fn new(detector: Box<dyn Detector>, input_size: Option<InputSize>, max_gap_s: f64) -> Self {
        let history = FrameHistory::new(detector.history(), max_gap_s);
        Self {
            detector,
            history,
            input_size,
            stills: false,
        }
    }

    /// Whether the stream's frames are unrelated stills ([`crate::source::SourceInfo::stills`]):
    /// then [`DetectStage::detect`] treats each as [`DetectStage::detect_still`] does.
    pub fn with_stills(mut self, stills: bool) -> Self {
        self.stills = stills;
        self
    }

    /// [`DetectStage::new`] with the config's input size and history gap.
    pub fn from_config(detector: Box<dyn Detector>, config: &Config) -> Self {
        Self::new(
            detector,
            config.input_size(),
            config.detector.history_max_gap_s,
        )
    }

    pub fn detector(&self) -> &dyn Detector {
        self.detector.as_ref()
    }

    pub fn input_size(&self) -> Option<InputSize> {
        self.input_size
    }

    /// Detects in the next frame of the stream, with the history that leads up to it.
    pub fn detect(&mut self, frame: &Frame) -> Result<DetectorOutput, DetectError> {
        if self.stills {
            return self.detect_still(frame);
        }
        let out = self
            .detector
            .detect(self.history.window(frame), self.input_size);
        self.history.push(frame);
        out
    }

    /// Detects in a frame that stands alone (a still image): no history before it, and the
    /// stream's history starts afresh after it.
    pub fn detect_still(&mut self, frame: &Frame) -> Result<DetectorOutput, DetectError> {
        self.history.clear();
        self.detector
            .detect(FrameWindow::still(frame), self.input_size)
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
}
