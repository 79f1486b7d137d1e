//! ECC camera-motion estimation (Evangelidis & Psarakis, "Parametric Image Alignment Using
//! Enhanced Correlation Coefficient Maximization", TPAMI 2008), Euclidean model, as StrongSORT
//! runs OpenCV's `findTransformECC`: both frames downscaled (here by block averaging to a factor
//! of `1 / scale`), identity start, at most 100 Gauss-Newton iterations or until the correlation
//! changes by less than 1e-5. No crate implements ECC; `benchmarks/gmc_parity.py` checks this one
//! against OpenCV's.

use nalgebra::{Matrix3, Vector3};

use super::Affine;
use super::sequential::{PairEstimator, Rejection};
use super::small::Small;
use crate::core::Detection;

/// StrongSORT's ECC settings (`ECC(scale=0.1, max_iter=100, eps=1e-5)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccParams {
    /// Downscale factor of both frames (their pixels are averaged in blocks of `1 / scale`).
    pub scale: f64,
    pub max_iterations: u32,
    /// Stop when the correlation coefficient changes by less than this.
    pub eps: f64,
    /// Below this many pixels on the short side the downscaled frame is too coarse; the
    /// block is shrunk to keep it (thermal frames are 320-640 px wide, not 1920).
    pub min_side: u32,
}

impl Default for EccParams {
    fn default() -> Self {
        Self {
            scale: 0.1,
            max_iterations: 100,
            eps: 1e-5,
            min_side: 48,
        }
    }
}

/// A Euclidean warp in small-image pixels: rotation `theta`, translation `(tx, ty)`, mapping a
/// point of the template (previous frame) to the input (current frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Euclidean {
    theta: f64,
    tx: f64,
    ty: f64,
}

impl Euclidean {
    fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (c * x - s * y + self.tx, s * x + c * y + self.ty)
    }
}

/// The outcome of one alignment: the warp (small-image pixels) and the final correlation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    pub warp: Affine,
    pub correlation: f64,
    pub iterations: u32,
}

/// Correlations below this are not trusted (a cut or a frame of noise aligns to anything).
const MIN_CORRELATION: f64 = 0.5;
/// The largest inter-frame translation believed, as a share of the frame's short side.
const MAX_SHIFT_SHARE: f64 = 0.25;
/// The largest inter-frame rotation believed (radians, ~6 degrees).
const MAX_ROTATION: f64 = 0.1;

/// Maximises the enhanced correlation coefficient between `template` and `input` warped back,
/// for a Euclidean warp from `template`'s pixels to `input`'s (both the same size).
pub fn align(template: &Small, input: &Small, params: &EccParams) -> Result<Alignment, Rejection> {
    let (gx, gy) = input.gradients();
    let mut p = Euclidean::default();
    let mut rho = -1.0;
    let mut iterations = 0;
    let n = template.width * template.height;
    let (mut t, mut i) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut g: Vec<[f64; 3]> = Vec::with_capacity(n);
    while iterations < params.max_iterations {
        iterations += 1;
        t.clear();
        i.clear();
        g.clear();
        let (s, c) = p.theta.sin_cos();
        for y in 0..template.height {
            for x in 0..template.width {
                let (xf, yf) = (x as f64, y as f64);
                let (wx, wy) = p.apply(xf, yf);
                let (Some(iv), Some(gxv), Some(gyv)) =
                    (input.sample(wx, wy), gx.sample(wx, wy), gy.sample(wx, wy))
                else {
                    continue;
                };
                t.push(template.at(x, y) as f64);
                i.push(iv);
                // d(warp)/d(theta, tx, ty) at this pixel, chained with the input's gradient.
                let (dx_dtheta, dy_dtheta) = (-xf * s - yf * c, xf * c - yf * s);
                g.push([gxv * dx_dtheta + gyv * dy_dtheta, gxv, gyv]);
            }
        }
        if t.len() < 16 {
            return Err(Rejection::Diverged);
        }
        let zero_mean = |v: &mut Vec<f64>| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.iter_mut().for_each(|x| *x -= m);
        };
        zero_mean(&mut t);
        zero_mean(&mut i);
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let (t_norm, i_norm) = (norm(&t), norm(&i));
        if t_norm < 1e-6 * (t.len() as f64).sqrt() || i_norm < 1e-6 * (i.len() as f64).sqrt() {
            return Err(Rejection::Textureless);
        }
        let correlation: f64 = t.iter().zip(&i).map(|(a, b)| a * b).sum();
        let last = rho;
        rho = correlation / (t_norm * i_norm);
        if (rho - last).abs() < params.eps {
            break;
        }
        let mut hessian = Matrix3::<f64>::zeros();
        let (mut i_proj, mut t_proj) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
        for ((gk, &tk), &ik) in g.iter().zip(&t).zip(&i) {
            let gv = Vector3::new(gk[0], gk[1], gk[2]);
            hessian += gv * gv.transpose();
            i_proj += gv * ik;
            t_proj += gv * tk;
        }
        let Some(h_inv) = hessian.try_inverse() else {
            return Err(Rejection::Diverged);
        };
        let i_proj_h = h_inv * i_proj;
        let lambda_n = i_norm * i_norm - i_proj.dot(&i_proj_h);
        let lambda_d = correlation - t_proj.dot(&i_proj_h);
        if lambda_d <= 0.0 {
            return Err(Rejection::Diverged);
        }
        let lambda = lambda_n / lambda_d;
        let mut e_proj = Vector3::<f64>::zeros();
        for ((gk, &tk), &ik) in g.iter().zip(&t).zip(&i) {
            let e = lambda * tk - ik;
            e_proj += Vector3::new(gk[0], gk[1], gk[2]) * e;
        }
        let dp = h_inv * e_proj;
        p.theta += dp[0];
        p.tx += dp[1];
        p.ty += dp[2];
        if !(p.theta.is_finite() && p.tx.is_finite() && p.ty.is_finite()) {
            return Err(Rejection::Diverged);
        }
    }
    if rho < MIN_CORRELATION {
        return Err(Rejection::LowCorrelation);
    }
    let max_shift = template.width.min(template.height) as f64 * MAX_SHIFT_SHARE;
    if p.theta.abs() > MAX_ROTATION || p.tx.hypot(p.ty) > max_shift {
        return Err(Rejection::Implausible);
    }
    let (s, c) = p.theta.sin_cos();
    Ok(Alignment {
        warp: [[c, -s, p.tx], [s, c, p.ty]],
        correlation: rho,
        iterations,
    })
}

/// StrongSORT's ECC between two frames; [`Sequential`] runs it over a stream.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ecc {
    params: EccParams,
}

impl Ecc {
    pub fn new(params: EccParams) -> Self {
        Self { params }
    }
}

impl PairEstimator for Ecc {
    type Memory = Small;

    fn working_size(&self) -> (f64, u32) {
        (self.params.scale, self.params.min_side)
    }

    fn prepare(&self, small: Small, _detections: &[Detection]) -> Small {
        small
    }

    fn compare(&self, prev: &Small, curr: &Small) -> Result<Affine, Rejection> {
        align(prev, curr, &self.params).map(|a| a.warp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Frame, Pixels};
    use crate::motion::MotionCompensator;
    use crate::motion::sequential::Sequential;
    use crate::motion::test_scenes::scene_frame;

    #[test]
    fn recovers_a_known_translation_and_rotation_at_full_resolution() {
        for (shift, theta) in [((6.0, -4.0), 0.0), ((-11.5, 3.25), 0.01), ((0.0, 0.0), 0.0)] {
            let prev = scene_frame(3, 320, 256, (0.0, 0.0), 0.0);
            let curr = scene_frame(3, 320, 256, shift, theta);
            let mut ecc = Sequential::new(Ecc::new(EccParams::default()));
            assert_eq!(ecc.estimate(Some(&prev), &[]), None);
            assert_eq!(ecc.rejection(), Some(Rejection::NoPrevious));
            let m = ecc.estimate(Some(&curr), &[]).expect("aligned");
            // The scene point at prev's (100, 80) is at W (100, 80) in curr.
            let (x, y) = (100.0, 80.0);
            let (s, c) = theta.sin_cos();
            let want = (c * x - s * y + shift.0, s * x + c * y + shift.1);
            let got = (
                m[0][0] * x + m[0][1] * y + m[0][2],
                m[1][0] * x + m[1][1] * y + m[1][2],
            );
            let err = ((got.0 - want.0).powi(2) + (got.1 - want.1).powi(2)).sqrt();
            assert!(
                err < 0.5,
                "shift {shift:?} theta {theta}: got {got:?}, want {want:?}"
            );
        }
    }

    #[test]
    fn flat_frames_and_cuts_are_rejected_not_guessed() {
        let flat = Frame::new(0, 160, 128, Pixels::Gray8(vec![90; 160 * 128])).unwrap();
        let mut ecc = Sequential::new(Ecc::new(EccParams::default()));
        ecc.estimate(Some(&flat), &[]);
        assert_eq!(ecc.estimate(Some(&flat), &[]), None);
        assert_eq!(ecc.rejection(), Some(Rejection::Textureless));
        let a = scene_frame(1, 160, 128, (0.0, 0.0), 0.0);
        let b = scene_frame(2, 160, 128, (0.0, 0.0), 0.0);
        ecc.reset();
        ecc.estimate(Some(&a), &[]);
        assert_eq!(ecc.estimate(Some(&b), &[]), None, "another scene");
        assert!(matches!(
            ecc.rejection(),
            Some(Rejection::LowCorrelation | Rejection::Diverged | Rejection::Implausible)
        ));
        // A frame of another size starts afresh.
        ecc.estimate(Some(&scene_frame(1, 320, 256, (0.0, 0.0), 0.0)), &[]);
        assert_eq!(ecc.rejection(), Some(Rejection::NoPrevious));
    }
}
