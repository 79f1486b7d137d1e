//! BoT-SORT (Aharon et al., "BoT-SORT: Robust Associations Multi-Pedestrian Tracking", 2022),
//! reference `NirAharon/BoT-SORT` `tracker/bot_sort.py`: BYTE association (see [`super::byte`])
//! with the xywh Kalman filter and camera motion compensation applied to the predicted tracks
//! (`gmc_method`, by default the reference's `sparseOptFlow`, [`crate::motion::sparse_flow`]).
//!
//! Appearance (`with_reid`): the pipeline embeds the high-score detections (`[appearance]`
//! `embedder`), tracks keep an EMA of their matches' vectors, and
//! the high-score and unconfirmed associations fuse the cosine distance with IoU as the
//! reference does, gated by `proximity_thresh` (IoU distance) and `appearance_thresh`
//! ([`super::byte::AppearanceGate`]). Off by default, as in the reference.

use super::byte::{AppearanceGate, ByteTracker, ByteVariant, byte_config};
use super::cost::Similarity;
use super::kalman::{BoxModel, Nsa};
use crate::motion::GmcMethod;

byte_config! {
    /// `[botsort]` in the config; defaults are the reference's `tools/track.py` arguments.
    pub struct BotSortConfig {
        pub gmc_method: GmcMethod,
        pub output_unconfirmed: bool,
        pub with_reid: bool,
        pub proximity_thresh: f64,
        pub appearance_thresh: f64,
    }
    variant(|c| ByteVariant {
        similarity: Similarity::Iou,
        model: BoxModel::Xywh,
        nsa: Nsa::Off,
        output_unconfirmed: c.output_unconfirmed,
        appearance: c.with_reid.then_some(AppearanceGate {
            proximity_thresh: c.proximity_thresh,
            appearance_thresh: c.appearance_thresh,
        }),
    })
}

/// BoT-SORT for one stream of `frame_rate` fps (the config's `frame_rate` when unknown). Its
/// camera-motion compensation (`gmc_method`) runs in the pipeline, which warps the tracks by
/// the result through [`crate::track::FrameContext::camera_motion`].
pub fn new(config: &BotSortConfig, frame_rate: Option<f64>) -> ByteTracker {
    ByteTracker::new(config.params(frame_rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::appearance::Embedding;
    use crate::config::Config;
    use crate::track::sort::tests::{CTX, crossing, det, id_near};
    use crate::track::{FrameContext, TrackState};

    fn tracker(sets: &[&str]) -> ByteTracker {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        new(&Config::load(None, &sets).unwrap().botsort, None)
    }

    #[test]
    fn reports_unconfirmed_tracks_like_the_reference_unless_told_not_to() {
        let mut t = tracker(&[]);
        t.step(&CTX, &[det(0.0, 0.0, 0.9)]);
        let out = t.step(&CTX, &[det(1.0, 0.0, 0.9), det(300.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 2);
        assert_eq!(out.tracks[1].state, TrackState::Tentative);
        let mut t = tracker(&["botsort.output_unconfirmed=false"]);
        t.step(&CTX, &[det(0.0, 0.0, 0.9)]);
        let out = t.step(&CTX, &[det(1.0, 0.0, 0.9), det(300.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
    }

    #[test]
    fn new_tracks_need_new_track_thresh_and_low_scores_rescue() {
        let mut t = tracker(&[]);
        // 0.65: a high detection (> 0.6) but below new_track_thresh (0.7): no track.
        assert!(t.step(&CTX, &[det(0.0, 0.0, 0.65)]).tracks.is_empty());
        for f in 0..5 {
            t.step(&CTX, &[det(3.0 * f as f64, 0.0, 0.9)]);
        }
        let out = t.step(&CTX, &[det(15.0, 0.0, 0.2)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.tracks[0].score, 0.2);
    }

    #[test]
    fn crossing_objects_keep_their_ids() {
        let mut t = tracker(&[]);
        for f in 0..40 {
            let out = t.step(&CTX, &crossing(f));
            let a = id_near(&out, 10.0 + 6.0 * f as f64, 100.0);
            let b = id_near(&out, 250.0 - 6.0 * f as f64, 115.0);
            assert_eq!((a, b), (Some(1), Some(2)), "frame {f}");
        }
    }

    #[test]
    fn the_default_compensation_is_the_references_sparse_optical_flow() {
        let c = Config::defaults();
        assert_eq!(c.botsort.gmc_method, GmcMethod::SparseOptFlow);
        let set = |v: &str| Config::load(None, &[format!("botsort.gmc_method=\"{v}\"")]);
        assert_eq!(set("none").unwrap().botsort.gmc_method, GmcMethod::None);
        assert_eq!(set("ecc").unwrap().botsort.gmc_method, GmcMethod::Ecc);
        assert_eq!(set("orb").unwrap().botsort.gmc_method, GmcMethod::Orb);
        assert_eq!(
            set("orb_adalam").unwrap().botsort.gmc_method,
            GmcMethod::OrbAdalam
        );
    }

    #[test]
    fn unknown_gmc_method_is_a_config_error() {
        let err = Config::load(None, &["botsort.gmc_method=\"lightglue\"".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("gmc_method") && err.contains("none"), "{err}");
    }

    /// Two overlapping objects whose detections come out swapped by 1.5 px: IoU alone hands
    /// each track the other's detection, appearance gives each its own.
    fn swap_by(with_reid: bool) -> (f64, f64) {
        let mut t = tracker(&[&format!("botsort.with_reid={with_reid}")]);
        let (a, b): (Embedding, Embedding) = (vec![1.0, 0.0], vec![0.0, 1.0]);
        let steady = [a.clone(), b.clone()];
        for _ in 0..3 {
            let ctx = FrameContext {
                embeddings: Some(&steady),
                ..CTX
            };
            t.step(&ctx, &[det(0.0, 0.0, 0.9), det(2.0, 0.0, 0.9)]);
        }
        // The detection at 0.5 looks like b, the one at 1.5 like a.
        let swapped = [b, a];
        let ctx = FrameContext {
            embeddings: Some(&swapped),
            ..CTX
        };
        let out = t.step(&ctx, &[det(0.5, 0.0, 0.9), det(1.5, 0.0, 0.9)]);
        let x = |id| out.tracks.iter().find(|t| t.id == id).unwrap().bbox.x;
        (x(1), x(2))
    }

    #[test]
    fn appearance_keeps_ids_where_iou_alone_would_swap_them() {
        let (a, b) = swap_by(false);
        assert!(a < b, "IoU: track 1 takes the nearer box ({a} vs {b})");
        let (a, b) = swap_by(true);
        assert!(
            a > b,
            "appearance: track 1 takes its look-alike ({a} vs {b})"
        );
        let err = Config::load(
            None,
            &[
                "botsort.with_reid=true".into(),
                "botsort.appearance_thresh=2.0".into(),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("appearance_thresh"), "{err}");
    }
}
