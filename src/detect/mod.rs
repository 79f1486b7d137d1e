//! Detectors: the trait every detector implements and the registry that builds one from a spec.

pub mod modality;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod replay;
pub mod simulated;

use std::time::Duration;

use thiserror::Error;

use crate::config::Config;
use crate::core::{Detection, FrameMeta, FrameWindow, InputSize};

/// One call's result.
#[derive(Debug, Clone, Default)]
pub struct DetectorOutput {
    pub detections: Vec<Detection>,
    /// Wall time of the call (preprocessing + inference + decoding).
    pub elapsed: Duration,
    /// The part of `elapsed` spent resizing and normalising the frame into the model's input.
    pub preprocess: Duration,
    /// The part of `elapsed` spent waiting for a model session other streams were using.
    pub session_wait: Duration,
    /// Compute spent by the call, when the detector knows it (from its model card).
    pub gflops: Option<f64>,
    /// The input size actually used, when the detector resizes.
    pub input_size: Option<InputSize>,
    /// Mean magnitude of the model's coarse feature map, when its card names that output
    /// (`activation_output`): the SOAR state's view of how busy the scene looks to the detector.
    pub activation: Option<f32>,
}

#[derive(Debug, Error)]
pub enum DetectError {
    #[error(
        "detector spec `{0}` not understood (expected auto, replay:DIR, a model file NAME.onnx, \
         or a model NAME from models/)"
    )]
    BadSpec(String),
    /// No `--detector` and no `onnx.model` in the config.
    #[error("no detector given: pass --detector SPEC or set onnx.model in the config")]
    NoDetector,
    /// A model, its card, or its session could not be loaded.
    #[error("{path}: {message}")]
    Model { path: String, message: String },
    /// The ONNX Runtime library is missing or unusable.
    #[error("{0}")]
    Runtime(String),
    #[error("{path}: {message}")]
    Inference { path: String, message: String },
    #[error("{path}: {message}")]
    Replay { path: String, message: String },
    #[error(
        "this detector needs pixels, but the sequence has none (a detections-only MOTChallenge \
         folder); use replay detections"
    )]
    NeedsPixels,
    #[error("input size {requested} not supported by this detector: {reason}")]
    InputSize {
        requested: InputSize,
        reason: String,
    },
}

/// A detector for one stream. Boxes come back in original-frame pixels.
pub trait Detector: Send {
    /// Class names indexed by [`crate::core::ClassId`].
    fn class_names(&self) -> &[String];

    /// The model's own input size; `None` for detectors that do not resize (replay).
    fn native_size(&self) -> Option<InputSize>;

    /// How many earlier frames of the stream the detector looks at (temporal models); the
    /// pipeline keeps that many per stream and passes them in the [`FrameWindow`].
    fn history(&self) -> usize {
        0
    }

    /// Detects objects in `window.current` (with `window.previous` as its history, when the
    /// detector has one); `input_size` = `None` uses the native size.
    fn detect(
        &mut self,
        window: FrameWindow<'_>,
        input_size: Option<InputSize>,
    ) -> Result<DetectorOutput, DetectError>;

    /// Detections for a frame whose pixels the source does not have (a MOTChallenge folder
    /// without `img1/`). Only detectors that do not look at pixels (replay) can answer.
    fn detect_meta(&mut self, _frame: &FrameMeta) -> Result<DetectorOutput, DetectError> {
        Err(DetectError::NeedsPixels)
    }
}

/// A parsed `--detector` value.
#[derive(Debug, Clone, PartialEq)]
pub enum DetectorSpec {
    /// `auto`: `onnx.model` for grey frames, `onnx.colour_model` (when set) for colour frames
    /// ([`modality::ModalityDetector`]).
    Auto,
    /// `replay:DIR` — detections read from `DIR/NAME.txt` or `DIR/NAME/det/det.txt`.
    Replay(std::path::PathBuf),
    /// An ONNX model: `path/NAME.onnx`, `onnx:PATH`, or a bare `NAME` looked up in the models
    /// folders (see `onnx::resolve_model`).
    Onnx(String),
}

impl std::str::FromStr for DetectorSpec {
    type Err = DetectError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.split_once(':') {
            Some(("replay", dir)) if !dir.is_empty() => Ok(Self::Replay(dir.into())),
            Some(("onnx", model)) if !model.is_empty() => Ok(Self::Onnx(model.into())),
            // Anything else with a scheme is a typo, not a file name.
            Some(_) => Err(DetectError::BadSpec(s.to_string())),
            None if s == "auto" => Ok(Self::Auto),
            None if !s.trim().is_empty() => Ok(Self::Onnx(s.into())),
            None => Err(DetectError::BadSpec(s.to_string())),
        }
    }
}

impl DetectorSpec {
    /// `--detector` if given, else `auto` (the config's `onnx.model`, and `onnx.colour_model`
    /// for colour frames).
    pub fn or_default(given: Option<&Self>, config: &Config) -> Result<Self, DetectError> {
        match given {
            Some(s) => Ok(s.clone()),
            None if !config.onnx.model.is_empty() => Ok(Self::Auto),
            None => Err(DetectError::NoDetector),
        }
    }
}

/// Builds the detector of `spec` for the sequence called `sequence`. ONNX models are loaded once
/// per process and shared by the detectors built from them.
pub fn build(
    spec: &DetectorSpec,
    sequence: &str,
    config: &Config,
) -> Result<Box<dyn Detector>, DetectError> {
    match spec {
        DetectorSpec::Auto => {
            let model = |name: &str| build(&DetectorSpec::Onnx(name.into()), sequence, config);
            if config.onnx.model.is_empty() {
                return Err(DetectError::NoDetector);
            }
            let grey = model(&config.onnx.model)?;
            if config.onnx.colour_model.is_empty() {
                return Ok(grey);
            }
            let colour = model(&config.onnx.colour_model)?;
            Ok(Box::new(modality::ModalityDetector::new(grey, colour)?))
        }
        DetectorSpec::Replay(dir) => Ok(Box::new(replay::ReplayDetector::open(
            dir,
            sequence,
            config.detector.replay_class_names.clone(),
        )?)),
        #[cfg(feature = "onnx")]
        DetectorSpec::Onnx(model) => Ok(Box::new(onnx::OnnxDetector::open(model, &config.onnx)?)),
        #[cfg(not(feature = "onnx"))]
        DetectorSpec::Onnx(_) => Err(DetectError::Runtime(
            "this build has no ONNX detector (built without the `onnx` feature); use replay:DIR"
                .into(),
        )),
    }
}
