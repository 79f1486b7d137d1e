//! `[soar]`: which policy picks the detector's input size, over which sizes and windows (see
//! config/default.toml for each key).

use serde::{Deserialize, Serialize};

use crate::core::InputSize;

/// Which [`super::ResolutionPolicy`] a stream's detection stage runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// `detector.input_size` on every frame.
    Fixed,
    /// [`super::heuristic::Heuristic`]: a transparent rule on the window's state.
    Heuristic,
    /// [`super::learned::LearnedPolicy`]: the offline-RL policy `soar.model`.
    Learned,
}

/// `[soar]` in the config.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoarConfig {
    pub policy: PolicyKind,
    /// A policy NAME of the models folders (NAME.onnx with its card NAME.toml).
    pub model: String,
    /// Frames per decision (W).
    pub window: u32,
    /// Input sizes the policy chooses between, smallest first ("WxH").
    pub sizes: Vec<String>,
    /// Detections scoring below this do not count in the state (confidence, objects, motion).
    pub score_floor: f32,
}

impl SoarConfig {
    /// The sizes, parsed (checked by [`SoarConfig::validate`]).
    pub fn input_sizes(&self) -> Vec<InputSize> {
        self.sizes.iter().filter_map(|s| s.parse().ok()).collect()
    }

    /// `Err((key, message))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.window == 0 {
            return Err(("window", "must be at least 1 frame".into()));
        }
        if self.sizes.is_empty() {
            return Err(("sizes", "needs at least one input size".into()));
        }
        let mut area = 0;
        for s in &self.sizes {
            let size: InputSize = s.parse().map_err(|e| ("sizes", e))?;
            let a = size.width * size.height;
            if a <= area {
                return Err((
                    "sizes",
                    "must be ordered smallest first, each larger than the last".into(),
                ));
            }
            area = a;
        }
        // Only a name: a client's stream config must not open a file of its choosing.
        if !crate::config::is_model_name(&self.model) {
            return Err((
                "model",
                "must be a policy NAME of the models folder (letters, digits, - and _)".into(),
            ));
        }
        if !(0.0..=1.0).contains(&self.score_floor) {
            return Err(("score_floor", "must be within 0..1".into()));
        }
        Ok(())
    }
}
