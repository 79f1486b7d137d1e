//! Hybrid deblurring before the detector (DC-MOT's idea, with a classical restorer): only frames
//! that the stream's own sharpness statistics call blurred ([`gate::SharpnessGate`]) are
//! restored, by Richardson-Lucy with the motion PSF the camera's displacement since the previous
//! frame implies ([`richardson_lucy`]). Off by default: on this project's thermal video it does
//! not pay (`benchmarks/README.md`, "Does motion blur need undoing here?").

pub mod gate;
pub mod richardson_lucy;

use serde::{Deserialize, Serialize};

use self::gate::SharpnessGate;
use self::richardson_lucy::{MotionPsf, deconvolve};
use crate::core::{Frame, Pixels};
use crate::motion::{self, GmcMethod, MotionCompensator, robust};
use crate::soar::state::laplacian_variance;

/// `[deblur]` in the config.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeblurConfig {
    pub method: DeblurMethod,
    /// Richardson-Lucy iterations per restored frame.
    pub iterations: usize,
    /// Frames of the stream's sharpness history the blur threshold comes from.
    pub window: usize,
    /// A frame is blurred when its Laplacian variance is below this share of the recent median.
    pub sharpness_ratio: f64,
    /// Share of the inter-frame camera displacement the exposure lasts (the blur length).
    pub exposure: f64,
    /// Blur shorter than this (px) is left alone; longer is capped at `max_blur_px`.
    pub min_blur_px: f64,
    pub max_blur_px: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeblurMethod {
    None,
    RichardsonLucy,
}

/// What a stream's deblurring did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DeblurStats {
    pub frames: u64,
    /// Frames the gate called blurred.
    pub flagged: u64,
    /// Frames restored (flagged, with a camera motion long enough to give a PSF).
    pub restored: u64,
    /// Seconds spent, gate and motion estimate included.
    pub seconds: f64,
}

impl std::ops::AddAssign for DeblurStats {
    fn add_assign(&mut self, o: Self) {
        self.frames += o.frames;
        self.flagged += o.flagged;
        self.restored += o.restored;
        self.seconds += o.seconds;
    }
}

/// One stream's deblurring: its sharpness history, previous frame and counts.
pub struct Deblurrer {
    config: DeblurConfig,
    gate: SharpnessGate,
    motion: Box<dyn MotionCompensator>,
    previous: Option<Frame>,
    stats: DeblurStats,
}

impl Deblurrer {
    /// `None` when the config's method is `none`.
    pub fn from_config(config: &DeblurConfig) -> Option<Self> {
        (config.method != DeblurMethod::None).then(|| Self {
            config: config.clone(),
            gate: SharpnessGate::new(config.window, config.sharpness_ratio),
            motion: motion::build(GmcMethod::Ecc),
            previous: None,
            stats: DeblurStats::default(),
        })
    }

    /// The restored frame when `frame` is blurred and the camera motion gives its PSF; `None`
    /// leaves the frame as it is.
    pub fn process(&mut self, frame: &Frame) -> Option<Frame> {
        let start = std::time::Instant::now();
        let restored = self.restore(frame);
        self.previous = Some(frame.clone());
        self.stats.frames += 1;
        self.stats.restored += restored.is_some() as u64;
        self.stats.seconds += start.elapsed().as_secs_f64();
        restored
    }

    fn restore(&mut self, frame: &Frame) -> Option<Frame> {
        let blurred = self.gate.observe(laplacian_variance(frame));
        self.stats.flagged += blurred as u64;
        let previous = self.previous.as_ref().filter(|_| blurred)?;
        // The camera's displacement at the frame centre, from the previous frame (ECC).
        self.motion.reset();
        self.motion.estimate(Some(previous), &[]);
        let warp = self.motion.estimate(Some(frame), &[])?;
        let (cx, cy) = (frame.width() as f64 / 2.0, frame.height() as f64 / 2.0);
        let (x, y) = robust::apply(&warp, (cx, cy));
        let (dx, dy) = (x - cx, y - cy);
        let length = dx.hypot(dy) * self.config.exposure;
        if length < self.config.min_blur_px {
            return None;
        }
        let k = self.config.exposure * length.min(self.config.max_blur_px) / length;
        let psf = MotionPsf::linear(dx * k, dy * k);
        Some(deconvolved(frame, &psf, self.config.iterations))
    }

    /// The stream restarted: forget its sharpness history and previous frame.
    pub fn reset(&mut self) {
        self.gate.reset();
        self.previous = None;
    }

    pub fn stats(&self) -> DeblurStats {
        self.stats
    }
}

/// `frame` with every channel deconvolved by `psf`.
fn deconvolved(frame: &Frame, psf: &MotionPsf, iterations: usize) -> Frame {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    fn planes<T: Copy + Into<f32>>(src: &[T], channels: usize) -> Vec<Vec<f32>> {
        (0..channels)
            .map(|c| {
                src.iter()
                    .skip(c)
                    .step_by(channels)
                    .map(|&v| v.into())
                    .collect()
            })
            .collect()
    }
    let (mut channels, interleave) = match frame.pixels() {
        Pixels::Gray8(p) => (planes(p, 1), 1),
        Pixels::Gray16(p) => (planes(p, 1), 1),
        Pixels::Rgb8(p) => (planes(p, 3), 3),
    };
    for plane in &mut channels {
        deconvolve(plane, w, h, psf, iterations);
    }
    // Back to the frame's own interleaving and range.
    let n = w * h * interleave;
    let value = |i: usize| channels[i % interleave][i / interleave];
    let values = |max: f32| (0..n).map(move |i| value(i).round().clamp(0.0, max));
    let pixels = match frame.pixels() {
        Pixels::Gray16(_) => Pixels::Gray16(values(65535.0).map(|v| v as u16).collect()),
        Pixels::Gray8(_) => Pixels::Gray8(values(255.0).map(|v| v as u8).collect()),
        Pixels::Rgb8(_) => Pixels::Rgb8(values(255.0).map(|v| v as u8).collect()),
    };
    let mut out = Frame::new(frame.index, frame.width(), frame.height(), pixels)
        .expect("same size as the frame");
    out.timestamp = frame.timestamp;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::test_scenes::edged_scene_frame;

    fn config() -> DeblurConfig {
        crate::config::Config::defaults().deblur
    }

    /// `frame` blurred by the camera's motion `(dx, dy)` during the exposure.
    fn motion_blurred(frame: &Frame, dx: f64, dy: f64) -> Frame {
        let (w, h) = (frame.width() as usize, frame.height() as usize);
        let Pixels::Gray8(p) = frame.pixels() else {
            unreachable!()
        };
        let src: Vec<f32> = p.iter().map(|&v| v as f32).collect();
        let mut out = vec![0.0; src.len()];
        MotionPsf::linear(dx, dy).convolve(&src, w, h, false, &mut out);
        let px = out.iter().map(|v| v.round() as u8).collect();
        Frame::new(
            frame.index,
            frame.width(),
            frame.height(),
            Pixels::Gray8(px),
        )
        .unwrap()
    }

    /// Mean absolute difference away from the borders (where the blur met the frame's edge).
    fn error(a: &Frame, b: &Frame) -> f64 {
        let (Pixels::Gray8(a), Pixels::Gray8(b)) = (a.pixels(), b.pixels()) else {
            unreachable!()
        };
        let w = 160;
        let inner =
            |i: &usize| (12..w - 12).contains(&(i % w)) && (12..128 - 12).contains(&(i / w));
        let d: Vec<f64> = (0..a.len())
            .filter(inner)
            .map(|i| (a[i] as f64 - b[i] as f64).abs())
            .collect();
        d.iter().sum::<f64>() / d.len() as f64
    }

    #[test]
    fn off_by_default_and_leaves_sharp_frames_alone() {
        assert_eq!(config().method, DeblurMethod::None);
        assert!(Deblurrer::from_config(&config()).is_none());
        let mut on = config();
        on.method = DeblurMethod::RichardsonLucy;
        let mut deblur = Deblurrer::from_config(&on).unwrap();
        for i in 0..40 {
            let frame = edged_scene_frame(3, 160, 128, (i as f64 * 0.5, 0.0), 0.0);
            assert!(deblur.process(&frame).is_none());
        }
        let s = deblur.stats();
        assert_eq!((s.frames, s.flagged, s.restored), (40, 0, 0));
    }

    #[test]
    fn a_slewing_frame_is_flagged_and_restored_towards_the_sharp_one() {
        let mut on = config();
        on.method = DeblurMethod::RichardsonLucy;
        on.iterations = 30;
        let mut deblur = Deblurrer::from_config(&on).unwrap();
        for i in 0..30 {
            let frame = edged_scene_frame(5, 160, 128, (0.2 * i as f64, 0.0), 0.0);
            deblur.process(&frame);
        }
        // The camera jumps 8 px right, blurring the frame along the way.
        let sharp = edged_scene_frame(5, 160, 128, (0.2 * 29.0 + 8.0, 0.0), 0.0);
        let blurred = motion_blurred(&sharp, 8.0, 0.0);
        let restored = deblur.process(&blurred).expect("flagged and restored");
        assert!(
            error(&restored, &sharp) < 0.9 * error(&blurred, &sharp),
            "{} vs {}",
            error(&restored, &sharp),
            error(&blurred, &sharp)
        );
        // Sharpness comes back part of the way (8 px of blur, 30 iterations).
        let (b, r, s) = (
            laplacian_variance(&blurred),
            laplacian_variance(&restored),
            laplacian_variance(&sharp),
        );
        assert!(r > 1.1 * b && r < s, "{b} {r} {s}");
        assert_eq!(deblur.stats().restored, 1);
        // After a reset the gate has no history: nothing is judged blurred.
        deblur.reset();
        assert!(deblur.process(&blurred).is_none());
    }
}
