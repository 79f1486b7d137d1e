//! MDTC: detect-verify-track of one target (Cao et al., "Anti-UAV Target Tracking with Motion
//! Association Integration", Electronics 2026).
//!
//! Per frame, as the paper: data filter (theta_d) -> Kalman motion association with IoU levels
//! (sigma_m, sigma_l) -> NCC verification (tau_R) -> explicit absent. The paper's "position
//! repository" serves one purpose, the last reliable box that the Kalman prediction starts from;
//! here the track's filter holds it. Beyond the paper, each
//! behind its own key (all off in `config/mdtc-paper.toml`):
//! - confirmation of new tracks (`confirm_frames`), the class veto, NCC-backed coasting;
//! - track ownership (`motion_gate`, `switch_frames`): while a track exists, a confident box far
//!   from its prediction is a challenger, which replaces the track only once it persists;
//! - track-level class evidence (`class_evidence`, [`evidence`]): the target is reported only
//!   while the track's drone-vs-rest log-odds reach `evidence_thresh`.

mod config;
pub mod evidence;

pub use self::config::{MdtcConfig, VerifiedOutput, VerifyAgainst};
use self::evidence::{ClassEvidence, frame_evidence, rival_score};
use super::kalman::XysrFilter;
use super::{FrameContext, TargetResult, TargetState, Tracker, TrackerError, TrackerOutput};
use crate::core::{BBox, ClassId, Detection, Frame};
use crate::verify::ncc::{self, Patch};

/// The motion track behind the target: the filter, the appearance kept from its last
/// reliable (confirmed) box, and its class evidence.
struct MotionTrack {
    filter: XysrFilter,
    /// Patch under the last reliable box, cut from that box's own frame.
    reference: Option<Patch>,
    /// Frames since the filter last took a measurement.
    frames_unmatched: u32,
    /// Consecutive frames output from the prediction alone (coasting improvement).
    coasted: u32,
    /// Consecutive frames without a confident candidate in the motion gate (ownership).
    unsupported: u32,
    /// Decayed sum of the best confident in-gate score per frame (0 for a frame without one).
    support: f64,
    evidence: ClassEvidence,
}

impl MotionTrack {
    fn start(bbox: &BBox, reference: Option<Patch>, evidence: ClassEvidence) -> Self {
        Self {
            filter: XysrFilter::new(bbox),
            reference,
            frames_unmatched: 0,
            coasted: 0,
            unsupported: 0,
            support: 0.0,
            evidence,
        }
    }

    fn measured(&mut self, bbox: &BBox) {
        self.filter.update(bbox);
        self.frames_unmatched = 0;
        self.coasted = 0;
    }
}

/// A not yet reported new target (only when `confirm_frames` > 1).
struct Tentative {
    bbox: BBox,
    hits: u32,
}

/// A confident candidate outside the track's motion gate, waiting to replace the track.
struct Challenger {
    bbox: BBox,
    hits: u32,
    /// Decayed sum of its scores, as the track's `support`.
    support: f64,
    evidence: ClassEvidence,
}

/// Maps class names (case-insensitive) to the detector's class ids; an unknown name is an error.
pub fn resolve_classes(
    names: &[String],
    class_names: &[String],
) -> Result<Vec<ClassId>, TrackerError> {
    names
        .iter()
        .map(|name| {
            class_names
                .iter()
                .position(|c| c.eq_ignore_ascii_case(name))
                .map(|i| i as ClassId)
                .ok_or_else(|| {
                    TrackerError::Config(format!(
                        "target_classes: the detector has no class `{name}` (it has: {})",
                        class_names.join(", ")
                    ))
                })
        })
        .collect()
}

/// The highest-scoring of `dets`.
fn best<'d>(dets: impl IntoIterator<Item = &'d Detection>) -> Option<&'d Detection> {
    dets.into_iter()
        .fold(None, |acc: Option<&Detection>, d| match acc {
            Some(b) if b.score >= d.score => acc,
            _ => Some(d),
        })
}

/// MDTC for one stream.
pub struct Mdtc {
    config: MdtcConfig,
    target_ids: Vec<ClassId>,
    track: Option<MotionTrack>,
    tentative: Option<Tentative>,
    challenger: Option<Challenger>,
}

impl Mdtc {
    /// `class_names` are the detector's; every `target_classes` entry must be among them.
    pub fn new(config: MdtcConfig, class_names: &[String]) -> Result<Self, TrackerError> {
        let target_ids = resolve_classes(&config.target_classes, class_names)?;
        Ok(Self {
            config,
            target_ids,
            track: None,
            tentative: None,
            challenger: None,
        })
    }

    /// The current track's class evidence (log-odds), when there is a track.
    pub fn evidence(&self) -> Option<f64> {
        self.track.as_ref().map(|t| t.evidence.log_odds())
    }

    /// Step 1, data filter: target-class boxes above the candidate floor, minus those another
    /// class claims more strongly on the same box when `class_veto_iou` is set.
    fn candidates<'d>(&self, detections: &'d [Detection]) -> Vec<&'d Detection> {
        let is_target = |d: &Detection| self.target_ids.contains(&d.class);
        detections
            .iter()
            .filter(|d| {
                is_target(d) && d.score >= self.config.candidate_min_score && d.bbox.is_valid()
            })
            .filter(|d| {
                self.config.class_veto_iou <= 0.0
                    || !detections.iter().any(|o| {
                        !is_target(o)
                            && o.score > d.score
                            && o.bbox.iou(&d.bbox) >= self.config.class_veto_iou
                    })
            })
            .collect()
    }

    /// The evidence `det` adds: its target score against the strongest other class on its box.
    /// A box below theta_d can keep a track alive but never make it more drone-like: otherwise
    /// a bird that the detector calls "drone" at 0.1 (and nothing else) would build evidence
    /// from boxes too weak to start a track.
    fn evidence_of(&self, det: &Detection, detections: &[Detection]) -> f64 {
        let rival = rival_score(&det.bbox, detections, &self.target_ids);
        let e = frame_evidence(det.score, rival, self.config.candidate_min_score);
        if det.score < self.config.det_thresh {
            e.min(0.0)
        } else {
            e
        }
    }

    /// Adds `det` (just matched to the track) to the track's class evidence.
    fn observe(&mut self, det: &Detection, detections: &[Detection]) {
        let e = self.evidence_of(det, detections);
        let decay = self.config.evidence_decay;
        if let Some(track) = self.track.as_mut() {
            track.evidence.observe(e, decay);
        }
    }

    /// A confirmed detection: update or start the track, refresh the appearance reference.
    fn confirm(
        &mut self,
        det: &Detection,
        detections: &[Detection],
        frame: Option<&Frame>,
    ) -> TargetResult {
        let reference = frame.and_then(|f| Patch::extract(f.gray(), &det.bbox));
        if self.track.is_none() && !self.tentative_passes(&det.bbox) {
            return TargetResult::absent();
        }
        match &mut self.track {
            Some(track) => {
                track.measured(&det.bbox);
                if reference.is_some() {
                    track.reference = reference;
                }
            }
            None => {
                self.track = Some(MotionTrack::start(
                    &det.bbox,
                    reference,
                    ClassEvidence::new(),
                ));
            }
        }
        self.observe(det, detections);
        result(TargetState::Confirmed, det.bbox, det, None)
    }

    /// Counts consecutive overlapping confirmations of a new target; true once there are
    /// `confirm_frames` of them (at once with the paper's 1).
    fn tentative_passes(&mut self, bbox: &BBox) -> bool {
        let hits = match &self.tentative {
            Some(t) if t.bbox.iou(bbox) > 0.0 => t.hits + 1,
            _ => 1,
        };
        if hits >= self.config.confirm_frames {
            self.tentative = None;
            true
        } else {
            self.tentative = Some(Tentative { bbox: *bbox, hits });
            false
        }
    }

    /// Whether `bbox` is inside the motion gate around `pred`.
    fn in_gate(&self, pred: &BBox, bbox: &BBox) -> bool {
        let [px, py] = pred.centre();
        let [bx, by] = bbox.centre();
        let radius = self.config.motion_gate * pred.w.max(pred.h);
        (self.config.sigma_l > 0.0 && pred.iou(bbox) >= self.config.sigma_l)
            || (px - bx).hypot(py - by) <= radius
    }

    /// Track ownership: confident candidates outside the gate challenge the track. The one that
    /// continues the current challenger (overlaps it or lies in its gate) keeps its count, else
    /// the best starts a new challenger. One that has persisted `switch_frames` frames becomes
    /// the track (returned as this frame's result) when the track has had no confident support
    /// of its own for `switch_frames` frames (`owner_lost`), or when the challenger's support
    /// (the decayed sum of its scores) exceeds the track's: a clutter spot that has waited all
    /// along at 0.3 does not take a 0.45 drone that looks like a bird for a frame or two, and a
    /// drone seen at 0.5 wins back a target that a 0.3 spot took. A track whose class evidence is
    /// too weak to be reported owns nothing: a challenger then takes over at once.
    fn challenge(
        &mut self,
        outside: &[&Detection],
        owner_lost: bool,
        detections: &[Detection],
        frame: Option<&Frame>,
    ) -> Option<TargetResult> {
        let previous = self.challenger.take();
        let continued = previous.as_ref().and_then(|c| {
            best(
                outside
                    .iter()
                    .copied()
                    .filter(|d| c.bbox.iou(&d.bbox) > 0.0 || self.in_gate(&c.bbox, &d.bbox)),
            )
        });
        let decay = self.config.evidence_decay;
        let (det, hits, support, mut evidence) = match (continued, previous) {
            (Some(d), Some(c)) => (d, c.hits + 1, c.support, c.evidence),
            _ => (best(outside.iter().copied())?, 1, 0.0, ClassEvidence::new()),
        };
        let support = decay * support + f64::from(det.score);
        evidence.observe(self.evidence_of(det, detections), decay);
        let owner_hidden = self.config.class_evidence
            && self
                .track
                .as_ref()
                .is_some_and(|t| t.evidence.log_odds() < self.config.evidence_thresh);
        let stronger = owner_lost || self.track.as_ref().is_some_and(|t| support > t.support);
        if !owner_hidden && (hits < self.config.switch_frames || !stronger) {
            self.challenger = Some(Challenger {
                bbox: det.bbox,
                hits,
                support,
                evidence,
            });
            return None;
        }
        let reference = frame.and_then(|f| Patch::extract(f.gray(), &det.bbox));
        let mut track = MotionTrack::start(&det.bbox, reference, evidence);
        track.support = support;
        self.track = Some(track);
        self.tentative = None;
        Some(result(TargetState::Confirmed, det.bbox, det, None))
    }

    /// Steps 2-3 for a frame whose best candidate is below theta_d (or, with a motion gate,
    /// outside it).
    fn associate(
        &mut self,
        candidates: &[&Detection],
        detections: &[Detection],
        predicted: Option<BBox>,
        frame: Option<&Frame>,
    ) -> TargetResult {
        let (Some(track), Some(pred)) = (self.track.as_mut(), predicted) else {
            return TargetResult::absent();
        };
        let best = candidates.iter().map(|d| (pred.iou(&d.bbox), *d)).fold(
            None,
            |acc: Option<(f64, &Detection)>, (iou, d)| match acc {
                Some((best, _)) if best >= iou => acc,
                _ => Some((iou, d)),
            },
        );
        let Some((iou, det)) = best else {
            return self.coast(pred, frame);
        };
        if iou >= self.config.sigma_m {
            track.measured(&det.bbox);
            self.observe(det, detections);
            return result(TargetState::Associated, det.bbox, det, None);
        }
        if iou < self.config.sigma_l {
            return self.coast(pred, frame);
        }
        // Medium IoU: appearance decides.
        let ncc = frame.and_then(|f| {
            let reference = match self.config.verify_against {
                VerifyAgainst::Reference => track.reference.clone(),
                VerifyAgainst::Predicted => Patch::extract(f.gray(), &pred),
            }?;
            ncc::verify(&reference, f.gray(), &det.bbox)
        });
        if ncc.is_some_and(|v| v >= self.config.ncc_thresh) {
            // The filter always takes the candidate as its measurement; only the reported box
            // follows `verified_output`.
            track.measured(&det.bbox);
            self.observe(det, detections);
            let out = match self.config.verified_output {
                VerifiedOutput::Candidate => det.bbox,
                VerifiedOutput::Predicted => pred,
            };
            return result(TargetState::Verified, out, det, ncc);
        }
        // Verification failed: suspend until a confident detection starts a new track.
        self.track = None;
        TargetResult {
            ncc,
            ..TargetResult::absent()
        }
    }

    /// No acceptable candidate. Paper: absent. With `coast_frames` > 0 the prediction is
    /// reported while its patch still matches the reference appearance.
    fn coast(&mut self, pred: BBox, frame: Option<&Frame>) -> TargetResult {
        let Some(track) = self.track.as_mut() else {
            return TargetResult::absent();
        };
        if track.coasted >= self.config.coast_frames {
            return TargetResult::absent();
        }
        let ncc = match (frame, &track.reference) {
            (Some(f), Some(reference)) => ncc::verify(reference, f.gray(), &pred),
            _ => None,
        };
        if ncc.is_some_and(|v| v >= self.config.ncc_thresh) {
            track.coasted += 1;
            TargetResult {
                bbox: Some(pred),
                state: TargetState::Coasted,
                score: None,
                class: None,
                ncc,
            }
        } else {
            TargetResult {
                ncc,
                ..TargetResult::absent()
            }
        }
    }

    /// Advances the filter one frame (per `predict_without_candidates`) and suspends a track
    /// that has gone `max_predict_frames` without a measurement.
    fn predict(&mut self, have_candidates: bool) -> Option<BBox> {
        let track = self.track.as_mut()?;
        if !have_candidates && !self.config.predict_without_candidates {
            return track.filter.bbox();
        }
        track.frames_unmatched += 1;
        let limit = self.config.max_predict_frames;
        let predicted = track.filter.predict();
        if predicted.is_none() || (limit > 0 && track.frames_unmatched > limit) {
            self.track = None;
            return None;
        }
        predicted
    }

    /// The paper's step: the best confident candidate is the target, else association.
    fn step_any_confident(
        &mut self,
        candidates: &[&Detection],
        detections: &[Detection],
        predicted: Option<BBox>,
        frame: Option<&Frame>,
    ) -> TargetResult {
        match best(candidates.iter().copied()) {
            Some(det) if det.score >= self.config.det_thresh => {
                self.confirm(det, detections, frame)
            }
            _ => {
                if self.track.is_none() {
                    // A confident detection is needed to start; a broken run of them restarts.
                    self.tentative = None;
                }
                self.associate(candidates, detections, predicted, frame)
            }
        }
    }

    /// With a track and a motion gate: confident candidates inside the gate confirm it, the best
    /// one outside challenges it, and the rest goes to association.
    fn step_owned(
        &mut self,
        candidates: &[&Detection],
        detections: &[Detection],
        pred: BBox,
        frame: Option<&Frame>,
    ) -> TargetResult {
        let confident = candidates
            .iter()
            .copied()
            .filter(|d| d.score >= self.config.det_thresh);
        let (inside, outside): (Vec<&Detection>, Vec<&Detection>) =
            confident.partition(|d| self.in_gate(&pred, &d.bbox));
        let decay = self.config.evidence_decay;
        let owner_lost = self.track.as_mut().is_some_and(|t| {
            let score = best(inside.iter().copied()).map_or(0.0, |d| f64::from(d.score));
            t.support = decay * t.support + score;
            t.unsupported = if inside.is_empty() {
                t.unsupported + 1
            } else {
                0
            };
            t.unsupported >= self.config.switch_frames
        });
        if let Some(took_over) = self.challenge(&outside, owner_lost, detections, frame) {
            return took_over;
        }
        match best(inside) {
            Some(det) => self.confirm(det, detections, frame),
            None => self.associate(candidates, detections, Some(pred), frame),
        }
    }
}

fn result(state: TargetState, bbox: BBox, det: &Detection, ncc: Option<f64>) -> TargetResult {
    TargetResult {
        bbox: Some(bbox),
        state,
        score: Some(det.score),
        class: Some(det.class),
        ncc,
    }
}

impl Tracker for Mdtc {
    fn update(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput {
        let candidates = self.candidates(detections);
        let predicted = self.predict(!candidates.is_empty());
        let owned = self.config.motion_gate > 0.0 && self.track.is_some();
        let out = match predicted {
            Some(pred) if owned => self.step_owned(&candidates, detections, pred, ctx.frame),
            _ => {
                self.challenger = None;
                self.step_any_confident(&candidates, detections, predicted, ctx.frame)
            }
        };
        // Class evidence decides whether the track's answer is reported at all.
        let doubtful = self.config.class_evidence
            && self
                .track
                .as_ref()
                .is_some_and(|t| t.evidence.log_odds() < self.config.evidence_thresh);
        let out = if doubtful {
            TargetResult {
                ncc: out.ncc,
                ..TargetResult::absent()
            }
        } else {
            out
        };
        TrackerOutput::Single(out)
    }

    fn needs_pixels(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::core::Pixels;

    const W: u32 = 96;
    const H: u32 = 64;

    fn names() -> Vec<String> {
        ["drone", "bird"].map(String::from).to_vec()
    }

    /// MDTC as the paper has it (config/mdtc-paper.toml), with `sets` on top.
    fn mdtc(sets: &[&str]) -> Mdtc {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/mdtc-paper.toml");
        Mdtc::new(Config::load(Some(&paper), &sets).unwrap().mdtc, &names()).unwrap()
    }

    /// A dark sky with a warm blob (drone-like) centred in `blob`, and optionally a flat square.
    fn frame(index: u64, blob: Option<BBox>, square: Option<BBox>) -> Frame {
        let mut px = vec![20u8; (W * H) as usize];
        for y in 0..H {
            for x in 0..W {
                let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
                let mut v = 20.0 + 0.1 * fx;
                if let Some(b) = blob {
                    let [cx, cy] = b.centre();
                    let d2 = ((fx - cx) / (b.w / 3.0)).powi(2) + ((fy - cy) / (b.h / 3.0)).powi(2);
                    v += 200.0 * (-d2 / 2.0).exp();
                }
                if let Some(s) = square {
                    let [x1, y1, x2, y2] = s.xyxy();
                    // A checkerboard: nothing like a blob.
                    if fx >= x1 && fx < x2 && fy >= y1 && fy < y2 && (x / 2 + y / 2) % 2 == 0 {
                        v = 230.0;
                    }
                }
                px[(y * W + x) as usize] = v.min(255.0) as u8;
            }
        }
        Frame::new(index, W, H, Pixels::Gray8(px)).unwrap()
    }

    fn det(x: f64, y: f64, score: f32, class: ClassId) -> Detection {
        Detection::new(BBox::from_xywh(x, y, 12.0, 10.0), score, class)
    }

    fn step(t: &mut Mdtc, f: &Frame, dets: &[Detection]) -> TargetResult {
        let TrackerOutput::Single(r) = t.update(&FrameContext::from_frame(f), dets) else {
            panic!("single-target output")
        };
        r
    }

    /// Three confident frames moving +2 px/frame in x, so the filter has a velocity.
    fn warm_up(t: &mut Mdtc) {
        for i in 0..3u64 {
            let d = det(20.0 + 2.0 * i as f64, 20.0, 0.9, 0);
            let r = step(t, &frame(i, Some(d.bbox), None), &[d]);
            assert_eq!(r.state, TargetState::Confirmed);
            assert_eq!(r.bbox, Some(d.bbox));
        }
    }

    #[test]
    fn confident_detection_is_confirmed_and_non_targets_are_not_candidates() {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        // Non-target classes and sub-floor scores are not candidates.
        let r = step(
            &mut t,
            &frame(3, None, None),
            &[det(26.0, 20.0, 0.9, 1), det(26.0, 20.0, 0.04, 0)],
        );
        assert_eq!(r.state, TargetState::Absent);
    }

    #[test]
    fn high_iou_low_score_is_associated() {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        let d = det(26.0, 20.0, 0.1, 0); // where the filter predicts: IoU ~ 1
        let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Associated);
        assert_eq!(r.bbox, Some(d.bbox));
        assert_eq!(r.ncc, None);
    }

    #[test]
    fn medium_iou_passes_ncc_when_it_looks_like_the_target() {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        // Shifted 8 px from the prediction (x=26): IoU = 4*10 / (2*120 - 40) = 0.2.
        let d = det(34.0, 20.0, 0.1, 0);
        let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Verified, "ncc {:?}", r.ncc);
        assert!(r.ncc.unwrap() >= 0.7);
        assert_eq!(r.bbox, Some(d.bbox));
    }

    #[test]
    fn medium_iou_fails_ncc_then_suspends_until_a_confident_detection() {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        let decoy = det(34.0, 20.0, 0.1, 0);
        let r = step(&mut t, &frame(3, None, Some(decoy.bbox)), &[decoy]);
        assert_eq!(r.state, TargetState::Absent);
        assert!(r.ncc.unwrap() < 0.7);
        // Suspended: even a perfectly placed low-score candidate is not associated.
        let d = det(28.0, 20.0, 0.2, 0);
        let r = step(&mut t, &frame(4, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Absent);
        // Re-acquisition: a confident detection starts a new track anywhere.
        let d = det(60.0, 40.0, 0.8, 0);
        let r = step(&mut t, &frame(5, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Confirmed);
        let d2 = det(60.0, 40.0, 0.1, 0);
        let r = step(&mut t, &frame(6, Some(d2.bbox), None), &[d2]);
        assert_eq!(r.state, TargetState::Associated);
    }

    #[test]
    fn low_iou_or_no_candidates_is_absent_but_track_survives() {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        let far = det(70.0, 45.0, 0.2, 0);
        assert_eq!(
            step(&mut t, &frame(3, Some(far.bbox), None), &[far]).state,
            TargetState::Absent
        );
        assert_eq!(
            step(&mut t, &frame(4, None, None), &[]).state,
            TargetState::Absent
        );
        // The filter kept predicting (+2 px/frame): x = 24 + 3 * 2 = 30 at frame 5.
        let d = det(30.0, 20.0, 0.1, 0);
        assert_eq!(
            step(&mut t, &frame(5, Some(d.bbox), None), &[d]).state,
            TargetState::Associated
        );
    }

    #[test]
    fn no_track_yet_is_absent() {
        let mut t = mdtc(&[]);
        let d = det(30.0, 20.0, 0.2, 0);
        assert_eq!(
            step(&mut t, &frame(0, Some(d.bbox), None), &[d]).state,
            TargetState::Absent
        );
        assert_eq!(
            step(&mut t, &frame(1, None, None), &[]),
            TargetResult::absent()
        );
    }

    #[test]
    fn filter_waits_without_candidates_when_configured() {
        let mut t = mdtc(&["mdtc.predict_without_candidates=false"]);
        warm_up(&mut t);
        for i in 3..6 {
            step(&mut t, &frame(i, None, None), &[]);
        }
        // Frozen for three frames, then one step ahead of the last update: x = 24 + 2 = 26.
        let d = det(26.0, 20.0, 0.1, 0);
        assert_eq!(
            step(&mut t, &frame(6, Some(d.bbox), None), &[d]).state,
            TargetState::Associated
        );
    }

    #[test]
    fn max_predict_frames_suspends() {
        let mut t = mdtc(&["mdtc.max_predict_frames=2"]);
        warm_up(&mut t);
        step(&mut t, &frame(3, None, None), &[]);
        step(&mut t, &frame(4, None, None), &[]);
        let d = det(30.0, 20.0, 0.1, 0);
        assert_eq!(
            step(&mut t, &frame(5, Some(d.bbox), None), &[d]).state,
            TargetState::Absent
        );
    }

    #[test]
    fn verified_output_can_be_the_prediction() {
        let mut t = mdtc(&["mdtc.verified_output=\"predicted\""]);
        warm_up(&mut t);
        let d = det(34.0, 20.0, 0.1, 0);
        let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Verified);
        assert!((r.bbox.unwrap().x - 26.0).abs() < 0.5, "{:?}", r.bbox);
    }

    #[test]
    fn confirmation_delays_a_new_track() {
        let mut t = mdtc(&["mdtc.confirm_frames=3"]);
        let states: Vec<_> = (0..4u64)
            .map(|i| {
                let d = det(20.0 + i as f64, 20.0, 0.9, 0);
                step(&mut t, &frame(i, Some(d.bbox), None), &[d]).state
            })
            .collect();
        use TargetState::*;
        assert_eq!(states, vec![Absent, Absent, Confirmed, Confirmed]);
        // A one-frame false alarm never reaches the output.
        let mut t = mdtc(&["mdtc.confirm_frames=2"]);
        let d = det(20.0, 20.0, 0.9, 0);
        assert_eq!(step(&mut t, &frame(0, None, None), &[d]).state, Absent);
        assert_eq!(step(&mut t, &frame(1, None, None), &[]).state, Absent);
        assert_eq!(step(&mut t, &frame(2, None, None), &[d]).state, Absent);
    }

    #[test]
    fn class_veto_drops_a_box_another_class_claims() {
        let bird_and_drone = [det(20.0, 20.0, 0.4, 0), det(20.5, 20.0, 0.8, 1)];
        let mut t = mdtc(&[]);
        assert_eq!(
            step(&mut t, &frame(0, None, None), &bird_and_drone).state,
            TargetState::Confirmed
        );
        let mut t = mdtc(&["mdtc.class_veto_iou=0.5"]);
        assert_eq!(
            step(&mut t, &frame(0, None, None), &bird_and_drone).state,
            TargetState::Absent
        );
    }

    #[test]
    fn coasting_follows_the_target_through_a_gap() {
        let mut t = mdtc(&["mdtc.coast_frames=2"]);
        warm_up(&mut t);
        // The blob keeps moving but the detector misses it: coast while it still looks right.
        let blob = |i: u64| Some(BBox::from_xywh(20.0 + 2.0 * i as f64, 20.0, 12.0, 10.0));
        assert_eq!(
            step(&mut t, &frame(3, blob(3), None), &[]).state,
            TargetState::Coasted
        );
        assert_eq!(
            step(&mut t, &frame(4, blob(4), None), &[]).state,
            TargetState::Coasted
        );
        assert_eq!(
            step(&mut t, &frame(5, blob(5), None), &[]).state,
            TargetState::Absent,
            "limit"
        );
        // Without the blob there is nothing to coast on.
        let mut t = mdtc(&["mdtc.coast_frames=2"]);
        warm_up(&mut t);
        assert_eq!(
            step(&mut t, &frame(3, None, None), &[]).state,
            TargetState::Absent
        );
    }

    #[test]
    fn paper_lets_any_confident_box_take_over_an_owned_track_waits() {
        // A confident box far from the track (a bird across the frame) for three frames.
        let far = |i: u64| det(70.0, 40.0 + i as f64, 0.8, 0);
        let mut paper = mdtc(&[]);
        warm_up(&mut paper);
        let r = step(&mut paper, &frame(3, None, None), &[far(3)]);
        assert_eq!(
            (r.state, r.bbox),
            (TargetState::Confirmed, Some(far(3).bbox))
        );

        let mut owned = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
        warm_up(&mut owned);
        for i in 3..5 {
            let r = step(&mut owned, &frame(i, None, None), &[far(i)]);
            assert_eq!(
                r.state,
                TargetState::Absent,
                "frame {i}: the challenger waits"
            );
        }
        // The third consecutive frame replaces the track.
        let r = step(&mut owned, &frame(5, None, None), &[far(5)]);
        assert_eq!(
            (r.state, r.bbox),
            (TargetState::Confirmed, Some(far(5).bbox))
        );
        // Now the challenger owns the target: a box at the old place is the far one now.
        let r = step(
            &mut owned,
            &frame(6, None, None),
            &[det(32.0, 20.0, 0.9, 0)],
        );
        assert_eq!(r.state, TargetState::Absent);
    }

    #[test]
    fn a_persistent_challenger_wins_even_when_clutter_outscores_it_now_and_then() {
        let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
        warm_up(&mut t);
        // The real drone sits at (70, 40); clutter elsewhere beats its score every other frame.
        let drone = det(70.0, 40.0, 0.6, 0);
        let states: Vec<TargetState> = (3..6u64)
            .map(|i| {
                let clutter = det(5.0 + 10.0 * i as f64, 50.0, 0.9, 0);
                let dets = if i % 2 == 0 {
                    vec![drone, clutter]
                } else {
                    vec![drone]
                };
                step(&mut t, &frame(i, None, None), &dets).state
            })
            .collect();
        assert_eq!(
            states,
            [
                TargetState::Absent,
                TargetState::Absent,
                TargetState::Confirmed
            ]
        );
    }

    #[test]
    fn two_persistent_objects_do_not_trade_the_target() {
        let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
        warm_up(&mut t);
        // The tracked drone keeps being detected; a static hot spot far away is detected too,
        // a little less confidently.
        for i in 3..40u64 {
            let drone = det(20.0 + 0.5 * i as f64, 20.0, 0.6, 0);
            let spot = det(75.0, 45.0, 0.5, 0);
            let r = step(&mut t, &frame(i, Some(drone.bbox), None), &[drone, spot]);
            assert_eq!(r.bbox, Some(drone.bbox), "frame {i}");
        }
    }

    #[test]
    fn a_clearly_stronger_persistent_object_wins_a_weakly_held_target() {
        let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
        // A clutter spot took the target first and keeps being detected at 0.3.
        let spot = det(75.0, 45.0, 0.3, 0);
        for i in 0..20u64 {
            step(&mut t, &frame(i, None, None), &[spot]);
        }
        // The drone appears elsewhere at 0.6: not at once, but after some frames it owns it.
        let states: Vec<bool> = (20..40u64)
            .map(|i| {
                let drone = det(20.0, 20.0, 0.6, 0);
                step(&mut t, &frame(i, None, None), &[spot, drone]).bbox == Some(drone.bbox)
            })
            .collect();
        assert!(!states[0] && !states[2], "{states:?}");
        assert!(states[15..].iter().all(|&b| b), "{states:?}");
    }

    #[test]
    fn one_weak_frame_of_the_drone_does_not_hand_it_to_waiting_clutter() {
        let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
        warm_up(&mut t);
        let spot = det(75.0, 45.0, 0.3, 0);
        for i in 3..12u64 {
            let drone = det(20.0 + 2.0 * i as f64, 20.0, 0.6, 0);
            // Every third frame the drone's box falls below theta_d (it looks like a bird then).
            let drone = if i % 3 == 0 {
                Detection {
                    score: 0.2,
                    ..drone
                }
            } else {
                drone
            };
            let r = step(&mut t, &frame(i, Some(drone.bbox), None), &[drone, spot]);
            assert_eq!(r.bbox, Some(drone.bbox), "frame {i}");
        }
        // Gone for good: the waiting spot takes over once the track has been unsupported for
        // switch_frames frames.
        let states: Vec<_> = (12..15u64)
            .map(|i| step(&mut t, &frame(i, None, None), &[spot]).bbox)
            .collect();
        assert_eq!(states.last(), Some(&Some(spot.bbox)));
    }

    #[test]
    fn an_owned_track_takes_confident_boxes_in_its_gate_and_ignores_a_far_one() {
        let mut t = mdtc(&["mdtc.motion_gate=2.0"]);
        warm_up(&mut t);
        // The true drone where predicted, and a more confident bird-like box far away.
        let near = det(26.0, 20.0, 0.6, 0);
        let r = step(
            &mut t,
            &frame(3, Some(near.bbox), None),
            &[near, det(75.0, 45.0, 0.95, 0)],
        );
        assert_eq!((r.state, r.bbox), (TargetState::Confirmed, Some(near.bbox)));
        // A challenger that does not persist (it jumps) never takes over.
        for i in 4..10u64 {
            let near = det(20.0 + 2.0 * i as f64, 20.0, 0.6, 0);
            let jumpy = det(if i % 2 == 0 { 75.0 } else { 5.0 }, 50.0, 0.95, 0);
            let r = step(&mut t, &frame(i, Some(near.bbox), None), &[near, jumpy]);
            assert_eq!(r.bbox, Some(near.bbox), "frame {i}");
        }
    }

    #[test]
    fn class_evidence_hides_a_track_the_detector_also_calls_a_bird() {
        let on = ["mdtc.class_evidence=true", "mdtc.evidence_thresh=3.0"];
        let mut t = mdtc(&on);
        // A 0.4 drone box that a 0.6 bird box claims, frame after frame: never reported.
        for i in 0..6u64 {
            let x = 20.0 + 2.0 * i as f64;
            let r = step(
                &mut t,
                &frame(i, None, None),
                &[det(x, 20.0, 0.4, 0), det(x + 0.5, 20.0, 0.6, 1)],
            );
            assert_eq!(r.state, TargetState::Absent, "frame {i}");
        }
        assert!(t.evidence().unwrap() < 0.0);
        // A confident drone nobody else claims is reported from its first box.
        let mut t = mdtc(&on);
        let d = det(20.0, 20.0, 0.8, 0);
        assert_eq!(
            step(&mut t, &frame(0, Some(d.bbox), None), &[d]).state,
            TargetState::Confirmed
        );
        // The paper reports the claimed box as the drone.
        let mut paper = mdtc(&[]);
        let r = step(
            &mut paper,
            &frame(0, None, None),
            &[det(20.0, 20.0, 0.4, 0), det(20.5, 20.0, 0.6, 1)],
        );
        assert_eq!(r.state, TargetState::Confirmed);
    }

    #[test]
    fn low_score_boxes_never_raise_a_track_above_the_evidence_threshold() {
        let mut t = mdtc(&["mdtc.class_evidence=true", "mdtc.evidence_thresh=3.0"]);
        // One confident box (evidence ~2.1 < 3), then the same object at 0.15 frame after frame.
        let first = det(20.0, 20.0, 0.3, 0);
        assert_eq!(
            step(&mut t, &frame(0, None, None), &[first]).state,
            TargetState::Absent
        );
        for i in 1..10u64 {
            let weak = det(20.0 + 0.5 * i as f64, 20.0, 0.15, 0);
            let r = step(&mut t, &frame(i, None, None), &[weak]);
            assert_eq!(r.state, TargetState::Absent, "frame {i}");
        }
        // Confident boxes of it do: the second one in a row reaches the threshold.
        let r = step(&mut t, &frame(10, None, None), &[det(25.0, 20.0, 0.3, 0)]);
        let r2 = step(&mut t, &frame(11, None, None), &[det(25.5, 20.0, 0.3, 0)]);
        assert_eq!(
            (r.state, r2.state),
            (TargetState::Absent, TargetState::Confirmed)
        );
    }

    #[test]
    fn unknown_target_class_is_a_config_error() {
        let mut c = Config::defaults().mdtc;
        c.target_classes = vec!["plane".into()];
        let err = Mdtc::new(c, &names()).err().unwrap().to_string();
        assert!(
            err.contains("plane") && err.contains("drone, bird"),
            "{err}"
        );
    }
}
