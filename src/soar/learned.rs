//! The learned policy: the greedy policy of a discrete CQL Q-network (`training/soar/`, exported
//! by d3rlpy's `save_policy`), run through ONNX Runtime once per window. Its card (`NAME.toml`
//! beside `NAME.onnx`) gives the sizes and window it was trained for and each feature's min/max
//! on the training split: states are scaled to 0..1 with them and clipped, as in training.

use std::path::Path;

use ort::session::Session;
use ort::value::TensorRef;
use serde::Deserialize;

use super::Decider;
use super::state::{FEATURE_NAMES, FEATURES, State};
use crate::config::OnnxConfig;
use crate::core::InputSize;
use crate::detect::onnx::runtime;

/// `NAME.toml` of a policy (the fields the runtime reads; the rest is for people).
#[derive(Debug, Clone, Deserialize)]
pub struct PolicyCard {
    pub sizes: Vec<String>,
    pub window: u32,
    pub features: Vec<String>,
    pub feature_min: Vec<f32>,
    pub feature_max: Vec<f32>,
    /// Recorded raw states and the actions Python's policy chose for them (checked by a test).
    #[serde(default)]
    pub check: Option<PolicyCheck>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct PolicyCheck {
    pub states: Vec<Vec<f32>>,
    pub actions: Vec<usize>,
}

impl PolicyCard {
    fn validate(&self) -> Result<(), String> {
        if self.features != FEATURE_NAMES {
            return Err(format!(
                "the card's features {:?} are not this build's state {FEATURE_NAMES:?}",
                self.features
            ));
        }
        if self.feature_min.len() != FEATURES || self.feature_max.len() != FEATURES {
            return Err(format!(
                "feature_min and feature_max need {FEATURES} values each"
            ));
        }
        Ok(())
    }

    /// `state` scaled to 0..1 by the training split's ranges, clipped.
    pub fn normalise(&self, state: &State) -> [f32; FEATURES] {
        let mut out = [0.0; FEATURES];
        for i in 0..FEATURES {
            let (lo, hi) = (self.feature_min[i], self.feature_max[i]);
            let span = hi - lo;
            out[i] = if span > 0.0 {
                ((state[i] - lo) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
        out
    }
}

pub struct LearnedPolicy {
    card: PolicyCard,
    session: Session,
}

impl LearnedPolicy {
    /// Opens policy `name` (`NAME.onnx` and `NAME.toml`) from the model folders. Errors name the
    /// policy, never a path (a stream's config may name it).
    pub fn open(name: &str, onnx: &OnnxConfig) -> Result<Self, String> {
        Self::load(&runtime::find_named(name, onnx, "policy")?)
    }

    /// Loads `path` and the card beside it.
    pub fn load(path: &Path) -> Result<Self, String> {
        let (card, session) = runtime::load_with_card::<PolicyCard>(path, "policy")?;
        card.validate()?;
        Ok(Self { card, session })
    }

    pub fn card(&self) -> &PolicyCard {
        &self.card
    }

    /// The configured sizes and window must be the ones the policy was trained for: its
    /// actions are indices into them.
    pub fn check(&self, sizes: &[InputSize], window: u32) -> Result<(), String> {
        let trained: Vec<InputSize> = self
            .card
            .sizes
            .iter()
            .filter_map(|s| s.parse().ok())
            .collect();
        if trained != sizes || self.card.window != window {
            return Err(format!(
                "it was trained for soar.sizes = {:?} and soar.window = {}; set those",
                self.card.sizes, self.card.window
            ));
        }
        Ok(())
    }

    /// The action for a raw state; `Err` when the model does not run.
    pub fn action(&mut self, state: &State) -> Result<usize, String> {
        let x = self.card.normalise(state);
        let input =
            TensorRef::from_array_view(([1usize, FEATURES], &x[..])).map_err(|e| e.to_string())?;
        let outputs = self
            .session
            .run(ort::inputs![input])
            .map_err(|e| e.to_string())?;
        let (_, a) = outputs[0]
            .try_extract_tensor::<i64>()
            .map_err(|e| format!("the policy's output is not an action index: {e}"))?;
        a.first()
            .and_then(|&a| usize::try_from(a).ok())
            .ok_or_else(|| "the policy answered no action".into())
    }
}

impl Decider for LearnedPolicy {
    /// A policy that fails to run keeps the largest size (and says so once per failure).
    fn decide(&mut self, state: &State, sizes: usize) -> usize {
        match self.action(state) {
            Ok(a) => a.min(sizes - 1),
            Err(e) => {
                tracing::warn!(error = %e, "SOAR policy failed; keeping the largest size");
                sizes - 1
            }
        }
    }
}
