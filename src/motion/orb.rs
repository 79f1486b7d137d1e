//! Feature-matching camera-motion estimates: `orb` (boxmot's `ORB` CMC: FAST corners with
//! threshold 20, ORB descriptors, brute-force Hamming 2-NN with a 0.9 ratio test, matches
//! gated to a quarter of the frame and to 2.5 standard deviations of the mean displacement,
//! then RANSAC similarity as `estimateAffinePartial2D`), and `orb_adalam` (DC-MOT: the same
//! matches filtered by local affine consistency, [`super::adalam`], then a RANSAC homography
//! with a 3 px reprojection threshold).
//!
//! ORB itself (Rublee et al., ICCV 2011) is written here: FAST-9 with OpenCV's score (the
//! largest threshold at which the pixel stays a corner) and 3x3 non-maximum suppression, the
//! intensity-centroid orientation over a radius-15 disc, and 256 steered BRIEF tests on a
//! Gaussian-smoothed image (7x7, sigma 2, as OpenCV). The test pattern is BRIEF's isotropic
//! Gaussian one, drawn from a fixed seed, not OpenCV's learned table, so descriptors do not
//! match OpenCV's bit for bit; `benchmarks/gmc_parity.py` compares the estimates. Frames are
//! worked downscaled like the other estimators: one pyramid level is enough between
//! consecutive frames, whose scale hardly changes.

use std::sync::OnceLock;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::Affine;
use super::adalam::{self, AdalamParams};
use super::robust::{self, Pair, Projective, RansacParams, Similarity};
use super::sequential::{PairEstimator, Rejection};
use super::small::Small;
use crate::core::Detection;

/// Settings of both ORB estimators (boxmot's where it has them; `min_side`, `max_features`
/// and `border` are ours).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbParams {
    pub scale: f64,
    /// Never work below this many pixels on the short side.
    pub min_side: u32,
    /// FAST threshold on 8-bit grey values.
    pub fast_threshold: f32,
    /// Corners kept per frame, strongest first (`ORB_create`'s `nfeatures`).
    pub max_features: usize,
    /// Lowe's ratio: a match is kept when its distance is below `ratio` x the second best.
    pub ratio: f32,
    /// Largest displacement of a match, as a share of the working image's width and height.
    pub max_spatial: f64,
    /// Matches further than this many standard deviations from the mean displacement are
    /// dropped (per axis).
    pub spread: f64,
    pub border: f64,
    pub ransac: RansacParams,
}

impl Default for OrbParams {
    fn default() -> Self {
        Self {
            scale: 0.15,
            min_side: 128,
            fast_threshold: 20.0,
            max_features: 500,
            ratio: 0.9,
            max_spatial: 0.25,
            spread: 2.5,
            border: 0.02,
            ransac: RansacParams::default(),
        }
    }
}

/// The two ways of turning matches into a motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MatchFilter {
    /// Ratio test, spatial gates, RANSAC similarity (boxmot's `orb`).
    RatioSimilarity,
    /// Local affine consistency, then RANSAC homography (DC-MOT's AdaLAM-based GMC).
    Adalam(AdalamParams),
}

/// Radius of the orientation disc and of the descriptor's test points (OpenCV's patchSize 31).
const PATCH_RADIUS: i32 = 15;
/// Test points lie within this radius so that any rotation keeps them inside the patch.
const TEST_RADIUS: f64 = 13.0;
/// Corners this close to the image edge have no full patch (plus the smoothing kernel).
const MARGIN: usize = PATCH_RADIUS as usize + 3;
const BITS: usize = 256;

/// FAST's Bresenham circle of radius 3, clockwise from the top.
const CIRCLE: [(i32, i32); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// A corner with its orientation and descriptor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    pub x: f32,
    pub y: f32,
    /// Radians, from the intensity centroid.
    pub angle: f32,
    pub descriptor: [u64; 4],
}

/// BRIEF's test pairs: coordinates i.i.d. Gaussian with sigma = patch / 5 (Calonder et al.'s
/// G II), kept inside `TEST_RADIUS`.
fn pattern() -> &'static [[(f32, f32); 2]; BITS] {
    static PATTERN: OnceLock<[[(f32, f32); 2]; BITS]> = OnceLock::new();
    PATTERN.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0x0b5e_55ed);
        let normal = Normal::new(0.0, 31.0 / 5.0).expect("valid sigma");
        let mut point = || loop {
            let (x, y): (f64, f64) = (normal.sample(&mut rng), normal.sample(&mut rng));
            if x.hypot(y) <= TEST_RADIUS {
                return (x as f32, y as f32);
            }
        };
        std::array::from_fn(|_| [point(), point()])
    })
}

/// FAST-9 score of the pixel at `i`: the largest `t` for which 9 contiguous circle pixels are
/// all brighter than centre + t or all darker than centre - t; `None` when it is not above
/// `threshold`.
fn fast_score(img: &[f32], stride: usize, i: usize, threshold: f32) -> Option<f32> {
    let centre = img[i];
    let at = |k: usize| {
        let (dx, dy) = CIRCLE[k];
        img[(i as isize + dy as isize * stride as isize + dx as isize) as usize] - centre
    };
    // Any 9 contiguous circle pixels include two of the four compass points.
    let compass = [at(0), at(4), at(8), at(12)];
    let brighter = compass.iter().filter(|&&d| d > threshold).count();
    let darker = compass.iter().filter(|&&d| d < -threshold).count();
    if brighter < 2 && darker < 2 {
        return None;
    }
    let d: [f32; 16] = std::array::from_fn(at);
    let mut best = f32::MIN;
    for start in 0..16 {
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for k in 0..9 {
            let v = d[(start + k) % 16];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        best = best.max(lo).max(-hi);
    }
    (best > threshold).then_some(best)
}

/// Separable Gaussian blur, 7 taps, sigma 2 (OpenCV's ORB smooths with this before BRIEF).
fn smooth(s: &Small) -> Vec<f32> {
    let k: [f32; 7] = {
        let raw: [f32; 7] = std::array::from_fn(|i| (-((i as f32 - 3.0).powi(2)) / 8.0).exp());
        let sum: f32 = raw.iter().sum();
        raw.map(|v| v / sum)
    };
    let (w, h) = (s.width, s.height);
    let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let mut rows = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            rows[y * w + x] = (0..7)
                .map(|t| k[t] * s.data[y * w + clamp(x as isize + t as isize - 3, w)])
                .sum();
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (0..7)
                .map(|t| k[t] * rows[clamp(y as isize + t as isize - 3, h) * w + x])
                .sum();
        }
    }
    out
}

/// ORB features of the unmasked pixels (`allowed`), strongest `max_features` first.
pub fn features(s: &Small, allowed: &[bool], p: &OrbParams) -> Vec<Feature> {
    let (w, h) = (s.width, s.height);
    if w <= 2 * MARGIN || h <= 2 * MARGIN {
        return Vec::new();
    }
    let (score, mut corners) = fast_corners(s, allowed, p.fast_threshold);
    corners.truncate(p.max_features);
    let blurred = smooth(s);
    corners
        .into_iter()
        .map(|(_, i)| {
            let (x, y) = ((i % w) as i32, (i / w) as i32);
            let angle = orientation(s, x, y);
            // Sub-pixel position: the vertex of a parabola through the score and its two
            // neighbours on each axis (whole-pixel corners cost up to a block of full pixels).
            let vertex = |before: f32, after: f32| {
                let curvature = before - 2.0 * score[i] + after;
                if curvature < 0.0 {
                    (0.5 * (before - after) / curvature).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            };
            Feature {
                x: x as f32 + vertex(score[i - 1], score[i + 1]),
                y: y as f32 + vertex(score[i - w], score[i + w]),
                angle,
                descriptor: describe(&blurred, w, x, y, angle),
            }
        })
        .collect()
}

/// FAST-9 scores at `threshold` (0 where not a corner) and the corners left by a 3x3
/// non-maximum suppression, strongest first.
fn fast_corners(s: &Small, allowed: &[bool], threshold: f32) -> (Vec<f32>, Vec<(f32, usize)>) {
    let (w, h) = (s.width, s.height);
    let mut score = vec![0f32; w * h];
    for y in MARGIN..h - MARGIN {
        for x in MARGIN..w - MARGIN {
            let i = y * w + x;
            if allowed[i] {
                score[i] = fast_score(&s.data, w, i, threshold).unwrap_or(0.0);
            }
        }
    }
    let mut corners: Vec<(f32, usize)> = Vec::new();
    for y in MARGIN..h - MARGIN {
        for x in MARGIN..w - MARGIN {
            let i = y * w + x;
            let v = score[i];
            // 3x3 non-maximum suppression; ties go to the first in raster order.
            let is_max = v > 0.0
                && (-1..=1).all(|dy: isize| {
                    (-1..=1).all(|dx: isize| {
                        let j = (i as isize + dy * w as isize + dx) as usize;
                        j == i || score[j] < v || (score[j] == v && j > i)
                    })
                });
            if is_max {
                corners.push((v, i));
            }
        }
    }
    corners.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    (score, corners)
}

/// The angle of the intensity centroid of the radius-15 disc around (x, y).
fn orientation(s: &Small, x: i32, y: i32) -> f32 {
    let (mut m10, mut m01) = (0f32, 0f32);
    for dy in -PATCH_RADIUS..=PATCH_RADIUS {
        let half = ((PATCH_RADIUS * PATCH_RADIUS - dy * dy) as f32).sqrt() as i32;
        let row = ((y + dy) as usize) * s.width;
        for dx in -half..=half {
            let v = s.data[row + (x + dx) as usize];
            m10 += dx as f32 * v;
            m01 += dy as f32 * v;
        }
    }
    m01.atan2(m10)
}

/// The 256 steered BRIEF tests at (x, y), rotated by `angle`.
fn describe(blurred: &[f32], stride: usize, x: i32, y: i32, angle: f32) -> [u64; 4] {
    let (sin, cos) = angle.sin_cos();
    // Test points lie within TEST_RADIUS < 16 of the corner: rounding half up by truncating
    // after a shift of 16.5 is one instruction, where `f32::round` is a library call.
    let round = |v: f32| (v + 16.5) as i32 - 16;
    let at = |(u, v): (f32, f32)| {
        let rx = round(cos * u - sin * v);
        let ry = round(sin * u + cos * v);
        blurred[(y + ry) as usize * stride + (x + rx) as usize]
    };
    let mut out = [0u64; 4];
    for (bit, [a, b]) in pattern().iter().enumerate() {
        if at(*a) < at(*b) {
            out[bit / 64] |= 1 << (bit % 64);
        }
    }
    out
}

fn hamming(a: &[u64; 4], b: &[u64; 4]) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// A previous-frame feature's nearest current one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub prev: usize,
    pub curr: usize,
    pub distance: u32,
    /// The second-nearest distance (`u32::MAX` when there is none).
    pub second: u32,
    /// Whether `prev` is also the nearest previous feature of `curr`.
    pub mutual: bool,
}

/// Brute-force Hamming 2-NN from every previous feature into the current ones.
pub fn nearest(prev: &[Feature], curr: &[Feature]) -> Vec<Match> {
    // The nearest previous feature of each current one, for `mutual`.
    let mut back = vec![(u32::MAX, usize::MAX); curr.len()];
    let mut out: Vec<Match> = prev
        .iter()
        .enumerate()
        .filter_map(|(i, f)| {
            let (mut best, mut second, mut at) = (u32::MAX, u32::MAX, None);
            for (j, g) in curr.iter().enumerate() {
                let d = hamming(&f.descriptor, &g.descriptor);
                if d < back[j].0 {
                    back[j] = (d, i);
                }
                if d < best {
                    second = best;
                    best = d;
                    at = Some(j);
                } else if d < second {
                    second = d;
                }
            }
            at.map(|curr| Match {
                prev: i,
                curr,
                distance: best,
                second,
                mutual: false,
            })
        })
        .collect();
    for m in &mut out {
        m.mutual = back[m.curr].1 == m.prev;
    }
    out
}

fn pair(prev: &[Feature], curr: &[Feature], m: &Match) -> Pair {
    let (a, b) = (&prev[m.prev], &curr[m.curr]);
    ((a.x as f64, a.y as f64), (b.x as f64, b.y as f64))
}

/// What is kept of a frame: its features and its working size.
#[derive(Debug, Clone)]
pub struct Described {
    features: Vec<Feature>,
    width: usize,
    height: usize,
}

/// The `orb` / `orb_adalam` estimate between two frames; [`super::sequential::Sequential`] runs
/// it over a stream.
#[derive(Debug, Clone)]
pub struct Orb {
    params: OrbParams,
    filter: MatchFilter,
}

impl Orb {
    pub fn new(params: OrbParams, filter: MatchFilter) -> Self {
        Self { params, filter }
    }

    /// boxmot's match filters: ratio test, quarter-frame gate, mean +- `spread` std.
    fn ratio_filtered(&self, prev: &[Feature], curr: &[Feature], w: usize, h: usize) -> Vec<Pair> {
        let (gx, gy) = (
            w as f64 * self.params.max_spatial,
            h as f64 * self.params.max_spatial,
        );
        let pairs: Vec<Pair> = nearest(prev, curr)
            .iter()
            .filter(|m| (m.distance as f32) < self.params.ratio * m.second as f32)
            .map(|m| pair(prev, curr, m))
            .filter(|((x, y), (u, v))| (u - x).abs() < gx && (v - y).abs() < gy)
            .collect();
        if pairs.len() < 2 {
            return pairs;
        }
        let n = pairs.len() as f64;
        let d: Vec<(f64, f64)> = pairs
            .iter()
            .map(|((x, y), (u, v))| (u - x, v - y))
            .collect();
        let (mx, my) = d
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
        let (vx, vy) = d.iter().fold((0.0, 0.0), |(a, b), p| {
            (a + (p.0 - mx).powi(2) / n, b + (p.1 - my).powi(2) / n)
        });
        let (sx, sy) = (vx.sqrt() + 1e-6, vy.sqrt() + 1e-6);
        pairs
            .into_iter()
            .zip(d)
            .filter(|(_, (dx, dy))| {
                (dx - mx).abs() < self.params.spread * sx
                    && (dy - my).abs() < self.params.spread * sy
            })
            .map(|(p, _)| p)
            .collect()
    }
}

impl PairEstimator for Orb {
    type Memory = Described;

    fn working_size(&self) -> (f64, u32) {
        (self.params.scale, self.params.min_side)
    }

    fn prepare(&self, small: Small, detections: &[Detection]) -> Described {
        let allowed = small.feature_mask(self.params.border, detections);
        Described {
            features: features(&small, &allowed, &self.params),
            width: small.width,
            height: small.height,
        }
    }

    fn compare(&self, prev: &Described, curr: &Described) -> Result<Affine, Rejection> {
        let (w, h) = (curr.width, curr.height);
        let (prev, curr) = (&prev.features[..], &curr.features[..]);
        if prev.len() < 5 || curr.len() < 5 {
            return Err(Rejection::Textureless);
        }
        // Seeded per call: the same frames give the same estimate.
        let mut rng = ChaCha8Rng::seed_from_u64(prev.len() as u64 ^ (curr.len() as u64) << 32);
        let (m, inliers, candidates) = match self.filter {
            MatchFilter::RatioSimilarity => {
                let pairs = self.ratio_filtered(prev, curr, w, h);
                if pairs.len() < 5 {
                    return Err(Rejection::Untracked);
                }
                let (Similarity(m), inliers) =
                    robust::ransac::<Similarity>(&pairs, &self.params.ransac, &mut rng)
                        .ok_or(Rejection::Inconsistent)?;
                (m, inliers.len(), pairs.len())
            }
            MatchFilter::Adalam(ap) => {
                let matches = nearest(prev, curr);
                let kept = adalam::filter(prev, curr, &matches, w, h, &ap, &mut rng);

                let pairs: Vec<Pair> = kept.iter().map(|m| pair(prev, curr, m)).collect();
                if pairs.len() < 5 {
                    return Err(Rejection::Untracked);
                }
                let (_, inliers) =
                    robust::ransac::<Projective>(&pairs, &self.params.ransac, &mut rng)
                        .ok_or(Rejection::Inconsistent)?;
                // The seam carries 2x3 warps: the least-squares similarity of the homography's
                // inliers. Between consecutive frames the perspective terms move no point by a
                // pixel, and a full affine fitted to the few clustered corners of a thermal sky
                // shears.
                let on: Vec<Pair> = inliers.iter().map(|&i| pairs[i]).collect();
                let m = robust::similarity_least_squares(&on).ok_or(Rejection::Inconsistent)?;
                (m, inliers.len(), pairs.len())
            }
        };
        if inliers < 4 || 2 * inliers < candidates {
            return Err(Rejection::Inconsistent);
        }
        robust::plausible(&m, w, h)?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Frame, Pixels};
    use crate::motion::MotionCompensator;
    use crate::motion::sequential::Sequential;
    use crate::motion::test_scenes::{corner_error, edged_scene_frame as scene_frame};

    fn both() -> [Sequential<Orb>; 2] {
        [
            MatchFilter::RatioSimilarity,
            MatchFilter::Adalam(AdalamParams::default()),
        ]
        .map(|filter| Sequential::new(Orb::new(OrbParams::default(), filter)))
    }

    #[test]
    fn recovers_known_camera_motions_at_full_resolution() {
        for (shift, theta) in [((6.0, -4.0), 0.0), ((-11.5, 3.25), 0.01), ((0.0, 0.0), 0.0)] {
            let prev = scene_frame(3, 320, 256, (0.0, 0.0), 0.0);
            let curr = scene_frame(3, 320, 256, shift, theta);
            for mut gmc in both() {
                assert_eq!(gmc.estimate(Some(&prev), &[]), None);
                assert_eq!(gmc.rejection(), Some(Rejection::NoPrevious));
                let m = gmc.estimate(Some(&curr), &[]).expect("estimated");
                let err = corner_error(&m, shift, theta, 320.0, 256.0);
                assert!(
                    err < 1.5,
                    "{:?} shift {shift:?} theta {theta}: corner error {err} ({m:?})",
                    gmc.estimator().filter
                );
            }
        }
    }

    #[test]
    fn flat_frames_and_cuts_are_rejected_not_guessed() {
        let flat = Frame::new(0, 320, 256, Pixels::Gray8(vec![90; 320 * 256])).unwrap();
        for mut gmc in both() {
            gmc.estimate(Some(&flat), &[]);
            assert_eq!(gmc.estimate(Some(&flat), &[]), None);
            assert_eq!(gmc.rejection(), Some(Rejection::Textureless));
            gmc.reset();
            gmc.estimate(Some(&scene_frame(1, 320, 256, (0.0, 0.0), 0.0)), &[]);
            assert_eq!(
                gmc.estimate(Some(&scene_frame(2, 320, 256, (0.0, 0.0), 0.0)), &[]),
                None
            );
            assert!(
                gmc.rejection().is_some_and(|r| r != Rejection::NoPrevious),
                "{:?}",
                gmc.estimator().filter
            );
        }
    }

    #[test]
    fn features_avoid_detections_and_are_rotation_steered() {
        let frame = scene_frame(5, 320, 256, (0.0, 0.0), 0.0);
        let p = OrbParams::default();
        let small = Small::of(&frame, p.scale, p.min_side);
        let det = Detection::new(BBox::from_xywh(100.0, 60.0, 41.0, 30.0), 0.9, 0);
        let found = features(&small, &small.feature_mask(p.border, &[det]), &p);
        assert!(found.len() > 20, "{} features", found.len());
        assert!(found.len() <= p.max_features);
        for f in &found {
            // The mask covers the small pixels the box touches: full x 100..142, y 60..90.
            let (fx, fy) = (f.x.round() as f64 * 2.0, f.y.round() as f64 * 2.0);
            assert!(
                !(100.0..142.0).contains(&fx) || !(60.0..90.0).contains(&fy),
                "{f:?}"
            );
        }
        // The same corner seen rotated by 90 degrees has the same descriptor, up to rounding.
        let (w, h) = (small.width, small.height);
        let rotated = Small {
            width: h,
            height: w,
            data: (0..w * h)
                .map(|i| {
                    let (x, y) = (i % h, i / h);
                    small.data[(h - 1 - x) * w + y]
                })
                .collect(),
            block: small.block,
        };
        let f = found[0];
        let (rx, ry) = ((h - 1) as i32 - f.y.round() as i32, f.x.round() as i32);
        let angle = orientation(&rotated, rx, ry);
        let turned = (angle - f.angle).rem_euclid(std::f32::consts::TAU);
        assert!(
            (turned - std::f32::consts::FRAC_PI_2).abs() < 0.05,
            "{turned}"
        );
        let d = describe(&smooth(&rotated), h, rx, ry, angle);
        assert!(
            hamming(&d, &f.descriptor) < 40,
            "{}",
            hamming(&d, &f.descriptor)
        );
    }

    #[test]
    fn fast_scores_a_bright_spot_and_not_a_flat_patch() {
        let (w, h) = (9usize, 9usize);
        let mut img = vec![50f32; w * h];
        let centre = 4 * w + 4;
        assert_eq!(fast_score(&img, w, centre, 20.0), None);
        img[centre] = 120.0;
        assert_eq!(fast_score(&img, w, centre, 20.0), Some(70.0));
        assert_eq!(fast_score(&img, w, centre, 80.0), None);
    }
}
