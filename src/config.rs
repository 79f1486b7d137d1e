//! Typed configuration: `config/default.toml` (compiled in) <- a user file <- `--set key=value`.
//!
//! The defaults live only in `config/default.toml`; user layers are merged over it as TOML tables
//! and the result is deserialised with unknown keys rejected, so a typo is an error naming the key.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub mod server;

use self::server::ServerConfig;
use crate::appearance::AppearanceConfig;
use crate::deblur::DeblurConfig;
use crate::soar::SoarConfig;
use crate::track::botsort::BotSortConfig;
use crate::track::bytetrack::ByteTrackConfig;
use crate::track::deep::DeepConfig;
use crate::track::mdtc::MdtcConfig;
use crate::track::oada::OadaConfig;
use crate::track::ocsort::OcSortConfig;
use crate::track::sort::SortConfig;

/// The bundled defaults, as shipped in `config/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Streams `uavtrack serve` starts with (`[[streams]]`: stream definitions).
    pub streams: Vec<serde_json::Value>,
    pub pipeline: PipelineConfig,
    pub source: SourceConfig,
    pub detector: DetectorConfig,
    pub deblur: DeblurConfig,
    pub onnx: OnnxConfig,
    pub soar: SoarConfig,
    pub appearance: AppearanceConfig,
    pub mdtc: MdtcConfig,
    pub sort: SortConfig,
    pub bytetrack: ByteTrackConfig,
    pub ocsort: OcSortConfig,
    pub botsort: BotSortConfig,
    pub oada: OadaConfig,
    pub strongsort: DeepConfig,
    pub deepsort: DeepConfig,
    pub server: ServerConfig,
}

/// The tracker sections of a [`Config`], borrowed.
#[derive(Debug, Clone, Copy)]
pub struct TrackerConfigs<'a> {
    pub mdtc: &'a MdtcConfig,
    pub sort: &'a SortConfig,
    pub bytetrack: &'a ByteTrackConfig,
    pub ocsort: &'a OcSortConfig,
    pub botsort: &'a BotSortConfig,
    pub oada: &'a OadaConfig,
    pub strongsort: &'a DeepConfig,
    pub deepsort: &'a DeepConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    pub tracker: String,
}

/// What colour frames are decoded (and posted images kept) as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VideoPixelFormat {
    /// The luma plane only (thermal cameras; the cheapest decode).
    Gray,
    /// Always RGB.
    Rgb,
    /// Colour where the frame has colour, else grey ([`crate::core::Pixels::from_ycbcr`] for
    /// videos and JPEGs, [`crate::core::Pixels::from_rgb`] for other images): thermal video stays
    /// grey (exactly as `Gray` decodes it), daylight video keeps its colour, so the detector can
    /// follow the frames.
    Auto,
}

/// How a folder of images is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageFolderMode {
    /// Stills when the images differ in size or the folder is a YOLO dataset's (`images/`),
    /// else a sequence.
    Auto,
    /// The frames of one video, in name order (one size; temporal detectors see the history).
    Sequence,
    /// Unrelated still images: any sizes, each its own frame, no history across them.
    Stills,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceConfig {
    pub video_pixel_format: VideoPixelFormat,
    pub image_folders: ImageFolderMode,
    pub ffmpeg: String,
    pub ffprobe: String,
    /// Seconds without data before ffprobe/ffmpeg give up on a live URL (0 = wait forever).
    pub network_timeout_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// `"native"` or `"WxH"`.
    pub input_size: String,
    pub replay_class_names: Vec<String>,
    /// Operating point of `eval detect`'s precision/recall/F1.
    pub score_thresh: f32,
    /// Temporal detectors: a pause longer than this between two frames of a stream (by their
    /// timestamps) starts the frame history afresh, as a gap in frame numbers does.
    pub history_max_gap_s: f64,
}

/// ONNX Runtime graph optimisation level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraphOptimization {
    Disable,
    Basic,
    Extended,
    All,
}

/// Where ONNX Runtime runs the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProviderName {
    Cpu,
    Cuda,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnnxConfig {
    /// Model used when `--detector` is not given ("" = none); with `colour_model`, the one for
    /// grey (thermal) frames.
    pub model: String,
    /// Model for colour (visible-light) frames when the detector is `auto` ("" = `model` takes
    /// every frame).
    pub colour_model: String,
    /// Folder searched for `--detector NAME` and `cards/NAME.toml`.
    pub models_dir: String,
    pub intra_threads: usize,
    /// Sessions of one model that may run at once (streams infer in parallel, each on its
    /// own); 0 = one per CPU core.
    pub max_sessions: usize,
    pub graph_optimization: GraphOptimization,
    pub execution_provider: ExecutionProviderName,
    pub cuda_device: i32,
    pub min_score: f32,
    pub nms_iou: f64,
    pub max_detections: usize,
    pub multi_label: bool,
}

/// The shared data and third-party models: `$UAVTRACK_SHARED`, else `../shared` of the folder
/// the program runs in (found at run time, so a binary built in one checkout and run from
/// another, or installed, looks where it runs).
pub fn shared_dir() -> std::path::PathBuf {
    std::env::var_os("UAVTRACK_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new("..").join("shared"))
}

/// Whether `name` can only name a model of the models folders (letters, digits, `-`, `_`): what
/// a client's stream config may name, never a path of its choosing.
pub fn is_model_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_'))
}

impl OnnxConfig {
    /// Folders searched for `NAME.onnx`: `models_dir`, then each folder of the shared data's
    /// `models/` ([`shared_dir`]), where third-party models live.
    pub fn model_dirs(&self) -> Vec<std::path::PathBuf> {
        let mut dirs = self.card_dirs();
        if let Ok(entries) = std::fs::read_dir(shared_dir().join("models")) {
            let mut subs: Vec<_> = entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            subs.sort();
            dirs.extend(subs);
        }
        dirs
    }

    /// Folders whose `cards/` hold cards of models kept elsewhere: `models_dir` (relative to
    /// the folder the program runs in).
    pub fn card_dirs(&self) -> Vec<std::path::PathBuf> {
        vec![std::path::PathBuf::from(&self.models_dir)]
    }
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("config file {path} is not valid TOML: {source}")]
    Parse {
        path: String,
        source: toml::de::Error,
    },
    #[error("--set `{0}` is not KEY=VALUE (e.g. mdtc.det_thresh=0.3)")]
    BadSet(String),
    #[error("--set `{key}`: `{prefix}` is a value, not a section")]
    NotATable { key: String, prefix: String },
    #[error("config key `{path}`: {message}")]
    Invalid { path: String, message: String },
    /// Override keys that are not in the config (all of them, dotted).
    #[error("unknown config keys: {}", .0.join(", "))]
    UnknownKeys(Vec<String>),
}

impl Config {
    /// Defaults, then `file` if given, then each `KEY=VALUE` of `sets` in order.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, ConfigError> {
        let mut table = parse_table(DEFAULT_TOML, "config/default.toml (built in)")?;
        if let Some(path) = file {
            let shown = path.display().to_string();
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: shown.clone(),
                source,
            })?;
            merge(&mut table, parse_table(&text, &shown)?);
        }
        for set in sets {
            apply_set(&mut table, set)?;
        }
        Self::from_table(table)
    }

    fn from_table(table: toml::Table) -> Result<Self, ConfigError> {
        let config: Config =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                ConfigError::Invalid {
                    path: e.path().to_string(),
                    message: e.inner().to_string(),
                }
            })?;
        config.validate()?;
        Ok(config)
    }

    /// This config with `overrides` merged over it, the same way a `--config` file layer is.
    /// `overrides` is a table of sections (`{"mdtc": {"det_thresh": 0.3}}`); a key may also be
    /// dotted (`{"mdtc.det_thresh": 0.3}`). Every key not in the config is reported at once
    /// ([`ConfigError::UnknownKeys`]); values are checked as in [`Config::load`].
    pub fn with_overrides(&self, overrides: &toml::Table) -> Result<Self, ConfigError> {
        let mut table = match toml::Value::try_from(self) {
            Ok(toml::Value::Table(t)) => t,
            _ => unreachable!("a Config serialises to a table"),
        };
        let mut unknown = Vec::new();
        let mut layer = toml::Table::new();
        for (key, value) in overrides {
            let mut node = &mut layer;
            let parts: Vec<&str> = key.split('.').collect();
            let (last, sections) = parts.split_last().expect("split yields a part");
            for part in sections {
                node = node
                    .entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| ConfigError::NotATable {
                        key: key.clone(),
                        prefix: part.to_string(),
                    })?;
            }
            match (node.get_mut(*last), value.clone()) {
                (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
                (_, v) => {
                    node.insert(last.to_string(), v);
                }
            }
        }
        unknown_keys(&table, &layer, "", &mut unknown);
        if !unknown.is_empty() {
            return Err(ConfigError::UnknownKeys(unknown));
        }
        merge(&mut table, layer);
        Self::from_table(table)
    }

    /// The bundled defaults.
    pub fn defaults() -> Self {
        Self::load(None, &[]).expect("config/default.toml is valid (checked by a test)")
    }

    /// Bounds that keep a restored frame's cost capped (each iteration is two passes over the
    /// frame per PSF tap).
    fn validate_deblur(&self) -> Result<(), ConfigError> {
        let d = &self.deblur;
        let invalid = |key: &str, message: &str| {
            Err(ConfigError::Invalid {
                path: format!("deblur.{key}"),
                message: message.into(),
            })
        };
        if !(1..=100).contains(&d.iterations) {
            return invalid("iterations", "must be in 1..=100");
        }
        if !(2..=1000).contains(&d.window) {
            return invalid("window", "must be in 2..=1000 frames");
        }
        if !(d.sharpness_ratio > 0.0 && d.sharpness_ratio <= 1.0) {
            return invalid("sharpness_ratio", "must be in (0, 1]");
        }
        if !(d.exposure > 0.0 && d.exposure <= 2.0) {
            return invalid("exposure", "must be in (0, 2]");
        }
        if !(d.min_blur_px >= 0.0 && d.min_blur_px <= d.max_blur_px && d.max_blur_px <= 31.0) {
            return invalid("min_blur_px", "needs 0 <= min_blur_px <= max_blur_px <= 31");
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.detector.input_size != "native" {
            self.detector
                .input_size
                .parse::<crate::core::InputSize>()
                .map_err(|message| ConfigError::Invalid {
                    path: "detector.input_size".into(),
                    message,
                })?;
        }
        if self.detector.replay_class_names.is_empty() {
            return Err(ConfigError::Invalid {
                path: "detector.replay_class_names".into(),
                message: "needs at least one class name".into(),
            });
        }
        if !(0.0..=1.0).contains(&self.detector.score_thresh) {
            return Err(ConfigError::Invalid {
                path: "detector.score_thresh".into(),
                message: "must be in [0, 1]".into(),
            });
        }
        self.validate_deblur()?;
        let gap = self.detector.history_max_gap_s;
        if !(gap.is_finite() && gap > 0.0) {
            return Err(ConfigError::Invalid {
                path: "detector.history_max_gap_s".into(),
                message: format!("must be a positive number of seconds, got {gap}"),
            });
        }
        let timeout = self.source.network_timeout_s;
        if !(timeout.is_finite() && timeout >= 0.0) {
            return Err(ConfigError::Invalid {
                path: "source.network_timeout_s".into(),
                message: format!(
                    "must be a number of seconds >= 0 (0 = no timeout), got {timeout}"
                ),
            });
        }
        let onnx = &self.onnx;
        let checks = [
            (
                "min_score",
                (0.0..=1.0).contains(&onnx.min_score),
                "must be in [0, 1]",
            ),
            (
                "nms_iou",
                onnx.nms_iou > 0.0 && onnx.nms_iou <= 1.0,
                "must be in (0, 1]",
            ),
            (
                "max_detections",
                onnx.max_detections > 0,
                "must be at least 1",
            ),
            ("cuda_device", onnx.cuda_device >= 0, "must be >= 0"),
        ];
        for (key, ok, message) in checks {
            if !ok {
                return Err(ConfigError::Invalid {
                    path: format!("onnx.{key}"),
                    message: message.into(),
                });
            }
        }
        let section = |name: &str, r: Result<(), (&'static str, String)>| {
            r.map_err(|(key, message)| ConfigError::Invalid {
                path: format!("{name}.{key}"),
                message,
            })
        };
        self.server
            .validate()
            .map_err(|(key, message)| ConfigError::Invalid {
                path: format!("server.{key}"),
                message,
            })?;
        section("soar", self.soar.validate())?;
        section("appearance", self.appearance.validate())?;
        section("mdtc", self.mdtc.validate())?;
        section("sort", self.sort.validate())?;
        section("bytetrack", self.bytetrack.validate())?;
        section("ocsort", self.ocsort.validate())?;
        section("botsort", self.botsort.validate())?;
        section("oada", self.oada.validate())?;
        section("strongsort", self.strongsort.validate())?;
        section("deepsort", self.deepsort.validate())
    }

    /// The trackers' own sections: all that [`crate::track::build`] reads.
    pub fn trackers(&self) -> TrackerConfigs<'_> {
        TrackerConfigs {
            mdtc: &self.mdtc,
            sort: &self.sort,
            bytetrack: &self.bytetrack,
            ocsort: &self.ocsort,
            botsort: &self.botsort,
            oada: &self.oada,
            strongsort: &self.strongsort,
            deepsort: &self.deepsort,
        }
    }

    /// The configured detector input size; `None` = the model's native size.
    pub fn input_size(&self) -> Option<crate::core::InputSize> {
        self.detector.input_size.parse().ok()
    }
}

fn parse_table(text: &str, path: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|source| ConfigError::Parse {
            path: path.to_string(),
            source,
        })
}

/// Collects the dotted keys of `over` that `base` lacks (a table where `base` has a value, or the
/// reverse, counts as known: the type error is reported by deserialisation).
fn unknown_keys(base: &toml::Table, over: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (key, value) in over {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match (base.get(key), value) {
            (None, _) => out.push(path),
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => unknown_keys(b, o, &path, out),
            _ => {}
        }
    }
}

/// Deep merge: tables merge key by key, anything else in `over` replaces what `base` had.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// `a.b.c=VALUE`; VALUE is read as TOML (`0.3`, `true`, `["drone"]`) and falls back to a string.
fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), ConfigError> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| ConfigError::BadSet(set.into()))?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(ConfigError::BadSet(set.into()));
    }
    let value = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let (last, sections) = parts.split_last().expect("split yields at least one part");
    let mut node = table;
    for (i, part) in sections.iter().enumerate() {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = entry.as_table_mut().ok_or_else(|| ConfigError::NotATable {
            key: key.into(),
            prefix: parts[..=i].join("."),
        })?;
    }
    node.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_with_paper_association_values() {
        let c = Config::defaults();
        assert_eq!(c.mdtc.sigma_m, 0.3);
        assert_eq!(c.mdtc.sigma_l, 0.01);
        assert_eq!(c.mdtc.ncc_thresh, 0.7);
        assert_eq!(c.pipeline.tracker, "mdtc");
        assert_eq!(c.input_size(), None);
    }

    #[test]
    fn set_overrides_and_parses_types() {
        let sets = [
            "mdtc.det_thresh=0.4".to_string(),
            "mdtc.target_classes=[\"bird\"]".into(),
        ];
        let c = Config::load(None, &sets).unwrap();
        assert_eq!(c.mdtc.det_thresh, 0.4);
        assert_eq!(c.mdtc.target_classes, vec!["bird".to_string()]);
    }

    #[test]
    fn file_layer_merges_over_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "[mdtc]\nncc_thresh = 0.5\n").unwrap();
        let c = Config::load(Some(&path), &[]).unwrap();
        assert_eq!(c.mdtc.ncc_thresh, 0.5);
        assert_eq!(
            c.mdtc.det_thresh,
            Config::defaults().mdtc.det_thresh,
            "untouched keys keep their defaults"
        );
    }

    #[test]
    fn the_paper_file_turns_every_improvement_off() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/mdtc-paper.toml");
        let c = Config::load(Some(&path), &[]).unwrap().mdtc;
        assert_eq!(
            (c.confirm_frames, c.coast_frames, c.max_predict_frames),
            (1, 0, 0)
        );
        assert_eq!((c.motion_gate, c.class_veto_iou), (0.0, 0.0));
        assert!(!c.class_evidence);
        let d = Config::defaults().mdtc;
        assert!(
            d.class_evidence && d.motion_gate > 0.0,
            "the default is not the paper's"
        );
        // theta_d is the paper's 0.25; the default raises it so that verification runs
        assert_eq!(c.det_thresh, 0.25);
        assert!(d.det_thresh > c.det_thresh);
        assert_eq!((c.sigma_m, c.sigma_l), (d.sigma_m, d.sigma_l));
    }

    #[test]
    fn byte_family_sections_reject_unknown_keys_and_name_type_errors() {
        // The shared keys come from one macro (track::byte::byte_config); each section must
        // still be strict and name the full key path.
        for section in ["bytetrack", "botsort", "oada"] {
            let err = Config::load(None, &[format!("{section}.track_bufer=3")])
                .unwrap_err()
                .to_string();
            assert!(err.contains("track_bufer"), "{section}: {err}");
            let err = Config::load(None, &[format!("{section}.track_buffer=\"long\"")])
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(&format!("{section}.track_buffer")),
                "{section}: {err}"
            );
            let c = Config::load(None, &[format!("{section}.match_thresh=0.5")]).unwrap();
            let m = match section {
                "bytetrack" => c.bytetrack.params(None).match_thresh,
                "botsort" => c.botsort.params(None).match_thresh,
                _ => c.oada.params(None).match_thresh,
            };
            assert_eq!(m, 0.5, "{section}");
        }
    }

    #[test]
    fn unknown_keys_are_named() {
        let err = Config::load(None, &["mdtc.det_thresold=0.3".into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("mdtc") && err.contains("det_thresold"),
            "{err}"
        );
        let err = Config::load(None, &["nosuch.key=1".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("nosuch"), "{err}");
    }

    #[test]
    fn tracker_sections_have_the_reference_defaults() {
        let c = Config::defaults();
        assert_eq!(
            (c.sort.max_age, c.sort.min_hits, c.sort.iou_threshold),
            (1, 3, 0.3)
        );
        let b = &c.bytetrack;
        assert_eq!(
            (b.track_high_thresh, b.track_low_thresh, b.new_track_thresh),
            (0.5, 0.1, 0.6)
        );
        assert_eq!(
            (b.match_thresh, b.track_buffer, b.fuse_score),
            (0.8, 30, true)
        );
        assert_eq!(
            (c.ocsort.det_thresh, c.ocsort.max_age, c.ocsort.delta_t),
            (0.6, 30, 3)
        );
        assert_eq!(c.ocsort.inertia, 0.2);
        assert_eq!(
            (c.botsort.track_high_thresh, c.botsort.new_track_thresh),
            (0.6, 0.7)
        );
        assert!(c.oada.nsa);
    }

    #[test]
    fn tracker_and_deblur_values_are_checked_and_named() {
        for (set, key) in [
            ("sort.iou_threshold=1.5", "sort.iou_threshold"),
            (
                "bytetrack.track_low_thresh=0.7",
                "bytetrack.track_low_thresh",
            ),
            ("bytetrack.frame_rate=0", "bytetrack.frame_rate"),
            ("ocsort.delta_t=0", "ocsort.delta_t"),
            ("botsort.match_thresh=3", "botsort.match_thresh"),
            ("oada.match_thresh=3", "oada.match_thresh"),
            ("sort.max_agee=3", "max_agee"),
            ("deblur.method=\"wiener\"", "deblur.method"),
            ("deblur.iterations=1000", "deblur.iterations"),
            ("deblur.sharpness_ratio=0", "deblur.sharpness_ratio"),
            ("deblur.max_blur_px=100", "deblur.min_blur_px"),
        ] {
            let err = Config::load(None, &[set.into()]).unwrap_err().to_string();
            assert!(err.contains(key), "{set}: {err}");
        }
    }

    #[test]
    fn overrides_merge_and_name_every_unknown_key() {
        let base = Config::defaults();
        let over: toml::Table =
            toml::from_str("\"mdtc.det_thresh\" = 0.4\n[mdtc]\nncc_thresh = 0.5\n").unwrap();
        let c = base.with_overrides(&over).unwrap();
        assert_eq!((c.mdtc.det_thresh, c.mdtc.ncc_thresh), (0.4, 0.5));
        assert_eq!(c.mdtc.sigma_m, 0.3);
        let over: toml::Table =
            toml::from_str("\"mdtc.nope\" = 1\n[bogus]\nx = 1\n[mdtc]\nalso_nope = 2\n").unwrap();
        let err = base.with_overrides(&over).unwrap_err().to_string();
        for key in ["mdtc.nope", "bogus", "mdtc.also_nope"] {
            assert!(err.contains(key), "{err}");
        }
        let over: toml::Table = toml::from_str("\"mdtc.det_thresh\" = 7.0\n").unwrap();
        assert!(base.with_overrides(&over).is_err());
    }

    #[test]
    fn bad_values_are_rejected() {
        assert!(Config::load(None, &["mdtc.det_thresh=1.5".into()]).is_err());
        assert!(Config::load(None, &["mdtc.det_thresh=\"high\"".into()]).is_err());
        assert!(Config::load(None, &["detector.input_size=big".into()]).is_err());
        assert!(Config::load(None, &["onnx.nms_iou=0".into()]).is_err());
        assert!(Config::load(None, &["onnx.execution_provider=\"tpu\"".into()]).is_err());
        assert!(Config::load(None, &["onnx.graph_optimization=\"max\"".into()]).is_err());
        assert!(Config::load(None, &["detector.score_thresh=2".into()]).is_err());
        assert!(Config::load(None, &["mdtc".into()]).is_err());
        assert!(Config::load(None, &["mdtc.det_thresh.x=1".into()]).is_err());
        for bad in ["-1", "nan", "inf"] {
            let err = Config::load(None, &[format!("source.network_timeout_s={bad}")])
                .unwrap_err()
                .to_string();
            assert!(err.contains("source.network_timeout_s"), "{bad}: {err}");
        }
    }

    #[test]
    fn network_timeout_defaults_to_10_s_and_0_is_allowed() {
        assert_eq!(Config::defaults().source.network_timeout_s, 10.0);
        let c = Config::load(None, &["source.network_timeout_s=0".into()]).unwrap();
        assert_eq!(c.source.network_timeout_s, 0.0);
        let c = Config::load(None, &["source.network_timeout_s=2.5".into()]).unwrap();
        assert_eq!(c.source.network_timeout_s, 2.5);
    }
}
