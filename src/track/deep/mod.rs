//! DeepSORT association (Wojke et al., "Simple Online and Realtime Tracking with a Deep
//! Association Metric", ICIP 2017), shared by DeepSORT and StrongSORT (Du et al., IEEE TMM
//! 2023), following the references' `deep_sort/tracker.py` (`nwojke/deep_sort`,
//! `dyhBUPT/StrongSORT`) step by step:
//!
//! 1. detections scoring below `min_conf` are dropped;
//! 2. every track's state is warped by the stream's camera motion (StrongSORT's ECC
//!    `camera_update`), then predicted (xyah Kalman filter);
//! 3. confirmed tracks are matched to the detections by appearance: the smallest cosine
//!    distance between the detection's vector and the track's gallery (its last `nn_budget`
//!    vectors), mixed with the squared Mahalanobis distance as `mc_lambda * appearance +
//!    (1 - mc_lambda) * mahalanobis` (DeepSORT: `mc_lambda = 1`), pairs beyond chi2inv95(4)
//!    gated out, cost limit `max_cos_dist`; by the matching cascade (the tracks seen most
//!    recently first, one assignment per frame gap) or one global assignment;
//! 4. unconfirmed tracks and confirmed ones missed on the previous frame only are matched to the
//!    remaining detections by `1 - IoU` (limit `max_iou_dist`);
//! 5. matched tracks are updated (NSA Kalman when `nsa`) and fold the detection's vector into
//!    their appearance (`ema_alpha`; 0 = the vector itself, as DeepSORT's gallery keeps it);
//!    unmatched tentative tracks and tracks unmatched for more than `max_age` frames end;
//!    unmatched detections start tentative tracks, confirmed after `n_init` matches.
//!
//! Reported: confirmed tracks matched on this frame, at their filter's box. Each gallery holds
//! at most `nn_budget` vectors and ended tracks are forgotten, so nothing grows over a stream.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::assign;
use super::cost::{self, Matrix};
use super::kalman::{BoxFilter, BoxModel, Nsa};
use super::lifecycle::{
    EndReason, EndedTrack, IdAllocator, MultiOutput, TrackMeta, TrackState, usable_with_embeddings,
};
use super::{FrameContext, Tracker, TrackerOutput, unit};
use crate::appearance::{Embedding, cosine, ema_update};
use crate::core::{BBox, Detection};
use crate::motion::GmcMethod;

/// The 0.95 quantile of the chi-square distribution with 4 degrees of freedom
/// (`kalman_filter.chi2inv95[4]`): the Mahalanobis gate.
pub const CHI2INV95_4: f64 = 9.4877;

/// The references' stand-in cost of a forbidden pair (`INFTY_COST`).
const INFTY_COST: f64 = 1e5;

/// Longest gallery a config may ask for (the references use 100).
const MAX_NN_BUDGET: usize = 1000;

/// `[deepsort]` and `[strongsort]` in the config (boxmot's key names); the defaults of each
/// section are its reference's.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeepConfig {
    pub min_conf: f32,
    pub max_cos_dist: f64,
    pub max_iou_dist: f64,
    pub max_age: u32,
    pub n_init: u32,
    pub nn_budget: usize,
    pub mc_lambda: f64,
    pub ema_alpha: f32,
    pub nsa: bool,
    pub matching_cascade: bool,
    pub gmc_method: GmcMethod,
}

impl DeepConfig {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        unit("min_conf", f64::from(self.min_conf))?;
        unit("max_iou_dist", self.max_iou_dist)?;
        unit("mc_lambda", self.mc_lambda)?;
        if !(0.0..=2.0).contains(&self.max_cos_dist) {
            return Err((
                "max_cos_dist",
                format!("{} is not a cosine distance in [0, 2]", self.max_cos_dist),
            ));
        }
        if !(0.0..1.0).contains(&self.ema_alpha) {
            return Err(("ema_alpha", format!("{} is not in [0, 1)", self.ema_alpha)));
        }
        if self.max_age == 0 {
            return Err(("max_age", "must be at least 1".into()));
        }
        if self.n_init == 0 {
            return Err(("n_init", "must be at least 1".into()));
        }
        if !(1..=MAX_NN_BUDGET).contains(&self.nn_budget) {
            return Err((
                "nn_budget",
                format!("{} is not in [1, {MAX_NN_BUDGET}]", self.nn_budget),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct DeepTrack {
    meta: TrackMeta,
    kf: BoxFilter,
    /// The smoothed appearance (`ema_alpha`), the gallery's newest entry.
    feature: Option<Embedding>,
    /// The last `nn_budget` appearance vectors, newest last (`NearestNeighborDistanceMetric`'s
    /// samples).
    gallery: VecDeque<Embedding>,
}

impl DeepTrack {
    fn confirmed(&self) -> bool {
        self.meta.state != TrackState::Tentative
    }

    /// The smallest cosine distance between `e` and the gallery (`_nn_cosine_distance`); 1 (no
    /// likeness known) for a missing vector or an empty gallery.
    fn appearance_distance(&self, e: Option<&Embedding>) -> f64 {
        let Some(e) = e else { return 1.0 };
        self.gallery
            .iter()
            .map(|g| f64::from(1.0 - cosine(g, e)))
            .min_by(f64::total_cmp)
            .unwrap_or(1.0)
    }

    fn remember(&mut self, e: Option<&Embedding>, alpha: f32, budget: usize) {
        let Some(e) = e else { return };
        ema_update(&mut self.feature, e, alpha);
        if let Some(f) = &self.feature {
            if self.gallery.len() == budget {
                self.gallery.pop_front();
            }
            self.gallery.push_back(f.clone());
        }
    }
}

/// `min_cost_matching`: costs above `max` are clamped to just above it, the assignment is
/// solved (scipy's `linear_sum_assignment`, as the references), and pairs above `max` dropped.
/// Returns matched `(row, col)` pairs, unmatched rows and unmatched columns.
fn min_cost_matching(cost: &Matrix, max: f64) -> (Vec<(usize, usize)>, Vec<usize>, Vec<usize>) {
    let clamped: Vec<f64> = cost.data.iter().map(|&c| c.min(max + 1e-5)).collect();
    let rows = assign::solve(&clamped, cost.rows, cost.cols);
    let matches: Vec<(usize, usize)> = assign::pairs(&rows)
        .filter(|&(r, c)| cost.get(r, c) <= max)
        .collect();
    let mut row_used = vec![false; cost.rows];
    let mut col_used = vec![false; cost.cols];
    for &(r, c) in &matches {
        row_used[r] = true;
        col_used[c] = true;
    }
    let free = |used: Vec<bool>| {
        used.iter()
            .enumerate()
            .filter(|(_, u)| !**u)
            .map(|(i, _)| i)
            .collect()
    };
    (matches, free(row_used), free(col_used))
}

/// The DeepSORT/StrongSORT tracker of one stream.
pub struct DeepTracker {
    config: DeepConfig,
    tracks: Vec<DeepTrack>,
    ids: IdAllocator,
}

impl DeepTracker {
    pub fn new(config: DeepConfig) -> Self {
        Self {
            config,
            tracks: Vec::new(),
            ids: IdAllocator::default(),
        }
    }

    fn nsa(&self) -> Nsa {
        // StrongSORT's reference scales the measurement std, not the variance.
        if self.config.nsa { Nsa::Std } else { Nsa::Off }
    }

    /// The gated appearance-and-motion cost of tracks `rows` against detections `cols`.
    fn appearance_cost(
        &self,
        rows: &[usize],
        cols: &[usize],
        dets: &[&Detection],
        emb: &[Option<&Embedding>],
    ) -> Matrix {
        let lambda = self.config.mc_lambda;
        let gating: Vec<Vec<f64>> = rows
            .iter()
            .map(|&i| {
                let boxes = cols.iter().map(|&d| &dets[d].bbox);
                self.tracks[i].kf.gating_distances(boxes)
            })
            .collect();
        Matrix::from_fn(rows.len(), cols.len(), |r, c| {
            let t = &self.tracks[rows[r]];
            let d = cols[c];
            let mahalanobis = gating[r][c];
            let appearance = if mahalanobis > CHI2INV95_4 {
                INFTY_COST
            } else {
                t.appearance_distance(emb[d])
            };
            lambda * appearance + (1.0 - lambda) * mahalanobis.min(INFTY_COST)
        })
    }

    /// Step 3: confirmed tracks by appearance, by the cascade or globally. Returns the matches
    /// (track, detection) and the detections left.
    fn match_appearance(
        &self,
        dets: &[&Detection],
        emb: &[Option<&Embedding>],
    ) -> (Vec<(usize, usize)>, Vec<usize>) {
        let confirmed: Vec<usize> = (0..self.tracks.len())
            .filter(|&i| self.tracks[i].confirmed())
            .collect();
        let levels: Vec<Vec<usize>> = if self.config.matching_cascade {
            (1..=self.config.max_age)
                .map(|gap| {
                    confirmed
                        .iter()
                        .copied()
                        .filter(|&i| self.tracks[i].meta.time_since_update == gap)
                        .collect()
                })
                .collect()
        } else {
            vec![confirmed]
        };
        let mut left: Vec<usize> = (0..dets.len()).collect();
        let mut matches = Vec::new();
        for rows in levels {
            if left.is_empty() {
                break;
            }
            if rows.is_empty() {
                continue;
            }
            let cost = self.appearance_cost(&rows, &left, dets, emb);
            let (m, _, free) = min_cost_matching(&cost, self.config.max_cos_dist);
            matches.extend(m.iter().map(|&(r, c)| (rows[r], left[c])));
            left = free.iter().map(|&c| left[c]).collect();
        }
        (matches, left)
    }

    /// One frame; see the module documentation for the steps.
    pub fn step(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> MultiOutput {
        let c = self.config.clone();
        let (detections, embeddings) = usable_with_embeddings(detections, ctx.embeddings);
        let (dets, emb): (Vec<&Detection>, Vec<Option<&Embedding>>) = detections
            .iter()
            .enumerate()
            .filter(|(_, d)| d.score >= c.min_conf)
            .map(|(i, d)| (d, embeddings.as_deref().and_then(|e| e.get(i))))
            .unzip();

        for t in &mut self.tracks {
            if let Some(warp) = &ctx.camera_motion {
                t.kf.warp(warp);
            }
            t.kf.predict();
            t.meta.step();
        }

        let (mut matches, left) = self.match_appearance(&dets, &emb);
        let matched: Vec<bool> = {
            let mut m = vec![false; self.tracks.len()];
            matches.iter().for_each(|&(t, _)| m[t] = true);
            m
        };
        let iou_rows: Vec<usize> = (0..self.tracks.len())
            .filter(|&i| {
                let t = &self.tracks[i];
                !matched[i] && (!t.confirmed() || t.meta.time_since_update == 1)
            })
            .collect();
        let tb: Vec<BBox> = iou_rows.iter().map(|&i| self.tracks[i].kf.bbox()).collect();
        let db: Vec<BBox> = left.iter().map(|&d| dets[d].bbox).collect();
        let (m, _, free) = min_cost_matching(
            &cost::distance(cost::Similarity::Iou, &tb, &db),
            c.max_iou_dist,
        );
        matches.extend(m.iter().map(|&(r, k)| (iou_rows[r], left[k])));
        let new_dets: Vec<usize> = free.iter().map(|&k| left[k]).collect();

        let nsa = self.nsa();
        for &(t, d) in &matches {
            let track = &mut self.tracks[t];
            track.kf.update(&dets[d].bbox, nsa, dets[d].score);
            track.meta.hit(dets[d]);
            track.remember(emb[d], c.ema_alpha, c.nn_budget);
            if track.meta.state == TrackState::Tentative && track.meta.hits >= c.n_init {
                track.meta.state = TrackState::Confirmed;
            }
        }

        let mut ended: Vec<EndedTrack> = Vec::new();
        self.tracks.retain_mut(|t| {
            if t.meta.time_since_update == 0 {
                if t.confirmed() {
                    t.meta.state = TrackState::Confirmed;
                }
                return true;
            }
            let reason = if !t.confirmed() {
                EndReason::Unconfirmed
            } else if t.meta.time_since_update > c.max_age {
                EndReason::Expired
            } else {
                t.meta.state = TrackState::Lost;
                return true;
            };
            ended.push(t.meta.ended(reason, t.kf.bbox()));
            false
        });
        for &d in &new_dets {
            let mut track = DeepTrack {
                meta: TrackMeta::new(self.ids.next_id(), dets[d]),
                kf: BoxFilter::new(BoxModel::Xyah, &dets[d].bbox),
                feature: None,
                gallery: VecDeque::new(),
            };
            track.remember(emb[d], c.ema_alpha, c.nn_budget);
            if c.n_init == 1 {
                track.meta.state = TrackState::Confirmed;
            }
            self.tracks.push(track);
        }

        MultiOutput {
            tracks: self
                .tracks
                .iter()
                .filter(|t| t.meta.state == TrackState::Confirmed)
                .map(|t| t.meta.track(t.kf.bbox()))
                .collect(),
            ended,
        }
        .sorted()
    }

    /// Live tracks (tentative, confirmed and lost).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }
}

impl Tracker for DeepTracker {
    fn update(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput {
        TrackerOutput::Multi(self.step(ctx, detections))
    }

    /// Appearance comes from the pipeline's embedder, which reads the frame.
    fn needs_pixels(&self) -> bool {
        true
    }

    fn appearance_floor(&self) -> f32 {
        self.config.min_conf
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::track::sort::tests::{CTX, det};

    /// A unit vector along axis `k` of 4: detections with different `k` look nothing alike.
    pub(crate) fn look(k: usize) -> Embedding {
        let mut v = vec![0.0; 4];
        v[k] = 1.0;
        v
    }

    /// One frame with detections `dets`, each with its appearance vector.
    pub(crate) fn step_with(
        t: &mut DeepTracker,
        dets: &[Detection],
        looks: &[Embedding],
    ) -> MultiOutput {
        let ctx = FrameContext {
            embeddings: Some(looks),
            ..CTX
        };
        t.step(&ctx, dets)
    }

    /// Two objects crossing, each with its own look: tentative until `n_init` (3), then ids 1
    /// and 2 for good.
    pub(crate) fn crossing_keeps_ids(t: &mut DeepTracker) {
        use crate::track::sort::tests::{crossing, id_near};
        for f in 0..40 {
            let out = step_with(t, &crossing(f), &[look(0), look(1)]);
            if f < 2 {
                assert!(out.tracks.is_empty(), "tentative until n_init");
                continue;
            }
            let a = id_near(&out, 10.0 + 6.0 * f as f64, 100.0);
            let b = id_near(&out, 250.0 - 6.0 * f as f64, 115.0);
            assert_eq!((a, b), (Some(1), Some(2)), "frame {f}");
        }
    }

    #[test]
    fn min_cost_matching_drops_pairs_above_the_limit_after_solving() {
        // Row 0 prefers col 0 (0.1); row 1 can only afford col 1 (0.3 > limit 0.2: unmatched).
        let cost = Matrix::from_fn(2, 2, |r, c| [[0.1, 0.15], [0.12, 0.3]][r][c]);
        let (m, rows, cols) = min_cost_matching(&cost, 0.2);
        // The clamped problem [[0.1, 0.15], [0.12, 0.20001]] is solved first: (0,1) + (1,0)
        // costs 0.27 < 0.30001, so both pairs stand and both are within the limit.
        assert_eq!(m, vec![(0, 1), (1, 0)]);
        assert!(rows.is_empty() && cols.is_empty());
        let (m, rows, cols) = min_cost_matching(&Matrix::from_fn(1, 2, |_, c| [0.5, 0.9][c]), 0.4);
        assert!(m.is_empty());
        assert_eq!((rows, cols), (vec![0], vec![0, 1]));
    }

    #[test]
    fn the_gallery_keeps_the_last_nn_budget_vectors() {
        let mut config = crate::config::Config::defaults().deepsort;
        config.nn_budget = 2;
        let mut t = DeepTracker::new(config);
        for k in 0..4 {
            step_with(&mut t, &[det(10.0, 10.0, 0.9)], &[look(k)]);
        }
        assert_eq!(t.len(), 1);
        let track = &t.tracks[0];
        assert_eq!(
            track.gallery.iter().cloned().collect::<Vec<_>>(),
            vec![look(2), look(3)]
        );
        assert_eq!(track.appearance_distance(Some(&look(3))), 0.0);
        assert_eq!(track.appearance_distance(Some(&look(0))), 1.0);
        assert_eq!(track.appearance_distance(None), 1.0);
    }

    #[test]
    fn every_frame_updates_and_tracks_end_after_max_age() {
        let mut config = crate::config::Config::defaults().deepsort;
        config.max_age = 3;
        let mut t = DeepTracker::new(config);
        for f in 0..3 {
            let out = step_with(&mut t, &[det(10.0 + 2.0 * f as f64, 10.0, 0.9)], &[look(0)]);
            assert_eq!(
                out.tracks.len(),
                usize::from(f >= 2),
                "confirmed at n_init = 3"
            );
        }
        for f in 0..3 {
            let out = t.step(&CTX, &[]);
            assert!(out.tracks.is_empty() && out.ended.is_empty(), "frame {f}");
        }
        let out = t.step(&CTX, &[]);
        assert_eq!(out.ended.len(), 1);
        assert_eq!(out.ended[0].reason, EndReason::Expired);
        assert!(t.is_empty());
    }

    #[test]
    fn unconfirmed_tracks_end_on_their_first_miss_and_low_scores_are_ignored() {
        let mut t = DeepTracker::new(crate::config::Config::defaults().deepsort);
        let min_conf = t.config.min_conf;
        step_with(
            &mut t,
            &[det(10.0, 10.0, 0.9), det(200.0, 10.0, min_conf - 0.01)],
            &[look(0), look(1)],
        );
        assert_eq!(t.len(), 1);
        let out = t.step(&CTX, &[]);
        assert_eq!(out.ended.len(), 1);
        assert_eq!(out.ended[0].reason, EndReason::Unconfirmed);
    }

    /// A confirmed track at `x` that looks like `look(k)` and was last matched `gap` frames ago.
    fn confirmed_track(id: u64, x: f64, k: usize, gap: u32) -> DeepTrack {
        let d = det(x, 10.0, 0.9);
        let mut meta = TrackMeta::new(id, &d);
        meta.state = TrackState::Confirmed;
        meta.time_since_update = gap;
        let mut kf = BoxFilter::new(BoxModel::Xyah, &d.bbox);
        kf.predict();
        DeepTrack {
            meta,
            kf,
            feature: Some(look(k)),
            gallery: VecDeque::from([look(k)]),
        }
    }

    #[test]
    fn the_cascade_prefers_the_track_seen_last_and_global_matching_the_cheaper_one() {
        // One detection between two tracks: the one seen on the previous frame (gap 1) looks
        // less like it (cosine distance ~0.13) than the one missed once (gap 2, distance 0).
        let mut v = look(0);
        v[1] = 0.5;
        crate::appearance::l2_normalise(&mut v);
        let dets = [det(12.0, 10.0, 0.9)];
        let emb = [Some(&v)];
        let refs: Vec<&Detection> = dets.iter().collect();
        let mut near = confirmed_track(1, 10.0, 0, 1);
        near.gallery = VecDeque::from([look(0)]);
        let mut far = confirmed_track(2, 14.0, 0, 2);
        far.gallery = VecDeque::from([v.clone()]);
        for (cascade, want) in [(true, 0), (false, 1)] {
            let mut config = crate::config::Config::defaults().strongsort;
            config.matching_cascade = cascade;
            let mut t = DeepTracker::new(config);
            t.tracks = vec![near.clone(), far.clone()];
            let (m, left) = t.match_appearance(&refs, &emb);
            assert_eq!((m, left), (vec![(want, 0)], vec![]), "cascade {cascade}");
        }
    }

    #[test]
    fn the_mahalanobis_gate_forbids_far_detections_whatever_they_look_like() {
        let mut t = DeepTracker::new(crate::config::Config::defaults().strongsort);
        t.tracks = vec![confirmed_track(1, 10.0, 0, 1)];
        let dets = [det(300.0, 10.0, 0.9)];
        let refs: Vec<&Detection> = dets.iter().collect();
        let l = look(0);
        let (m, left) = t.match_appearance(&refs, &[Some(&l)]);
        assert!(m.is_empty());
        assert_eq!(left, vec![0]);
    }

    #[test]
    fn bad_config_values_name_their_key() {
        for (set, key) in [
            ("strongsort.nn_budget=0", "strongsort.nn_budget"),
            ("strongsort.ema_alpha=1.0", "strongsort.ema_alpha"),
            ("deepsort.max_cos_dist=3.0", "deepsort.max_cos_dist"),
            ("deepsort.mc_lambda=1.5", "deepsort.mc_lambda"),
            ("strongsort.n_init=0", "strongsort.n_init"),
            ("deepsort.max_age=0", "deepsort.max_age"),
        ] {
            let err = crate::config::Config::load(None, &[set.into()])
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{set}: {err}");
        }
    }
}
