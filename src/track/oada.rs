//! OADA, the association of GLOA (Shi et al.): a high-score stage, then a low-score stage, as in
//! BYTE (see [`super::byte`]), with Distance-IoU (Zheng et al., AAAI 2020) instead of IoU in
//! every stage, so near-miss boxes of small, fast targets still associate by centre distance,
//! and the NSA Kalman filter (measurement noise scaled by `1 - score`, Du et al., GIAOTracker).
//! GLOA's high-score stage compares appearance too (`with_reid`): the pipeline's embedder, fused
//! with the DIoU distance as BoT-SORT fuses it with IoU ([`super::byte::AppearanceGate`]; GLOA
//! does not say how it combines the two).
//!
//! GLOA publishes no reference code or thresholds that we could check, so the thresholds default
//! to ByteTrack's (and are documented as such in `config/default.toml`). GLOA compensates no
//! camera motion; `gmc_method` (off by default) warps the tracks as BoT-SORT's do.

use super::byte::{AppearanceGate, ByteTracker, ByteVariant, byte_config};
use super::cost::Similarity;
use super::kalman::{BoxModel, Nsa};
use crate::motion::GmcMethod;

byte_config! {
    /// `[oada]` in the config.
    pub struct OadaConfig {
        pub gmc_method: GmcMethod,
        pub asso_func: Similarity,
        pub nsa: bool,
        pub with_reid: bool,
        pub proximity_thresh: f64,
        pub appearance_thresh: f64,
    }
    variant(|c| ByteVariant {
        similarity: c.asso_func,
        model: BoxModel::Xyah,
        nsa: if c.nsa { Nsa::Variance } else { Nsa::Off },
        output_unconfirmed: false,
        appearance: c.with_reid.then_some(AppearanceGate {
            proximity_thresh: c.proximity_thresh,
            appearance_thresh: c.appearance_thresh,
        }),
    })
}

/// OADA for one stream of `frame_rate` fps (the config's `frame_rate` when unknown).
pub fn new(config: &OadaConfig, frame_rate: Option<f64>) -> ByteTracker {
    ByteTracker::new(config.params(frame_rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::core::{BBox, Detection};
    use crate::track::sort::tests::{CTX, crossing, det, id_near};

    fn tracker(sets: &[&str]) -> ByteTracker {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        new(&Config::load(None, &sets).unwrap().oada, None)
    }

    #[test]
    fn defaults_use_diou_and_nsa() {
        let p = Config::defaults().oada.params(None);
        assert_eq!((p.similarity, p.nsa), (Similarity::Diou, Nsa::Variance));
        assert!(p.appearance.is_none());
        let c = Config::load(None, &["oada.with_reid=true".into()]).unwrap();
        let gate = c.oada.params(None).appearance.expect("appearance on");
        assert_eq!((gate.proximity_thresh, gate.appearance_thresh), (0.5, 0.25));
        let embedder = crate::track::embedder_for("oada", &c).unwrap();
        assert_eq!(
            embedder.map(|e| e.dim()),
            Some(256),
            "the grey patch by default"
        );
    }

    #[test]
    fn crossing_objects_keep_their_ids_and_low_scores_are_rescued() {
        let mut t = tracker(&[]);
        for f in 0..40 {
            let out = t.step(&CTX, &crossing(f));
            let a = id_near(&out, 10.0 + 6.0 * f as f64, 100.0);
            let b = id_near(&out, 250.0 - 6.0 * f as f64, 115.0);
            assert_eq!((a, b), (Some(1), Some(2)), "frame {f}");
        }
        let mut t = tracker(&[]);
        for f in 0..5 {
            t.step(&CTX, &[det(3.0 * f as f64, 0.0, 0.9)]);
        }
        let out = t.step(&CTX, &[det(15.0, 0.0, 0.3)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.tracks[0].id, 1);
    }

    /// Two candidates overlap the prediction equally (IoU 0.5 each); DIoU prefers the one whose
    /// centre coincides with the prediction's, whatever the detection order.
    #[test]
    fn diou_prefers_the_nearer_centre_at_equal_iou() {
        let b = |x: f64, w: f64| Detection::new(BBox::from_xywh(x, 100.0, w, 20.0), 0.9, 0);
        let (centred, shifted) = (b(90.0, 40.0), b(100.0, 40.0));
        assert_eq!(b(100.0, 20.0).bbox.iou(&centred.bbox), 0.5);
        assert_eq!(b(100.0, 20.0).bbox.iou(&shifted.bbox), 0.5);
        for dets in [[centred, shifted], [shifted, centred]] {
            let mut t = tracker(&[]);
            for _ in 0..5 {
                t.step(&CTX, &[b(100.0, 20.0)]);
            }
            let out = t.step(&CTX, &dets);
            assert_eq!(out.tracks.len(), 1);
            let [cx, _] = out.tracks[0].bbox.centre();
            assert!((cx - 110.0).abs() < 1e-6, "took the centred box: cx {cx}");
        }
    }
}
