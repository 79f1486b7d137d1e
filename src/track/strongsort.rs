//! StrongSORT (Du et al., "StrongSORT: Make DeepSORT Great Again", IEEE TMM 2023), reference
//! `dyhBUPT/StrongSORT` (`opts.py`, `deep_sort/`), the base of YL-SS: DeepSORT's association
//! (see [`super::deep`]) with
//! - the NSA Kalman filter (measurement std scaled by `1 - score`; gating without it),
//! - an EMA of each track's appearance (`ema_alpha` 0.9, renormalised) instead of raw vectors,
//! - a cost of `mc_lambda` 0.98 appearance + 0.02 Mahalanobis after the chi2inv95(4) gate,
//! - one global assignment instead of the matching cascade (`woC`),
//! - ECC camera-motion compensation (`gmc_method = "ecc"`), run by the pipeline.
//!
//! Appearance is the pipeline's embedder (the grey patch so far), so StrongSORT reads pixels.

use super::deep::{DeepConfig, DeepTracker};

/// StrongSORT for one stream; `[strongsort]` holds the reference's defaults.
pub fn new(config: &DeepConfig) -> DeepTracker {
    DeepTracker::new(config.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::motion::GmcMethod;
    use crate::track::deep::tests::{crossing_keeps_ids, look, step_with};
    use crate::track::sort::tests::det;

    #[test]
    fn crossing_objects_that_look_different_keep_their_ids() {
        crossing_keeps_ids(&mut new(&Config::defaults().strongsort));
    }

    #[test]
    fn defaults_are_the_references() {
        let c = Config::defaults().strongsort;
        assert_eq!(
            (c.max_cos_dist, c.max_iou_dist, c.mc_lambda),
            (0.45, 0.7, 0.98)
        );
        assert_eq!(
            (c.max_age, c.n_init, c.ema_alpha, c.nn_budget),
            (30, 3, 0.9, 1)
        );
        assert_eq!(c.min_conf, 0.6);
        assert!(c.nsa && !c.matching_cascade);
        assert_eq!(c.gmc_method, GmcMethod::Ecc);
    }

    #[test]
    fn a_target_missed_for_frames_is_found_again_by_its_looks() {
        let mut t = new(&Config::defaults().strongsort);
        for f in 0..5 {
            step_with(
                &mut t,
                &[det(100.0 + 2.0 * f as f64, 50.0, 0.9)],
                &[look(2)],
            );
        }
        for _ in 0..4 {
            t.step(&crate::track::sort::tests::CTX, &[]);
        }
        // Back where its motion says, looking the same: the same id, not a new track.
        let out = step_with(&mut t, &[det(118.0, 50.0, 0.9)], &[look(2)]);
        assert_eq!(out.tracks.iter().map(|t| t.id).collect::<Vec<_>>(), vec![1]);
        // Something else at that place is not taken for it after a miss.
        t.step(&crate::track::sort::tests::CTX, &[]);
        let out = step_with(&mut t, &[det(122.0, 50.0, 0.9)], &[look(3)]);
        assert!(out.tracks.is_empty(), "a new, tentative track");
    }
}
