//! Richardson-Lucy deconvolution of one image plane by a linear motion PSF (the camera's
//! displacement during the exposure), edges clamped.

/// A point-spread function as sparse taps: (dx, dy, weight), weights summing to 1.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionPsf {
    taps: Vec<(i32, i32, f32)>,
}

impl MotionPsf {
    /// Uniform motion over the segment from -(dx, dy)/2 to +(dx, dy)/2 (centred, so the
    /// deconvolved image does not shift), sampled every quarter pixel and splatted bilinearly.
    pub fn linear(dx: f64, dy: f64) -> Self {
        let samples = ((dx.hypot(dy) * 4.0).ceil() as usize).max(1);
        let mut grid: Vec<(i32, i32, f32)> = Vec::new();
        let mut add = |x: i32, y: i32, w: f64| {
            if w <= 0.0 {
                return;
            }
            match grid.iter_mut().find(|t| (t.0, t.1) == (x, y)) {
                Some(t) => t.2 += w as f32,
                None => grid.push((x, y, w as f32)),
            }
        };
        for i in 0..=samples {
            let f = i as f64 / samples as f64 - 0.5;
            let (x, y) = (f * dx, f * dy);
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = (x - x0, y - y0);
            let (xi, yi) = (x0 as i32, y0 as i32);
            add(xi, yi, (1.0 - fx) * (1.0 - fy));
            add(xi + 1, yi, fx * (1.0 - fy));
            add(xi, yi + 1, (1.0 - fx) * fy);
            add(xi + 1, yi + 1, fx * fy);
        }
        let total: f32 = grid.iter().map(|t| t.2).sum();
        grid.iter_mut().for_each(|t| t.2 /= total);
        Self { taps: grid }
    }

    pub fn taps(&self) -> &[(i32, i32, f32)] {
        &self.taps
    }

    /// `out = src * psf` (or the correlation with it, `flipped`), edges clamped.
    pub fn convolve(&self, src: &[f32], w: usize, h: usize, flipped: bool, out: &mut [f32]) {
        let sign = if flipped { -1 } else { 1 };
        out.iter_mut().for_each(|v| *v = 0.0);
        for &(dx, dy, k) in &self.taps {
            let (dx, dy) = (sign * dx, sign * dy);
            for y in 0..h {
                let sy = (y as i32 - dy).clamp(0, h as i32 - 1) as usize;
                let row = &src[sy * w..(sy + 1) * w];
                let dst = &mut out[y * w..(y + 1) * w];
                for (x, d) in dst.iter_mut().enumerate() {
                    let sx = (x as i32 - dx).clamp(0, w as i32 - 1) as usize;
                    *d += k * row[sx];
                }
            }
        }
    }
}

/// Deconvolves `plane` (`w` x `h`, non-negative values) in place by `iterations` of
/// Richardson-Lucy: u <- u * (psf' * (g / (psf * u))), starting from the observed image g.
pub fn deconvolve(plane: &mut [f32], w: usize, h: usize, psf: &MotionPsf, iterations: usize) {
    let observed = plane.to_vec();
    let mut blurred = vec![0.0f32; plane.len()];
    let mut correction = vec![0.0f32; plane.len()];
    for _ in 0..iterations {
        psf.convolve(plane, w, h, false, &mut blurred);
        for (b, &g) in blurred.iter_mut().zip(&observed) {
            *b = g / b.max(1e-3);
        }
        psf.convolve(&blurred, w, h, true, &mut correction);
        for (u, &c) in plane.iter_mut().zip(&correction) {
            *u *= c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_psf_is_a_centred_normalised_segment() {
        let psf = MotionPsf::linear(6.0, 0.0);
        let total: f32 = psf.taps().iter().map(|t| t.2).sum();
        assert!((total - 1.0).abs() < 1e-5);
        assert!(psf.taps().iter().all(|t| t.1 == 0 && t.0.abs() <= 3));
        let moment: f32 = psf.taps().iter().map(|t| t.0 as f32 * t.2).sum();
        assert!(moment.abs() < 1e-4, "{moment}");
        // Diagonal motion spreads over both axes; no motion is the identity.
        let diag = MotionPsf::linear(4.0, 4.0);
        assert!(diag.taps().iter().any(|t| t.0 == 2 && t.1 == 2));
        assert_eq!(MotionPsf::linear(0.0, 0.0).taps(), &[(0, 0, 1.0)]);
    }

    #[test]
    fn deconvolution_undoes_known_motion_blur() {
        // Bars 3 px wide every 12 px, blurred by 7 px of horizontal motion.
        let (w, h) = (64, 8);
        let sharp: Vec<f32> = (0..w * h)
            .map(|i| if (i % w) % 12 < 3 { 200.0 } else { 40.0 })
            .collect();
        let psf = MotionPsf::linear(7.0, 0.0);
        let mut blurred = vec![0.0; w * h];
        psf.convolve(&sharp, w, h, false, &mut blurred);
        let err = |a: &[f32]| {
            a.iter()
                .zip(&sharp)
                .skip(w * 2)
                .take(w * 4)
                .map(|(x, y)| (x - y).abs())
                .sum::<f32>()
                / (w * 4) as f32
        };
        let mut restored = blurred.clone();
        deconvolve(&mut restored, w, h, &psf, 30);
        assert!(
            err(&restored) < 0.6 * err(&blurred),
            "{} vs {}",
            err(&restored),
            err(&blurred)
        );
        // A flat image is a fixed point.
        let mut flat = vec![90.0; w * h];
        deconvolve(&mut flat, w, h, &psf, 10);
        assert!(flat.iter().all(|&v| (v - 90.0).abs() < 1e-3));
    }
}
