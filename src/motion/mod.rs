//! Camera motion: the seam every camera-motion estimator implements (BoT-SORT's GMC,
//! StrongSORT's ECC, a global translation for thermal pan/tilt units). The pipeline runs the
//! stream's estimator once per frame and hands its result to the tracker in
//! [`crate::track::FrameContext::camera_motion`]; trackers never call it themselves. Only
//! `none` and `ecc` exist so far.

pub mod ecc;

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
    }
}
