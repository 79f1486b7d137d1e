//! BoT-SORT's `sparseOptFlow` camera-motion estimate (`tracker/gmc.py`, as boxmot runs it):
//! Shi-Tomasi corners of the previous frame (`goodFeaturesToTrack`: maxCorners 1000, quality
//! 0.01, minDistance 1, blockSize 3), tracked into the current frame by pyramidal Lucas-Kanade
//! (Bouguet's, `calcOpticalFlowPyrLK`: window 21, 3 levels, 30 iterations or 0.01 px), and a
//! 4-degree-of-freedom similarity fitted by RANSAC (`estimateAffinePartial2D`: two-point
//! samples, 3 px, confidence 0.99) with a least-squares refit on its inliers.
//!
//! Both frames are downscaled first (`scale` 0.15, but never below `min_side` px on the short
//! side: a 320x256 thermal frame is worked at 160x128, BoT-SORT's own `downscale = 2`). Corners
//! are not taken on the detections (moving objects) nor in a 2% border, as boxmot masks them.
//! No crate offers the three steps together with OpenCV's conventions; `benchmarks/gmc_parity.py`
//! checks this one against OpenCV.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::Affine;
use super::robust::{self, Pair, RansacParams, Similarity};
use super::sequential::{PairEstimator, Rejection};
use super::small::Small;
use crate::core::Detection;

/// The references' settings; `min_side` and `border` are ours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseFlowParams {
    pub scale: f64,
    pub min_side: u32,
    pub max_corners: usize,
    pub quality: f32,
    pub min_distance: f32,
    pub window: usize,
    pub levels: usize,
    pub max_iterations: u32,
    pub eps: f32,
    /// Smallest eigenvalue of a window's gradient matrix, per pixel, of a point worth tracking,
    /// for grey values in 0..1 and per-pixel gradients: OpenCV's `minEigThreshold` 1e-4 is in
    /// its fixed-point units (8-bit values, unnormalised Scharr, / 2^20), 63.5x these.
    pub min_eigen: f32,
    pub ransac: RansacParams,
    /// Share of the frame on each side where corners are not taken.
    pub border: f64,
}

impl SparseFlowParams {
    /// The replicated border every pyramid level carries: a point is tracked while its window's
    /// centre stays within `window / 2` px of the image, so its window reaches `window` px out.
    fn pad(&self) -> usize {
        self.window + 1
    }
}

impl Default for SparseFlowParams {
    fn default() -> Self {
        Self {
            scale: 0.15,
            min_side: 96,
            max_corners: 1000,
            quality: 0.01,
            min_distance: 1.0,
            window: 21,
            levels: 3,
            max_iterations: 30,
            eps: 0.01,
            min_eigen: 1e-4 / 63.5,
            ransac: RansacParams::default(),
            border: 0.02,
        }
    }
}

/// A float image with a border of replicated pixels on every side (`pad`, enough for the LK
/// window of any point the tracker samples), so that windows and filters read neighbours without
/// clamping. Pixel `(x, y)` is at `(y + pad) * stride + x + pad` for `x` in `-pad..width + pad`.
#[derive(Debug, Clone)]
struct Level {
    width: usize,
    height: usize,
    pad: usize,
    stride: usize,
    data: Vec<f32>,
}

impl Level {
    /// `interior` (row-major, `width * height`) with `pad` replicated pixels around it.
    fn new(width: usize, height: usize, interior: &[f32], pad: usize) -> Self {
        let stride = width + 2 * pad;
        let mut data = Vec::with_capacity(stride * (height + 2 * pad));
        for y in 0..height + 2 * pad {
            let row = &interior[(y.saturating_sub(pad)).min(height - 1) * width..][..width];
            data.extend(std::iter::repeat_n(row[0], pad));
            data.extend_from_slice(row);
            data.extend(std::iter::repeat_n(row[width - 1], pad));
        }
        Self {
            width,
            height,
            pad,
            stride,
            data,
        }
    }

    fn from_small(s: &Small, pad: usize) -> Self {
        let interior: Vec<f32> = s.data.iter().map(|v| v / 255.0).collect();
        Self::new(s.width, s.height, &interior, pad)
    }

    /// Row `y` (in `-pad..height + pad`) from column `-pad`.
    fn row(&self, y: isize) -> &[f32] {
        let start = (y + self.pad as isize) as usize * self.stride;
        &self.data[start..start + self.stride]
    }

    /// The pixel at `(x, y)`, clamped into the padded image (= the image's edge replicated).
    fn at(&self, x: isize, y: isize) -> f32 {
        let p = self.pad as isize;
        let x = x.clamp(-p, (self.width + self.pad) as isize - 1);
        let y = y.clamp(-p, (self.height + self.pad) as isize - 1);
        self.row(y)[(x + p) as usize]
    }

    /// The `(2 half + 1)^2` bilinear samples of the window centred on `(x, y)` into `out`, row by
    /// row. All share one fractional offset, so the weights are computed once; a window inside
    /// the padded image (every window the tracker asks for) reads without clamping.
    fn window(&self, x: f32, y: f32, half: isize, out: &mut Vec<f32>) {
        out.clear();
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (w00, w01, w10, w11) = (
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        );
        let (xi, yi) = (x0 as isize, y0 as isize);
        let p = self.pad as isize;
        let inside = xi - half >= -p
            && yi - half >= -p
            && xi + half + 1 < (self.width + self.pad) as isize
            && yi + half + 1 < (self.height + self.pad) as isize;
        let n = (2 * half + 1) as usize;
        if inside {
            let (s, col) = (self.stride, (xi - half + p) as usize);
            let first = (yi - half + p) as usize * s + col;
            if fx == 0.0 && fy == 0.0 {
                // On the pixel grid (corners are found at whole pixels): the pixels themselves.
                for row in 0..n {
                    out.extend_from_slice(&self.data[first + row * s..][..n]);
                }
                return;
            }
            out.resize(n * n, 0.0);
            for (row, dst) in out.chunks_exact_mut(n).enumerate() {
                let start = first + row * s;
                // Two rows of n + 1 pixels: contiguous slices, so the loop vectorises.
                let (a, b) = (&self.data[start..][..n], &self.data[start + 1..][..n]);
                let (c, d) = (
                    &self.data[start + s..][..n],
                    &self.data[start + s + 1..][..n],
                );
                for k in 0..n {
                    dst[k] = w00 * a[k] + w01 * b[k] + w10 * c[k] + w11 * d[k];
                }
            }
        } else {
            for dy in -half..=half {
                for dx in -half..=half {
                    let (px, py) = (xi + dx, yi + dy);
                    out.push(
                        w00 * self.at(px, py)
                            + w01 * self.at(px + 1, py)
                            + w10 * self.at(px, py + 1)
                            + w11 * self.at(px + 1, py + 1),
                    );
                }
            }
        }
    }

    /// `pyrDown`: the 5-tap binomial filter [1 4 6 4 1] / 16 in both directions, every second
    /// pixel kept.
    fn down(&self) -> Self {
        let (w, h) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let tap =
            |a: f32, b: f32, c: f32, d: f32, e: f32| (a + 4.0 * b + 6.0 * c + 4.0 * d + e) / 16.0;
        // Horizontal pass on every row from -2 to height + 2, then vertical on the kept rows.
        let rows = self.height + 4;
        let mut horiz = vec![0f32; w * rows];
        for y in 0..rows {
            let r = &self.row(y as isize - 2)[self.pad - 2..];
            for x in 0..w {
                let c = 2 * x + 2;
                horiz[y * w + x] = tap(r[c - 2], r[c - 1], r[c], r[c + 1], r[c + 2]);
            }
        }
        let mut data = vec![0f32; w * h];
        for y in 0..h {
            let c = 2 * y + 2;
            for x in 0..w {
                let v = |yy: usize| horiz[yy * w + x];
                data[y * w + x] = tap(v(c - 2), v(c - 1), v(c), v(c + 1), v(c + 2));
            }
        }
        Level::new(w, h, &data, self.pad)
    }

    /// Scharr derivatives (x, y), per pixel (OpenCV's LK uses Scharr's 3x3 kernels).
    fn derivatives(&self) -> (Level, Level) {
        let (w, h) = (self.width, self.height);
        let mut gx = vec![0f32; w * h];
        let mut gy = vec![0f32; w * h];
        for y in 0..h {
            let at = |dy: isize| &self.row(y as isize + dy)[self.pad - 1..];
            let (up, mid, down) = (at(-1), at(0), at(1));
            for x in 0..w {
                let i = y * w + x;
                gx[i] = (3.0 * (up[x + 2] - up[x])
                    + 10.0 * (mid[x + 2] - mid[x])
                    + 3.0 * (down[x + 2] - down[x]))
                    / 32.0;
                gy[i] = (3.0 * (down[x] - up[x])
                    + 10.0 * (down[x + 1] - up[x + 1])
                    + 3.0 * (down[x + 2] - up[x + 2]))
                    / 32.0;
            }
        }
        (
            Level::new(w, h, &gx, self.pad),
            Level::new(w, h, &gy, self.pad),
        )
    }
}
/// `buildOpticalFlowPyramid`: up to `levels` halvings, stopping before a level no larger than
/// the window.
fn pyramid(base: Level, levels: usize, window: usize) -> Vec<Level> {
    let mut out = vec![base];
    for _ in 0..levels {
        let last = &out[out.len() - 1];
        if last.width.div_ceil(2) <= window || last.height.div_ceil(2) <= window {
            break;
        }
        let next = last.down();
        out.push(next);
    }
    out
}

/// Smaller eigenvalue of the 2x2 symmetric matrix [[a, b], [b, c]].
fn min_eigen(a: f32, b: f32, c: f32) -> f32 {
    (a + c) / 2.0 - (((a - c) / 2.0).powi(2) + b * b).sqrt()
}

/// `goodFeaturesToTrack` with `blockSize` 3 on the unmasked pixels (`allowed`).
fn corners(img: &Level, allowed: &[bool], p: &SparseFlowParams) -> Vec<(f32, f32)> {
    let (w, h) = (img.width, img.height);
    // Sobel 3x3 derivatives, then the structure tensor summed over 3x3 blocks (border
    // replicated, as OpenCV's BORDER_REFLECT_101 differs only on the outermost pixel, which
    // the border mask excludes anyway).
    let (pw, ph) = (w + 2, h + 2);
    let mut dx2 = vec![0f32; pw * ph];
    let mut dy2 = vec![0f32; pw * ph];
    let mut dxy = vec![0f32; pw * ph];
    for y in 0..h {
        let at = |dy: isize| &img.row(y as isize + dy)[img.pad - 1..];
        let (up, mid, down) = (at(-1), at(0), at(1));
        for x in 0..w {
            let gx = up[x + 2] + 2.0 * mid[x + 2] + down[x + 2] - up[x] - 2.0 * mid[x] - down[x];
            let gy =
                down[x] + 2.0 * down[x + 1] + down[x + 2] - up[x] - 2.0 * up[x + 1] - up[x + 2];
            let i = (y + 1) * pw + x + 1;
            dx2[i] = gx * gx;
            dy2[i] = gy * gy;
            dxy[i] = gx * gy;
        }
    }
    // The tensor of each pixel's 3x3 block, by separable sums; the padding ring is zero (the
    // block stops at the edge).
    let block = |m: &[f32]| -> Vec<f32> {
        let mut rows = vec![0f32; pw * ph];
        for y in 0..ph {
            let r = &m[y * pw..(y + 1) * pw];
            for x in 1..pw - 1 {
                rows[y * pw + x] = r[x - 1] + r[x] + r[x + 1];
            }
        }
        let mut out = vec![0f32; w * h];
        for y in 0..h {
            let (a, b, c) = (
                &rows[y * pw..],
                &rows[(y + 1) * pw..],
                &rows[(y + 2) * pw..],
            );
            for x in 0..w {
                out[y * w + x] = a[x + 1] + b[x + 1] + c[x + 1];
            }
        }
        out
    };
    let (sxx, sxy, syy) = (block(&dx2), block(&dxy), block(&dy2));
    let eig: Vec<f32> = (0..w * h)
        .map(|i| min_eigen(sxx[i], sxy[i], syy[i]))
        .collect();
    let max = eig.iter().copied().fold(0.0, f32::max);
    if max <= 0.0 {
        return Vec::new();
    }
    let thresh = max * p.quality;
    // Local maxima of the 3x3 neighbourhood above the threshold, strongest first.
    let mut candidates: Vec<(f32, usize, usize)> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let v = eig[y * w + x];
            if v <= thresh || !allowed[y * w + x] {
                continue;
            }
            let is_max = (y.saturating_sub(1)..(y + 2).min(h))
                .all(|yy| (x.saturating_sub(1)..(x + 2).min(w)).all(|xx| eig[yy * w + xx] <= v));
            if is_max {
                candidates.push((v, x, y));
            }
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.2, a.1).cmp(&(b.2, b.1))));
    // minDistance on a grid of cells that size.
    let cell = p.min_distance.max(1.0);
    let (gw, gh) = (
        (w as f32 / cell).ceil() as usize,
        (h as f32 / cell).ceil() as usize,
    );
    let mut grid: Vec<Vec<(f32, f32)>> = vec![Vec::new(); gw * gh];
    let mut out = Vec::new();
    for (_, x, y) in candidates {
        let (fx, fy) = (x as f32, y as f32);
        let (cx, cy) = ((fx / cell) as usize, (fy / cell) as usize);
        let near = (cy.saturating_sub(1)..(cy + 2).min(gh)).any(|gy| {
            (cx.saturating_sub(1)..(cx + 2).min(gw)).any(|gx| {
                grid[gy * gw + gx]
                    .iter()
                    .any(|&(ox, oy)| (ox - fx).powi(2) + (oy - fy).powi(2) < p.min_distance.powi(2))
            })
        });
        if near {
            continue;
        }
        grid[cy * gw + cx].push((fx, fy));
        out.push((fx, fy));
        if out.len() == p.max_corners {
            break;
        }
    }
    out
}

/// `sum (i - j) gx`, `sum (i - j) gy` over a window, in 8 lanes so that it vectorises.
fn mismatch(i: &[f32], j: &[f32], gx: &[f32], gy: &[f32]) -> (f32, f32) {
    let (mut bx, mut by) = ([0f32; 8], [0f32; 8]);
    let n = i.len() / 8 * 8;
    for k in (0..n).step_by(8) {
        for l in 0..8 {
            let diff = i[k + l] - j[k + l];
            bx[l] += diff * gx[k + l];
            by[l] += diff * gy[k + l];
        }
    }
    let (mut sx, mut sy) = (bx.iter().sum::<f32>(), by.iter().sum::<f32>());
    for k in n..i.len() {
        let diff = i[k] - j[k];
        sx += diff * gx[k];
        sy += diff * gy[k];
    }
    (sx, sy)
}

/// Pyramidal Lucas-Kanade (Bouguet) of `points` of `prev` into `next`; `None` for a point lost.
/// `derivs` are `prev`'s Scharr derivatives per level.
fn track(
    prev: &[Level],
    derivs: &[(Level, Level)],
    next: &[Level],
    points: &[(f32, f32)],
    p: &SparseFlowParams,
) -> Vec<Option<(f32, f32)>> {
    let half = (p.window / 2) as isize;
    let area = (p.window * p.window) as f32;
    let top = prev.len().min(next.len()) - 1;
    let (mut iv, mut gxv, mut gyv, mut jv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    points
        .iter()
        .map(|&(px, py)| {
            let mut guess = (0f32, 0f32);
            for level in (0..=top).rev() {
                let scale = (1usize << level) as f32;
                let (lx, ly) = (px / scale, py / scale);
                let j = &next[level];
                let (ix, iy) = &derivs[level];
                // The window of the previous frame: values, gradients and their matrix.
                prev[level].window(lx, ly, half, &mut iv);
                ix.window(lx, ly, half, &mut gxv);
                iy.window(lx, ly, half, &mut gyv);
                let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
                for (&gx, &gy) in gxv.iter().zip(&gyv) {
                    a += gx * gx;
                    b += gx * gy;
                    c += gy * gy;
                }
                // As OpenCV: a flat window or a step out of the image loses the point on the
                // finest level; on coarser ones that level is skipped, the guess kept.
                let det = a * c - b * b;
                if min_eigen(a, b, c) / area < p.min_eigen || det.abs() < f32::EPSILON {
                    if level == 0 {
                        return None;
                    }
                    guess = (2.0 * guess.0, 2.0 * guess.1);
                    continue;
                }
                let mut d = (0f32, 0f32);
                let mut last = (0f32, 0f32);
                for k in 0..p.max_iterations {
                    let (nx, ny) = (lx + guess.0 + d.0, ly + guess.1 + d.1);
                    if nx < -(half as f32)
                        || ny < -(half as f32)
                        || nx >= j.width as f32
                        || ny >= j.height as f32
                    {
                        if level == 0 {
                            return None;
                        }
                        break;
                    }
                    j.window(nx, ny, half, &mut jv);
                    let (bx, by) = mismatch(&iv, &jv, &gxv, &gyv);
                    let step = ((c * bx - b * by) / det, (a * by - b * bx) / det);
                    d = (d.0 + step.0, d.1 + step.1);
                    if step.0 * step.0 + step.1 * step.1 < p.eps * p.eps {
                        break;
                    }
                    // An oscillation between two positions: settle in the middle (as OpenCV).
                    if k > 0 && (step.0 + last.0).abs() < p.eps && (step.1 + last.1).abs() < p.eps {
                        d = (d.0 - step.0 / 2.0, d.1 - step.1 / 2.0);
                        break;
                    }
                    last = step;
                }
                guess = if level > 0 {
                    (2.0 * (guess.0 + d.0), 2.0 * (guess.1 + d.1))
                } else {
                    (guess.0 + d.0, guess.1 + d.1)
                };
            }
            let (nx, ny) = (px + guess.0, py + guess.1);
            let inside =
                nx >= 0.0 && ny >= 0.0 && nx < next[0].width as f32 && ny < next[0].height as f32;
            (inside && nx.is_finite() && ny.is_finite()).then_some((nx, ny))
        })
        .collect()
}

/// What is kept of a frame: its pyramid, the pyramid's derivatives, and its corners.
#[derive(Debug, Clone)]
pub struct Tracked {
    pyramid: Vec<Level>,
    derivatives: Vec<(Level, Level)>,
    corners: Vec<(f32, f32)>,
}

/// BoT-SORT's `sparseOptFlow` between two frames; [`super::sequential::Sequential`] runs it
/// over a stream.
#[derive(Debug, Clone, Default)]
pub struct SparseFlow {
    params: SparseFlowParams,
}

impl SparseFlow {
    pub fn new(params: SparseFlowParams) -> Self {
        Self { params }
    }
}

impl PairEstimator for SparseFlow {
    type Memory = Tracked;

    fn working_size(&self) -> (f64, u32) {
        (self.params.scale, self.params.min_side)
    }

    fn prepare(&self, small: Small, detections: &[Detection]) -> Tracked {
        let allowed = small.feature_mask(self.params.border, detections);
        let pyramid = pyramid(
            Level::from_small(&small, self.params.pad()),
            self.params.levels,
            self.params.window,
        );
        Tracked {
            corners: corners(&pyramid[0], &allowed, &self.params),
            derivatives: pyramid.iter().map(Level::derivatives).collect(),
            pyramid,
        }
    }

    fn compare(&self, prev: &Tracked, curr: &Tracked) -> Result<Affine, Rejection> {
        if prev.corners.len() < 5 {
            return Err(Rejection::Textureless);
        }
        let tracked = track(
            &prev.pyramid,
            &prev.derivatives,
            &curr.pyramid,
            &prev.corners,
            &self.params,
        );
        let pairs: Vec<Pair> = prev
            .corners
            .iter()
            .zip(&tracked)
            .filter_map(|(&a, b)| b.map(|b| ((a.0 as f64, a.1 as f64), (b.0 as f64, b.1 as f64))))
            .collect();
        if pairs.len() < 5 {
            return Err(Rejection::Untracked);
        }
        // Seeded per call: the same frames give the same estimate.
        let mut rng = ChaCha8Rng::seed_from_u64(pairs.len() as u64);
        let (Similarity(m), inliers) =
            robust::ransac::<Similarity>(&pairs, &self.params.ransac, &mut rng)
                .ok_or(Rejection::Inconsistent)?;
        if inliers.len() < 4 || 2 * inliers.len() < pairs.len() {
            return Err(Rejection::Inconsistent);
        }
        let level = &curr.pyramid[0];
        robust::plausible(&m, level.width, level.height)?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Frame, Pixels};
    use crate::motion::MotionCompensator;
    use crate::motion::sequential::Sequential;
    use crate::motion::test_scenes::{corner_error, scene_frame};

    #[test]
    fn recovers_known_camera_motions_at_full_resolution() {
        for (shift, theta) in [((6.0, -4.0), 0.0), ((-11.5, 3.25), 0.01), ((0.0, 0.0), 0.0)] {
            let prev = scene_frame(3, 320, 256, (0.0, 0.0), 0.0);
            let curr = scene_frame(3, 320, 256, shift, theta);
            let mut gmc = Sequential::new(SparseFlow::new(SparseFlowParams::default()));
            assert_eq!(gmc.estimate(Some(&prev), &[]), None);
            assert_eq!(gmc.rejection(), Some(Rejection::NoPrevious));
            let m = gmc.estimate(Some(&curr), &[]).expect("estimated");
            let err = corner_error(&m, shift, theta, 320.0, 256.0);
            assert!(
                err < 1.0,
                "shift {shift:?} theta {theta}: corner error {err} ({m:?})"
            );
        }
    }

    #[test]
    fn flat_frames_and_cuts_are_rejected_not_guessed() {
        let flat = Frame::new(0, 160, 128, Pixels::Gray8(vec![90; 160 * 128])).unwrap();
        let mut gmc = Sequential::new(SparseFlow::new(SparseFlowParams::default()));
        gmc.estimate(Some(&flat), &[]);
        assert_eq!(gmc.estimate(Some(&flat), &[]), None);
        assert_eq!(gmc.rejection(), Some(Rejection::Textureless));
        gmc.reset();
        gmc.estimate(Some(&scene_frame(1, 160, 128, (0.0, 0.0), 0.0)), &[]);
        assert_eq!(
            gmc.estimate(Some(&scene_frame(2, 160, 128, (0.0, 0.0), 0.0)), &[]),
            None
        );
        assert!(gmc.rejection().is_some_and(|r| r != Rejection::NoPrevious));
    }

    /// Windows read from the padded level equal bilinear samples of the image with clamped
    /// coordinates (the edge replicated), inside, across the edge and far out.
    #[test]
    fn windows_replicate_the_edge() {
        let (w, h) = (23, 17);
        let interior: Vec<f32> = (0..w * h)
            .map(|i| ((i * 37) % 101) as f32 / 100.0)
            .collect();
        let pixel = |x: isize, y: isize| {
            interior[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize]
        };
        let half = 5;
        let level = Level::new(w, h, &interior, 2 * half as usize + 2);
        let mut got = Vec::new();
        for (x, y) in [
            (11.0, 8.0),
            (11.25, 8.5),
            (0.5, 0.75),
            (-4.5, 16.9),
            (22.9, -3.2),
            (-60.0, 40.5),
        ] {
            level.window(x, y, half, &mut got);
            let (x0, y0) = (f32::floor(x), f32::floor(y));
            let (fx, fy) = (x - x0, y - y0);
            let mut want = Vec::new();
            for dy in -half..=half {
                for dx in -half..=half {
                    let (px, py) = (x0 as isize + dx, y0 as isize + dy);
                    want.push(
                        (1.0 - fx) * (1.0 - fy) * pixel(px, py)
                            + fx * (1.0 - fy) * pixel(px + 1, py)
                            + (1.0 - fx) * fy * pixel(px, py + 1)
                            + fx * fy * pixel(px + 1, py + 1),
                    );
                }
            }
            assert_eq!(got.len(), want.len());
            for (g, e) in got.iter().zip(&want) {
                assert!((g - e).abs() < 1e-6, "({x}, {y}): {g} vs {e}");
            }
        }
    }

    #[test]
    fn corners_are_not_taken_on_detections_or_the_border() {
        let frame = scene_frame(5, 320, 256, (0.0, 0.0), 0.0);
        let gmc = SparseFlow::new(SparseFlowParams::default());
        let small = Small::of(&frame, gmc.params.scale, gmc.params.min_side);
        assert_eq!(small.block, 2, "320x256 is worked at 160x128");
        let det = Detection::new(BBox::from_xywh(100.0, 60.0, 41.0, 30.0), 0.9, 0);
        let allowed = small.feature_mask(gmc.params.border, &[det]);
        let level = Level::from_small(&small, gmc.params.pad());
        let found = corners(&level, &allowed, &gmc.params);
        assert!(found.len() > 20, "{} corners", found.len());
        for &(x, y) in &found {
            let (fx, fy) = (x as f64 * 2.0, y as f64 * 2.0);
            assert!(
                !(98.0..=142.0).contains(&fx) || !(58.0..=92.0).contains(&fy),
                "{x},{y}"
            );
            assert!(
                (4.0..156.0).contains(&x) && (3.0..125.0).contains(&y),
                "{x},{y}"
            );
        }
    }
}
