//! The detector-only baseline: each frame's best target-class detection at or above theta_d,
//! else absent. No motion model and no memory; it shows what MDTC adds over the detector.

use super::{FrameContext, TargetResult, TargetState, Tracker, TrackerError, TrackerOutput};
use crate::core::{ClassId, Detection};
use crate::track::mdtc::{MdtcConfig, resolve_classes};

pub struct BestDetection {
    target_ids: Vec<ClassId>,
    det_thresh: f32,
}

impl BestDetection {
    /// Uses `target_classes` and `det_thresh` of the `[mdtc]` section, so the two compare at
    /// the same operating point.
    pub fn new(config: &MdtcConfig, class_names: &[String]) -> Result<Self, TrackerError> {
        Ok(Self {
            target_ids: resolve_classes(&config.target_classes, class_names)?,
            det_thresh: config.det_thresh,
        })
    }
}

impl Tracker for BestDetection {
    fn update(&mut self, _ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput {
        let best = detections
            .iter()
            .filter(|d| self.target_ids.contains(&d.class) && d.bbox.is_valid())
            .filter(|d| d.score >= self.det_thresh)
            .fold(None, |acc: Option<&Detection>, d| match acc {
                Some(b) if b.score >= d.score => acc,
                _ => Some(d),
            });
        TrackerOutput::Single(match best {
            Some(d) => TargetResult {
                bbox: Some(d.bbox),
                state: TargetState::Confirmed,
                score: Some(d.score),
                class: Some(d.class),
                ncc: None,
            },
            None => TargetResult::absent(),
        })
    }

    fn needs_pixels(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::core::BBox;

    #[test]
    fn picks_best_target_box_above_threshold() {
        let names = ["drone", "bird"].map(String::from);
        let mut t = BestDetection::new(&Config::defaults().mdtc, &names).unwrap();
        let ctx = FrameContext {
            index: 0,
            width: 10,
            height: 10,
            frame: None,
            timestamp: None,
            dt: None,
            camera_motion: None,
            embeddings: None,
        };
        let b = |x| BBox::from_xywh(x, 0.0, 2.0, 2.0);
        let dets = [
            Detection::new(b(1.0), 0.5, 0),
            Detection::new(b(2.0), 0.9, 1),
            Detection::new(b(3.0), 0.7, 0),
        ];
        let TrackerOutput::Single(r) = t.update(&ctx, &dets) else {
            panic!("single-target output")
        };
        assert_eq!((r.bbox, r.state), (Some(b(3.0)), TargetState::Confirmed));
        let TrackerOutput::Single(r) = t.update(&ctx, &[Detection::new(b(1.0), 0.2, 0)]) else {
            panic!("single-target output")
        };
        assert_eq!(r, TargetResult::absent());
    }
}
