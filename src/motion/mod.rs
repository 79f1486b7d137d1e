//! Camera motion: the seam every camera-motion estimator implements (BoT-SORT's GMC,
//! StrongSORT's ECC, a global translation for thermal pan/tilt units). The pipeline runs the
//! stream's estimator once per frame and hands its result to the tracker in
//! [`crate::track::FrameContext::camera_motion`]; trackers never call it themselves. Only
//! `none`, `ecc` and `sparseOptFlow` exist so far.

pub mod ecc;
pub mod small;
pub mod sparse_flow;

use serde::{Deserialize, Serialize};

use crate::core::{Detection, Frame};

/// A 2x3 affine warp `[R | t]` from the previous frame's pixels to this frame's.
pub type Affine = [[f64; 3]; 2];

/// Estimates the camera's motion between consecutive frames of one stream. An estimator keeps
/// what it needs of the previous frame (typically a downscaled grey copy) itself.
pub trait MotionCompensator: Send {
    /// The warp from the previous frame to `frame`; `None` = unknown or none (identity), also on
    /// the first frame after [`MotionCompensator::reset`]. `frame` is `None` for frames without
    /// pixels. `detections` are the frame's boxes, which estimators mask out (moving objects).
    fn estimate(&mut self, frame: Option<&Frame>, detections: &[Detection]) -> Option<Affine>;

    /// Forgets the previous frame: the next one starts afresh (stream start, a gap).
    fn reset(&mut self);

    /// Whether the estimator reads pixels.
    fn needs_pixels(&self) -> bool;

    /// Why the latest estimate was `None`, when the estimator rejected one (too little texture,
    /// no convergence, a cut); `None` after an accepted estimate.
    fn last_rejection(&self) -> Option<&'static str> {
        None
    }
}

/// `gmc_method` in the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum GmcMethod {
    /// No compensation (a static camera, or compensation done upstream).
    None,
    /// ECC, Euclidean, on frames downscaled 10x (StrongSORT's choice), [`ecc::Ecc`].
    Ecc,
    /// Corners + pyramidal Lucas-Kanade + RANSAC similarity (BoT-SORT's default),
    /// [`sparse_flow::SparseFlow`].
    #[serde(rename = "sparseOptFlow")]
    #[value(name = "sparseOptFlow")]
    SparseOptFlow,
}

/// The identity: a static camera.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoMotion;

impl MotionCompensator for NoMotion {
    fn estimate(&mut self, _frame: Option<&Frame>, _detections: &[Detection]) -> Option<Affine> {
        None
    }

    fn reset(&mut self) {}

    fn needs_pixels(&self) -> bool {
        false
    }
}

/// Builds the compensator `method` for one stream.
pub fn build(method: GmcMethod) -> Box<dyn MotionCompensator> {
    match method {
        GmcMethod::None => Box::new(NoMotion),
        GmcMethod::Ecc => Box::new(ecc::Ecc::new(ecc::EccParams::default())),
        GmcMethod::SparseOptFlow => Box::new(sparse_flow::SparseFlow::new(
            sparse_flow::SparseFlowParams::default(),
        )),
    }
}

/// Synthetic camera motions for the estimators' tests.
#[cfg(test)]
pub(crate) mod test_scenes {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use crate::core::{Frame, Pixels};

    /// A smooth random scene (sum of blobs), sampled through `warp` (full-res points of the
    /// returned frame map to the scene by its inverse): a camera that moved by `warp`.
    pub(crate) fn scene_frame(seed: u64, w: u32, h: u32, shift: (f64, f64), theta: f64) -> Frame {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let blobs: Vec<(f64, f64, f64, f64)> = (0..40)
            .map(|_| {
                (
                    rng.random_range(-50.0..w as f64 + 50.0),
                    rng.random_range(-50.0..h as f64 + 50.0),
                    rng.random_range(6.0..30.0),
                    rng.random_range(-60.0..60.0),
                )
            })
            .collect();
        let (s, c) = theta.sin_cos();
        let mut px = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                // This frame's pixel (x, y) shows the scene point W^-1 (x, y).
                let (dx, dy) = (x as f64 - shift.0, y as f64 - shift.1);
                let (sx, sy) = (c * dx + s * dy, -s * dx + c * dy);
                let v: f64 = blobs
                    .iter()
                    .map(|&(bx, by, r, a)| {
                        a * (-((sx - bx).powi(2) + (sy - by).powi(2)) / (2.0 * r * r)).exp()
                    })
                    .sum();
                px.push((128.0 + v).clamp(0.0, 255.0) as u8);
            }
        }
        Frame::new(0, w, h, Pixels::Gray8(px)).unwrap()
    }
}
