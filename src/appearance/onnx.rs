//! ONNX embedders: a re-identification network (ours, `models/uavemb_ir`, or one a user
//! exported, e.g. OSNet) run through ONNX Runtime on every box of a frame in one batch. Its card
//! (`NAME.toml` beside `NAME.onnx`) says how a box becomes the network's input:
//!
//! - the crop: `crop = "square"` takes a square of side `context * max(w, h)` (thermal targets
//!   of a few pixels need their surroundings and keep their aspect), `crop = "box"` the box
//!   scaled by `context` per axis (person ReID: the box stretched to the input); either at least
//!   `min_side` px, centred on the box, sampled bilinearly at the input's pixel centres,
//!   coordinates outside the frame clamped to its edge (`training/embedder/crops.py` is the same
//!   definition in numpy);
//! - the values: grey or RGB (`channels` 1 or 3; a grey frame feeds all three), / 255 (16-bit
//!   frames / 65535), then `(v - mean) / std` per channel;
//! - the output: `[N, dim]`, L2-normalised here whatever the network did.

use std::path::Path;

use ort::session::Session;
use ort::value::TensorRef;
use serde::Deserialize;

use super::{Embedder, Embedding, l2_normalise};
use crate::config::OnnxConfig;
use crate::core::{BBox, Frame, InputSize, Pixels};
use crate::detect::onnx::runtime;

/// Most boxes one network run takes; more are run in chunks.
const MAX_BATCH: usize = 64;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CropShape {
    Square,
    Box,
}

/// `NAME.toml` of an embedder (the fields the runtime reads; the rest is for people).
#[derive(Debug, Clone, Deserialize)]
pub struct EmbedderCard {
    /// The network's input, "WxH".
    pub input_size: String,
    pub channels: usize,
    pub crop: CropShape,
    pub context: f64,
    pub min_side: f64,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub dim: usize,
    /// Boxes of a generated frame and the vectors Python computed for them (checked by a test).
    #[serde(default)]
    pub check: Option<EmbedderCheck>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct EmbedderCheck {
    /// The frame `check_frame(width, height)` generates.
    pub width: u32,
    pub height: u32,
    /// Boxes as `[x, y, w, h]`.
    pub boxes: Vec<[f64; 4]>,
    pub embeddings: Vec<Vec<f32>>,
}

impl EmbedderCard {
    fn validate(&self) -> Result<InputSize, String> {
        let size: InputSize = self
            .input_size
            .parse()
            .map_err(|_| format!("input_size `{}` is not WxH", self.input_size))?;
        if ![1, 3].contains(&self.channels) {
            return Err(format!("channels = {}: 1 or 3", self.channels));
        }
        if self.mean.len() != self.channels || self.std.len() != self.channels {
            return Err("mean and std need one value per channel".into());
        }
        if self.std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err("std must be positive".into());
        }
        if !(self.context.is_finite() && self.context > 0.0 && self.min_side >= 1.0) {
            return Err("context must be positive and min_side at least 1".into());
        }
        if self.dim == 0 {
            return Err("dim must be positive".into());
        }
        Ok(size)
    }
}

/// The frame a card's `check` was computed on: grey `(7 x + 13 y + x y / 5) mod 256`.
pub fn check_frame(width: u32, height: u32) -> Frame {
    let px = (0..height)
        .flat_map(|y| (0..width).map(move |x| ((7 * x + 13 * y + x * y / 5) % 256) as u8))
        .collect();
    Frame::new(0, width, height, Pixels::Gray8(px)).expect("a non-empty generated frame")
}

/// Samples box `b` of `frame` into `out` (`channels` planes of `size`), as the module says.
fn sample_crop(frame: &Frame, b: &BBox, card: &EmbedderCard, size: InputSize, out: &mut [f32]) {
    let (sw, sh) = match card.crop {
        CropShape::Square => {
            let side = (card.context * b.w.max(b.h)).max(card.min_side);
            (side, side)
        }
        CropShape::Box => (
            (card.context * b.w).max(card.min_side),
            (card.context * b.h).max(card.min_side),
        ),
    };
    let [cx, cy] = b.centre();
    let (w, h) = (size.width as usize, size.height as usize);
    let (fw, fh) = (frame.width() as usize, frame.height() as usize);
    // Source coordinate of output pixel i's centre; pixel k covers [k, k + 1).
    let axis = |n: usize, side: f64, centre: f64, limit: usize| -> Vec<(usize, usize, f32)> {
        (0..n)
            .map(|i| {
                let s = centre + (i as f64 + 0.5) * side / n as f64 - side / 2.0 - 0.5;
                let s = if s.is_finite() { s } else { 0.0 };
                let k = s.floor();
                let clamp = |v: f64| v.clamp(0.0, (limit - 1) as f64) as usize;
                (clamp(k), clamp(k + 1.0), (s - k) as f32)
            })
            .collect()
    };
    let xs = axis(w, sw, cx, fw);
    let ys = axis(h, sh, cy, fh);
    let value = |c: usize, i: usize| -> f32 {
        match frame.pixels() {
            Pixels::Gray8(p) => f32::from(p[i]) / 255.0,
            Pixels::Gray16(p) => f32::from(p[i]) / 65535.0,
            Pixels::Rgb8(p) if card.channels == 3 => f32::from(p[3 * i + c]) / 255.0,
            Pixels::Rgb8(p) => {
                crate::core::frame::luma(p[3 * i], p[3 * i + 1], p[3 * i + 2]) / 255.0
            }
        }
    };
    for c in 0..card.channels {
        let plane = &mut out[c * w * h..(c + 1) * w * h];
        for (oy, &(ya, yb, fy)) in ys.iter().enumerate() {
            for (ox, &(xa, xb, fx)) in xs.iter().enumerate() {
                let at = |y: usize, x: usize| value(c, y * fw + x);
                let top = at(ya, xa) * (1.0 - fx) + at(ya, xb) * fx;
                let bottom = at(yb, xa) * (1.0 - fx) + at(yb, xb) * fx;
                let v = top * (1.0 - fy) + bottom * fy;
                plane[oy * w + ox] = (v - card.mean[c]) / card.std[c];
            }
        }
    }
}

pub struct OnnxEmbedder {
    card: EmbedderCard,
    size: InputSize,
    session: Session,
    input: Vec<f32>,
}

impl OnnxEmbedder {
    /// Opens embedder `name` (`NAME.onnx` and `NAME.toml`) from the model folders. Errors name
    /// the embedder, never a path (a stream's config may name it).
    pub fn open(name: &str, onnx: &OnnxConfig) -> Result<Self, String> {
        Self::load(&runtime::find_named(name, onnx, "embedder")?)
    }

    /// Loads `path` and the card beside it.
    pub fn load(path: &Path) -> Result<Self, String> {
        let (card, session) = runtime::load_with_card::<EmbedderCard>(path, "embedder")?;
        let size = card.validate()?;
        Ok(Self {
            card,
            size,
            session,
            input: Vec::new(),
        })
    }

    pub fn card(&self) -> &EmbedderCard {
        &self.card
    }

    /// The vectors of `boxes` (at most [`MAX_BATCH`]) in one run.
    fn run(&mut self, frame: &Frame, boxes: &[BBox]) -> Result<Vec<Embedding>, String> {
        let per = self.card.channels * (self.size.width * self.size.height) as usize;
        self.input.resize(boxes.len() * per, 0.0);
        for (b, out) in boxes.iter().zip(self.input.chunks_exact_mut(per)) {
            sample_crop(frame, b, &self.card, self.size, out);
        }
        let shape = [
            boxes.len(),
            self.card.channels,
            self.size.height as usize,
            self.size.width as usize,
        ];
        let input =
            TensorRef::from_array_view((shape, &self.input[..])).map_err(|e| e.to_string())?;
        let outputs = self
            .session
            .run(ort::inputs![input])
            .map_err(|e| e.to_string())?;
        let (out_shape, values) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| format!("the embedder's output is not f32: {e}"))?;
        if out_shape.len() != 2
            || out_shape[0] as usize != boxes.len()
            || out_shape[1] as usize != self.card.dim
        {
            return Err(format!(
                "the embedder answered shape {out_shape:?}, its card says [{}, {}]",
                boxes.len(),
                self.card.dim
            ));
        }
        Ok(values
            .chunks_exact(self.card.dim)
            .map(|v| {
                let mut v = v.to_vec();
                l2_normalise(&mut v);
                v
            })
            .collect())
    }
}

impl Embedder for OnnxEmbedder {
    /// A network that fails to run gives zero vectors (no likeness known) and says so.
    fn embed(&mut self, frame: &Frame, boxes: &[BBox]) -> Vec<Embedding> {
        let mut out = Vec::with_capacity(boxes.len());
        for chunk in boxes.chunks(MAX_BATCH) {
            match self.run(frame, chunk) {
                Ok(v) => out.extend(v),
                Err(e) => {
                    tracing::warn!(error = %e, "embedder failed; no appearance on this frame");
                    out.extend(chunk.iter().map(|_| vec![0.0; self.card.dim]));
                }
            }
        }
        out
    }

    fn dim(&self) -> usize {
        self.card.dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card(crop: CropShape, channels: usize) -> EmbedderCard {
        EmbedderCard {
            input_size: "4x4".into(),
            channels,
            crop,
            context: 1.0,
            min_side: 1.0,
            mean: vec![0.0; channels],
            std: vec![1.0; channels],
            dim: 2,
            check: None,
        }
    }

    #[test]
    fn a_crop_of_the_frame_at_its_own_pixels_is_the_pixels() {
        // A 4x4 box sampled at 4x4 hits every pixel centre exactly.
        let frame = check_frame(8, 8);
        let size = InputSize {
            width: 4,
            height: 4,
        };
        let mut out = vec![0.0; 16];
        let b = BBox::from_xywh(2.0, 3.0, 4.0, 4.0);
        sample_crop(&frame, &b, &card(CropShape::Square, 1), size, &mut out);
        for y in 0..4 {
            for x in 0..4 {
                let want = f32::from(frame.gray().get(2 + x, 3 + y) as u8) / 255.0;
                assert!((out[(y * 4 + x) as usize] - want).abs() < 1e-6, "{x},{y}");
            }
        }
    }

    #[test]
    fn crops_interpolate_inside_and_clamp_outside_the_frame() {
        let frame = check_frame(8, 8);
        let size = InputSize {
            width: 4,
            height: 4,
        };
        let px = |x: u32, y: u32| frame.gray().get(x, y) / 255.0;
        // Half-pixel shift: each sample is the mean of two horizontal neighbours.
        let mut out = vec![0.0; 16];
        let b = BBox::from_xywh(1.5, 0.0, 4.0, 4.0);
        sample_crop(&frame, &b, &card(CropShape::Box, 1), size, &mut out);
        assert!((out[0] - (px(1, 0) + px(2, 0)) / 2.0).abs() < 1e-6);
        // Left of the frame: clamped to column 0.
        let b = BBox::from_xywh(-10.0, 0.0, 4.0, 4.0);
        sample_crop(&frame, &b, &card(CropShape::Box, 1), size, &mut out);
        assert!((0..4).all(|y| (out[y * 4] - px(0, y as u32)).abs() < 1e-6));
        // Three channels from a grey frame: the same plane thrice, normalised per channel.
        let mut c3 = card(CropShape::Square, 3);
        c3.mean = vec![0.0, 0.5, 0.0];
        c3.std = vec![1.0, 1.0, 0.5];
        let mut out3 = vec![0.0; 48];
        let b = BBox::from_xywh(2.0, 3.0, 4.0, 4.0);
        sample_crop(&frame, &b, &c3, size, &mut out3);
        for i in 0..16 {
            assert!((out3[16 + i] - (out3[i] - 0.5)).abs() < 1e-6);
            assert!((out3[32 + i] - 2.0 * out3[i]).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_cards_are_refused_with_a_reason() {
        let mut c = card(CropShape::Square, 1);
        c.channels = 2;
        assert!(c.validate().unwrap_err().contains("channels"));
        let mut c = card(CropShape::Square, 3);
        c.mean = vec![0.0];
        assert!(c.validate().unwrap_err().contains("mean"));
        let mut c = card(CropShape::Square, 1);
        c.input_size = "big".into();
        assert!(c.validate().unwrap_err().contains("input_size"));
        assert!(card(CropShape::Box, 1).validate().is_ok());
    }
}
