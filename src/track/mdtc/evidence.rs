//! Track-level class evidence. One frame cannot tell a 12-px drone from a bird; a track's
//! history can. Every box matched to the track adds the log-odds of "target class" against the
//! strongest other class the detector put on the same box:
//!
//! `e = logit(s_target) - logit(max(s_other, floor))`, clipped to +-[`MAX_FRAME_EVIDENCE`],
//!
//! where `floor` is the lowest score the detector reports (a class it did not report there scored
//! below it). The track's evidence is `L <- decay * L + e`: a run of confident drone boxes
//! builds it within a frame or two, a bird that the detector keeps calling "bird" as often as
//! "drone" never reaches the threshold, and a track that lived only on low-score boxes stays
//! below it.

use crate::core::{BBox, ClassId, Detection};

/// One box's evidence is bounded, so a single very confident frame cannot outweigh a history.
pub const MAX_FRAME_EVIDENCE: f64 = 4.0;

/// A non-target detection overlapping a target box at least this much claims that box.
pub const CLAIM_IOU: f64 = 0.3;

fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-4, 1.0 - 1e-4);
    (p / (1.0 - p)).ln()
}

/// The evidence one matched box adds.
pub fn frame_evidence(target_score: f32, other_score: Option<f32>, floor: f32) -> f64 {
    let other = other_score.unwrap_or(floor).max(floor);
    (logit(target_score as f64) - logit(other as f64))
        .clamp(-MAX_FRAME_EVIDENCE, MAX_FRAME_EVIDENCE)
}

/// The strongest score of a non-target detection that claims `bbox` (IoU >= [`CLAIM_IOU`]).
pub fn rival_score(bbox: &BBox, detections: &[Detection], targets: &[ClassId]) -> Option<f32> {
    detections
        .iter()
        .filter(|d| !targets.contains(&d.class) && d.bbox.iou(bbox) >= CLAIM_IOU)
        .map(|d| d.score)
        .max_by(f32::total_cmp)
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassEvidence {
    log_odds: f64,
    /// Boxes observed.
    boxes: u32,
}

impl ClassEvidence {
    pub fn new() -> Self {
        Self {
            log_odds: 0.0,
            boxes: 0,
        }
    }

    pub fn observe(&mut self, evidence: f64, decay: f64) {
        self.log_odds = decay * self.log_odds + evidence;
        self.boxes += 1;
    }

    pub fn log_odds(&self) -> f64 {
        self.log_odds
    }

    pub fn boxes(&self) -> u32 {
        self.boxes
    }
}

impl Default for ClassEvidence {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confident_drones_build_evidence_birds_do_not() {
        let floor = 0.05;
        // 0.8 drone, nothing else there: logit(0.8) - logit(0.05) = 1.386 + 2.944.
        assert!(
            (frame_evidence(0.8, None, floor) - 4.0).abs() < 1e-12,
            "clipped"
        );
        assert!((frame_evidence(0.3, None, floor) - (-0.847 + 2.944)).abs() < 1e-3);
        // The same 0.3 drone box that the detector also calls a 0.6 bird counts against.
        assert!(frame_evidence(0.3, Some(0.6), floor) < -1.0);
        // A rival below the floor is the floor.
        assert_eq!(
            frame_evidence(0.3, Some(0.01), floor),
            frame_evidence(0.3, None, floor)
        );

        let mut drone = ClassEvidence::new();
        let mut bird = ClassEvidence::new();
        let mut bird_peak = f64::MIN;
        for t in 0..10 {
            drone.observe(frame_evidence(0.7, None, floor), 0.9);
            assert!(
                drone.log_odds() > 3.0,
                "a confident drone counts from its first box"
            );
            // A bird the detector calls "drone" on one frame in three, "bird" on the others.
            let rival = (t % 3 != 0).then_some(0.6);
            bird.observe(frame_evidence(0.35, rival, floor), 0.9);
            bird_peak = bird_peak.max(bird.log_odds());
        }
        assert!(drone.log_odds() > 20.0, "{drone:?}");
        assert!(bird_peak < 3.0, "{bird_peak}");
        assert_eq!(drone.boxes(), 10);
    }

    #[test]
    fn rivals_are_other_classes_on_the_same_box() {
        let b = BBox::from_xywh(10.0, 10.0, 10.0, 10.0);
        let dets = [
            Detection::new(BBox::from_xywh(10.0, 10.0, 10.0, 10.0), 0.9, 0),
            Detection::new(BBox::from_xywh(11.0, 10.0, 10.0, 10.0), 0.5, 1),
            Detection::new(BBox::from_xywh(60.0, 60.0, 10.0, 10.0), 0.95, 2),
        ];
        assert_eq!(rival_score(&b, &dets, &[0]), Some(0.5));
        assert_eq!(rival_score(&b, &dets[..1], &[0]), None);
    }
}
