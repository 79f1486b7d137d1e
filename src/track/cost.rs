//! Association costs shared by the multi-object trackers: IoU-family similarity and distance
//! matrices and ByteTrack's score fusion.
//!
//! Matrices are row-major, one row per track and one column per detection, as
//! [`super::assign`] takes them.

use crate::core::BBox;

/// A dense `rows x cols` matrix of `f64`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    /// Fills entry `(r, c)` with `f(r, c)`.
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> f64) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                data.push(f(r, c));
            }
        }
        Self { rows, cols, data }
    }

    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }

    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        self.data[r * self.cols + c] = v;
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The largest entry; `None` when empty.
    pub fn max(&self) -> Option<f64> {
        self.data.iter().copied().reduce(f64::max)
    }

    /// Applies `f` to every entry.
    pub fn map(mut self, f: impl Fn(f64) -> f64) -> Self {
        for v in &mut self.data {
            *v = f(*v);
        }
        self
    }
}

/// Which member of the IoU family a cost uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Similarity {
    Iou,
    /// Generalised IoU (Rezatofighi et al., CVPR 2019), in [-1, 1].
    Giou,
    /// Distance IoU (Zheng et al., AAAI 2020), in [-1, 1].
    Diou,
}

impl Similarity {
    /// The similarity of two boxes; 0 when a coordinate is NaN, so a cost matrix never holds NaN.
    pub fn of(self, a: &BBox, b: &BBox) -> f64 {
        let v = match self {
            Self::Iou => a.iou(b),
            Self::Giou => a.giou(b),
            Self::Diou => a.diou(b),
        };
        if v.is_nan() { 0.0 } else { v }
    }
}

/// `sim[t][d]` between track boxes and detection boxes.
pub fn similarity(kind: Similarity, tracks: &[BBox], dets: &[BBox]) -> Matrix {
    Matrix::from_fn(tracks.len(), dets.len(), |t, d| {
        kind.of(&tracks[t], &dets[d])
    })
}

/// IoU matrix (no "+1 pixel" convention, as SORT's `iou_batch` and Ultralytics compute it).
pub fn iou(tracks: &[BBox], dets: &[BBox]) -> Matrix {
    similarity(Similarity::Iou, tracks, dets)
}

/// Distance `1 - sim`, ByteTrack's `iou_distance` (and its GIoU/DIoU counterparts, in [0, 2]).
pub fn distance(kind: Similarity, tracks: &[BBox], dets: &[BBox]) -> Matrix {
    similarity(kind, tracks, dets).map(|s| 1.0 - s)
}

/// ByteTrack's `fuse_score`: the similarity `1 - cost` is multiplied by the detection's score,
/// so a confident detection is preferred at equal overlap; returns the fused cost.
pub fn fuse_score(cost: Matrix, scores: &[f32]) -> Matrix {
    assert_eq!(cost.cols, scores.len(), "fuse_score: one score per column");
    let mut cost = cost;
    for r in 0..cost.rows {
        for (c, &s) in scores.iter().enumerate() {
            let sim = 1.0 - cost.get(r, c);
            cost.set(r, c, 1.0 - sim * s as f64);
        }
    }
    cost
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrices_are_track_major_and_match_the_box_functions() {
        let tracks = [
            BBox::from_xywh(0.0, 0.0, 10.0, 10.0),
            BBox::from_xywh(5.0, 0.0, 10.0, 10.0),
        ];
        let dets = [
            BBox::from_xywh(0.0, 0.0, 10.0, 10.0),
            BBox::from_xywh(20.0, 0.0, 10.0, 10.0),
            BBox::from_xywh(10.0, 0.0, 10.0, 10.0),
        ];
        let m = iou(&tracks, &dets);
        assert_eq!((m.rows, m.cols), (2, 3));
        assert_eq!(m.get(0, 0), 1.0);
        assert_eq!(m.get(0, 1), 0.0);
        assert!((m.get(1, 2) - 1.0 / 3.0).abs() < 1e-12);
        for kind in [Similarity::Iou, Similarity::Giou, Similarity::Diou] {
            let d = distance(kind, &tracks, &dets);
            for (t, tb) in tracks.iter().enumerate() {
                for (c, db) in dets.iter().enumerate() {
                    assert_eq!(d.get(t, c), 1.0 - kind.of(tb, db));
                }
            }
        }
        // Disjoint boxes: GIoU and DIoU still rank the nearer one higher, IoU cannot.
        let g = similarity(Similarity::Giou, &tracks[..1], &dets[1..]);
        assert!(g.get(0, 1) > g.get(0, 0));
        assert_eq!(m.max(), Some(1.0));
    }

    #[test]
    fn swept_iou_equals_the_dense_matrix() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut boxes = |n: usize| -> Vec<BBox> {
            (0..n)
                .map(|_| {
                    BBox::from_xywh(
                        rng.random_range(0.0..300.0),
                        rng.random_range(0.0..200.0),
                        rng.random_range(1.0..60.0),
                        rng.random_range(1.0..60.0),
                    )
                })
                .collect()
        };
        for (nt, nd) in [(40, 30), (100, 120), (3, 200)] {
            let (t, d) = (boxes(nt), boxes(nd));
            let dense = Matrix::from_fn(nt, nd, |i, j| t[i].iou(&d[j]));
            assert_eq!(iou(&t, &d), dense);
            assert!(dense.data.iter().filter(|v| **v > 0.0).count() > 10);
        }
    }

    #[test]
    fn fuse_score_scales_the_similarity() {
        let cost = Matrix {
            rows: 1,
            cols: 2,
            data: vec![0.2, 0.5],
        };
        let fused = fuse_score(cost, &[0.5, 1.0]);
        assert!((fused.get(0, 0) - (1.0 - 0.8 * 0.5)).abs() < 1e-12);
        assert!((fused.get(0, 1) - 0.5).abs() < 1e-12);
    }
}
