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
use crate::motion::Affine;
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

    /// Advances the filter one frame (per `predict_without_candidates`), moves it with the
    /// camera (`camera_motion`, previous frame to this one), and suspends a track that has gone
    /// `max_predict_frames` without a measurement.
    fn predict(&mut self, have_candidates: bool, camera_motion: Option<&Affine>) -> Option<BBox> {
        let track = self.track.as_mut()?;
        // The camera moved whether or not the filter advances.
        if let Some(m) = camera_motion {
            track.filter.warp(m);
        }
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
        let predicted = self.predict(!candidates.is_empty(), ctx.camera_motion.as_ref());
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
mod tests;
