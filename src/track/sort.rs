//! SORT (Bewley et al., "Simple Online and Realtime Tracking", ICIP 2016), as the reference
//! implementation `abewley/sort` (`sort.py`) runs it: a constant-velocity Kalman filter on
//! (u, v, s, r) per track, IoU assignment of detections to the predicted boxes, tracks dropped
//! after `max_age` unmatched frames and reported once `min_hits` consecutive matches confirm
//! them (or during the first `min_hits` frames of the stream).

use serde::{Deserialize, Serialize};

use super::assign;
use super::cost::{self, Matrix};
use super::kalman::XysrFilter;
use super::lifecycle::{
    EndReason, EndedTrack, IdAllocator, MultiOutput, TrackMeta, TrackState, usable,
};
use super::{FrameContext, Tracker, TrackerOutput, unit};
use crate::core::{BBox, Detection};

/// `[sort]` in the config; defaults are the reference's (`sort.py` argument defaults).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SortConfig {
    /// Frames a track survives without a matched detection.
    pub max_age: u32,
    /// Consecutive matches before a track is reported.
    pub min_hits: u32,
    /// Minimum IoU of a match.
    pub iou_threshold: f64,
    /// Detections below this score are ignored (0 = all, as the reference, which expects
    /// pre-filtered detections).
    pub det_thresh: f32,
}

impl SortConfig {
    /// Checks ranges; the error names the key.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        unit("iou_threshold", self.iou_threshold)?;
        unit("det_thresh", self.det_thresh as f64)
    }
}

/// The outcome of one association round, indices into the detection and track lists.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Association {
    /// `(detection, track)` pairs, in detection order.
    pub matches: Vec<(usize, usize)>,
    /// Detections never assigned (ascending), then assigned ones rejected for low IoU.
    pub unmatched_dets: Vec<usize>,
    pub unmatched_trks: Vec<usize>,
}

/// A term added to the IoU of `(detection, track)` when the assignment is solved.
pub(crate) type Bonus<'a> = &'a dyn Fn(usize, usize) -> f64;

/// SORT's `associate_detections_to_trackers` (and OC-SORT's `associate`): `iou` is
/// detections x tracks. When every detection and track has at most one IoU above the threshold
/// the pairs are taken as they are; otherwise a full assignment maximising `iou + bonus` is
/// solved (the bonus is only evaluated then), and pairs with IoU below the threshold are
/// dropped afterwards.
pub(crate) fn associate(iou: &Matrix, bonus: Option<Bonus<'_>>, threshold: f64) -> Association {
    let (nd, nt) = (iou.rows, iou.cols);
    if nt == 0 || nd == 0 {
        return Association {
            matches: vec![],
            unmatched_dets: (0..nd).collect(),
            unmatched_trks: (0..nt).collect(),
        };
    }
    let mut row_sum = vec![0u32; nd];
    let mut col_sum = vec![0u32; nt];
    for (d, row) in row_sum.iter_mut().enumerate() {
        for (t, col) in col_sum.iter_mut().enumerate() {
            if iou.get(d, t) > threshold {
                *row += 1;
                *col += 1;
            }
        }
    }
    let one_to_one = row_sum.iter().max() == Some(&1) && col_sum.iter().max() == Some(&1);
    let candidates: Vec<(usize, usize)> = if one_to_one {
        (0..nd)
            .flat_map(|d| (0..nt).map(move |t| (d, t)))
            .filter(|&(d, t)| iou.get(d, t) > threshold)
            .collect()
    } else {
        let neg: Vec<f64> = match bonus {
            Some(b) => Matrix::from_fn(nd, nt, |d, t| -(iou.get(d, t) + b(d, t))).data,
            None => iou.data.iter().map(|i| -i).collect(),
        };
        assign::pairs(&assign::solve(&neg, nd, nt)).collect()
    };
    let mut det_used = vec![false; nd];
    let mut trk_used = vec![false; nt];
    for &(d, t) in &candidates {
        det_used[d] = true;
        trk_used[t] = true;
    }
    let mut out = Association {
        unmatched_dets: (0..nd).filter(|&d| !det_used[d]).collect(),
        unmatched_trks: (0..nt).filter(|&t| !trk_used[t]).collect(),
        ..Default::default()
    };
    for (d, t) in candidates {
        if iou.get(d, t) < threshold {
            out.unmatched_dets.push(d);
            out.unmatched_trks.push(t);
        } else {
            out.matches.push((d, t));
        }
    }
    out
}

struct SortTrack {
    meta: TrackMeta,
    kf: XysrFilter,
    /// Consecutive frames with a match (the reference's `hit_streak`; 0 on the first frame).
    hit_streak: u32,
}

/// SORT for one stream.
pub struct Sort {
    config: SortConfig,
    tracks: Vec<SortTrack>,
    /// Frames seen (the reference's `frame_count`).
    frame_count: u64,
    ids: IdAllocator,
}

impl Sort {
    pub fn new(config: SortConfig) -> Self {
        Self {
            config,
            tracks: Vec::new(),
            frame_count: 0,
            ids: IdAllocator::default(),
        }
    }

    /// Live tracks (reported or not).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// One frame: predict, associate, update, start tracks, report, drop expired tracks.
    pub fn step(&mut self, detections: &[Detection]) -> MultiOutput {
        self.frame_count += 1;
        let mut ended: Vec<EndedTrack> = Vec::new();
        // Predict (`KalmanBoxTracker.predict`); a degenerate prediction drops the track.
        let mut predicted = Vec::with_capacity(self.tracks.len());
        self.tracks.retain_mut(|t| {
            if t.meta.time_since_update > 0 {
                t.hit_streak = 0;
            }
            t.meta.step();
            match t.kf.predict() {
                Some(b) => {
                    predicted.push(b);
                    true
                }
                None => {
                    let last = t.kf.bbox().unwrap_or_default();
                    ended.push(t.meta.ended(EndReason::Degenerate, last));
                    false
                }
            }
        });
        let boxes: Vec<BBox> = detections.iter().map(|d| d.bbox).collect();
        let iou = cost::iou(&boxes, &predicted);
        let a = associate(&iou, None, self.config.iou_threshold);
        for &(d, t) in &a.matches {
            let track = &mut self.tracks[t];
            track.meta.hit(&detections[d]);
            track.hit_streak += 1;
            track.kf.update(&detections[d].bbox);
        }
        for &d in &a.unmatched_dets {
            let det = &detections[d];
            self.tracks.push(SortTrack {
                meta: TrackMeta::new(self.ids.next_id(), det),
                kf: XysrFilter::new(&det.bbox),
                hit_streak: 0,
            });
        }
        // Report (`Sort.update`'s output rule), then drop tracks unmatched for too long.
        let min_hits = self.config.min_hits;
        let warm_up = self.frame_count <= min_hits as u64;
        let mut out = MultiOutput::default();
        let max_age = self.config.max_age;
        self.tracks.retain_mut(|t| {
            t.meta.state = if t.meta.time_since_update > 0 {
                TrackState::Lost
            } else if t.hit_streak >= min_hits {
                TrackState::Confirmed
            } else {
                TrackState::Tentative
            };
            let state = t.kf.bbox();
            if t.meta.time_since_update < 1
                && (t.hit_streak >= min_hits || warm_up)
                && let Some(b) = state
            {
                out.tracks.push(t.meta.track(b));
            }
            if t.meta.time_since_update > max_age {
                let mut meta = t.meta;
                meta.state = TrackState::Removed;
                ended.push(meta.ended(EndReason::Expired, state.unwrap_or_default()));
                return false;
            }
            true
        });
        out.ended = ended;
        out.sorted()
    }
}

impl Tracker for Sort {
    fn update(&mut self, _ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput {
        let dets: Vec<Detection> = usable(detections)
            .iter()
            .filter(|d| d.score >= self.config.det_thresh)
            .copied()
            .collect();
        TrackerOutput::Multi(self.step(&dets))
    }

    fn needs_pixels(&self) -> bool {
        false
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::Config;

    /// A 640x480 frame without pixels, for the motion-only trackers' tests.
    pub(crate) const CTX: FrameContext<'static> = FrameContext {
        index: 0,
        width: 640,
        height: 480,
        frame: None,
        timestamp: None,
        dt: None,
        camera_motion: None,
        embeddings: None,
    };

    pub(crate) fn det(x: f64, y: f64, score: f32) -> Detection {
        Detection::new(BBox::from_xywh(x, y, 20.0, 40.0), score, 0)
    }

    /// Two objects crossing: A moves right, B moves left on the same row band, offset in y so
    /// their boxes overlap partially while passing.
    pub(crate) fn crossing(t: u32) -> Vec<Detection> {
        let t = t as f64;
        vec![
            det(10.0 + 6.0 * t, 100.0, 0.9),
            det(250.0 - 6.0 * t, 115.0, 0.9),
        ]
    }

    /// Id of the reported track whose top-left corner is nearest to `(x, y)` (within 10 px).
    pub(crate) fn id_near(out: &MultiOutput, x: f64, y: f64) -> Option<u64> {
        let d = |t: &crate::track::Track| (t.bbox.x - x).hypot(t.bbox.y - y);
        out.tracks
            .iter()
            .min_by(|a, b| d(a).total_cmp(&d(b)))
            .filter(|t| d(t) < 10.0)
            .map(|t| t.id)
    }

    fn sort(sets: &[&str]) -> Sort {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Sort::new(Config::load(None, &sets).unwrap().sort)
    }

    #[test]
    fn det_thresh_ignores_low_scores() {
        let ctx = FrameContext {
            index: 0,
            width: 320,
            height: 256,
            frame: None,
            timestamp: None,
            dt: None,
            camera_motion: None,
            embeddings: None,
        };
        let dets = [det(0.0, 0.0, 0.9), det(100.0, 0.0, 0.2)];
        let count = |s: &mut Sort| match s.update(&ctx, &dets) {
            TrackerOutput::Multi(out) => out.tracks.len(),
            TrackerOutput::Single(_) => unreachable!("SORT is multi-object"),
        };
        assert_eq!(
            count(&mut sort(&[])),
            2,
            "the reference takes every detection"
        );
        assert_eq!(count(&mut sort(&["sort.det_thresh=0.5"])), 1);
    }

    #[test]
    fn reports_during_warm_up_then_only_confirmed_tracks() {
        let mut s = sort(&[]);
        // Frame 1: reported at once (frame_count <= min_hits), tentative.
        let out = s.step(&[det(0.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(
            (out.tracks[0].id, out.tracks[0].state),
            (1, TrackState::Tentative)
        );
        assert_eq!(out.tracks[0].bbox, BBox::from_xywh(0.0, 0.0, 20.0, 40.0));
        for f in 1..3 {
            assert_eq!(s.step(&[det(f as f64, 0.0, 0.9)]).tracks.len(), 1);
        }
        // Frame 4 a new object appears: not reported until 3 consecutive matches.
        let out = s.step(&[det(3.0, 0.0, 0.9), det(200.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.tracks[0].state, TrackState::Confirmed);
        let out = s.step(&[det(4.0, 0.0, 0.9), det(200.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.len(), 1);
        let out = s.step(&[det(5.0, 0.0, 0.9), det(200.0, 0.0, 0.9)]);
        assert_eq!(
            out.tracks.len(),
            1,
            "hit streak 2 after 3 frames (the first is 0)"
        );
        let out = s.step(&[det(6.0, 0.0, 0.9), det(200.0, 0.0, 0.9)]);
        assert_eq!(out.tracks.iter().map(|t| t.id).collect::<Vec<_>>(), [1, 2]);
    }

    #[test]
    fn crossing_objects_keep_their_ids() {
        let mut s = sort(&["sort.max_age=3"]);
        let mut ids = None;
        for t in 0..40 {
            let out = s.step(&crossing(t));
            let a = id_near(&out, 10.0 + 6.0 * t as f64, 100.0);
            let b = id_near(&out, 250.0 - 6.0 * t as f64, 115.0);
            if t >= 3 {
                let (a, b) = (a.unwrap(), b.unwrap());
                assert_ne!(a, b);
                match ids {
                    None => ids = Some((a, b)),
                    Some(p) => assert_eq!(p, (a, b), "frame {t}"),
                }
            }
        }
        assert_eq!(ids, Some((1, 2)));
    }

    #[test]
    fn missing_object_recovered_within_max_age_keeps_its_id() {
        let mut s = sort(&["sort.max_age=5"]);
        for t in 0..10 {
            s.step(&[det(5.0 * t as f64, 0.0, 0.9)]);
        }
        for t in 10..14 {
            let out = s.step(&[]);
            assert!(out.tracks.is_empty(), "unmatched tracks are not reported");
            assert!(out.ended.is_empty(), "frame {t}");
        }
        let mut last = None;
        for t in 14..18 {
            last = Some(s.step(&[det(5.0 * t as f64, 0.0, 0.9)]));
        }
        let out = last.unwrap();
        assert_eq!(out.tracks.len(), 1);
        assert_eq!(out.tracks[0].id, 1, "recovered by the prediction");
        // Beyond max_age the track ends, once, as expired.
        let mut ended = Vec::new();
        for _ in 0..10 {
            ended.extend(s.step(&[]).ended);
        }
        assert_eq!(ended.len(), 1);
        assert_eq!((ended[0].id, ended[0].reason), (1, EndReason::Expired));
        assert!(s.is_empty());
    }

    #[test]
    fn no_detection_frames_and_bounded_state() {
        let mut s = sort(&[]);
        for _ in 0..5 {
            assert_eq!(s.step(&[]), MultiOutput::default());
        }
        // Thousands of frames of objects appearing and vanishing: only live tracks are kept.
        for t in 0..3000u32 {
            let dets: Vec<Detection> = if t % 7 < 4 {
                (0..5)
                    .map(|k| det(100.0 * k as f64 + (t % 7) as f64, 0.0, 0.9))
                    .collect()
            } else {
                vec![]
            };
            s.step(&dets);
            assert!(s.len() <= 10, "{} tracks at frame {t}", s.len());
        }
    }

    #[test]
    fn unusable_detections_are_ignored_by_every_mot_tracker() {
        let config = Config::defaults();
        let ctx = FrameContext {
            index: 0,
            width: 64,
            height: 64,
            frame: None,
            timestamp: None,
            dt: None,
            camera_motion: None,
            embeddings: None,
        };
        let bad = [
            Detection::new(BBox::from_xywh(f64::NAN, 0.0, 5.0, 5.0), 0.9, 0),
            Detection::new(BBox::from_xywh(0.0, 0.0, -5.0, 5.0), 0.9, 0),
            Detection::new(BBox::from_xywh(0.0, 0.0, 5.0, 5.0), f32::NAN, 0),
            det(10.0, 10.0, 0.9),
        ];
        for entry in crate::track::REGISTRY.iter().filter(|e| !e.single_target) {
            let name = entry.name;
            let mut t = crate::track::build(name, &config.trackers(), &["x".into()]).unwrap();
            // Three frames: enough for every tracker to confirm the one usable detection
            // (DeepSORT and StrongSORT report from their `n_init`-th match).
            for f in 0..3 {
                let TrackerOutput::Multi(out) = t.update(&ctx, &bad) else {
                    panic!("multi-object output")
                };
                assert!(out.tracks.len() <= 1, "{name}");
                if f == 2 {
                    assert_eq!(out.tracks.len(), 1, "{name}");
                }
            }
        }
    }

    #[test]
    fn association_one_to_one_and_rejection_order() {
        // One-to-one above the threshold: taken directly.
        let iou = Matrix {
            rows: 2,
            cols: 2,
            data: vec![0.0, 0.9, 0.8, 0.0],
        };
        let a = associate(&iou, None, 0.3);
        assert_eq!(a.matches, [(0, 1), (1, 0)]);
        // Ambiguous: solved; the low pair is rejected and listed after the never-assigned.
        let iou = Matrix {
            rows: 3,
            cols: 2,
            data: vec![0.5, 0.4, 0.6, 0.1, 0.0, 0.0],
        };
        let a = associate(&iou, None, 0.3);
        assert_eq!(a.matches, [(0, 1), (1, 0)]);
        assert_eq!(a.unmatched_dets, [2]);
        let iou = Matrix {
            rows: 2,
            cols: 2,
            data: vec![0.5, 0.1, 0.6, 0.25],
        };
        let a = associate(&iou, None, 0.3);
        assert_eq!(
            a.matches,
            [(0, 0)],
            "0.5 + 0.25 beats 0.1 + 0.6; 0.25 is then rejected"
        );
        assert_eq!((a.unmatched_dets, a.unmatched_trks), (vec![1], vec![1]));
    }
}
