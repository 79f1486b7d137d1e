//! Adaptive input resolution (SOAR: Tang, Zhao et al., "Scene-Aware Adaptive Resolution for
//! Efficient UAV Multi-Object Tracking"): a policy picks the detector's input size for each
//! window of frames from what the frames and the detector showed in the window before.
//!
//! The pipeline's detection stage owns one policy per stream and asks it before every detector
//! call. `[soar] policy` picks it: [`FixedResolution`] (the configured size on every frame),
//! [`heuristic::Heuristic`] (a transparent rule) or [`learned::LearnedPolicy`] (an offline-RL
//! Q-network exported to ONNX by `training/soar/`). The two windowed ones share
//! [`WindowedPolicy`]: it gathers the window's [`state::Observation`] and asks a [`Decider`] for
//! the next window's size.

pub mod collect;
pub mod config;
pub mod heuristic;
#[cfg(feature = "onnx")]
pub mod learned;
pub mod state;

use thiserror::Error;

pub use self::config::{PolicyKind, SoarConfig};
use self::state::{State, WindowObserver};
use crate::core::{Frame, InputSize};
use crate::detect::DetectorOutput;

pub trait ResolutionPolicy: Send {
    /// The detector input size for the stream's next frame (`None` = the model's native size).
    fn input_size(&mut self) -> Option<InputSize>;

    /// The frame the detector just saw and what it returned (its detections, the size it used).
    fn observe(&mut self, _frame: &Frame, _output: &DetectorOutput) {}

    /// The stream restarted (its start, a gap, a still image): forget the frames before.
    fn reset(&mut self) {}
}

/// The same input size on every frame: `detector.input_size` of the config, or `--size`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedResolution(pub Option<InputSize>);

impl ResolutionPolicy for FixedResolution {
    fn input_size(&mut self) -> Option<InputSize> {
        self.0
    }
}

/// Picks the index of the next window's size from the last window's state.
pub trait Decider: Send {
    /// `state` is raw ([`state::State`]); `sizes` is the number of choices.
    fn decide(&mut self, state: &State, sizes: usize) -> usize;
}

/// A policy that decides once per window of `window` frames. A stream starts, and restarts after
/// a gap, at the largest size: the first window must see the scene at its best.
pub struct WindowedPolicy<D> {
    decider: D,
    sizes: Vec<InputSize>,
    window: u32,
    observer: WindowObserver,
    current: usize,
    previous: usize,
}

impl<D: Decider> WindowedPolicy<D> {
    /// `sizes` smallest first; at least one.
    pub fn new(decider: D, sizes: Vec<InputSize>, window: u32, score_floor: f32) -> Self {
        assert!(!sizes.is_empty(), "a windowed policy needs sizes");
        let largest = sizes.len() - 1;
        Self {
            decider,
            sizes,
            window: window.max(1),
            observer: WindowObserver::new(score_floor),
            current: largest,
            previous: largest,
        }
    }
}

impl<D: Decider> ResolutionPolicy for WindowedPolicy<D> {
    fn input_size(&mut self) -> Option<InputSize> {
        Some(self.sizes[self.current])
    }

    fn observe(&mut self, frame: &Frame, output: &DetectorOutput) {
        self.observer.observe(frame, output);
        if self.observer.frames() >= self.window {
            let n = self.sizes.len();
            let state = self.observer.finish().state(self.current, self.previous, n);
            let next = self.decider.decide(&state, n).min(n - 1);
            self.previous = self.current;
            self.current = next;
        }
    }

    fn reset(&mut self) {
        self.observer.reset();
        self.current = self.sizes.len() - 1;
        self.previous = self.current;
    }
}

/// Compute a frame run at `used` (`[width, height]`) with `gflops` saved against the largest of
/// `soar.sizes` (the card's gflops scale with input area); `None` under the fixed policy.
pub fn gflops_saved(soar: &SoarConfig, gflops: f64, used: (u32, u32)) -> Option<f64> {
    if soar.policy == PolicyKind::Fixed {
        return None;
    }
    let largest = *soar.input_sizes().last()?;
    let area = |w: u32, h: u32| f64::from(w) * f64::from(h);
    let used = area(used.0, used.1);
    (used > 0.0).then(|| (gflops * (area(largest.width, largest.height) / used - 1.0)).max(0.0))
}

#[derive(Debug, Error)]
pub enum SoarError {
    #[error("soar.policy = \"learned\" needs the `onnx` feature (this build has no ONNX Runtime)")]
    NoOnnx,
    #[error("SOAR policy `{name}`: {message}")]
    Policy { name: String, message: String },
}

/// The stream's policy as `[soar]` asks; `fixed` answers `fixed_size` (`detector.input_size`).
pub fn build(
    soar: &SoarConfig,
    fixed_size: Option<InputSize>,
    onnx: &crate::config::OnnxConfig,
) -> Result<Box<dyn ResolutionPolicy>, SoarError> {
    let sizes = soar.input_sizes();
    Ok(match soar.policy {
        PolicyKind::Fixed => Box::new(FixedResolution(fixed_size)),
        PolicyKind::Heuristic => Box::new(WindowedPolicy::new(
            heuristic::Heuristic,
            sizes,
            soar.window,
            soar.score_floor,
        )),
        PolicyKind::Learned => learned_policy(soar, sizes, onnx)?,
    })
}

#[cfg(feature = "onnx")]
fn learned_policy(
    soar: &SoarConfig,
    sizes: Vec<InputSize>,
    onnx: &crate::config::OnnxConfig,
) -> Result<Box<dyn ResolutionPolicy>, SoarError> {
    let policy =
        learned::LearnedPolicy::open(&soar.model, onnx).map_err(|message| SoarError::Policy {
            name: soar.model.clone(),
            message,
        })?;
    policy
        .check(&sizes, soar.window)
        .map_err(|message| SoarError::Policy {
            name: soar.model.clone(),
            message,
        })?;
    Ok(Box::new(WindowedPolicy::new(
        policy,
        sizes,
        soar.window,
        soar.score_floor,
    )))
}

#[cfg(not(feature = "onnx"))]
fn learned_policy(
    _: &SoarConfig,
    _: Vec<InputSize>,
    _: &crate::config::OnnxConfig,
) -> Result<Box<dyn ResolutionPolicy>, SoarError> {
    Err(SoarError::NoOnnx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::Pixels;

    fn size(w: u32, h: u32) -> InputSize {
        InputSize {
            width: w,
            height: h,
        }
    }

    #[test]
    fn compute_saved_is_counted_against_the_largest_size_under_a_windowed_policy() {
        let mut soar = crate::config::Config::defaults().soar;
        assert_eq!(gflops_saved(&soar, 1.0, (160, 128)), None);
        soar.policy = PolicyKind::Heuristic;
        // 160x128 is a quarter of 320x256: 1 GFLOP spent saves 3.
        assert_eq!(gflops_saved(&soar, 1.0, (160, 128)), Some(3.0));
        assert_eq!(gflops_saved(&soar, 1.0, (320, 256)), Some(0.0));
    }

    #[test]
    fn fixed_resolution_answers_its_size_whatever_it_observed() {
        let mut p = FixedResolution(Some(size(320, 256)));
        let frame = Frame::new(0, 2, 2, Pixels::Gray8(vec![0; 4])).unwrap();
        assert_eq!(p.input_size(), Some(size(320, 256)));
        p.observe(
            &frame,
            &DetectorOutput {
                input_size: Some(size(640, 512)),
                ..DetectorOutput::default()
            },
        );
        p.reset();
        assert_eq!(p.input_size(), Some(size(320, 256)));
        assert_eq!(FixedResolution(None).input_size(), None);
    }

    /// Answers a scripted sequence of indices and records the states it was shown.
    struct Scripted(Vec<usize>, Vec<State>);

    impl Decider for Scripted {
        fn decide(&mut self, state: &State, _: usize) -> usize {
            self.1.push(*state);
            self.0.remove(0)
        }
    }

    #[test]
    fn a_windowed_policy_decides_once_per_window_and_restarts_at_the_largest_size() {
        let sizes = vec![size(160, 128), size(256, 192), size(320, 256)];
        let mut p = WindowedPolicy::new(Scripted(vec![0, 1, 7], vec![]), sizes, 3, 0.25);
        let frame = Frame::new(0, 4, 4, Pixels::Gray8(vec![0; 16])).unwrap();
        let mut seen = Vec::new();
        for _ in 0..9 {
            seen.push(p.input_size().unwrap().width);
            p.observe(&frame, &DetectorOutput::default());
        }
        assert_eq!(seen, [320, 320, 320, 160, 160, 160, 256, 256, 256]);
        // The decider's out-of-range answer is clipped to the largest size.
        assert_eq!(p.input_size(), Some(size(320, 256)));
        // Each state carries the window's own size index and the one before it.
        let s = &p.decider.1;
        assert_eq!((s[0][0], s[0][8]), (1.0, 1.0));
        assert_eq!((s[1][0], s[1][8]), (0.0, 1.0));
        assert_eq!((s[2][0], s[2][8]), (0.5, 0.0));
        p.current = 0;
        p.observe(&frame, &DetectorOutput::default());
        p.reset();
        assert_eq!(p.input_size(), Some(size(320, 256)));
        assert_eq!(p.observer.frames(), 0);
    }
}
