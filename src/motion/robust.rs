//! Robust fitting of a camera motion to point correspondences, shared by the feature-based
//! estimators (`sparseOptFlow`, `orb`, `orb_adalam`): minimal and least-squares similarity,
//! affine and homography fits, RANSAC with OpenCV's adaptive stopping, and the reasons an
//! estimate is rejected.

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::Affine;
use super::sequential::Rejection;

/// A point in the previous frame and where it is in the current one.
pub type Pair = ((f64, f64), (f64, f64));

/// A 3x3 projective warp, row-major, `h[2][2]` normalised to 1.
pub type Homography = [[f64; 3]; 3];

/// A pan/tilt unit or a drone's gimbal moves the picture by far less than this between
/// consecutive frames; anything larger is a cut or a wrong fit. `w`, `h`: the working image.
pub fn plausible(m: &Affine, w: usize, h: usize) -> Result<(), Rejection> {
    let scale = (m[0][0] * m[1][1] - m[0][1] * m[1][0]).abs().sqrt();
    let rotation = m[1][0].atan2(m[0][0]);
    let max_shift = w.min(h) as f64 * 0.25;
    if rotation.abs() > 0.1 || !(0.9..=1.1).contains(&scale) || m[0][2].hypot(m[1][2]) > max_shift {
        return Err(Rejection::Implausible);
    }
    Ok(())
}

pub fn apply(m: &Affine, (x, y): (f64, f64)) -> (f64, f64) {
    (
        m[0][0] * x + m[0][1] * y + m[0][2],
        m[1][0] * x + m[1][1] * y + m[1][2],
    )
}

pub fn project(h: &Homography, (x, y): (f64, f64)) -> Option<(f64, f64)> {
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    if w.abs() < 1e-12 {
        return None;
    }
    Some((
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w,
    ))
}

/// The similarity `[[a, -b, tx], [b, a, ty]]` through two point pairs.
pub fn similarity_from_two(pairs: &[Pair]) -> Option<Affine> {
    let [(p0, q0), (p1, q1)] = pairs else {
        return None;
    };
    let (dpx, dpy) = (p1.0 - p0.0, p1.1 - p0.1);
    let (dqx, dqy) = (q1.0 - q0.0, q1.1 - q0.1);
    let n = dpx * dpx + dpy * dpy;
    if n < 1e-9 {
        return None;
    }
    // (a + ib) = dq / dp in complex numbers.
    let a = (dqx * dpx + dqy * dpy) / n;
    let b = (dqy * dpx - dqx * dpy) / n;
    let tx = q0.0 - (a * p0.0 - b * p0.1);
    let ty = q0.1 - (b * p0.0 + a * p0.1);
    Some([[a, -b, tx], [b, a, ty]])
}

/// The least-squares similarity of the pairs (linear in a, b, tx, ty).
pub fn similarity_least_squares(pairs: &[Pair]) -> Option<Affine> {
    if pairs.len() < 2 {
        return None;
    }
    let ((px, py), (qx, qy)) = centroids(pairs);
    let (mut sa, mut sb, mut ss) = (0.0, 0.0, 0.0);
    for &((x, y), (u, v)) in pairs {
        let (x, y, u, v) = (x - px, y - py, u - qx, v - qy);
        sa += x * u + y * v;
        sb += x * v - y * u;
        ss += x * x + y * y;
    }
    if ss < 1e-9 {
        return None;
    }
    let (a, b) = (sa / ss, sb / ss);
    Some([
        [a, -b, qx - (a * px - b * py)],
        [b, a, qy - (b * px + a * py)],
    ])
}

/// The least-squares affine of three or more pairs (exact through three); `None` when the
/// points are collinear.
pub fn affine_least_squares(pairs: &[Pair]) -> Option<Affine> {
    if pairs.len() < 3 {
        return None;
    }
    let ((px, py), (qx, qy)) = centroids(pairs);
    // Centred normal equations: [x y] M^T = [u v] for the linear part.
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    let (mut sxu, mut syu, mut sxv, mut syv) = (0.0, 0.0, 0.0, 0.0);
    for &((x, y), (u, v)) in pairs {
        let (x, y, u, v) = (x - px, y - py, u - qx, v - qy);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxu += x * u;
        syu += y * u;
        sxv += x * v;
        syv += y * v;
    }
    let det = sxx * syy - sxy * sxy;
    if det.abs() < 1e-9 * (sxx * syy).max(1e-12) {
        return None;
    }
    let solve = |bx: f64, by: f64| ((syy * bx - sxy * by) / det, (sxx * by - sxy * bx) / det);
    let (a, b) = solve(sxu, syu);
    let (c, d) = solve(sxv, syv);
    Some([
        [a, b, qx - (a * px + b * py)],
        [c, d, qy - (c * px + d * py)],
    ])
}

/// The homography of four or more pairs by the normalised DLT (Hartley's conditioning, SVD).
pub fn homography_dlt(pairs: &[Pair]) -> Option<Homography> {
    if pairs.len() < 4 {
        return None;
    }
    let conditioner = |pts: &mut dyn Iterator<Item = (f64, f64)>| -> Matrix3<f64> {
        let pts: Vec<_> = pts.collect();
        let n = pts.len() as f64;
        let (cx, cy) = pts
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
        let spread = pts.iter().map(|p| (p.0 - cx).hypot(p.1 - cy)).sum::<f64>() / n;
        let s = if spread > 1e-12 {
            std::f64::consts::SQRT_2 / spread
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
    };
    let tp = conditioner(&mut pairs.iter().map(|p| p.0));
    let tq = conditioner(&mut pairs.iter().map(|p| p.1));
    let norm = |t: &Matrix3<f64>, (x, y): (f64, f64)| {
        (t[(0, 0)] * x + t[(0, 2)], t[(1, 1)] * y + t[(1, 2)])
    };
    let mut a = DMatrix::<f64>::zeros(2 * pairs.len().max(5), 9);
    for (i, &(p, q)) in pairs.iter().enumerate() {
        let (x, y) = norm(&tp, p);
        let (u, v) = norm(&tq, q);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (k, row) in rows.iter().enumerate() {
            for (j, &value) in row.iter().enumerate() {
                a[(2 * i + k, j)] = value;
            }
        }
    }
    // The right singular vector of the smallest singular value (rows padded with zeros to at
    // least 9 so that the thin SVD has all nine).
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h: SVector<f64, 9> = SVector::from_iterator(v_t.row(k).iter().copied());
    let hn = SMatrix::<f64, 3, 3>::from_row_slice(h.as_slice());
    let full = tq.try_inverse()? * hn * tp;
    let s = full[(2, 2)];
    if s.abs() < 1e-12 || !full.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|r| {
        std::array::from_fn(|c| full[(r, c)] / s)
    }))
}

fn centroids(pairs: &[Pair]) -> ((f64, f64), (f64, f64)) {
    let n = pairs.len() as f64;
    pairs.iter().fold(
        ((0.0, 0.0), (0.0, 0.0)),
        |((a, b), (c, d)), &((x, y), (u, v))| ((a + x / n, b + y / n), (c + u / n, d + v / n)),
    )
}

/// RANSAC settings: OpenCV's `estimateAffinePartial2D` / `findHomography` defaults are a 3 px
/// threshold, 2000 iterations and 0.99 confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    pub threshold: f64,
    pub iterations: usize,
    pub confidence: f64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            threshold: 3.0,
            iterations: 2000,
            confidence: 0.99,
        }
    }
}

/// A model RANSAC can fit: from a minimal sample, by least squares, and a point's residual.
pub trait Model: Sized + Copy {
    /// Pairs in a minimal sample.
    const SAMPLE: usize;
    fn fit_minimal(sample: &[Pair]) -> Option<Self>;
    fn fit_least_squares(pairs: &[Pair]) -> Option<Self>;
    fn residual(&self, pair: &Pair) -> f64;
}

/// A 4-degree-of-freedom similarity (`estimateAffinePartial2D`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity(pub Affine);

/// A projective warp (`findHomography`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projective(pub Homography);

fn affine_residual(m: &Affine, &(a, b): &Pair) -> f64 {
    let (x, y) = apply(m, a);
    (x - b.0).hypot(y - b.1)
}

impl Model for Similarity {
    const SAMPLE: usize = 2;
    fn fit_minimal(sample: &[Pair]) -> Option<Self> {
        similarity_from_two(sample).map(Similarity)
    }
    fn fit_least_squares(pairs: &[Pair]) -> Option<Self> {
        similarity_least_squares(pairs).map(Similarity)
    }
    fn residual(&self, pair: &Pair) -> f64 {
        affine_residual(&self.0, pair)
    }
}

impl Model for Projective {
    const SAMPLE: usize = 4;
    fn fit_minimal(sample: &[Pair]) -> Option<Self> {
        homography_dlt(sample).map(Projective)
    }
    fn fit_least_squares(pairs: &[Pair]) -> Option<Self> {
        homography_dlt(pairs).map(Projective)
    }
    fn residual(&self, &(a, b): &Pair) -> f64 {
        project(&self.0, a).map_or(f64::INFINITY, |(x, y)| (x - b.0).hypot(y - b.1))
    }
}

/// RANSAC over minimal samples with OpenCV's adaptive number of iterations, then the
/// least-squares fit on the best sample's inliers; the fit and the indices of its inliers.
pub fn ransac<M: Model>(
    pairs: &[Pair],
    params: &RansacParams,
    rng: &mut ChaCha8Rng,
) -> Option<(M, Vec<usize>)> {
    if pairs.len() < M::SAMPLE {
        return None;
    }
    let inliers_of = |m: &M| -> Vec<usize> {
        (0..pairs.len())
            .filter(|&i| m.residual(&pairs[i]) < params.threshold)
            .collect()
    };
    let mut best: Option<(M, usize)> = None;
    let mut needed = params.iterations;
    let mut sample = Vec::with_capacity(M::SAMPLE);
    let mut picked = Vec::with_capacity(M::SAMPLE);
    let mut i = 0;
    while i < needed.min(params.iterations) {
        i += 1;
        picked.clear();
        while picked.len() < M::SAMPLE {
            let k = rng.random_range(0..pairs.len());
            if !picked.contains(&k) {
                picked.push(k);
            }
        }
        sample.clear();
        sample.extend(picked.iter().map(|&k| pairs[k]));
        let Some(m) = M::fit_minimal(&sample) else {
            continue;
        };
        let count = inliers_of(&m).len();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((m, count));
            // Adaptive stop: enough samples to have drawn an all-inlier one with `confidence`.
            let w = count as f64 / pairs.len() as f64;
            let miss = 1.0 - w.powi(M::SAMPLE as i32);
            if miss <= f64::EPSILON {
                break;
            }
            needed = ((1.0 - params.confidence).ln() / miss.ln()).ceil().max(1.0) as usize;
        }
    }
    let (m, _) = best?;
    let inliers: Vec<Pair> = inliers_of(&m).iter().map(|&i| pairs[i]).collect();
    let refit = M::fit_least_squares(&inliers)?;
    let kept = inliers_of(&refit);
    Some((refit, kept))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    fn close(a: &Affine, b: &Affine, tol: f64) -> bool {
        (0..2).all(|r| (0..3).all(|c| (a[r][c] - b[r][c]).abs() < tol))
    }

    const PTS: [(f64, f64); 6] = [
        (10.0, 20.0),
        (40.0, 5.0),
        (70.0, 60.0),
        (15.0, 90.0),
        (120.0, 33.0),
        (88.0, 110.0),
    ];

    #[test]
    fn minimal_and_least_squares_fits_are_exact_on_exact_pairs() {
        let sim: Affine = [[0.99, -0.05, 3.0], [0.05, 0.99, -2.0]];
        let pairs: Vec<Pair> = PTS.iter().map(|&p| (p, apply(&sim, p))).collect();
        assert!(close(
            &similarity_from_two(&pairs[..2]).unwrap(),
            &sim,
            1e-9
        ));
        assert!(close(
            &similarity_least_squares(&pairs).unwrap(),
            &sim,
            1e-9
        ));
        assert!(
            similarity_from_two(&[((1.0, 1.0), (0.0, 0.0)), ((1.0, 1.0), (2.0, 2.0))]).is_none()
        );

        let aff: Affine = [[1.02, 0.03, -4.0], [-0.01, 0.97, 6.5]];
        let pairs: Vec<Pair> = PTS.iter().map(|&p| (p, apply(&aff, p))).collect();
        assert!(close(
            &affine_least_squares(&pairs[..3]).unwrap(),
            &aff,
            1e-9
        ));
        assert!(close(&affine_least_squares(&pairs).unwrap(), &aff, 1e-9));
        let collinear: Vec<Pair> = (0..4)
            .map(|i| ((i as f64, 2.0 * i as f64), (0.0, 0.0)))
            .collect();
        assert!(affine_least_squares(&collinear).is_none());

        let hom: Homography = [[1.01, 0.02, 5.0], [-0.015, 0.99, -3.0], [1e-4, -2e-4, 1.0]];
        let pairs: Vec<Pair> = PTS
            .iter()
            .map(|&p| (p, project(&hom, p).unwrap()))
            .collect();
        for fit in [
            homography_dlt(&pairs[..4]).unwrap(),
            homography_dlt(&pairs).unwrap(),
        ] {
            for &p in &PTS {
                let (a, b) = (project(&fit, p).unwrap(), project(&hom, p).unwrap());
                assert!((a.0 - b.0).hypot(a.1 - b.1) < 1e-6, "{fit:?}");
            }
        }
    }

    #[test]
    fn ransac_finds_the_motion_most_pairs_agree_on() {
        let truth: Affine = [[1.0, -0.01, 7.0], [0.01, 1.0, -3.0]];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut pairs = Vec::new();
        for i in 0..60 {
            let p = (rng.random_range(0.0..300.0), rng.random_range(0.0..240.0));
            let q = if i % 3 == 0 {
                // A third are wrong matches.
                (rng.random_range(0.0..300.0), rng.random_range(0.0..240.0))
            } else {
                let (x, y) = apply(&truth, p);
                (
                    x + rng.random_range(-0.3..0.3),
                    y + rng.random_range(-0.3..0.3),
                )
            };
            pairs.push((p, q));
        }
        let params = RansacParams::default();
        let (Similarity(sim), kept) = ransac::<Similarity>(&pairs, &params, &mut rng).unwrap();
        assert!(close(&sim, &truth, 0.2), "{sim:?}");
        assert!(
            kept.len() >= 38 && kept.iter().all(|i| i % 3 != 0),
            "{kept:?}"
        );
        let (Projective(h), kept) = ransac::<Projective>(&pairs, &params, &mut rng).unwrap();
        assert!(kept.len() >= 38, "{}", kept.len());
        let (x, y) = project(&h, (150.0, 120.0)).unwrap();
        let (u, v) = apply(&truth, (150.0, 120.0));
        assert!((x - u).hypot(y - v) < 0.5);
        assert!(ransac::<Projective>(&pairs[..3], &params, &mut rng).is_none());
    }

    #[test]
    fn implausible_motions_are_named() {
        let ok: Affine = [[1.0, 0.0, 5.0], [0.0, 1.0, -5.0]];
        assert_eq!(plausible(&ok, 160, 128), Ok(()));
        for bad in [
            [[1.0, 0.0, 40.0], [0.0, 1.0, 0.0]],
            [[1.3, 0.0, 0.0], [0.0, 1.3, 0.0]],
            [[0.98, -0.2, 0.0], [0.2, 0.98, 0.0]],
        ] {
            assert_eq!(plausible(&bad, 160, 128), Err(Rejection::Implausible));
        }
    }
}
