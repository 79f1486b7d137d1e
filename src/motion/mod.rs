//! Camera motion: the seam every camera-motion estimator implements (BoT-SORT's GMC,
//! StrongSORT's ECC, DC-MOT's AdaLAM-filtered ORB). The pipeline runs the stream's estimator
//! once per frame and hands its result to the tracker in
//! [`crate::track::FrameContext::camera_motion`]; trackers never call it themselves.

pub mod adalam;
pub mod ecc;
pub mod orb;
pub mod robust;
pub mod sequential;
pub mod small;
pub mod sparse_flow;

use serde::{Deserialize, Serialize};

use crate::core::{Detection, Frame};
use sequential::Sequential;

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
    /// FAST + ORB + ratio-tested matches + RANSAC similarity (boxmot's `orb`), [`orb::Orb`].
    Orb,
    /// ORB matches filtered by local affine consistency (AdaLAM), then a RANSAC homography
    /// (DC-MOT), [`orb::Orb`] with [`adalam`].
    #[serde(rename = "orb_adalam")]
    #[value(name = "orb_adalam")]
    OrbAdalam,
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
    let orb = |filter| {
        Box::new(Sequential::new(orb::Orb::new(
            orb::OrbParams::default(),
            filter,
        )))
    };
    match method {
        GmcMethod::None => Box::new(NoMotion),
        GmcMethod::Ecc => Box::new(Sequential::new(ecc::Ecc::new(ecc::EccParams::default()))),
        GmcMethod::SparseOptFlow => Box::new(Sequential::new(sparse_flow::SparseFlow::new(
            sparse_flow::SparseFlowParams::default(),
        ))),
        GmcMethod::Orb => orb(orb::MatchFilter::RatioSimilarity),
        GmcMethod::OrbAdalam => orb(orb::MatchFilter::Adalam(adalam::AdalamParams::default())),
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
        render(seed, w, h, shift, theta, 0)
    }

    /// The same kind of scene with hard-edged squares on it: corners for FAST, which smooth
    /// blobs lack.
    pub(crate) fn edged_scene_frame(
        seed: u64,
        w: u32,
        h: u32,
        shift: (f64, f64),
        theta: f64,
    ) -> Frame {
        render(seed, w, h, shift, theta, 60)
    }

    fn render(seed: u64, w: u32, h: u32, shift: (f64, f64), theta: f64, squares: usize) -> Frame {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut spot = |size: std::ops::Range<f64>, amplitude: f64| {
            (
                rng.random_range(-50.0..w as f64 + 50.0),
                rng.random_range(-50.0..h as f64 + 50.0),
                rng.random_range(size),
                rng.random_range(-amplitude..amplitude),
            )
        };
        let blobs: Vec<(f64, f64, f64, f64)> = (0..40).map(|_| spot(6.0..30.0, 60.0)).collect();
        let boxes: Vec<(f64, f64, f64, f64)> =
            (0..squares).map(|_| spot(4.0..12.0, 70.0)).collect();
        let (s, c) = theta.sin_cos();
        let mut px = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                // This frame's pixel (x, y) shows the scene point W^-1 (x, y).
                let (dx, dy) = (x as f64 - shift.0, y as f64 - shift.1);
                let (sx, sy) = (c * dx + s * dy, -s * dx + c * dy);
                let smooth: f64 = blobs
                    .iter()
                    .map(|&(bx, by, r, a)| {
                        a * (-((sx - bx).powi(2) + (sy - by).powi(2)) / (2.0 * r * r)).exp()
                    })
                    .sum();
                let edged: f64 = boxes
                    .iter()
                    .filter(|&&(bx, by, r, _)| (sx - bx).abs() < r && (sy - by).abs() < r)
                    .map(|b| b.3)
                    .sum();
                px.push((128.0 + smooth + edged).clamp(0.0, 255.0) as u8);
            }
        }
        Frame::new(0, w, h, Pixels::Gray8(px)).unwrap()
    }

    /// Mean distance of the four frame corners mapped by `m` and by the true motion.
    pub(crate) fn corner_error(
        m: &super::Affine,
        shift: (f64, f64),
        theta: f64,
        w: f64,
        h: f64,
    ) -> f64 {
        let (s, c) = theta.sin_cos();
        [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
            .iter()
            .map(|&(x, y)| {
                let want = (c * x - s * y + shift.0, s * x + c * y + shift.1);
                let got = super::robust::apply(m, (x, y));
                (got.0 - want.0).hypot(got.1 - want.1)
            })
            .sum::<f64>()
            / 4.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Pixels};

    /// Frames a client can send (1x1, thin strips, odd sizes, smaller than a feature patch),
    /// with boxes outside them: every estimator answers, none panics.
    #[test]
    fn every_estimator_survives_tiny_and_odd_frames() {
        let methods = [
            GmcMethod::Ecc,
            GmcMethod::SparseOptFlow,
            GmcMethod::Orb,
            GmcMethod::OrbAdalam,
        ];
        let boxes = [
            Detection::new(BBox::from_xywh(-50.0, -50.0, 500.0, 20.0), 0.9, 0),
            Detection::new(BBox::from_xywh(3.0, 2.0, 1.0, 1.0), 0.5, 0),
        ];
        for (w, h) in [(1, 1), (2, 300), (300, 3), (17, 13), (40, 33), (97, 61)] {
            let frame = |seed: u32| {
                let px = (0..w * h)
                    .map(|i| ((i * 37 + seed * 11) % 251) as u8)
                    .collect();
                Frame::new(0, w, h, Pixels::Gray8(px)).unwrap()
            };
            for method in methods {
                let mut gmc = build(method);
                for k in 0..3 {
                    let m = gmc.estimate(Some(&frame(k)), &boxes);
                    assert!(
                        m.is_none_or(|m| m.iter().flatten().all(|v| v.is_finite())),
                        "{method:?} {w}x{h}"
                    );
                }
                assert!(gmc.estimate(None, &boxes).is_none());
            }
        }
    }
}
