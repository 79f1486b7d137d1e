//! Appearance: the seam every appearance model implements (a ReID network for BoT-SORT,
//! StrongSORT and DeepSORT; a grey patch for thermal targets too small for one). An embedder
//! turns the crops of a frame's boxes into L2-normalised vectors, so the cosine similarity of
//! two is their dot product. The pipeline runs the stream's embedder once per frame on the
//! detections and hands the vectors to the tracker in
//! [`crate::track::FrameContext::embeddings`]; trackers never call it themselves.

#[cfg(feature = "onnx")]
pub mod onnx;
pub mod patch;

use serde::{Deserialize, Serialize};

pub use self::patch::GreyPatch;
use crate::config::OnnxConfig;
use crate::core::{BBox, Frame};

/// The built-in embedder's name in `appearance.embedder`.
pub const GREY_PATCH: &str = "grey_patch";

/// `[appearance]` in the config: the embedder of the trackers that use appearance.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AppearanceConfig {
    /// `grey_patch`, or the NAME of an ONNX embedder in the models folders.
    pub embedder: String,
}

impl AppearanceConfig {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if crate::config::is_model_name(&self.embedder) {
            Ok(())
        } else {
            Err((
                "embedder",
                format!(
                    "must be `{GREY_PATCH}` or an embedder NAME of the models folder (letters, \
                     digits, - and _)"
                ),
            ))
        }
    }
}

/// Builds the embedder `name` (`grey_patch`, or an ONNX embedder of the models folders). Errors
/// name the embedder, never a path.
pub fn build(name: &str, onnx: &OnnxConfig) -> Result<Box<dyn Embedder>, String> {
    if name == GREY_PATCH {
        return Ok(Box::new(GreyPatch::default()));
    }
    if !crate::config::is_model_name(name) {
        return Err(format!(
            "embedder `{name}` is not a NAME of the models folder"
        ));
    }
    open_onnx(name, onnx)
}

#[cfg(feature = "onnx")]
fn open_onnx(name: &str, onnx: &OnnxConfig) -> Result<Box<dyn Embedder>, String> {
    onnx::OnnxEmbedder::open(name, onnx)
        .map(|e| Box::new(e) as Box<dyn Embedder>)
        .map_err(|e| format!("embedder `{name}`: {e}"))
}

#[cfg(not(feature = "onnx"))]
fn open_onnx(name: &str, _: &OnnxConfig) -> Result<Box<dyn Embedder>, String> {
    Err(format!(
        "embedder `{name}` needs the `onnx` feature (this build has no ONNX Runtime)"
    ))
}

/// An L2-normalised appearance vector (a zero vector where the crop had nothing to describe).
pub type Embedding = Vec<f32>;

pub trait Embedder: Send {
    /// One vector per box, in the boxes' order, each of length [`Embedder::dim`].
    fn embed(&mut self, frame: &Frame, boxes: &[BBox]) -> Vec<Embedding>;

    /// The length of every vector this embedder returns.
    fn dim(&self) -> usize;
}

/// Cosine similarity of two embeddings (their dot product; 0 when either is the zero vector).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Scales `v` to unit length in place; a vector with (almost) no length becomes zero.
pub fn l2_normalise(v: &mut [f32]) {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    let scale = if norm > 1e-12 { 1.0 / norm } else { 0.0 };
    v.iter_mut().for_each(|x| *x *= scale);
}

/// Folds `new` into a track's smoothed appearance, `alpha * old + (1 - alpha) * new`, then
/// renormalises (BoT-SORT's `update_features`, StrongSORT's EMA); a track without one (or with
/// one of another length) takes `new` as it is.
pub fn ema_update(feature: &mut Option<Embedding>, new: &[f32], alpha: f32) {
    let mut f = match feature.take() {
        Some(mut f) if f.len() == new.len() => {
            f.iter_mut()
                .zip(new)
                .for_each(|(a, &b)| *a = alpha * *a + (1.0 - alpha) * b);
            f
        }
        _ => new.to_vec(),
    };
    l2_normalise(&mut f);
    *feature = Some(f);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ema_update_weights_the_old_feature_and_renormalises() {
        let mut f = None;
        ema_update(&mut f, &[0.0, 1.0], 0.9);
        assert_eq!(f.as_deref(), Some(&[0.0, 1.0][..]));
        ema_update(&mut f, &[1.0, 0.0], 0.9);
        let f = f.unwrap();
        let norm = (0.1f32 * 0.1 + 0.9 * 0.9).sqrt();
        assert!((f[0] - 0.1 / norm).abs() < 1e-6 && (f[1] - 0.9 / norm).abs() < 1e-6);
        // A vector of another length replaces the old one.
        let mut g = Some(vec![1.0, 0.0, 0.0]);
        ema_update(&mut g, &[0.0, 2.0], 0.5);
        assert_eq!(g.as_deref(), Some(&[0.0, 1.0][..]));
    }
}
