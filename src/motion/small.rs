//! A downscaled grey frame, the working image of the camera-motion estimators, and the mapping
//! of its warps back to full resolution.

use super::Affine;
use crate::core::{Detection, Frame};

/// A downscaled grey frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Small {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
    /// Full-resolution pixels per small pixel.
    pub block: usize,
}

impl Small {
    /// Block-averages `frame`'s grey values in blocks of about `1 / scale` pixels, smaller where
    /// that would leave fewer than `min_side` pixels on the short side.
    pub fn of(frame: &Frame, scale: f64, min_side: u32) -> Small {
        let (w, h) = (frame.width() as usize, frame.height() as usize);
        let wanted = (1.0 / scale).round().max(1.0) as usize;
        let fits = (w.min(h) / min_side.max(1) as usize).max(1);
        let block = wanted.min(fits);
        let (sw, sh) = (w / block, h / block);
        let gray = frame.gray();
        let mut row = vec![0f32; w];
        let mut data = vec![0f32; sw * sh];
        for sy in 0..sh {
            for y in sy * block..(sy + 1) * block {
                gray.row_into(y as u32, &mut row);
                for (sx, cell) in data[sy * sw..(sy + 1) * sw].iter_mut().enumerate() {
                    *cell += row[sx * block..(sx + 1) * block].iter().sum::<f32>();
                }
            }
        }
        let n = (block * block) as f32;
        data.iter_mut().for_each(|v| *v /= n);
        Small {
            width: sw,
            height: sh,
            data,
            block,
        }
    }

    /// Pixels where features may be taken: not on a detection (a moving object), not in a
    /// `border` share of the image on each side, as boxmot masks them.
    pub fn feature_mask(&self, border: f64, detections: &[Detection]) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        let k = self.block as f64;
        let (bx, by) = (
            (w as f64 * border).ceil() as usize,
            (h as f64 * border).ceil() as usize,
        );
        let mut allowed = vec![false; w * h];
        for y in by..h.saturating_sub(by) {
            for x in bx..w.saturating_sub(bx) {
                allowed[y * w + x] = true;
            }
        }
        for d in detections {
            let b = &d.bbox;
            if !b.is_valid() {
                continue;
            }
            // Small pixel i covers full pixels [k i, k (i + 1)).
            let lo = |v: f64, n: usize| ((v / k).floor().max(0.0) as usize).min(n);
            let hi = |v: f64, n: usize| ((v / k).ceil().max(0.0) as usize).min(n);
            let (x0, x1) = (lo(b.x, w), hi(b.x + b.w, w));
            let (y0, y1) = (lo(b.y, h), hi(b.y + b.h, h));
            for y in y0..y1 {
                allowed[y * w + x0..y * w + x1].fill(false);
            }
        }
        allowed
    }

    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample; `None` outside the image.
    pub fn sample(&self, x: f64, y: f64) -> Option<f64> {
        if x < 0.0 || y < 0.0 || x > (self.width - 1) as f64 || y > (self.height - 1) as f64 {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let top = self.at(x0, y0) as f64 * (1.0 - fx) + self.at(x1, y0) as f64 * fx;
        let bottom = self.at(x0, y1) as f64 * (1.0 - fx) + self.at(x1, y1) as f64 * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// Central-difference gradients (OpenCV's ECC filters with [-0.5, 0, 0.5]).
    pub fn gradients(&self) -> (Small, Small) {
        let (w, h) = (self.width, self.height);
        let mut gx = vec![0f32; w * h];
        let mut gy = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
                gx[y * w + x] = (self.at(xr, y) - self.at(xl, y)) / (xr - xl).max(1) as f32;
                gy[y * w + x] = (self.at(x, yd) - self.at(x, yu)) / (yd - yu).max(1) as f32;
            }
        }
        let like = |data| Small {
            width: w,
            height: h,
            data,
            block: self.block,
        };
        (like(gx), like(gy))
    }
}

/// A small-image warp in full-resolution pixels. Small pixel `i` averages full pixels
/// `k i .. k i + k - 1`, so full `x = k xs + o` with `o = (k - 1) / 2`, and
/// `x' = R x + k t + (I - R) o`.
pub fn to_full_resolution(warp: &Affine, block: usize) -> Affine {
    let k = block as f64;
    let o = (k - 1.0) / 2.0;
    let [[a, b, tx], [c, d, ty]] = *warp;
    [
        [a, b, k * tx + (1.0 - a) * o - b * o],
        [c, d, k * ty - c * o + (1.0 - d) * o],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_offset_maps_small_pixels_to_full_ones() {
        // Identity stays identity at any block size.
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert_eq!(to_full_resolution(&id, 10), id);
        // A small-pixel shift is `block` full pixels.
        let m = to_full_resolution(&[[1.0, 0.0, 1.5], [0.0, 1.0, -2.0]], 4);
        assert_eq!((m[0][2], m[1][2]), (6.0, -8.0));
    }
}
