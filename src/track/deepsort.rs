//! DeepSORT (Wojke et al., ICIP 2017), reference `nwojke/deep_sort` (`deep_sort_app.py`,
//! `deep_sort/tracker.py`): the matching cascade on appearance (a gallery of each track's last
//! `nn_budget` vectors, nearest-neighbour cosine distance) gated by the Mahalanobis distance of
//! the xyah Kalman filter, then IoU for new and just-missed tracks (see [`super::deep`]). It is
//! DC-MOT's tracker; DC-MOT adds camera-motion compensation (`gmc_method`) and deblurring.
//!
//! Appearance is the pipeline's embedder (the grey patch so far, [`crate::appearance::GreyPatch`]),
//! so DeepSORT reads pixels.

use super::deep::{DeepConfig, DeepTracker};

/// DeepSORT for one stream; `[deepsort]` holds the reference's defaults.
pub fn new(config: &DeepConfig) -> DeepTracker {
    DeepTracker::new(config.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::track::deep::tests::crossing_keeps_ids;

    #[test]
    fn crossing_objects_that_look_different_keep_their_ids() {
        crossing_keeps_ids(&mut new(&Config::defaults().deepsort));
    }

    #[test]
    fn defaults_are_the_references() {
        let c = Config::defaults().deepsort;
        assert_eq!(
            (c.min_conf, c.max_cos_dist, c.max_iou_dist),
            (0.8, 0.2, 0.7)
        );
        assert_eq!((c.max_age, c.n_init, c.nn_budget), (30, 3, 100));
        assert_eq!(
            (c.mc_lambda, c.ema_alpha, c.nsa, c.matching_cascade),
            (1.0, 0.0, false, true)
        );
    }
}
