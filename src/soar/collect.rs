//! Offline data for the learned policy (`uavtrack soar collect`): a video run once per input
//! size, each run cut into windows, and per window and size what the policy would have seen
//! ([`Observation`]), what it cost, and how well the tracker did there (the window's Anti-UAV
//! score, from the labels: it exists only offline).

use std::sync::{Arc, Mutex};

use serde::Serialize;

use super::ResolutionPolicy;
use super::state::{Observation, WindowObserver};
use crate::core::{Frame, InputSize};
use crate::detect::DetectorOutput;
use crate::eval::antiuav::{SequenceLabels, score_sequence};

/// A fixed size that records the [`Observation`] of every full window, exactly as
/// [`super::WindowedPolicy`] computes the state it decides on.
pub struct Recorder {
    size: InputSize,
    window: u32,
    observer: WindowObserver,
    windows: Arc<Mutex<Vec<Observation>>>,
}

impl Recorder {
    /// The recorder and the list it appends each window's observation to.
    pub fn new(
        size: InputSize,
        window: u32,
        score_floor: f32,
    ) -> (Self, Arc<Mutex<Vec<Observation>>>) {
        let windows = Arc::new(Mutex::new(Vec::new()));
        let r = Self {
            size,
            window: window.max(1),
            observer: WindowObserver::new(score_floor),
            windows: Arc::clone(&windows),
        };
        (r, windows)
    }
}

impl ResolutionPolicy for Recorder {
    fn input_size(&mut self) -> Option<InputSize> {
        Some(self.size)
    }

    fn observe(&mut self, frame: &Frame, output: &DetectorOutput) {
        self.observer.observe(frame, output);
        if self.observer.frames() >= self.window {
            let o = self.observer.finish();
            self.windows.lock().expect("recorder lock").push(o);
        }
    }

    fn reset(&mut self) {
        self.observer.reset();
    }
}

/// One window of one video: per size (in `sizes` order) the score, cost and observation.
#[derive(Debug, Clone, Serialize)]
pub struct WindowRecord {
    pub video: String,
    pub window: usize,
    /// The window's first frame.
    pub start: usize,
    pub frames: usize,
    /// Frames of the window where the target is present.
    pub present: usize,
    pub acc: Vec<f64>,
    pub gflops: Vec<f64>,
    pub detector_ms: Vec<f64>,
    pub obs: Vec<Observation>,
}

/// The Anti-UAV score (ACC) of each full window of `window` frames: `res[t]` is frame t's
/// prediction, scored against the same frames of `labels`. A window with no frame scored (past
/// the labels) is left out.
pub fn window_scores(
    res: &[Vec<f64>],
    labels: &SequenceLabels,
    window: usize,
) -> Vec<(f64, usize)> {
    let n = res.len().min(labels.exist.len()).min(labels.gt_rect.len());
    (0..n / window.max(1))
        .filter_map(|w| {
            let r = w * window..(w + 1) * window;
            let part = SequenceLabels {
                exist: labels.exist[r.clone()].to_vec(),
                gt_rect: labels.gt_rect[r.clone()].to_vec(),
            };
            let s = score_sequence(&res[r], &part);
            s.acc.map(|acc| (acc, s.present))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::Pixels;

    #[test]
    fn the_recorder_keeps_its_size_and_records_one_observation_per_full_window() {
        let size = InputSize {
            width: 160,
            height: 128,
        };
        let (mut r, windows) = Recorder::new(size, 2, 0.25);
        let frame = Frame::new(0, 4, 4, Pixels::Gray8(vec![0; 16])).unwrap();
        for _ in 0..5 {
            assert_eq!(r.input_size(), Some(size));
            r.observe(&frame, &DetectorOutput::default());
        }
        assert_eq!(windows.lock().unwrap().len(), 2);
    }

    #[test]
    fn each_window_is_scored_on_its_own_frames() {
        let gt = vec![10.0, 10.0, 10.0, 10.0];
        // Frames 0-1 present and hit exactly; frames 2-3 absent but boxed; frame 4 is a partial
        // window and is left out.
        let labels = SequenceLabels {
            exist: vec![true, true, false, false, false],
            gt_rect: vec![gt.clone(), gt.clone(), vec![], vec![], vec![]],
        };
        let res = vec![gt.clone(), gt.clone(), gt.clone(), gt.clone(), vec![]];
        let s = window_scores(&res, &labels, 2);
        assert_eq!(s.len(), 2);
        assert!((s[0].0 - 1.0).abs() < 1e-12, "{s:?}");
        assert_eq!(s[0].1, 2);
        assert_eq!(s[1], (0.0, 0));
    }
}
