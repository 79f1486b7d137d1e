//! `[mdtc]`: the paper's parameters and the improvements beyond it (see config/default.toml for
//! each key, config/mdtc-paper.toml for the paper's exact behaviour).

use serde::{Deserialize, Serialize};

use crate::motion::GmcMethod;

/// What a medium-IoU candidate is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VerifyAgainst {
    /// The patch under the last reliable box, kept from that box's frame.
    Reference,
    /// The current frame's patch under the predicted box.
    Predicted,
}

/// Which box a verified candidate outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VerifiedOutput {
    Candidate,
    Predicted,
}

/// `[mdtc]` in the config; see `config/default.toml` for each key's meaning.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdtcConfig {
    pub target_classes: Vec<String>,
    pub candidate_min_score: f32,
    pub det_thresh: f32,
    pub sigma_m: f64,
    pub sigma_l: f64,
    pub ncc_thresh: f64,
    pub verify_against: VerifyAgainst,
    pub verified_output: VerifiedOutput,
    pub predict_without_candidates: bool,
    pub max_predict_frames: u32,
    pub confirm_frames: u32,
    pub class_veto_iou: f64,
    pub coast_frames: u32,
    /// Track ownership: while a track exists, a confident candidate is the target only inside
    /// this gate around the prediction (centre distance in units of the predicted box's larger
    /// side, or IoU >= sigma_l); 0 = off (the paper: any confident box is the target).
    pub motion_gate: f64,
    /// Consecutive frames a confident candidate outside the gate must persist before it
    /// replaces the track (with `motion_gate` > 0).
    pub switch_frames: u32,
    /// Track-level class evidence: report the target only while its accumulated drone-vs-rest
    /// log-odds reach `evidence_thresh`.
    pub class_evidence: bool,
    /// Weight of the evidence already accumulated when a new box adds its own (0..1; 0 = only
    /// the current box counts); also the memory of the ownership support (`switch_frames`).
    pub evidence_decay: f64,
    pub evidence_thresh: f64,
    /// Camera-motion compensation of the track's prediction (the pipeline estimates it).
    pub gmc_method: GmcMethod,
}

impl MdtcConfig {
    /// Checks ranges; the error names the key.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let unit = |key: &'static str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err((key, format!("{v} is not in [0, 1]")))
            }
        };
        unit("candidate_min_score", self.candidate_min_score as f64)?;
        unit("det_thresh", self.det_thresh as f64)?;
        unit("sigma_m", self.sigma_m)?;
        unit("sigma_l", self.sigma_l)?;
        unit("class_veto_iou", self.class_veto_iou)?;
        unit("evidence_decay", self.evidence_decay)?;
        if !(self.motion_gate.is_finite() && self.motion_gate >= 0.0) {
            return Err(("motion_gate", format!("{} is not >= 0", self.motion_gate)));
        }
        if !self.evidence_thresh.is_finite() {
            return Err(("evidence_thresh", "must be a finite number".into()));
        }
        if self.motion_gate > 0.0 && self.switch_frames == 0 {
            return Err((
                "switch_frames",
                "must be at least 1 with a motion_gate (1 = the next frame)".into(),
            ));
        }
        if !(-1.0..=1.0).contains(&self.ncc_thresh) {
            return Err((
                "ncc_thresh",
                format!("{} is not in [-1, 1]", self.ncc_thresh),
            ));
        }
        if self.sigma_l > self.sigma_m {
            return Err((
                "sigma_l",
                format!("{} is above sigma_m ({})", self.sigma_l, self.sigma_m),
            ));
        }
        if self.candidate_min_score > self.det_thresh {
            return Err(("candidate_min_score", "is above det_thresh".into()));
        }
        if self.confirm_frames == 0 {
            return Err((
                "confirm_frames",
                "must be at least 1 (1 = report at once)".into(),
            ));
        }
        if self.target_classes.is_empty() {
            return Err(("target_classes", "needs at least one class".into()));
        }
        Ok(())
    }
}
