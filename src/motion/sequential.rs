//! What every frame-pair estimator does around its own comparison: downscale the frame, keep
//! what it needs of it for the next one, compare only frames of the same working size, map the
//! warp back to full resolution, and remember why an estimate was rejected.

use super::small::{Small, to_full_resolution};
use super::{Affine, MotionCompensator};
use crate::core::{Detection, Frame};

/// Why an estimate was rejected (the pipeline then uses the identity).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// The first frame, or one after a reset or a change of size.
    NoPrevious,
    /// A flat frame (sky without texture): too few gradients or features to align on.
    Textureless,
    /// Fewer than five features found again in the current frame (a cut, heavy blur).
    Untracked,
    /// Fewer than half of the correspondences, or fewer than four, agree on one motion.
    Inconsistent,
    /// ECC's iteration diverged ("lambda_d <= 0") or its Hessian was singular.
    Diverged,
    /// The aligned frames correlate too weakly to trust the warp (a scene cut, heavy blur).
    LowCorrelation,
    /// A warp no camera makes between consecutive frames (a quarter of the frame or more than
    /// ~6 degrees): the estimate locked onto something else.
    Implausible,
}

impl Rejection {
    pub fn name(self) -> &'static str {
        match self {
            Rejection::NoPrevious => "no_previous_frame",
            Rejection::Textureless => "textureless",
            Rejection::Untracked => "untracked",
            Rejection::Inconsistent => "inconsistent",
            Rejection::Diverged => "diverged",
            Rejection::LowCorrelation => "low_correlation",
            Rejection::Implausible => "implausible",
        }
    }
}

/// One estimator's own part: what it keeps of a downscaled frame, and the warp between two.
pub trait PairEstimator: Send {
    /// What is kept of a frame (its working image, pyramid, corners or features).
    type Memory: Send;

    /// `Small::of`'s scale and smallest short side.
    fn working_size(&self) -> (f64, u32);

    /// What is kept of `small`; `detections` (full-resolution boxes) are masked out.
    fn prepare(&self, small: Small, detections: &[Detection]) -> Self::Memory;

    /// The warp, in working pixels, from `prev` to `curr` (frames of the same working size).
    fn compare(&self, prev: &Self::Memory, curr: &Self::Memory) -> Result<Affine, Rejection>;
}

/// A [`PairEstimator`] run over the frames of one stream.
pub struct Sequential<E: PairEstimator> {
    estimator: E,
    /// The previous frame's memory with its working width, height and block.
    previous: Option<(E::Memory, (usize, usize, usize))>,
    last_rejection: Option<Rejection>,
}

impl<E: PairEstimator> Sequential<E> {
    pub fn new(estimator: E) -> Self {
        Self {
            estimator,
            previous: None,
            last_rejection: None,
        }
    }

    pub fn estimator(&self) -> &E {
        &self.estimator
    }

    /// Why the latest estimate was the identity, if it was rejected.
    pub fn rejection(&self) -> Option<Rejection> {
        self.last_rejection
    }
}

impl<E: PairEstimator> MotionCompensator for Sequential<E> {
    fn estimate(&mut self, frame: Option<&Frame>, detections: &[Detection]) -> Option<Affine> {
        let Some(frame) = frame else {
            self.reset();
            return None;
        };
        let (scale, min_side) = self.estimator.working_size();
        let small = Small::of(frame, scale, min_side);
        let size = (small.width, small.height, small.block);
        let current = self.estimator.prepare(small, detections);
        let result = match self.previous.take() {
            Some((prev, was)) if was == size => self
                .estimator
                .compare(&prev, &current)
                .map(|m| to_full_resolution(&m, size.2)),
            _ => Err(Rejection::NoPrevious),
        };
        self.previous = Some((current, size));
        self.last_rejection = result.err();
        result.ok()
    }

    fn reset(&mut self) {
        self.previous = None;
    }

    fn needs_pixels(&self) -> bool {
        true
    }

    fn last_rejection(&self) -> Option<&'static str> {
        self.last_rejection.map(Rejection::name)
    }
}
