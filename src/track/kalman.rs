//! Kalman filters shared by the trackers: a generic linear filter, the constant-velocity box
//! model on (u, v, s, r) used by SORT, OC-SORT and MDTC, and the box-size-scaled filters of
//! ByteTrack (xyah) and BoT-SORT (xywh), with the NSA option of GIAOTracker/StrongSORT.

use nalgebra::{SMatrix, SVector};

use crate::core::BBox;

/// Linear Kalman filter with `N` state and `M` measurement dimensions. The update uses the
/// Joseph form, as filterpy (the reference trackers' filter) does, so results match it.
#[derive(Debug, Clone)]
pub struct KalmanFilter<const N: usize, const M: usize> {
    pub x: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
    pub f: SMatrix<f64, N, N>,
    pub h: SMatrix<f64, M, N>,
    pub q: SMatrix<f64, N, N>,
    pub r: SMatrix<f64, M, M>,
}

impl<const N: usize, const M: usize> KalmanFilter<N, M> {
    /// x = F x, P = F P F' + Q.
    pub fn predict(&mut self) {
        self.x = self.f * self.x;
        self.p = self.f * self.p * self.f.transpose() + self.q;
    }

    /// Update with measurement `z` and the filter's own R; false (state unchanged) if the
    /// innovation covariance is singular.
    pub fn update(&mut self, z: &SVector<f64, M>) -> bool {
        let r = self.r;
        self.update_with_noise(z, &r)
    }

    /// Update with a measurement noise `r` for this measurement only (NSA-style scaling).
    pub fn update_with_noise(&mut self, z: &SVector<f64, M>, r: &SMatrix<f64, M, M>) -> bool {
        let s = self.h * self.p * self.h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        let k = self.p * self.h.transpose() * s_inv;
        self.x += k * (z - self.h * self.x);
        let i_kh = SMatrix::<f64, N, N>::identity() - k * self.h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        true
    }
}

/// Box as the (u, v, s, r) measurement: centre, area, aspect ratio w/h.
pub fn bbox_to_xysr(b: &BBox) -> SVector<f64, 4> {
    let [u, v] = b.centre();
    SVector::<f64, 4>::new(u, v, b.w * b.h, b.w / b.h)
}

/// Inverse of [`bbox_to_xysr`]; `None` when area or aspect ratio are not positive.
pub fn xysr_to_bbox(u: f64, v: f64, s: f64, r: f64) -> Option<BBox> {
    if !(s > 0.0 && r > 0.0) {
        return None;
    }
    let w = (s * r).sqrt();
    Some(BBox::from_cxcywh(u, v, w, s / w))
}

/// SORT's matrices for the (u, v, s, r, du, dv, ds) model (Bewley et al. 2016,
/// `KalmanBoxTracker.__init__`), started at measurement `z`.
pub fn sort_filter(z: &SVector<f64, 4>) -> KalmanFilter<7, 4> {
    let mut f = SMatrix::<f64, 7, 7>::identity();
    f[(0, 4)] = 1.0;
    f[(1, 5)] = 1.0;
    f[(2, 6)] = 1.0;
    let h = SMatrix::<f64, 4, 7>::identity();
    let mut r = SMatrix::<f64, 4, 4>::identity();
    r[(2, 2)] = 10.0;
    r[(3, 3)] = 10.0;
    // Unobserved velocities start very uncertain; then everything is scaled by 10.
    let mut p = SMatrix::<f64, 7, 7>::identity();
    for i in 4..7 {
        p[(i, i)] = 1000.0;
    }
    p *= 10.0;
    let mut q = SMatrix::<f64, 7, 7>::identity();
    for i in 4..7 {
        q[(i, i)] = 0.01;
    }
    q[(6, 6)] *= 0.01;
    let mut x = SVector::<f64, 7>::zeros();
    x.fixed_rows_mut::<4>(0).copy_from(z);
    KalmanFilter { x, p, f, h, q, r }
}

/// Constant-velocity filter on (u, v, s, r, du, dv, ds) with the noise settings of SORT
/// (Bewley et al. 2016, `KalmanBoxTracker`), which MDTC's motion association uses too.
#[derive(Debug, Clone)]
pub struct XysrFilter {
    kf: KalmanFilter<7, 4>,
}

impl XysrFilter {
    pub fn new(b: &BBox) -> Self {
        Self {
            kf: sort_filter(&bbox_to_xysr(b)),
        }
    }

    /// Advances one frame and returns the predicted box (`None` if it degenerated).
    pub fn predict(&mut self) -> Option<BBox> {
        // SORT's guard: never let the predicted area go negative.
        if self.kf.x[6] + self.kf.x[2] <= 0.0 {
            self.kf.x[6] = 0.0;
        }
        self.kf.predict();
        self.bbox()
    }

    pub fn update(&mut self, b: &BBox) {
        self.kf.update(&bbox_to_xysr(b));
    }

    /// The current state as a box.
    pub fn bbox(&self) -> Option<BBox> {
        let x = &self.kf.x;
        xysr_to_bbox(x[0], x[1], x[2], x[3])
    }

    pub fn state(&self) -> &KalmanFilter<7, 4> {
        &self.kf
    }

    /// Applies a 2x3 affine camera-motion warp `[R | t]`: the centre moves by `R c + t` and its
    /// velocity by `R`; the area and its rate scale by `|det R|`; the aspect ratio is kept.
    pub fn warp(&mut self, m: &[[f64; 3]; 2]) {
        let r = nalgebra::Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1]);
        let area = r.determinant().abs();
        let mut j = SMatrix::<f64, 7, 7>::identity();
        j.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
        j.fixed_view_mut::<2, 2>(4, 4).copy_from(&r);
        j[(2, 2)] = area;
        j[(6, 6)] = area;
        self.kf.x = j * self.kf.x;
        self.kf.x[0] += m[0][2];
        self.kf.x[1] += m[1][2];
        self.kf.p = j * self.kf.p * j.transpose();
    }
}

/// How a [`BoxFilter`] parameterises a box (state = these four plus their velocities).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxModel {
    /// (cx, cy, w/h, h): ByteTrack's `KalmanFilter` (from DeepSORT); noise scales with h.
    Xyah,
    /// (cx, cy, w, h): BoT-SORT's `KalmanFilter`; noise scales with w for x, w and h for y, h.
    Xywh,
}

/// NSA Kalman (Du et al., GIAOTracker 2021): the measurement noise of a detection of score `c`
/// shrinks with `c`. The paper (and GLOA) writes R' = (1 - c) R; StrongSORT's reference code
/// scales the standard deviations by (1 - c), so R' = (1 - c)^2 R.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nsa {
    Off,
    /// R' = (1 - c) R.
    Variance,
    /// R' = (1 - c)^2 R.
    Std,
}

impl Nsa {
    /// The factor on the measurement covariance for a detection of score `score`.
    pub fn noise_scale(self, score: f32) -> f64 {
        let keep = (1.0 - f64::from(score)).max(0.0);
        match self {
            Nsa::Off => 1.0,
            Nsa::Variance => keep,
            Nsa::Std => keep * keep,
        }
    }
}

/// Standard deviation weights of ByteTrack/BoT-SORT: position 1/20, velocity 1/160 of the box
/// size (`_std_weight_position`, `_std_weight_velocity`).
pub const STD_WEIGHT_POSITION: f64 = 1.0 / 20.0;
pub const STD_WEIGHT_VELOCITY: f64 = 1.0 / 160.0;

/// Constant-velocity filter on 8 states whose noise is proportional to the box size, as in
/// ByteTrack (`yolox/tracker/kalman_filter.py`) and BoT-SORT (`tracker/kalman_filter.py`). The
/// update uses their form, `P - K S K'`.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxFilter {
    pub model: BoxModel,
    pub mean: SVector<f64, 8>,
    pub cov: SMatrix<f64, 8, 8>,
}

impl BoxFilter {
    /// The measurement of box `b` in this model.
    pub fn measure(model: BoxModel, b: &BBox) -> SVector<f64, 4> {
        let [cx, cy] = b.centre();
        match model {
            BoxModel::Xyah => SVector::<f64, 4>::new(cx, cy, b.w / b.h, b.h),
            BoxModel::Xywh => SVector::<f64, 4>::new(cx, cy, b.w, b.h),
        }
    }

    /// `(w, h)` of the state or measurement `m`.
    fn size(model: BoxModel, m: &[f64]) -> (f64, f64) {
        match model {
            BoxModel::Xyah => (m[2] * m[3], m[3]),
            BoxModel::Xywh => (m[2], m[3]),
        }
    }

    /// Per-coordinate std of the four box coordinates, `k` times the box scale, with the fixed
    /// aspect-ratio std `aspect` of the xyah model.
    fn std4(&self, m: &[f64], k: f64, aspect: f64) -> [f64; 4] {
        let (w, h) = Self::size(self.model, m);
        match self.model {
            BoxModel::Xyah => [k * h, k * h, aspect, k * h],
            BoxModel::Xywh => [k * w, k * h, k * w, k * h],
        }
    }

    /// `initiate`: mean = (measurement, 0), covariance from the box size.
    pub fn new(model: BoxModel, b: &BBox) -> Self {
        let z = Self::measure(model, b);
        let mut f = Self {
            model,
            mean: SVector::<f64, 8>::zeros(),
            cov: SMatrix::<f64, 8, 8>::zeros(),
        };
        f.mean.fixed_rows_mut::<4>(0).copy_from(&z);
        let pos = f.std4(z.as_slice(), 2.0 * STD_WEIGHT_POSITION, 1e-2);
        let vel = f.std4(z.as_slice(), 10.0 * STD_WEIGHT_VELOCITY, 1e-5);
        for i in 0..4 {
            f.cov[(i, i)] = pos[i] * pos[i];
            f.cov[(i + 4, i + 4)] = vel[i] * vel[i];
        }
        f
    }

    /// x = F x, P = F P F' + Q, with Q from the box size before the step.
    pub fn predict(&mut self) {
        let pos = self.std4(self.mean.as_slice(), STD_WEIGHT_POSITION, 1e-2);
        let vel = self.std4(self.mean.as_slice(), STD_WEIGHT_VELOCITY, 1e-5);
        let mut f = SMatrix::<f64, 8, 8>::identity();
        for i in 0..4 {
            f[(i, i + 4)] = 1.0;
        }
        self.mean = f * self.mean;
        self.cov = f * self.cov * f.transpose();
        for i in 0..4 {
            self.cov[(i, i)] += pos[i] * pos[i];
            self.cov[(i + 4, i + 4)] += vel[i] * vel[i];
        }
    }

    /// Measurement-space mean and covariance `H x`, `H P H' + R`; `R` scaled by `noise_scale`.
    pub fn project(&self, noise_scale: f64) -> (SVector<f64, 4>, SMatrix<f64, 4, 4>) {
        let std = self.std4(self.mean.as_slice(), STD_WEIGHT_POSITION, 1e-1);
        let mean = self.mean.fixed_rows::<4>(0).into_owned();
        let mut cov = self.cov.fixed_view::<4, 4>(0, 0).into_owned();
        for i in 0..4 {
            cov[(i, i)] += std[i] * std[i] * noise_scale;
        }
        (mean, cov)
    }

    /// Update with box `b` of score `score`, the measurement noise scaled as `nsa` says (so
    /// confident detections pull the state harder). False (unchanged) if the innovation
    /// covariance is not positive definite.
    pub fn update(&mut self, b: &BBox, nsa: Nsa, score: f32) -> bool {
        let (proj_mean, proj_cov) = self.project(nsa.noise_scale(score));
        let Some(chol) = proj_cov.cholesky() else {
            return false;
        };
        // K = P H' S^-1; H selects the first four states.
        let pht = self.cov.fixed_view::<8, 4>(0, 0).into_owned();
        let gain = chol.solve(&pht.transpose()).transpose();
        let innovation = Self::measure(self.model, b) - proj_mean;
        self.mean += gain * innovation;
        self.cov -= gain * proj_cov * gain.transpose();
        true
    }

    /// Squared Mahalanobis distances of boxes `boxes` from the state's projection, over all
    /// four measured coordinates and without NSA (DeepSORT's `gating_distance`, the projection
    /// factored once for all of them); `+inf` when the projected covariance is not positive
    /// definite.
    pub fn gating_distances<'a>(&self, boxes: impl IntoIterator<Item = &'a BBox>) -> Vec<f64> {
        let (mean, cov) = self.project(1.0);
        let chol = cov.cholesky();
        boxes
            .into_iter()
            .map(|b| match &chol {
                Some(chol) => {
                    let d = Self::measure(self.model, b) - mean;
                    d.dot(&chol.solve(&d))
                }
                None => f64::INFINITY,
            })
            .collect()
    }

    /// Sets the size velocities to 0, as ByteTrack (h velocity) and BoT-SORT (w and h
    /// velocities) do before predicting a track that is not being tracked.
    pub fn freeze_size_velocity(&mut self) {
        match self.model {
            BoxModel::Xyah => self.mean[7] = 0.0,
            BoxModel::Xywh => {
                self.mean[6] = 0.0;
                self.mean[7] = 0.0;
            }
        }
    }

    /// Applies a 2x3 affine camera-motion warp `[R | t]` to the state, in this model's
    /// coordinates: the centre moves by `R c + t` and its velocity by `R`, and
    /// - xywh (BoT-SORT's `multi_gmc`): (w, h) and their velocities are rotated/scaled by R
    ///   like the centre, as the reference does;
    /// - xyah: the aspect ratio and its velocity are unchanged, the height and its velocity
    ///   scale by the warp's scale `sqrt(|det R|)` (a ratio and a length are not points).
    pub fn warp(&mut self, m: &[[f64; 3]; 2]) {
        let r = nalgebra::Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1]);
        let mut j = SMatrix::<f64, 8, 8>::zeros();
        match self.model {
            BoxModel::Xywh => {
                for k in 0..4 {
                    j.fixed_view_mut::<2, 2>(2 * k, 2 * k).copy_from(&r);
                }
            }
            BoxModel::Xyah => {
                let scale = r.determinant().abs().sqrt();
                for base in [0, 4] {
                    j.fixed_view_mut::<2, 2>(base, base).copy_from(&r);
                    j[(base + 2, base + 2)] = 1.0;
                    j[(base + 3, base + 3)] = scale;
                }
            }
        }
        self.mean = j * self.mean;
        self.mean[0] += m[0][2];
        self.mean[1] += m[1][2];
        self.cov = j * self.cov * j.transpose();
    }

    /// The state's box (ByteTrack's `tlwh`); may be degenerate, which every IoU treats as 0.
    pub fn bbox(&self) -> BBox {
        let (w, h) = Self::size(self.model, self.mean.as_slice());
        BBox::from_cxcywh(self.mean[0], self.mean[1], w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xysr_round_trip() {
        let b = BBox::from_xywh(10.0, 20.0, 16.0, 8.0);
        let z = bbox_to_xysr(&b);
        assert_eq!(z.as_slice(), &[18.0, 24.0, 128.0, 2.0]);
        let back = xysr_to_bbox(z[0], z[1], z[2], z[3]).unwrap();
        for (a, e) in back.xywh().iter().zip(b.xywh()) {
            assert!((a - e).abs() < 1e-12);
        }
        assert!(xysr_to_bbox(0.0, 0.0, -1.0, 1.0).is_none());
    }

    /// Values worked out by hand from SORT's matrices: P0 = diag(10,10,10,10,1e4,1e4,1e4).
    #[test]
    fn predict_and_update_match_hand_computation() {
        let mut kf = XysrFilter::new(&BBox::from_xywh(0.0, 0.0, 10.0, 10.0));
        kf.predict();
        let s = kf.state();
        // P00 = 10 + 1e4 (velocity) + Q00 (1); P04 = 1e4; P44 = 1e4 + 0.01.
        assert!((s.p[(0, 0)] - 10011.0).abs() < 1e-9);
        assert!((s.p[(0, 4)] - 10000.0).abs() < 1e-9);
        assert!((s.p[(4, 4)] - 10000.01).abs() < 1e-9);
        // Area velocity noise is 0.01 * 0.01.
        assert!((s.p[(6, 6)] - 10000.0001).abs() < 1e-9);
        assert_eq!(s.x[0], 5.0);

        // Measure the box moved by +2 in x: gain on u is P00 / (P00 + R00).
        kf.update(&BBox::from_xywh(2.0, 0.0, 10.0, 10.0));
        let s = kf.state();
        let k_u = 10011.0 / 10012.0;
        let k_du = 10000.0 / 10012.0;
        assert!((s.x[0] - (5.0 + 2.0 * k_u)).abs() < 1e-9);
        assert!((s.x[4] - 2.0 * k_du).abs() < 1e-9);
        // Posterior variance of u: P00 * R00 / (P00 + R00).
        assert!((s.p[(0, 0)] - 10011.0 / 10012.0).abs() < 1e-9);
        assert_eq!(s.x[1], 5.0, "unmoved coordinate stays");
    }

    #[test]
    fn constant_velocity_is_learned() {
        let mut kf = XysrFilter::new(&BBox::from_xywh(0.0, 0.0, 10.0, 10.0));
        for t in 1..20 {
            kf.predict();
            kf.update(&BBox::from_xywh(3.0 * t as f64, 0.0, 10.0, 10.0));
        }
        let next = kf.predict().unwrap();
        assert!((next.x - 60.0).abs() < 0.5, "predicted x {}", next.x);
    }

    #[test]
    fn area_never_predicted_negative() {
        let mut kf = XysrFilter::new(&BBox::from_xywh(0.0, 0.0, 10.0, 10.0));
        kf.predict();
        kf.update(&BBox::from_xywh(0.0, 0.0, 1.0, 1.0));
        for _ in 0..50 {
            kf.predict();
        }
        assert!(kf.state().x[2] > 0.0);
    }

    /// ByteTrack's xyah filter on tlwh (10, 20, 20, 40) = (cx 20, cy 40, a 0.5, h 40): initial
    /// std 2/20 h = 4 (position), 10/160 h = 2.5 (velocity); Q = (h/20)^2 = 4 and (h/160)^2;
    /// R = (h/20)^2 = 4. Coordinates are uncorrelated, so each gain is a scalar ratio.
    #[test]
    fn xyah_predict_and_update_match_hand_computation() {
        let b = BBox::from_xywh(10.0, 20.0, 20.0, 40.0);
        let mut kf = BoxFilter::new(BoxModel::Xyah, &b);
        assert_eq!(
            kf.mean.as_slice(),
            &[20.0, 40.0, 0.5, 40.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert!((kf.cov[(0, 0)] - 16.0).abs() < 1e-12);
        assert!((kf.cov[(2, 2)] - 1e-4).abs() < 1e-15);
        assert!((kf.cov[(4, 4)] - 6.25).abs() < 1e-12);
        assert!((kf.cov[(6, 6)] - 1e-10).abs() < 1e-20);
        kf.predict();
        assert!((kf.cov[(0, 0)] - 26.25).abs() < 1e-12, "16 + 6.25 + 4");
        assert!((kf.cov[(0, 4)] - 6.25).abs() < 1e-12);
        assert!((kf.cov[(4, 4)] - 6.3125).abs() < 1e-12, "6.25 + 0.25^2");
        assert!((kf.cov[(3, 3)] - 26.25).abs() < 1e-12);
        assert!((kf.cov[(2, 2)] - (2e-4 + 1e-10)).abs() < 1e-15);
        let mut nsa = kf.clone();
        let mut nsa_std = kf.clone();
        let measured = BBox::from_xywh(12.0, 20.0, 20.0, 40.0);
        // Mahalanobis: only x is off (by 2), against its innovation variance 26.25 + 4.
        assert!((kf.gating_distances([&measured])[0] - 4.0 / 30.25).abs() < 1e-12);

        assert!(kf.update(&measured, Nsa::Off, 0.9));
        let s = 26.25 + 4.0;
        assert!((kf.mean[0] - (20.0 + 2.0 * 26.25 / s)).abs() < 1e-12);
        assert!((kf.mean[4] - 2.0 * 6.25 / s).abs() < 1e-12);
        assert!((kf.cov[(0, 0)] - 26.25 * 4.0 / s).abs() < 1e-12);
        assert_eq!(kf.mean[1], 40.0);
        let out = kf.bbox();
        assert!((out.x - (kf.mean[0] - 10.0)).abs() < 1e-12 && (out.w - 20.0).abs() < 1e-12);

        // NSA: R scaled by 1 - 0.75, so the gain on x is 26.25 / (26.25 + 1); with the
        // reference code's std scaling by (1 - 0.75)^2, 26.25 / (26.25 + 0.25).
        assert!(nsa.update(&measured, Nsa::Variance, 0.75));
        assert!((nsa.mean[0] - (20.0 + 2.0 * 26.25 / 27.25)).abs() < 1e-12);
        assert!(nsa_std.update(&measured, Nsa::Std, 0.75));
        assert!((nsa_std.mean[0] - (20.0 + 2.0 * 26.25 / 26.5)).abs() < 1e-12);
    }

    /// BoT-SORT's xywh filter on tlwh (10, 20, 20, 40): x noise scales with w = 20, y with h.
    #[test]
    fn xywh_predict_and_update_match_hand_computation() {
        let b = BBox::from_xywh(10.0, 20.0, 20.0, 40.0);
        let mut kf = BoxFilter::new(BoxModel::Xywh, &b);
        assert_eq!(
            kf.mean.as_slice(),
            &[20.0, 40.0, 20.0, 40.0, 0.0, 0.0, 0.0, 0.0]
        );
        let diag = |kf: &BoxFilter| (0..8).map(|i| kf.cov[(i, i)]).collect::<Vec<_>>();
        let want = [4.0, 16.0, 4.0, 16.0, 1.5625, 6.25, 1.5625, 6.25];
        for (a, e) in diag(&kf).iter().zip(want) {
            assert!((a - e).abs() < 1e-12, "{a} vs {e}");
        }
        kf.predict();
        // P00 = 4 + 1.5625 + (20/20)^2; P44 = 1.5625 + (20/160)^2.
        assert!((kf.cov[(0, 0)] - 6.5625).abs() < 1e-12);
        assert!((kf.cov[(4, 4)] - 1.578125).abs() < 1e-12);
        assert!((kf.cov[(1, 1)] - (16.0 + 6.25 + 4.0)).abs() < 1e-12);
        kf.update(&BBox::from_xywh(12.0, 20.0, 20.0, 40.0), Nsa::Off, 0.9);
        let s = 6.5625 + 1.0;
        assert!((kf.mean[0] - (20.0 + 2.0 * 6.5625 / s)).abs() < 1e-12);
        assert!((kf.mean[4] - 2.0 * 1.5625 / s).abs() < 1e-12);
        assert!((kf.cov[(0, 0)] - 6.5625 / s).abs() < 1e-12);
    }

    #[test]
    fn velocity_freeze_zeroes_the_size_velocities() {
        let b = BBox::from_xywh(10.0, 20.0, 20.0, 40.0);
        let mut kf = BoxFilter::new(BoxModel::Xywh, &b);
        kf.mean[6] = 1.0;
        kf.mean[7] = 1.0;
        kf.mean[4] = 1.0;
        kf.freeze_size_velocity();
        assert_eq!(&kf.mean.as_slice()[4..], &[1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn xysr_warp_moves_the_centre_and_scales_the_area() {
        let mut f = XysrFilter::new(&BBox::from_xywh(10.0, 20.0, 8.0, 4.0));
        let before = f.bbox().unwrap();
        // A pan by (5, -3): the same box, moved.
        f.warp(&[[1.0, 0.0, 5.0], [0.0, 1.0, -3.0]]);
        let b = f.bbox().unwrap();
        assert!((b.x - (before.x + 5.0)).abs() < 1e-9 && (b.y - (before.y - 3.0)).abs() < 1e-9);
        assert!((b.w - before.w).abs() < 1e-9 && (b.h - before.h).abs() < 1e-9);
        // A zoom by 2 about the origin: centre and sides double, the aspect ratio stays.
        f.warp(&[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]]);
        let z = f.bbox().unwrap();
        assert!((z.w - 2.0 * b.w).abs() < 1e-9 && (z.h - 2.0 * b.h).abs() < 1e-9);
        let (cx, cy) = (z.x + z.w / 2.0, z.y + z.h / 2.0);
        assert!((cx - 2.0 * (b.x + b.w / 2.0)).abs() < 1e-9);
        assert!((cy - 2.0 * (b.y + b.h / 2.0)).abs() < 1e-9);
    }

    #[test]
    fn warp_moves_and_scales_the_state() {
        let b = BBox::from_xywh(10.0, 20.0, 20.0, 40.0);
        let mut kf = BoxFilter::new(BoxModel::Xywh, &b);
        kf.warp(&[[1.0, 0.0, 5.0], [0.0, 1.0, -3.0]]);
        assert_eq!(kf.bbox(), BBox::from_xywh(15.0, 17.0, 20.0, 40.0));
        kf.warp(&[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]]);
        assert_eq!(kf.bbox(), BBox::from_cxcywh(50.0, 74.0, 40.0, 80.0));
        assert!((kf.cov[(0, 0)] - 16.0).abs() < 1e-12);
    }

    #[test]
    fn xyah_warp_keeps_the_aspect_and_scales_the_height() {
        let b = BBox::from_xywh(10.0, 20.0, 20.0, 40.0);
        let mut kf = BoxFilter::new(BoxModel::Xyah, &b);
        // Twice the size, rotated by 90 degrees about the origin, then shifted.
        kf.warp(&[[0.0, -2.0, 100.0], [2.0, 0.0, 0.0]]);
        let m = kf.mean.as_slice();
        assert!((m[0] - (100.0 - 2.0 * 40.0)).abs() < 1e-9 && (m[1] - 2.0 * 20.0).abs() < 1e-9);
        assert!((m[2] - 0.5).abs() < 1e-12, "aspect unchanged: {}", m[2]);
        assert!((m[3] - 80.0).abs() < 1e-9, "height doubled: {}", m[3]);
        // A pure translation leaves the covariance alone.
        let mut kf = BoxFilter::new(BoxModel::Xyah, &b);
        let before = kf.cov;
        kf.warp(&[[1.0, 0.0, 3.0], [0.0, 1.0, 4.0]]);
        assert_eq!(kf.cov, before);
    }
}
