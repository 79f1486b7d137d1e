//! Frame -> model input: grey/16-bit/RGB pixels to a `[1, 3, H, W]` f32 tensor in the card's
//! channel order and scale, resized with `fast_image_resize` (letterbox or stretch) and smoothed
//! when the card asks (`input.smooth_sigma`), plus the transform that maps boxes back to frame
//! pixels.
//!
//! 16-bit frames (raw radiometric counts) are first mapped to 8 bits by a per-frame robust
//! min-max stretch: the 0.1th and 99.9th percentiles become 0 and 255. Raw counts usually
//! occupy a narrow, drifting band (a few thousand of 65536 levels), so a fixed shift (`>> 8`)
//! would give a nearly flat image; the stretch reproduces what the camera's automatic gain
//! control does for the 8-bit videos the detectors are trained on, and the percentiles keep a
//! few dead or hot pixels from setting the range (a small drone still ends up at the bright end).

use fast_image_resize::{
    FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer,
    images::{Image, ImageRef},
};

use image::imageops::{GaussianBlurParameters, blur_advanced};
use image::{ImageBuffer, Luma, Rgb};

use super::card::{Anchor, ColourOrder, INPUT_CHANNELS, InputSpec, ResizeMode, Scale};
use crate::core::frame::luma8;
use crate::core::{BBox, Frame, FrameWindow, InputSize, Pixels};

/// Maps frame pixels to input pixels: `input = frame * scale + pad`, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputTransform {
    pub scale_x: f64,
    pub scale_y: f64,
    pub pad_x: f64,
    pub pad_y: f64,
}

impl InputTransform {
    /// The placement of a `frame_w` x `frame_h` frame in `input`; also returns the resized
    /// image's size and its integer offset in the input.
    pub fn fit(
        frame_w: u32,
        frame_h: u32,
        input: InputSize,
        mode: ResizeMode,
        anchor: Anchor,
    ) -> (Self, (u32, u32), (u32, u32)) {
        let (fw, fh) = (frame_w as f64, frame_h as f64);
        let (iw, ih) = (input.width, input.height);
        let (nw, nh) = match mode {
            ResizeMode::Stretch => (iw, ih),
            ResizeMode::Letterbox => {
                let r = (iw as f64 / fw).min(ih as f64 / fh);
                (
                    ((fw * r).round() as u32).clamp(1, iw),
                    ((fh * r).round() as u32).clamp(1, ih),
                )
            }
        };
        let (ox, oy) = match (mode, anchor) {
            (ResizeMode::Letterbox, Anchor::Centre) => ((iw - nw) / 2, (ih - nh) / 2),
            _ => (0, 0),
        };
        let t = Self {
            // The realised scale of the rounded size, so boxes map back exactly.
            scale_x: nw as f64 / fw,
            scale_y: nh as f64 / fh,
            pad_x: ox as f64,
            pad_y: oy as f64,
        };
        (t, (nw, nh), (ox, oy))
    }

    /// A box in input pixels as frame pixels.
    pub fn to_frame(&self, b: &BBox) -> BBox {
        BBox::from_xywh(
            (b.x - self.pad_x) / self.scale_x,
            (b.y - self.pad_y) / self.scale_y,
            b.w / self.scale_x,
            b.h / self.scale_y,
        )
    }
}

/// Reusable buffers, so a stream's frames do not allocate.
#[derive(Default)]
pub struct Preprocessor {
    resizer: Resizer,
    gray: Vec<u8>,
    resized: Vec<u8>,
    smoothed: Vec<u8>,
    histogram: Vec<u32>,
}

impl Preprocessor {
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `window` as a `[1, 3, H, W]` tensor into `tensor` (resized to fit) and returns the
    /// transform from frame to input pixels. Models without history see the current frame (grey
    /// replicated to the three channels); models with history see grey frame c steps back in
    /// channel c (see [`InputSpec::history`]).
    pub fn run(
        &mut self,
        window: FrameWindow<'_>,
        spec: &InputSpec,
        input: InputSize,
        tensor: &mut Vec<f32>,
    ) -> Result<InputTransform, String> {
        let frame = window.current;
        let (fw, fh) = (frame.width(), frame.height());
        let (transform, resized_size, offset) =
            InputTransform::fit(fw, fh, input, spec.resize, spec.anchor);
        let k = match spec.scale {
            Scale::Unit => 1.0 / 255.0,
            Scale::Raw => 1.0,
        };
        let lut: [f32; 256] = std::array::from_fn(|v| v as f32 * k);
        let plane = input.width as usize * input.height as usize;
        tensor.clear();
        tensor.resize(INPUT_CHANNELS * plane, lut[spec.pad_value as usize]);
        let place = Placement {
            input_width: input.width as usize,
            size: (resized_size.0 as usize, resized_size.1 as usize),
            offset: (offset.0 as usize, offset.1 as usize),
            lut: &lut,
        };

        if spec.history == 0 {
            let (channels, resized) =
                self.resized(frame, false, resized_size, spec.smooth_sigma)?;
            // Tensor channel c takes frame channel order[c]; grey frames fill all three.
            let order: [usize; 3] = match (channels, spec.colour) {
                (1, _) => [0, 0, 0],
                (_, ColourOrder::Rgb) => [0, 1, 2],
                (_, ColourOrder::Bgr) => [2, 1, 0],
            };
            for (c, dst) in tensor.chunks_exact_mut(plane).enumerate() {
                place.write(dst, resized, channels, order[c]);
            }
        } else {
            for (c, dst) in tensor.chunks_exact_mut(plane).enumerate() {
                let f = window.back(c.min(spec.history));
                if (f.width(), f.height()) != (fw, fh) {
                    return Err(format!(
                        "history frame is {}x{}, the current frame {fw}x{fh}",
                        f.width(),
                        f.height()
                    ));
                }
                let (_, resized) = self.resized(f, true, resized_size, spec.smooth_sigma)?;
                place.write(dst, resized, 1, 0);
            }
        }
        Ok(transform)
    }

    /// `frame`'s pixels at `size` (8-bit; grey when `grey` or the frame is grey, else RGB),
    /// smoothed when `smooth_sigma` > 0, and their channel count.
    fn resized<'s>(
        &'s mut self,
        frame: &'s Frame,
        grey: bool,
        size: (u32, u32),
        smooth_sigma: f32,
    ) -> Result<(usize, &'s [u8]), String> {
        let (fw, fh) = (frame.width(), frame.height());
        let (channels, src): (usize, &[u8]) = match frame.pixels() {
            Pixels::Gray8(p) => (1, p),
            Pixels::Gray16(p) => {
                stretch_to_u8(p, &mut self.histogram, &mut self.gray);
                (1, &self.gray)
            }
            Pixels::Rgb8(p) if grey => {
                self.gray.clear();
                self.gray
                    .extend(p.chunks_exact(3).map(|px| luma8(px[0], px[1], px[2])));
                (1, &self.gray)
            }
            Pixels::Rgb8(p) => (3, p),
        };
        let pixels: &[u8] = if size == (fw, fh) {
            src
        } else {
            let pixel = if channels == 1 {
                PixelType::U8
            } else {
                PixelType::U8x3
            };
            let src_img = ImageRef::new(fw, fh, src, pixel).map_err(|e| e.to_string())?;
            self.resized.clear();
            self.resized
                .resize(size.0 as usize * size.1 as usize * channels, 0);
            let mut dst = Image::from_slice_u8(size.0, size.1, &mut self.resized, pixel)
                .map_err(|e| e.to_string())?;
            let options =
                ResizeOptions::new().resize_alg(ResizeAlg::Interpolation(FilterType::Bilinear));
            self.resizer
                .resize(&src_img, &mut dst, &options)
                .map_err(|e| format!("resize failed: {e}"))?;
            &self.resized
        };
        if smooth_sigma > 0.0 {
            self.smoothed = gaussian_smooth(pixels, size, channels, smooth_sigma)?;
            return Ok((channels, &self.smoothed));
        }
        Ok((channels, pixels))
    }
}

/// Isotropic Gaussian smoothing of interleaved 8-bit pixels (1 or 3 channels), edges clamped.
fn gaussian_smooth(
    src: &[u8],
    (w, h): (u32, u32),
    channels: usize,
    sigma: f32,
) -> Result<Vec<u8>, String> {
    let params = GaussianBlurParameters::new_from_sigma(sigma);
    let smoothed = if channels == 1 {
        ImageBuffer::<Luma<u8>, _>::from_raw(w, h, src)
            .map(|i| blur_advanced(&i, params).into_raw())
    } else {
        ImageBuffer::<Rgb<u8>, _>::from_raw(w, h, src).map(|i| blur_advanced(&i, params).into_raw())
    };
    smoothed.ok_or_else(|| format!("{w}x{h}x{channels} pixels do not fill the image"))
}

/// Where the resized frame sits in one input plane, and the value map.
struct Placement<'a> {
    input_width: usize,
    size: (usize, usize),
    offset: (usize, usize),
    lut: &'a [f32; 256],
}

impl Placement<'_> {
    /// Writes channel `channel` of the interleaved `src` (`channels` per pixel) into `plane`.
    fn write(&self, plane: &mut [f32], src: &[u8], channels: usize, channel: usize) {
        let (nw, nh) = self.size;
        let (ox, oy) = self.offset;
        for y in 0..nh {
            let row = &src[y * nw * channels..(y + 1) * nw * channels];
            let at = (y + oy) * self.input_width + ox;
            for (d, px) in plane[at..at + nw]
                .iter_mut()
                .zip(row.chunks_exact(channels))
            {
                *d = self.lut[px[channel] as usize];
            }
        }
    }
}

/// 16-bit counts to 8 bits: the 0.1th..99.9th percentile range stretched to 0..255.
pub fn stretch_to_u8(src: &[u16], histogram: &mut Vec<u32>, out: &mut Vec<u8>) {
    histogram.clear();
    histogram.resize(1 << 16, 0);
    for &v in src {
        histogram[v as usize] += 1;
    }
    let n = src.len() as u64;
    let cut = n / 1000;
    let percentile = |skip: u64, iter: &mut dyn Iterator<Item = (usize, &u32)>| {
        let mut seen = 0u64;
        for (v, &c) in iter {
            seen += c as u64;
            if seen > skip {
                return v;
            }
        }
        0
    };
    let lo = percentile(cut, &mut histogram.iter().enumerate());
    let hi = percentile(cut, &mut histogram.iter().enumerate().rev());
    let span = hi.saturating_sub(lo).max(1) as f32;
    out.clear();
    out.extend(src.iter().map(|&v| {
        ((v as f32 - lo as f32) * 255.0 / span)
            .round()
            .clamp(0.0, 255.0) as u8
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(colour: ColourOrder, scale: Scale, resize: ResizeMode, anchor: Anchor) -> InputSpec {
        InputSpec {
            name: None,
            colour,
            scale,
            resize,
            anchor,
            pad_value: 114,
            native_size: "8x8".into(),
            dynamic: true,
            stride: 4,
            sizes: vec![],
            history: 0,
            smooth_sigma: 0.0,
        }
    }

    fn size(w: u32, h: u32) -> InputSize {
        InputSize {
            width: w,
            height: h,
        }
    }

    #[test]
    fn letterbox_centre_and_top_left_map_boxes_back() {
        // 320x256 into 320x320: scale 1, 32 rows of padding above (centred) or none (top-left).
        let (t, sz, off) = InputTransform::fit(
            320,
            256,
            size(320, 320),
            ResizeMode::Letterbox,
            Anchor::Centre,
        );
        assert_eq!((sz, off), ((320, 256), (0, 32)));
        let b = BBox::from_xywh(10.0, 42.0, 8.0, 8.0);
        assert_eq!(t.to_frame(&b), BBox::from_xywh(10.0, 10.0, 8.0, 8.0));
        // 500x335 into 416x416 top-left (YOLOX): r = 0.832, 416x279.
        let (t, sz, off) = InputTransform::fit(
            500,
            335,
            size(416, 416),
            ResizeMode::Letterbox,
            Anchor::TopLeft,
        );
        assert_eq!((sz, off), ((416, 279), (0, 0)));
        let back = t.to_frame(&BBox::from_xywh(41.6, 0.0, 416.0, 279.0));
        assert!((back.x - 50.0).abs() < 1e-9 && (back.w - 500.0).abs() < 1e-9);
        assert!((back.h - 335.0).abs() < 1e-9);
        // Stretch: independent scales.
        let (t, sz, _) = InputTransform::fit(
            500,
            335,
            size(352, 352),
            ResizeMode::Stretch,
            Anchor::Centre,
        );
        assert_eq!(sz, (352, 352));
        let back = t.to_frame(&BBox::from_xywh(0.0, 0.0, 352.0, 352.0));
        assert!((back.w - 500.0).abs() < 1e-9 && (back.h - 335.0).abs() < 1e-9);
    }

    #[test]
    fn grey_is_replicated_scaled_and_padded() {
        // 4x2 grey into 4x4 centred: one pad row above and below.
        let frame = Frame::new(
            0,
            4,
            2,
            Pixels::Gray8(vec![0, 51, 102, 255, 255, 255, 0, 0]),
        )
        .unwrap();
        let s = spec(
            ColourOrder::Rgb,
            Scale::Unit,
            ResizeMode::Letterbox,
            Anchor::Centre,
        );
        let mut t = Vec::new();
        let tr = Preprocessor::new()
            .run(FrameWindow::still(&frame), &s, size(4, 4), &mut t)
            .unwrap();
        assert_eq!(t.len(), 48);
        assert_eq!(tr.pad_y, 1.0);
        let pad = 114.0 / 255.0;
        for c in 0..3 {
            let p = &t[c * 16..(c + 1) * 16];
            assert!(p[..4].iter().all(|&v| (v - pad).abs() < 1e-6), "{p:?}");
            assert!((p[5] - 0.2).abs() < 1e-6 && (p[7] - 1.0).abs() < 1e-6);
            assert_eq!(p[10], 0.0);
            assert!(p[12..].iter().all(|&v| (v - pad).abs() < 1e-6));
        }
    }

    #[test]
    fn history_fills_channels_newest_first_and_repeats_the_oldest() {
        let flat = |i: u64, v: u8| Frame::new(i, 2, 2, Pixels::Gray8(vec![v; 4])).unwrap();
        let mut s = spec(
            ColourOrder::Rgb,
            Scale::Raw,
            ResizeMode::Stretch,
            Anchor::Centre,
        );
        s.history = 2;
        let (cur, prev) = (flat(2, 30), [flat(1, 20), flat(0, 10)]);
        let channel_values = |window: FrameWindow<'_>| {
            let mut t = Vec::new();
            Preprocessor::new()
                .run(window, &s, size(2, 2), &mut t)
                .unwrap();
            t.chunks(4).map(|c| c[0]).collect::<Vec<_>>()
        };
        let full = FrameWindow {
            current: &cur,
            previous: &prev,
        };
        assert_eq!(channel_values(full), [30.0, 20.0, 10.0]);
        let short = FrameWindow {
            current: &cur,
            previous: &prev[..1],
        };
        assert_eq!(channel_values(short), [30.0, 20.0, 20.0]);
        assert_eq!(channel_values(FrameWindow::still(&cur)), [30.0; 3]);
        // Colour frames enter a temporal model as luma.
        let rgb = Frame::new(0, 2, 2, Pixels::Rgb8(vec![100; 12])).unwrap();
        assert_eq!(channel_values(FrameWindow::still(&rgb)), [100.0; 3]);
        // A history frame of another size is refused rather than misread.
        let odd = [Frame::new(1, 1, 4, Pixels::Gray8(vec![0; 4])).unwrap()];
        let mut t = Vec::new();
        let bad = FrameWindow {
            current: &cur,
            previous: &odd,
        };
        assert!(
            Preprocessor::new()
                .run(bad, &s, size(2, 2), &mut t)
                .is_err()
        );
    }

    #[test]
    fn colour_order_and_raw_scale() {
        let frame = Frame::new(0, 1, 1, Pixels::Rgb8(vec![10, 20, 30])).unwrap();
        let mut t = Vec::new();
        let bgr = spec(
            ColourOrder::Bgr,
            Scale::Raw,
            ResizeMode::Stretch,
            Anchor::Centre,
        );
        Preprocessor::new()
            .run(FrameWindow::still(&frame), &bgr, size(1, 1), &mut t)
            .unwrap();
        assert_eq!(t, [30.0, 20.0, 10.0]);
        let rgb = spec(
            ColourOrder::Rgb,
            Scale::Raw,
            ResizeMode::Stretch,
            Anchor::Centre,
        );
        Preprocessor::new()
            .run(FrameWindow::still(&frame), &rgb, size(1, 1), &mut t)
            .unwrap();
        assert_eq!(t, [10.0, 20.0, 30.0]);
    }

    #[test]
    fn resize_keeps_a_flat_image_flat_and_places_content() {
        // A 64x32 frame, left half 200, right half 0, stretched to 32x32: columns < 15 stay 200.
        let mut px = vec![0u8; 64 * 32];
        for y in 0..32 {
            for x in 0..32 {
                px[y * 64 + x] = 200;
            }
        }
        let frame = Frame::new(0, 64, 32, Pixels::Gray8(px)).unwrap();
        let s = spec(
            ColourOrder::Rgb,
            Scale::Raw,
            ResizeMode::Stretch,
            Anchor::Centre,
        );
        let mut t = Vec::new();
        Preprocessor::new()
            .run(FrameWindow::still(&frame), &s, size(32, 32), &mut t)
            .unwrap();
        assert_eq!(t[5 * 32 + 3], 200.0);
        assert_eq!(t[5 * 32 + 20], 0.0);
    }

    #[test]
    fn smoothing_spreads_a_point_symmetrically_and_keeps_flat_areas() {
        // One bright pixel in the middle of a dark 9x9 frame, at native size and letterboxed
        // from 18x18 (the smoothing runs on the resized pixels, every history channel alike).
        let point = |n: usize| {
            let mut px = vec![0u8; n * n];
            for y in n / 2 - n / 18..=n / 2 {
                for x in n / 2 - n / 18..=n / 2 {
                    px[y * n + x] = 255;
                }
            }
            Frame::new(0, n as u32, n as u32, Pixels::Gray8(px)).unwrap()
        };
        let mut s = spec(
            ColourOrder::Rgb,
            Scale::Raw,
            ResizeMode::Letterbox,
            Anchor::Centre,
        );
        s.history = 2;
        let run = |s: &InputSpec, frame: &Frame| {
            let mut t = Vec::new();
            Preprocessor::new()
                .run(FrameWindow::still(frame), s, size(9, 9), &mut t)
                .unwrap();
            t
        };
        let sharp = run(&s, &point(9));
        s.smooth_sigma = 1.0;
        for frame in [point(9), point(18)] {
            let t = run(&s, &frame);
            for plane in t.chunks(81) {
                let at = |x: usize, y: usize| plane[y * 9 + x];
                // A sigma-1 Gaussian keeps about a sixth of a point at its centre.
                assert!((30.0..55.0).contains(&at(4, 4)), "{}", at(4, 4));
                assert_eq!(at(3, 4), at(5, 4));
                assert_eq!(at(4, 3), at(4, 5));
                assert_eq!(at(3, 4), at(4, 3));
                assert!(at(4, 4) > at(3, 4) && at(3, 4) > at(3, 3) && at(3, 3) > 0.0);
                assert_eq!(at(0, 0), 0.0);
                // The point's light is spread, not lost (up to 8-bit rounding).
                let total: f32 = plane.iter().sum();
                assert!((total - 255.0).abs() < 20.0, "{total}");
            }
        }
        assert_eq!(sharp[4 * 9 + 4], 255.0);
        // A flat frame stays flat up to its clamped edges; tiny frames do not upset it.
        let flat = Frame::new(0, 9, 9, Pixels::Gray8(vec![77; 81])).unwrap();
        assert!(run(&s, &flat).iter().all(|&v| v == 77.0));
        for (w, h) in [(1, 1), (2, 1), (1, 9)] {
            let tiny = Frame::new(0, w, h, Pixels::Gray8(vec![9; (w * h) as usize])).unwrap();
            assert!(run(&s, &tiny).contains(&9.0));
        }
        // Colour input (a model without history) is smoothed per channel.
        s.history = 0;
        let mut rgb = vec![0u8; 81 * 3];
        rgb[40 * 3 + 2] = 255;
        let t = run(&s, &Frame::new(0, 9, 9, Pixels::Rgb8(rgb)).unwrap());
        assert_eq!((t[40], t[81 + 40]), (0.0, 0.0));
        assert!((30.0..55.0).contains(&t[162 + 40]));
    }

    #[test]
    fn sixteen_bit_stretch_ignores_outliers() {
        // 10000 pixels from 7000 to 7999, plus one dead (0) and one hot (65535) pixel.
        let mut src: Vec<u16> = (0..10_000u32).map(|i| 7000 + (i % 1000) as u16).collect();
        src[0] = 0;
        src[1] = 65535;
        let (mut h, mut out) = (Vec::new(), Vec::new());
        stretch_to_u8(&src, &mut h, &mut out);
        assert_eq!(out[0], 0);
        assert_eq!(out[1], 255);
        // The bulk spans nearly the full range rather than a sliver of it.
        let (min, max) = out[2..]
            .iter()
            .fold((255u8, 0u8), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(min <= 3 && max >= 252, "{min} {max}");
        // A flat frame does not divide by zero.
        stretch_to_u8(&[500; 16], &mut h, &mut out);
        assert!(out.iter().all(|&v| v == 0));
    }
}
