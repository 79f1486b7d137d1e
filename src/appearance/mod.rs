//! Appearance: the seam every appearance model implements (a ReID network for BoT-SORT,
//! StrongSORT and DeepSORT; a grey patch for thermal targets too small for one). An embedder
//! turns the crops of a frame's boxes into L2-normalised vectors, so the cosine similarity of
//! two is their dot product. The pipeline runs the stream's embedder once per frame on the
//! detections and hands the vectors to the tracker in
//! [`crate::track::FrameContext::embeddings`]; trackers never call it themselves.

pub mod patch;

pub use self::patch::GreyPatch;
use crate::core::{BBox, Frame};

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
