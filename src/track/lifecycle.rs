//! The multi-object track lifecycle shared by every MOT tracker: ids, states, counters, the
//! per-frame output and the record of ended tracks.
//!
//! tentative -> confirmed -> lost -> removed: a track starts tentative, is confirmed by enough
//! matched detections (each algorithm says how many), becomes lost while it goes unmatched, and
//! is removed when it stays lost too long, was never confirmed, or duplicates another track. A
//! lost track matched again is confirmed again. Removal is reported once, in
//! [`MultiOutput::ended`], with its [`EndReason`]; nothing of a removed track is kept.

use serde::{Deserialize, Serialize};

use crate::appearance::Embedding;
use crate::core::{BBox, ClassId, Detection};

/// Where a track is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackState {
    /// Started, not yet confirmed by enough detections.
    Tentative,
    /// Matched to a detection on its latest frame and confirmed.
    Confirmed,
    /// Unmatched on its latest frame(s), predicted by its motion model.
    Lost,
    /// Ended; only seen in [`EndedTrack`].
    Removed,
}

/// Why a track ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Unmatched for longer than the tracker allows (`max_age`, `track_buffer`).
    Expired,
    /// A tentative track that missed its confirmation (ByteTrack's unconfirmed tracks).
    Unconfirmed,
    /// Overlapped a longer-lived track (ByteTrack's duplicate removal).
    Duplicate,
    /// Its motion model produced an invalid box (SORT drops NaN predictions).
    Degenerate,
}

/// One reported track on one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Per stream, from 1, in creation order.
    pub id: u64,
    pub bbox: BBox,
    /// Score of the latest matched detection.
    pub score: f32,
    /// Class of the latest matched detection (the trackers are class-agnostic).
    pub class: ClassId,
    pub state: TrackState,
    /// Frames with a matched detection, the first one included.
    pub hits: u32,
    /// Frames since the track started (0 on its first frame).
    pub age: u32,
    /// Frames since the latest matched detection (0 = matched on this frame).
    pub time_since_update: u32,
}

/// A track that ended on this frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EndedTrack {
    pub id: u64,
    pub reason: EndReason,
    pub hits: u32,
    pub age: u32,
    /// The last box the track had (its prediction when it was lost).
    pub last_bbox: BBox,
}

/// One frame's answer of a multi-object tracker. Both lists are sorted by id.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MultiOutput {
    /// The tracks the algorithm reports on this frame (what a MOTChallenge file holds).
    pub tracks: Vec<Track>,
    /// Tracks removed on this frame.
    pub ended: Vec<EndedTrack>,
}

impl MultiOutput {
    /// Sorts both lists by id, so output order never depends on internal list order.
    pub fn sorted(mut self) -> Self {
        self.tracks.sort_by_key(|t| t.id);
        self.ended.sort_by_key(|t| t.id);
        self
    }
}

/// The detections a tracker can use: finite, positive-size boxes with a finite score. Borrowed
/// when all are (the usual case), so the check costs no copy.
pub fn usable(detections: &[Detection]) -> std::borrow::Cow<'_, [Detection]> {
    let ok = |d: &Detection| d.bbox.is_valid() && d.score.is_finite();
    if detections.iter().all(ok) {
        std::borrow::Cow::Borrowed(detections)
    } else {
        std::borrow::Cow::Owned(detections.iter().copied().filter(ok).collect())
    }
}

/// [`usable`] for a tracker that reads the detections' embeddings too: the usable detections
/// and their embeddings, still in the same order (one per detection).
pub fn usable_with_embeddings<'a>(
    detections: &'a [Detection],
    embeddings: Option<&'a [Embedding]>,
) -> (
    std::borrow::Cow<'a, [Detection]>,
    Option<std::borrow::Cow<'a, [Embedding]>>,
) {
    let dets = usable(detections);
    let emb = match (&dets, embeddings) {
        (std::borrow::Cow::Owned(_), Some(e)) => Some(std::borrow::Cow::Owned(
            detections
                .iter()
                .zip(e)
                .filter(|(d, _)| d.bbox.is_valid() && d.score.is_finite())
                .map(|(_, e)| e.clone())
                .collect(),
        )),
        (_, e) => e.map(std::borrow::Cow::Borrowed),
    };
    (dets, emb)
}

/// Hands out track ids of one stream: 1, 2, 3, ...
#[derive(Debug, Clone)]
pub struct IdAllocator {
    next: u64,
}

impl Default for IdAllocator {
    fn default() -> Self {
        Self { next: 1 }
    }
}

impl IdAllocator {
    pub fn next_id(&mut self) -> u64 {
        let id = self.next;
        self.next += 1;
        id
    }
}

/// The counters and identity every track carries, whatever its motion model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackMeta {
    pub id: u64,
    pub state: TrackState,
    pub score: f32,
    pub class: ClassId,
    pub hits: u32,
    pub age: u32,
    pub time_since_update: u32,
}

impl TrackMeta {
    /// A new tentative track started by `det`.
    pub fn new(id: u64, det: &Detection) -> Self {
        Self {
            id,
            state: TrackState::Tentative,
            score: det.score,
            class: det.class,
            hits: 1,
            age: 0,
            time_since_update: 0,
        }
    }

    /// A new frame began: one frame older and one more frame since the last match.
    pub fn step(&mut self) {
        self.age = self.age.saturating_add(1);
        self.time_since_update = self.time_since_update.saturating_add(1);
    }

    /// Matched to `det` on this frame.
    pub fn hit(&mut self, det: &Detection) {
        self.hits = self.hits.saturating_add(1);
        self.time_since_update = 0;
        self.score = det.score;
        self.class = det.class;
    }

    /// The output record with box `bbox`.
    pub fn track(&self, bbox: BBox) -> Track {
        Track {
            id: self.id,
            bbox,
            score: self.score,
            class: self.class,
            state: self.state,
            hits: self.hits,
            age: self.age,
            time_since_update: self.time_since_update,
        }
    }

    /// The record of this track ending for `reason`, last seen at `last_bbox`.
    pub fn ended(&self, reason: EndReason, last_bbox: BBox) -> EndedTrack {
        EndedTrack {
            id: self.id,
            reason,
            hits: self.hits,
            age: self.age,
            last_bbox,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unusable_detections_take_their_embeddings_with_them() {
        let good = |x| Detection::new(BBox::from_xywh(x, 0.0, 2.0, 2.0), 0.9, 0);
        let dets = [
            good(0.0),
            Detection::new(BBox::from_xywh(f64::NAN, 0.0, 2.0, 2.0), 0.9, 0),
            good(5.0),
        ];
        let emb = vec![vec![1.0], vec![2.0], vec![3.0]];
        let (d, e) = usable_with_embeddings(&dets, Some(&emb));
        assert_eq!(d.len(), 2);
        assert_eq!(e.unwrap().into_owned(), vec![vec![1.0], vec![3.0]]);
        let (d, e) = usable_with_embeddings(&dets[..1], Some(&emb[..1]));
        assert!(matches!(d, std::borrow::Cow::Borrowed(_)));
        assert!(matches!(e, Some(std::borrow::Cow::Borrowed(_))));
        assert!(usable_with_embeddings(&dets, None).1.is_none());
    }

    #[test]
    fn ids_start_at_one_and_counters_follow_the_frames() {
        let mut ids = IdAllocator::default();
        assert_eq!((ids.next_id(), ids.next_id()), (1, 2));
        let det = Detection::new(BBox::from_xywh(0.0, 0.0, 2.0, 2.0), 0.9, 3);
        let mut m = TrackMeta::new(7, &det);
        assert_eq!((m.hits, m.age, m.time_since_update), (1, 0, 0));
        m.step();
        m.step();
        assert_eq!((m.age, m.time_since_update), (2, 2));
        m.hit(&Detection::new(det.bbox, 0.4, 1));
        assert_eq!(
            (m.hits, m.time_since_update, m.score, m.class),
            (2, 0, 0.4, 1)
        );
        let e = m.ended(EndReason::Expired, det.bbox);
        assert_eq!(
            (e.id, e.reason, e.hits, e.age),
            (7, EndReason::Expired, 2, 2)
        );
    }

    #[test]
    fn output_is_sorted_by_id() {
        let det = Detection::new(BBox::from_xywh(0.0, 0.0, 2.0, 2.0), 0.9, 0);
        let t = |id| TrackMeta::new(id, &det).track(det.bbox);
        let out = MultiOutput {
            tracks: vec![t(3), t(1), t(2)],
            ended: vec![],
        }
        .sorted();
        let ids: Vec<u64> = out.tracks.iter().map(|t| t.id).collect();
        assert_eq!(ids, [1, 2, 3]);
    }
}
