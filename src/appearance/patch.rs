//! The grey-patch embedder: each crop resampled to a fixed grid of grey values, zero-mean and
//! L2-normalised. The dot product of two such vectors is the zero-mean NCC of the two crops at
//! that grid ([`crate::verify::ncc::zncc`]), the appearance cue MDTC verifies with, so trackers
//! can use it where a drone is a few pixels wide and a ReID network sees nothing.

use super::{Embedder, Embedding, l2_normalise};
use crate::core::{BBox, Frame};
use crate::verify::ncc::Patch;

/// `width` x `height` grey samples per crop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GreyPatch {
    pub width: u32,
    pub height: u32,
}

impl Default for GreyPatch {
    /// 16 x 16: fine enough for a drone of 10-40 px, 256 floats per box.
    fn default() -> Self {
        Self {
            width: 16,
            height: 16,
        }
    }
}

impl GreyPatch {
    fn one(&self, frame: &Frame, bbox: &BBox) -> Embedding {
        let Some(patch) = Patch::extract(frame.gray(), bbox) else {
            return vec![0.0; self.dim()];
        };
        let mut v = patch.resized(self.width, self.height).data;
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        v.iter_mut().for_each(|x| *x -= mean);
        l2_normalise(&mut v);
        v
    }
}

impl Embedder for GreyPatch {
    fn embed(&mut self, frame: &Frame, boxes: &[BBox]) -> Vec<Embedding> {
        boxes.iter().map(|b| self.one(frame, b)).collect()
    }

    fn dim(&self) -> usize {
        (self.width * self.height) as usize
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::appearance::cosine;
    use crate::core::Pixels;
    use crate::verify::ncc::zncc;

    fn noise_frame(seed: u64, w: u32, h: u32) -> Frame {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let px = (0..w * h).map(|_| rng.random::<u8>()).collect();
        Frame::new(0, w, h, Pixels::Gray8(px)).unwrap()
    }

    #[test]
    fn the_dot_product_is_the_ncc_of_the_resampled_crops() {
        let frame = noise_frame(1, 64, 48);
        let boxes = [
            BBox::from_xywh(3.0, 4.0, 20.0, 12.0),
            BBox::from_xywh(30.5, 20.2, 9.0, 17.0),
        ];
        let mut e = GreyPatch {
            width: 8,
            height: 6,
        };
        let v = e.embed(&frame, &boxes);
        assert_eq!((v.len(), v[0].len()), (2, e.dim()));
        for x in &v {
            assert!((cosine(x, x) - 1.0).abs() < 1e-5, "unit length");
        }
        let patch = |b: &BBox| Patch::extract(frame.gray(), b).unwrap().resized(8, 6);
        let reference = zncc(&patch(&boxes[0]), &patch(&boxes[1])).unwrap();
        assert!((f64::from(cosine(&v[0], &v[1])) - reference).abs() < 1e-5);
    }

    #[test]
    fn the_same_target_brighter_elsewhere_is_the_same_and_a_flat_or_outside_box_is_zero() {
        // A bright blob on a dark sky, then the same blob shifted and brighter (thermal gain).
        let blob = |dx: u32, gain: u8| {
            let mut px = vec![10u8; 64 * 64];
            for y in 20..30 {
                for x in 20..26 {
                    px[y * 64 + x + dx as usize] = 10 + gain * ((x + y) % 3 + 1) as u8;
                }
            }
            Frame::new(0, 64, 64, Pixels::Gray8(px)).unwrap()
        };
        let mut e = GreyPatch::default();
        let a = e.embed(&blob(0, 20), &[BBox::from_xywh(17.0, 17.0, 12.0, 16.0)]);
        let b = e.embed(&blob(9, 40), &[BBox::from_xywh(26.0, 17.0, 12.0, 16.0)]);
        assert!(cosine(&a[0], &b[0]) > 0.99);
        let flat = e.embed(&blob(0, 20), &[BBox::from_xywh(40.0, 40.0, 8.0, 8.0)]);
        let outside = e.embed(&blob(0, 20), &[BBox::from_xywh(100.0, 0.0, 8.0, 8.0)]);
        for v in [&flat[0], &outside[0]] {
            assert!(v.iter().all(|&x| x == 0.0) && v.len() == e.dim());
        }
    }
}
