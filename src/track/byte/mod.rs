//! BYTE association (Zhang et al., "ByteTrack: Multi-Object Tracking by Associating Every
//! Detection Box", ECCV 2022), shared by ByteTrack, BoT-SORT and OADA, following the reference
//! `BYTETracker.update` (`yolox/tracker/byte_tracker.py`) step by step:
//!
//! 1. detections are split into high (`score > track_high_thresh`) and low
//!    (`track_low_thresh < score < track_high_thresh`);
//! 2. confirmed and lost tracks are predicted (lost ones with their size velocity frozen), the
//!    camera-motion warp applied, and matched to the high detections by `1 - IoU` (score-fused
//!    when `fuse_score`) with cost limit `match_thresh`;
//! 3. still-unmatched *tracked* tracks are matched to the low detections (`1 - IoU`, limit
//!    `second_match_thresh`); those left unmatched become lost;
//! 4. unconfirmed tracks (started on the previous frame) are matched to the remaining high
//!    detections (limit `unconfirmed_match_thresh`), unmatched ones are removed;
//! 5. remaining high detections with `score >= new_track_thresh` start tracks (confirmed at once
//!    on the stream's first frame only);
//! 6. lost tracks unmatched for more than `max_time_lost` frames are removed, and of a tracked
//!    and a lost track overlapping with IoU distance below `duplicate_iou_dist`, the younger goes.
//!
//! Removed tracks are reported once and then forgotten, so nothing grows over a long stream
//! (the reference keeps every removed track in `removed_stracks` forever).

mod params;

pub(crate) use self::params::byte_config;
pub use self::params::{AppearanceGate, ByteParams, ByteVariant, buffer_size, validate};
use super::assign;
use super::cost::{self, Matrix, Similarity};
use super::kalman::{BoxFilter, Nsa};
use super::lifecycle::{
    EndReason, EndedTrack, IdAllocator, MultiOutput, TrackMeta, TrackState, usable_with_embeddings,
};
use super::{FrameContext, Tracker, TrackerOutput};
use crate::appearance::{Embedding, cosine, ema_update};
use crate::core::{BBox, Detection};

/// Weight of a track's feature so far when a matched detection's is folded in (BoT-SORT's
/// `alpha`).
const FEATURE_EMA: f32 = 0.9;

/// The reference's per-track state besides the shared counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Tracked,
    Lost,
}

#[derive(Debug, Clone)]
struct STrack {
    meta: TrackMeta,
    kf: BoxFilter,
    phase: Phase,
    /// `is_activated`: confirmed by a second match (or started on frame 1).
    activated: bool,
    /// Smoothed, unit-length appearance (`smooth_feat`), with appearance on.
    feature: Option<Embedding>,
}

impl STrack {
    fn bbox(&self) -> BBox {
        self.kf.bbox()
    }

    /// Frames between the track's start and its latest update (`frame_id - start_frame`).
    fn tracked_for(&self) -> u32 {
        self.meta.age - self.meta.time_since_update
    }

    fn update(&mut self, det: &Detection, nsa: Nsa) {
        self.kf.update(&det.bbox, nsa, det.score);
        self.meta.hit(det);
        self.phase = Phase::Tracked;
        self.activated = true;
    }

    /// `update_features`: folds a matched detection's appearance into the track's.
    fn update_feature(&mut self, embedding: Option<&Embedding>) {
        if let Some(e) = embedding {
            ema_update(&mut self.feature, e, FEATURE_EMA);
        }
    }

    fn lifecycle_state(&self) -> TrackState {
        match (self.phase, self.activated) {
            (Phase::Lost, _) => TrackState::Lost,
            (Phase::Tracked, true) => TrackState::Confirmed,
            (Phase::Tracked, false) => TrackState::Tentative,
        }
    }
}

/// The BYTE tracker of one stream.
pub struct ByteTracker {
    params: ByteParams,
    /// `tracked_stracks`, in the reference's order (ties in assignment depend on it).
    tracked: Vec<STrack>,
    /// `lost_stracks`.
    lost: Vec<STrack>,
    frame_id: u64,
    ids: IdAllocator,
}

/// Matched `(row, col)` pairs and the unmatched rows and columns, ascending, of a cost-limited
/// assignment (ByteTrack's `matching.linear_assignment`, `lap.lapjv(extend_cost=True,
/// cost_limit=thresh)`).
///
/// A pair costing more than `thresh` is never matched, so the problem splits into the connected
/// components of the pairs within the limit, each solved on its own: the same optimum, at a
/// fraction of the cost when objects are many and spread out.
fn linear_assignment(cost: &Matrix, thresh: f64) -> (Vec<(usize, usize)>, Vec<usize>, Vec<usize>) {
    let (rows, cols) = (cost.rows, cost.cols);
    // Union-find over rows (0..rows) and columns (rows..rows + cols).
    let mut parent: Vec<usize> = (0..rows + cols).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for r in 0..rows {
        for c in 0..cols {
            if cost.get(r, c) <= thresh {
                let (a, b) = (root(&mut parent, r), root(&mut parent, rows + c));
                parent[a] = b;
            }
        }
    }
    let mut members: std::collections::BTreeMap<usize, (Vec<usize>, Vec<usize>)> =
        Default::default();
    for r in 0..rows {
        let k = root(&mut parent, r);
        members.entry(k).or_default().0.push(r);
    }
    for c in 0..cols {
        let k = root(&mut parent, rows + c);
        members.entry(k).or_default().1.push(c);
    }
    let mut row_to_col = vec![None; rows];
    for (sub_rows, sub_cols) in members.values() {
        if sub_rows.is_empty() || sub_cols.is_empty() {
            continue;
        }
        let sub: Vec<f64> = sub_rows
            .iter()
            .flat_map(|&r| sub_cols.iter().map(move |&c| cost.get(r, c)))
            .collect();
        let solved = assign::solve_with_limit(&sub, sub_rows.len(), sub_cols.len(), thresh);
        for (i, c) in solved.into_iter().enumerate() {
            row_to_col[sub_rows[i]] = c.map(|c| sub_cols[c]);
        }
    }
    let matches: Vec<(usize, usize)> = assign::pairs(&row_to_col).collect();
    let col_to_row = assign::col_to_row(&row_to_col, cols);
    let u_rows = (0..rows).filter(|&r| row_to_col[r].is_none()).collect();
    let u_cols = (0..cols).filter(|&c| col_to_row[c].is_none()).collect();
    (matches, u_rows, u_cols)
}

impl ByteTracker {
    pub fn new(params: ByteParams) -> Self {
        Self {
            params,
            tracked: Vec::new(),
            lost: Vec::new(),
            frame_id: 0,
            ids: IdAllocator::default(),
        }
    }

    pub fn params(&self) -> &ByteParams {
        &self.params
    }

    /// Live tracks (tracked, unconfirmed and lost).
    pub fn len(&self) -> usize {
        self.tracked.len() + self.lost.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Association cost of tracks `all[i]` for `i` in `rows` against `dets`; with `embeddings`
    /// (the detections' appearance) and the appearance gate on, fused with appearance.
    fn cost(
        &self,
        all: &[STrack],
        rows: &[usize],
        dets: &[&Detection],
        fuse: bool,
        embeddings: Option<&[Option<&Embedding>]>,
    ) -> Matrix {
        let tb: Vec<BBox> = rows.iter().map(|&i| all[i].bbox()).collect();
        let db: Vec<BBox> = dets.iter().map(|d| d.bbox).collect();
        let overlap = cost::distance(self.params.similarity, &tb, &db);
        let fused = |m: Matrix| {
            if fuse && self.params.fuse_score {
                let scores: Vec<f32> = dets.iter().map(|d| d.score).collect();
                cost::fuse_score(m, &scores)
            } else {
                m
            }
        };
        // Without appearance the overlap matrix is the cost; with it, the gate needs it too.
        let Some((gate, embeddings)) = self.params.appearance.zip(embeddings) else {
            return fused(overlap);
        };
        let mut dist = fused(overlap.clone());
        for (r, &i) in rows.iter().enumerate() {
            for (c, e) in embeddings.iter().enumerate() {
                let appearance = match (&all[i].feature, e) {
                    (Some(f), Some(e)) => (f64::from(1.0 - cosine(f, e)) / 2.0).max(0.0),
                    _ => 1.0,
                };
                let gated = if appearance > gate.appearance_thresh
                    || overlap.get(r, c) > gate.proximity_thresh
                {
                    1.0
                } else {
                    appearance
                };
                let k = r * dist.cols + c;
                dist.data[k] = dist.data[k].min(gated);
            }
        }
        dist
    }

    /// One frame of BYTE association; see the module documentation for the steps.
    pub fn step(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> MultiOutput {
        self.frame_id += 1;
        let p = self.params.clone();
        // The high detections and, with appearance on, their embeddings (the pipeline's, one per
        // detection in `detections`' order).
        let (high, high_emb): (Vec<&Detection>, Vec<Option<&Embedding>>) = detections
            .iter()
            .enumerate()
            .filter(|(_, d)| d.score > p.track_high_thresh)
            .map(|(i, d)| (d, ctx.embeddings.and_then(|e| e.get(i))))
            .unzip();
        let high_emb = p.appearance.is_some().then_some(high_emb);
        let low: Vec<&Detection> = detections
            .iter()
            .filter(|d| d.score > p.track_low_thresh && d.score < p.track_high_thresh)
            .collect();
        let mut ended: Vec<EndedTrack> = Vec::new();

        // One arena: the previous tracked list, then the previous lost list; every live track is
        // one frame older.
        let n_tracked = self.tracked.len();
        let mut all: Vec<STrack> = std::mem::take(&mut self.tracked);
        all.append(&mut self.lost);
        for t in &mut all {
            t.meta.step();
        }
        let mut removed = vec![false; all.len()];
        // Pool = confirmed tracked + lost (`joint_stracks`); unconfirmed stay apart, unpredicted.
        let unconfirmed: Vec<usize> = (0..n_tracked).filter(|&i| !all[i].activated).collect();
        let pool: Vec<usize> = (0..n_tracked)
            .filter(|&i| all[i].activated)
            .chain(n_tracked..all.len())
            .collect();
        for &i in &pool {
            let t = &mut all[i];
            if t.phase != Phase::Tracked {
                t.kf.freeze_size_velocity();
            }
            t.kf.predict();
        }
        // The pipeline's camera-motion estimate (BoT-SORT's GMC) for this frame.
        if let Some(warp) = &ctx.camera_motion {
            for &i in pool.iter().chain(&unconfirmed) {
                all[i].kf.warp(warp);
            }
        }

        // First association: pool x high detections.
        let dists = self.cost(&all, &pool, &high, true, high_emb.as_deref());
        let emb_of = |id: usize| high_emb.as_ref().and_then(|e| e[id]);
        let (matches, u_track, u_detection) = linear_assignment(&dists, p.match_thresh);
        let mut refind: Vec<usize> = Vec::new();
        for &(it, id) in &matches {
            let i = pool[it];
            if all[i].phase != Phase::Tracked {
                refind.push(i);
            }
            all[i].update(high[id], p.nsa);
            all[i].update_feature(emb_of(id));
        }

        // Second association: remaining tracked (not lost) tracks x low detections.
        let r_tracked: Vec<usize> = u_track
            .iter()
            .map(|&it| pool[it])
            .filter(|&i| all[i].phase == Phase::Tracked)
            .collect();
        let dists = self.cost(&all, &r_tracked, &low, false, None);
        let (matches2, u_track2, _) = linear_assignment(&dists, p.second_match_thresh);
        for &(it, id) in &matches2 {
            all[r_tracked[it]].update(low[id], p.nsa);
        }
        let newly_lost: Vec<usize> = u_track2.iter().map(|&it| r_tracked[it]).collect();
        for &i in &newly_lost {
            all[i].phase = Phase::Lost;
        }

        // Unconfirmed tracks x the high detections left over; unmatched ones are removed.
        let left: Vec<&Detection> = u_detection.iter().map(|&i| high[i]).collect();
        let left_emb: Option<Vec<Option<&Embedding>>> = high_emb
            .as_ref()
            .map(|e| u_detection.iter().map(|&i| e[i]).collect());
        let dists = self.cost(&all, &unconfirmed, &left, true, left_emb.as_deref());
        let (matches3, u_unconfirmed, u_left) =
            linear_assignment(&dists, p.unconfirmed_match_thresh);
        for &(it, id) in &matches3 {
            all[unconfirmed[it]].update(left[id], p.nsa);
            all[unconfirmed[it]].update_feature(emb_of(u_detection[id]));
        }
        for &it in &u_unconfirmed {
            let i = unconfirmed[it];
            removed[i] = true;
            ended.push(all[i].meta.ended(EndReason::Unconfirmed, all[i].bbox()));
        }

        // New tracks from confident leftovers.
        let n_old = all.len();
        for &id in &u_left {
            let det = left[id];
            if det.score < p.new_track_thresh {
                continue;
            }
            let mut track = STrack {
                meta: TrackMeta::new(self.ids.next_id(), det),
                kf: BoxFilter::new(p.model, &det.bbox),
                phase: Phase::Tracked,
                activated: self.frame_id == 1,
                feature: None,
            };
            track.update_feature(emb_of(u_detection[id]));
            all.push(track);
            removed.push(false);
        }

        // Tracks of the previous lost list that stayed lost too long.
        for i in n_tracked..n_old {
            let t = &all[i];
            if t.phase == Phase::Lost && t.meta.time_since_update > p.max_time_lost {
                removed[i] = true;
                ended.push(t.meta.ended(EndReason::Expired, t.bbox()));
            }
        }

        // Merge in the reference's list order. Tracked: the previous tracked list's tracks still
        // tracked, new tracks, refound tracks. Lost: the previous lost list's tracks still lost,
        // then the newly lost.
        let mut order_tracked: Vec<usize> = (0..n_tracked)
            .filter(|&i| all[i].phase == Phase::Tracked && !removed[i])
            .collect();
        order_tracked.extend(n_old..all.len());
        order_tracked.extend(&refind);
        let mut order_lost: Vec<usize> = (n_tracked..n_old)
            .filter(|&i| all[i].phase == Phase::Lost && !removed[i])
            .collect();
        order_lost.extend(&newly_lost);
        let mut slots: Vec<Option<STrack>> = all.into_iter().map(Some).collect();
        let mut tracked: Vec<STrack> = order_tracked
            .iter()
            .filter_map(|&i| slots[i].take())
            .collect();
        let mut lost: Vec<STrack> = order_lost.iter().filter_map(|&i| slots[i].take()).collect();
        self.remove_duplicates(&mut tracked, &mut lost, &mut ended);

        let mut out = MultiOutput {
            tracks: Vec::new(),
            ended,
        };
        for t in tracked.iter_mut().chain(lost.iter_mut()) {
            t.meta.state = t.lifecycle_state();
        }
        for t in &tracked {
            if t.activated || p.output_unconfirmed {
                out.tracks.push(t.meta.track(t.bbox()));
            }
        }
        self.tracked = tracked;
        self.lost = lost;
        out.sorted()
    }

    /// `remove_duplicate_stracks`: of a tracked and a lost track closer than
    /// `duplicate_iou_dist` in IoU distance, the one tracked for fewer frames is dropped.
    fn remove_duplicates(
        &self,
        tracked: &mut Vec<STrack>,
        lost: &mut Vec<STrack>,
        ended: &mut Vec<EndedTrack>,
    ) {
        if tracked.is_empty() || lost.is_empty() {
            return;
        }
        let tb: Vec<BBox> = tracked.iter().map(|t| t.bbox()).collect();
        let lb: Vec<BBox> = lost.iter().map(|t| t.bbox()).collect();
        let dist = cost::distance(Similarity::Iou, &tb, &lb);
        let mut drop_tracked = vec![false; tracked.len()];
        let mut drop_lost = vec![false; lost.len()];
        for p in 0..tracked.len() {
            for q in 0..lost.len() {
                if dist.get(p, q) < self.params.duplicate_iou_dist {
                    if tracked[p].tracked_for() > lost[q].tracked_for() {
                        drop_lost[q] = true;
                    } else {
                        drop_tracked[p] = true;
                    }
                }
            }
        }
        let mut keep = |list: &mut Vec<STrack>, drop: &[bool]| {
            let mut i = 0;
            list.retain(|t| {
                let d = drop[i];
                i += 1;
                if d {
                    ended.push(t.meta.ended(EndReason::Duplicate, t.bbox()));
                }
                !d
            });
        };
        keep(tracked, &drop_tracked);
        keep(lost, &drop_lost);
    }
}

impl Tracker for ByteTracker {
    fn update(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput {
        let (detections, embeddings) = usable_with_embeddings(detections, ctx.embeddings);
        let ctx = FrameContext {
            embeddings: embeddings.as_deref(),
            ..*ctx
        };
        TrackerOutput::Multi(self.step(&ctx, &detections))
    }

    fn needs_pixels(&self) -> bool {
        false
    }

    /// Appearance enters the high-score stages only.
    fn appearance_floor(&self) -> f32 {
        self.params.track_high_thresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Splitting into components gives the same total as one cost-limited solve.
    #[test]
    fn component_assignment_matches_the_whole_problem() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let (rows, cols) = (rng.random_range(0..9), rng.random_range(0..9));
            let data: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    if rng.random_bool(0.6) {
                        1.0
                    } else {
                        rng.random_range(0.0..1.0)
                    }
                })
                .collect();
            let cost = Matrix { rows, cols, data };
            let total = |pairs: &[(usize, usize)]| -> f64 {
                pairs.iter().map(|&(r, c)| cost.get(r, c) - 0.8).sum()
            };
            let (m, u_rows, u_cols) = linear_assignment(&cost, 0.8);
            let whole: Vec<(usize, usize)> =
                assign::pairs(&assign::solve_with_limit(&cost.data, rows, cols, 0.8)).collect();
            assert!((total(&m) - total(&whole)).abs() < 1e-9);
            assert_eq!(m.len() + u_rows.len(), rows);
            assert_eq!(m.len() + u_cols.len(), cols);
            assert!(m.iter().all(|&(r, c)| cost.get(r, c) <= 0.8));
        }
    }
}
