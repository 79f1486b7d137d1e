//! Model cards: `NAME.toml` beside `NAME.onnx` (or `models/cards/NAME.toml` for third-party models
//! that live elsewhere). The card says what the tensors mean — classes, output layout,
//! preprocessing, input sizes — and records where the model comes from and how well it does.
//! The schema is documented in `models/README.md`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::layout::Layout;
use crate::core::InputSize;

/// A parsed model card. Unknown keys are rejected so a typo cannot silently change decoding;
/// free-form records (`[metrics]`, `[training]`, `[latency]`) take anything.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    /// Short name shown in logs; defaults to the file stem.
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    /// Class names in output order.
    pub classes: Vec<String>,
    /// Output layout; `auto` (the default) infers it from the output shape.
    #[serde(default)]
    pub layout: LayoutChoice,
    /// YOLOX only: the strides of its grids, in output order.
    #[serde(default = "default_strides")]
    pub strides: Vec<u32>,
    /// Name of the output to decode (default: the model's first output).
    #[serde(default)]
    pub output: Option<String>,
    /// Name of an output holding the mean magnitude of a coarse feature map (one number per
    /// image): the SOAR state's `activation` feature. Absent: that feature is 0.
    #[serde(default)]
    pub activation_output: Option<String>,
    pub input: InputSpec,
    /// GFLOPs of one inference at `input.native_size` (2 x multiply-accumulates of the conv and
    /// matmul layers, as `training/model_flops.py` counts them); scaled by input area for other
    /// sizes. Absent: the detector reports no compute.
    #[serde(default)]
    pub gflops: Option<f64>,
    pub licence: String,
    pub provenance: String,
    #[serde(default)]
    pub metrics: toml::Table,
    #[serde(default)]
    pub training: toml::Table,
    #[serde(default)]
    pub latency: toml::Table,
}

fn default_strides() -> Vec<u32> {
    vec![8, 16, 32]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutChoice {
    #[default]
    Auto,
    Ultralytics,
    UltralyticsTransposed,
    Yolov5,
    Yolox,
    Fastestdet,
}

impl LayoutChoice {
    pub fn fixed(self) -> Option<Layout> {
        match self {
            Self::Auto => None,
            Self::Ultralytics => Some(Layout::Ultralytics),
            Self::UltralyticsTransposed => Some(Layout::UltralyticsTransposed),
            Self::Yolov5 => Some(Layout::Yolov5),
            Self::Yolox => Some(Layout::Yolox),
            Self::Fastestdet => Some(Layout::FastestDet),
        }
    }
}

/// Channel order of the model's 3-channel input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColourOrder {
    Rgb,
    Bgr,
}

/// Pixel scaling: `unit` = value / 255 (0..1), `raw` = 0..255 as is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    Unit,
    Raw,
}

/// How a frame is fitted to the input size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ResizeMode {
    /// Keep the aspect ratio, pad the rest with `pad_value`.
    Letterbox,
    /// Scale width and height independently to fill the input.
    Stretch,
}

/// Where a letterboxed image sits inside the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Anchor {
    Centre,
    TopLeft,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSpec {
    /// Input tensor name (default: the model's first input).
    #[serde(default)]
    pub name: Option<String>,
    pub colour: ColourOrder,
    pub scale: Scale,
    pub resize: ResizeMode,
    #[serde(default = "default_anchor")]
    pub anchor: Anchor,
    #[serde(default = "default_pad")]
    pub pad_value: u8,
    /// Size used when the caller asks for none ("WxH").
    pub native_size: String,
    /// Whether the model accepts other sizes (dynamic height/width).
    #[serde(default)]
    pub dynamic: bool,
    /// Dynamic models accept multiples of this.
    #[serde(default = "default_stride")]
    pub stride: u32,
    /// Sizes the card's latency/accuracy figures were measured at ("WxH"); informative.
    #[serde(default)]
    pub sizes: Vec<String>,
    /// Temporal input: the number of earlier frames the model sees. 0 = one frame (grey frames
    /// replicated to the three channels). 1 or 2 = tensor channel c holds the grey frame c steps
    /// back ([t, t-1, t-2]); where the stream has fewer (its start, after a gap, a still image)
    /// the missing ones are copies of the oldest frame there is, so a still image is [t, t, t].
    #[serde(default)]
    pub history: usize,
    /// Gaussian smoothing of every resized frame before the model, sigma in input pixels (0 =
    /// none): a net that takes sensor noise and fine clutter for small targets scores better on
    /// slightly smoothed input (benchmarks/results/smoothing-folds.md).
    #[serde(default)]
    pub smooth_sigma: f32,
}

/// The smoothing a card may ask for besides none, in input pixels: below it the kernel is the
/// identity, beyond it a 10-px drone is gone.
pub const SMOOTH_SIGMA_RANGE: std::ops::RangeInclusive<f32> = 0.1..=5.0;

/// Channels of the input tensor, and so the most history a model can take.
pub const INPUT_CHANNELS: usize = 3;

fn default_anchor() -> Anchor {
    Anchor::Centre
}

fn default_pad() -> u8 {
    114
}

fn default_stride() -> u32 {
    32
}

impl ModelCard {
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let table: toml::Table = text.parse().map_err(|e| format!("not valid TOML: {e}"))?;
        let card: ModelCard = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| format!("key `{}`: {}", e.path(), e.inner()))?;
        card.validate()?;
        Ok(card)
    }

    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
        Self::from_toml(&text)
    }

    fn validate(&self) -> Result<(), String> {
        if self.classes.is_empty() {
            return Err("`classes` is empty".into());
        }
        let native = self.native_size()?;
        if self.input.stride == 0 {
            return Err("`input.stride` must be positive".into());
        }
        if self.input.dynamic
            && (!native.width.is_multiple_of(self.input.stride)
                || !native.height.is_multiple_of(self.input.stride))
        {
            return Err(format!(
                "`input.native_size` {native} is not a multiple of `input.stride` {}",
                self.input.stride
            ));
        }
        for s in &self.input.sizes {
            s.parse::<InputSize>()
                .map_err(|e| format!("`input.sizes`: {e}"))?;
        }
        if self.input.history >= INPUT_CHANNELS {
            return Err(format!(
                "`input.history` {} needs more than the input's {INPUT_CHANNELS} channels (at \
                 most {})",
                self.input.history,
                INPUT_CHANNELS - 1
            ));
        }
        let sigma = self.input.smooth_sigma;
        if sigma != 0.0 && !SMOOTH_SIGMA_RANGE.contains(&sigma) {
            return Err(format!(
                "`input.smooth_sigma` {sigma} is neither 0 (none) nor in {}..={}",
                SMOOTH_SIGMA_RANGE.start(),
                SMOOTH_SIGMA_RANGE.end()
            ));
        }
        if self.strides.is_empty() || self.strides.contains(&0) {
            return Err("`strides` must be positive".into());
        }
        if self.gflops.is_some_and(|g| !(g.is_finite() && g > 0.0)) {
            return Err("`gflops` must be a positive number".into());
        }
        Ok(())
    }

    /// GFLOPs of one inference at `size`: the card's figure (at `native`, the parsed
    /// `native_size`) scaled by the input area (the nets this reads are fully convolutional, so
    /// compute grows with the pixels).
    pub fn gflops_at(&self, native: InputSize, size: InputSize) -> Option<f64> {
        let area = |s: InputSize| f64::from(s.width) * f64::from(s.height);
        self.gflops.map(|g| g * area(size) / area(native))
    }

    pub fn native_size(&self) -> Result<InputSize, String> {
        self.input
            .native_size
            .parse()
            .map_err(|e| format!("`input.native_size`: {e}"))
    }

    /// Checks that `size` is one this model accepts; the error says which sizes are.
    pub fn check_size(&self, size: InputSize) -> Result<(), String> {
        let native = self.native_size()?;
        if self.input.dynamic {
            let s = self.input.stride;
            if !size.width.is_multiple_of(s) || !size.height.is_multiple_of(s) {
                return Err(format!(
                    "width and height must be multiples of the model's stride {s} (e.g. {native})"
                ));
            }
        } else if size != native {
            return Err(format!(
                "the model has a fixed input size of {native} (its card says dynamic = false)"
            ));
        }
        Ok(())
    }
}

/// Where the card of `model` is looked for: `STEM.toml` beside it, then `cards/STEM.toml` in each
/// of `models_dirs` (for third-party models kept outside the repository).
pub fn card_candidates(model: &Path, models_dirs: &[PathBuf]) -> Vec<PathBuf> {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut out = vec![model.with_extension("toml")];
    for dir in models_dirs {
        let p = dir.join("cards").join(format!("{stem}.toml"));
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const CARD: &str = r#"
        classes = ["drone", "bird"]
        licence = "MIT"
        provenance = "test"
        [input]
        colour = "rgb"
        scale = "unit"
        resize = "letterbox"
        native_size = "320x256"
        dynamic = true
    "#;

    #[test]
    fn parses_defaults() {
        let c = ModelCard::from_toml(CARD).unwrap();
        assert_eq!(c.layout, LayoutChoice::Auto);
        assert_eq!(c.input.anchor, Anchor::Centre);
        assert_eq!(c.input.pad_value, 114);
        assert_eq!(c.input.stride, 32);
        assert_eq!(c.strides, [8, 16, 32]);
        assert_eq!(c.input.history, 0);
    }

    #[test]
    fn history_fits_the_input_channels() {
        let with = |h: usize| ModelCard::from_toml(&format!("{CARD}\nhistory = {h}"));
        assert_eq!(with(2).unwrap().input.history, 2);
        let err = with(3).unwrap_err();
        assert!(
            err.contains("input.history") && err.contains("at most 2"),
            "{err}"
        );
    }

    #[test]
    fn smoothing_is_off_by_default_and_bounded() {
        assert_eq!(ModelCard::from_toml(CARD).unwrap().input.smooth_sigma, 0.0);
        let with = |s: &str| ModelCard::from_toml(&format!("{CARD}\nsmooth_sigma = {s}"));
        assert_eq!(with("1.0").unwrap().input.smooth_sigma, 1.0);
        for bad in ["-0.5", "0.01", "5.5", "nan", "inf"] {
            let err = with(bad).unwrap_err();
            assert!(err.contains("input.smooth_sigma"), "{bad}: {err}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = ModelCard::from_toml(&format!("{CARD}\nlayuot = 1")).unwrap_err();
        assert!(err.contains("layuot"), "{err}");
        let err = ModelCard::from_toml(&CARD.replace("\"rgb\"", "\"rgba\"")).unwrap_err();
        assert!(err.contains("input.colour"), "{err}");
        let err = ModelCard::from_toml(&CARD.replace("320x256", "330x256")).unwrap_err();
        assert!(err.contains("stride"), "{err}");
    }

    #[test]
    fn compute_scales_with_input_area() {
        let native = "320x256".parse().unwrap();
        let c = ModelCard::from_toml(CARD).unwrap();
        assert_eq!(c.gflops_at(native, native), None);
        let c = ModelCard::from_toml(&format!("gflops = 0.5\n{CARD}")).unwrap();
        let at = |s: &str| c.gflops_at(native, s.parse().unwrap()).unwrap();
        assert!((at("320x256") - 0.5).abs() < 1e-12);
        assert!((at("640x512") - 2.0).abs() < 1e-12);
        assert!((at("160x128") - 0.125).abs() < 1e-12);
        let err = ModelCard::from_toml(&format!("gflops = -1.0\n{CARD}")).unwrap_err();
        assert!(err.contains("gflops"), "{err}");
    }

    #[test]
    fn size_rules() {
        let c = ModelCard::from_toml(CARD).unwrap();
        assert!(c.check_size("640x512".parse().unwrap()).is_ok());
        assert!(
            c.check_size("320x250".parse().unwrap())
                .unwrap_err()
                .contains("stride 32")
        );
        let fixed =
            ModelCard::from_toml(&CARD.replace("dynamic = true", "dynamic = false")).unwrap();
        assert!(fixed.check_size("320x256".parse().unwrap()).is_ok());
        assert!(
            fixed
                .check_size("640x512".parse().unwrap())
                .unwrap_err()
                .contains("fixed")
        );
    }

    #[test]
    fn card_lookup_order() {
        let got = card_candidates(
            Path::new("/x/m/yolox_nano.onnx"),
            &[PathBuf::from("models")],
        );
        assert_eq!(
            got,
            [
                PathBuf::from("/x/m/yolox_nano.toml"),
                PathBuf::from("models/cards/yolox_nano.toml")
            ]
        );
    }
}
