//! The ONNX detector: YOLO-family models run through ONNX Runtime (`ort`, library loaded at run
//! time, see [`runtime`]).
//!
//! A model is `NAME.onnx` plus its card `NAME.toml` ([`card`]): classes, output layout
//! ([`layout`]), preprocessing ([`preprocess`]) and input sizes. Loaded models are cached per
//! process by path and session options, so building a detector per sequence does not reload
//! the model; streams share one session behind a mutex (ONNX Runtime's `run` needs exclusive
//! access) and each detector keeps its own preprocessing buffers.

pub mod card;
pub mod layout;
pub mod nms;
pub mod pool;
pub mod preprocess;
pub mod runtime;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use ort::ep::{self, ExecutionProvider as _};
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use self::card::{ModelCard, card_candidates};
use self::layout::{DecodeParams, Layout};
use self::pool::Pool;
use self::preprocess::Preprocessor;
use super::{DetectError, Detector, DetectorOutput};
use crate::config::{ExecutionProviderName, GraphOptimization, OnnxConfig};
use crate::core::{Detection, FrameWindow, InputSize};

/// Session options that make two loads of one file different sessions.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct SessionKey {
    path: PathBuf,
    intra_threads: usize,
    optimization: GraphOptimization,
    provider: ExecutionProviderName,
    cuda_device: i32,
}

impl SessionKey {
    fn new(path: PathBuf, c: &OnnxConfig) -> Self {
        Self {
            path,
            intra_threads: c.intra_threads,
            optimization: c.graph_optimization,
            provider: c.execution_provider,
            cuda_device: c.cuda_device,
        }
    }
}

static MODELS: OnceLock<Mutex<HashMap<SessionKey, Arc<OnnxModel>>>> = OnceLock::new();

/// A loaded model: its card, what its tensors look like, and the session.
pub struct OnnxModel {
    path: PathBuf,
    card: ModelCard,
    card_path: PathBuf,
    native: InputSize,
    /// The card's layout, or the one the declared output shape implies; `None` = decided per
    /// run from the actual shape (`[1, N, 5+nc]`: YOLOv5 or YOLOX).
    layout: Option<Layout>,
    output_index: usize,
    /// The card's `activation_output`, when it names one.
    activation_index: Option<usize>,
    sessions: Pool<Session>,
}

impl std::fmt::Debug for OnnxModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxModel")
            .field("path", &self.path)
            .field("card", &self.card_path)
            .field("layout", &self.layout)
            .finish_non_exhaustive()
    }
}

fn model_err(path: &Path, message: impl Into<String>) -> DetectError {
    DetectError::Model {
        path: path.display().to_string(),
        message: message.into(),
    }
}

impl OnnxModel {
    /// Loads `path` (card looked up beside it, then in `cards/` of the models folders), or
    /// returns the already loaded model with the same session options.
    pub fn load(path: &Path, config: &OnnxConfig) -> Result<Arc<Self>, DetectError> {
        let real = std::fs::canonicalize(path)
            .map_err(|e| model_err(path, format!("cannot open model: {e}")))?;
        let key = SessionKey::new(real.clone(), config);
        let cache = MODELS.get_or_init(Default::default);
        let mut cache = cache.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = cache.get(&key) {
            return Ok(Arc::clone(m));
        }
        let model = Arc::new(Self::open(&real, path, config)?);
        cache.insert(key, Arc::clone(&model));
        Ok(model)
    }

    fn open(real: &Path, shown: &Path, config: &OnnxConfig) -> Result<Self, DetectError> {
        if !real.is_file() {
            return Err(model_err(shown, "not a file"));
        }
        let cards = card_candidates(shown, &config.card_dirs());
        let card_path = cards.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
            model_err(
                shown,
                format!(
                    "no model card (looked for {}); see models/README.md for what a card holds",
                    cards
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?;
        let card = ModelCard::read(&card_path)
            .map_err(|m| model_err(&card_path, format!("bad model card: {m}")))?;
        let native = card.native_size().map_err(|m| model_err(&card_path, m))?;
        let env = runtime::environment().map_err(DetectError::Runtime)?;
        let session = build_session(env, real, config).map_err(|m| model_err(shown, m))?;

        // What the graph declares must agree with the card, so mismatches fail at load.
        let inputs = session.inputs();
        if inputs.len() != 1 {
            let names: Vec<&str> = inputs.iter().map(|i| i.name()).collect();
            return Err(model_err(
                shown,
                format!(
                    "expected one image input, the model has {}: {names:?}",
                    names.len()
                ),
            ));
        }
        let input = &inputs[0];
        if let Some(want) = &card.input.name
            && input.name() != want
        {
            return Err(model_err(
                shown,
                format!(
                    "the card names input `{want}`, the model's is `{}`",
                    input.name()
                ),
            ));
        }
        let in_shape: Vec<i64> = input
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().copied().collect())
            .ok_or_else(|| model_err(shown, "the input is not a tensor"))?;
        match in_shape.as_slice() {
            [_, c, h, w] if *c == 3 || *c < 0 => {
                let fixed = *h > 0 && *w > 0;
                if card.input.dynamic && fixed {
                    return Err(model_err(
                        shown,
                        format!(
                            "the card says dynamic = true but the model's input is fixed at {w}x{h}"
                        ),
                    ));
                }
                if fixed && (native.width as i64, native.height as i64) != (*w, *h) {
                    return Err(model_err(
                        shown,
                        format!(
                            "the card's native_size {native} differs from the model's fixed input {w}x{h}"
                        ),
                    ));
                }
            }
            _ => {
                return Err(model_err(
                    shown,
                    format!("input shape {in_shape:?} is not [1, 3, H, W]"),
                ));
            }
        }
        let outputs = session.outputs();
        let output_index = match &card.output {
            Some(name) => outputs
                .iter()
                .position(|o| o.name() == name)
                .ok_or_else(|| {
                    model_err(
                        shown,
                        format!("the card's output `{name}` is not an output of the model"),
                    )
                })?,
            None => 0,
        };
        let activation_index = match &card.activation_output {
            Some(name) => Some(outputs.iter().position(|o| o.name() == name).ok_or_else(|| {
                model_err(
                    shown,
                    format!("the card's activation_output `{name}` is not an output of the model"),
                )
            })?),
            None => None,
        };
        let output = outputs
            .get(output_index)
            .ok_or_else(|| model_err(shown, "the model has no outputs"))?;
        let out_shape: Vec<i64> = output
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().copied().collect())
            .ok_or_else(|| model_err(shown, "the output is not a tensor"))?;
        let layout = layout::check_declared(card.layout.fixed(), &out_shape, card.classes.len())
            .map_err(|m| model_err(shown, format!("unexpected output `{}`: {m}", output.name())))?;
        tracing::info!(
            "loaded {} (card {}, layout {:?})",
            shown.display(),
            card_path.display(),
            layout
        );
        let max = match config.max_sessions {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        let (real, config) = (real.to_path_buf(), config.clone());
        Ok(Self {
            path: shown.to_path_buf(),
            card,
            card_path,
            native,
            layout,
            output_index,
            activation_index,
            sessions: Pool::new(session, max, move || build_session(env, &real, &config)),
        })
    }

    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn native_size(&self) -> InputSize {
        self.native
    }

    /// Runs the model on a preprocessed `[1, 3, H, W]` tensor and decodes its output
    /// (candidates in input pixels, before NMS); also returns the card's activation output
    /// (its mean) and the wait for a free session.
    fn infer(&self, tensor: &[f32], params: &DecodeParams) -> Result<Inference, String> {
        let size = params.input;
        let shape = [1usize, 3, size.height as usize, size.width as usize];
        let (decoded, waited) = self.sessions.run(|session| {
            let value = TensorRef::from_array_view((shape, tensor)).map_err(|e| e.to_string())?;
            let outputs = session
                .run(ort::inputs![value])
                .map_err(|e| format!("inference failed at {size}: {e}"))?;
            let (out_shape, data) = outputs[self.output_index]
                .try_extract_tensor::<f32>()
                .map_err(|e| format!("cannot read the output: {e}"))?;
            let dims: Vec<usize> = out_shape
                .iter()
                .map(|&d| usize::try_from(d))
                .collect::<Result<_, _>>()
                .map_err(|_| format!("output shape {out_shape:?} has a negative dimension"))?;
            let layout = layout::resolve(self.layout, &dims, params)?;
            let candidates = layout::decode(layout, &dims, data, params)?;
            let activation = match self.activation_index {
                Some(i) => {
                    let (_, a) = outputs[i]
                        .try_extract_tensor::<f32>()
                        .map_err(|e| format!("cannot read the activation output: {e}"))?;
                    Some(a.iter().sum::<f32>() / a.len().max(1) as f32)
                }
                None => None,
            };
            Ok::<_, String>((candidates, activation))
        })?;
        let (candidates, activation) = decoded?;
        Ok(Inference {
            candidates,
            activation,
            session_wait: waited,
        })
    }
}

/// One model run: candidates in input pixels (before NMS), the activation output's mean when the
/// card names one, and the wait for a free session.
struct Inference {
    candidates: Vec<Detection>,
    activation: Option<f32>,
    session_wait: Duration,
}

fn build_session(
    env: &ort::environment::Environment,
    path: &Path,
    c: &OnnxConfig,
) -> Result<Session, String> {
    let level = match c.graph_optimization {
        GraphOptimization::Disable => GraphOptimizationLevel::Disable,
        GraphOptimization::Basic => GraphOptimizationLevel::Level1,
        GraphOptimization::Extended => GraphOptimizationLevel::Level2,
        GraphOptimization::All => GraphOptimizationLevel::All,
    };
    let err = |e: ort::Error<_>| e.to_string();
    let mut builder = Session::builder(env)
        .map_err(|e| e.to_string())?
        .with_optimization_level(level)
        .map_err(err)?;
    if c.intra_threads > 0 {
        builder = builder.with_intra_threads(c.intra_threads).map_err(err)?;
    }
    if c.execution_provider == ExecutionProviderName::Cuda {
        let lib = runtime::loaded_library()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let hint = "install the onnxruntime-gpu wheel (e.g. `python3 -m pip install --no-deps \
                    --target .onnxruntime onnxruntime-gpu`) on a machine with an NVIDIA GPU and \
                    CUDA, or set onnx.execution_provider = \"cpu\"";
        if !ep::CUDA::is_available().unwrap_or(false) {
            return Err(format!(
                "execution_provider = \"cuda\", but the ONNX Runtime library {lib} was built \
                 without CUDA; {hint}"
            ));
        }
        builder = builder
            .with_execution_providers([ep::CUDA::default()
                .with_device_id(c.cuda_device)
                .build()
                .error_on_failure()])
            .map_err(|e| format!("cannot start the CUDA execution provider: {e}; {hint}"))?;
    }
    builder
        .commit_from_file(path)
        .map_err(|e| format!("ONNX Runtime cannot load the model: {e}"))
}

/// Finds the model a `--detector` value names: a path to a file, or a NAME: `NAME.onnx` in each of
/// the models folders (the configured one, the source tree's `models/`, `../shared/models/*/`).
pub fn resolve_model(spec: &str, config: &OnnxConfig) -> Result<PathBuf, DetectError> {
    let p = Path::new(spec);
    // A bare NAME is looked up in the model folders only (the service lets clients name models
    // this way), never as a file of the working directory.
    let is_name = p.components().count() == 1 && p.extension().is_none();
    if !is_name && p.is_file() {
        return Ok(p.to_path_buf());
    }
    let mut looked = if is_name {
        vec![]
    } else {
        vec![p.to_path_buf()]
    };
    if is_name {
        for dir in config.model_dirs() {
            let c = dir.join(format!("{spec}.onnx"));
            if c.is_file() {
                return Ok(c);
            }
            looked.push(c);
        }
    }
    Err(model_err(
        p,
        format!(
            "model not found (looked at {})",
            looked
                .iter()
                .map(|l| l.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    ))
}

/// One stream's ONNX detector: a shared model plus its own buffers and decoding settings.
pub struct OnnxDetector {
    model: Arc<OnnxModel>,
    min_score: f32,
    nms_iou: f64,
    max_detections: usize,
    multi_label: bool,
    pre: Preprocessor,
    tensor: Vec<f32>,
}

impl OnnxDetector {
    /// The detector for the model `spec` names (see [`resolve_model`]).
    pub fn open(spec: &str, config: &OnnxConfig) -> Result<Self, DetectError> {
        let path = resolve_model(spec, config)?;
        Ok(Self::new(OnnxModel::load(&path, config)?, config))
    }

    pub fn new(model: Arc<OnnxModel>, config: &OnnxConfig) -> Self {
        Self {
            model,
            min_score: config.min_score,
            nms_iou: config.nms_iou,
            max_detections: config.max_detections,
            multi_label: config.multi_label,
            pre: Preprocessor::new(),
            tensor: Vec::new(),
        }
    }

    pub fn model(&self) -> &Arc<OnnxModel> {
        &self.model
    }
}

impl Detector for OnnxDetector {
    fn class_names(&self) -> &[String] {
        &self.model.card.classes
    }

    fn native_size(&self) -> Option<InputSize> {
        Some(self.model.native)
    }

    fn history(&self) -> usize {
        self.model.card.input.history
    }

    fn detect(
        &mut self,
        window: FrameWindow<'_>,
        input_size: Option<InputSize>,
    ) -> Result<DetectorOutput, DetectError> {
        let frame = window.current;
        let start = Instant::now();
        let size = input_size.unwrap_or(self.model.native);
        let card = &self.model.card;
        card.check_size(size)
            .map_err(|reason| DetectError::InputSize {
                requested: size,
                reason: format!("{}: {reason}", self.model.path.display()),
            })?;
        let inference_err = |message: String| DetectError::Inference {
            path: self.model.path.display().to_string(),
            message,
        };
        let transform = self
            .pre
            .run(window, &card.input, size, &mut self.tensor)
            .map_err(inference_err)?;
        let preprocess = start.elapsed();
        let params = DecodeParams {
            num_classes: card.classes.len(),
            input: size,
            min_score: self.min_score,
            multi_label: self.multi_label,
            strides: card.strides.clone(),
        };
        let Inference {
            candidates,
            activation,
            session_wait,
        } = self
            .model
            .infer(&self.tensor, &params)
            .map_err(inference_err)?;
        let (w, h) = (frame.width(), frame.height());
        let detections = nms::nms(candidates, self.nms_iou, self.max_detections)
            .into_iter()
            .filter_map(|d| {
                let bbox = transform.to_frame(&d.bbox).clip(w, h)?;
                Some(Detection::new(bbox, d.score, d.class))
            })
            .collect();
        Ok(DetectorOutput {
            detections,
            elapsed: start.elapsed(),
            preprocess,
            session_wait,
            gflops: card.gflops_at(self.model.native, size),
            input_size: Some(size),
            activation,
        })
    }
}
