//! A stream definition (`POST /v1/streams` body): its keys, parsing and checks.

use std::str::FromStr;
use std::sync::atomic::Ordering;

use serde_json::Value;

use crate::config::{Config, ConfigError};
use crate::detect::DetectorSpec;
use crate::server::App;
use crate::server::error::{ApiError, ErrorCode};
use crate::track;

/// Keys a stream definition may have.
pub const STREAM_KEYS: &[&str] = &[
    "id",
    "name",
    "tracker",
    "detector",
    "input_size",
    "target_classes",
    "config",
    "source",
    "pace",
    "loop",
    "fps",
];

/// Config sections a stream definition may not override: `server` (the service), `source`
/// (the ffmpeg and ffprobe programs it runs) and `onnx` (model folders, execution provider).
pub const OPERATOR_SECTIONS: &[&str] = &["server", "source", "onnx", "streams"];

/// How a server-side source is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// At the source's frame rate; a full queue follows `server.limits.overflow`.
    Realtime,
    /// As fast as the pipeline takes frames; a full queue makes the source wait (nothing dropped).
    Max,
}

#[derive(Debug, Clone)]
pub struct SourceSpec {
    /// As the client wrote it (shown back).
    pub url: String,
    /// What the server opens: the URL, or the path resolved when it was allowed.
    pub open_as: String,
    pub pace: Pace,
    pub looped: bool,
    pub fps: Option<f64>,
}

/// What a stream was created with, resolved against the config.
#[derive(Debug, Clone)]
pub struct StreamSpec {
    pub id: String,
    pub name: String,
    pub tracker: String,
    pub detector: String,
    pub config: Config,
    pub source: Option<SourceSpec>,
}

impl StreamSpec {
    /// The frame rate its server-side source declares (`fps`), if any.
    pub fn declared_frame_rate(&self) -> Option<f64> {
        self.source.as_ref().and_then(|s| s.fps)
    }
}

/// 1-64 characters of A-Z a-z 0-9 - _ . that do not start with a dot (its saved file would be a
/// hidden one, which a restart skips).
fn valid_id(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && !id.starts_with('.')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Parses and checks a stream definition (`POST /v1/streams` body) against the base config.
/// `trusted`: the operator's own (`[[streams]]` of the config), whose sources and detectors the
/// allow-lists do not restrict.
pub fn parse_spec(app: &App, body: &Value, trusted: bool) -> Result<StreamSpec, ApiError> {
    let obj = body.as_object().ok_or_else(|| {
        ApiError::bad_request(ErrorCode::BadJson, "a stream definition is a JSON object")
    })?;
    let mut unknown: Vec<String> = obj
        .keys()
        .filter(|k| !STREAM_KEYS.contains(&k.as_str()))
        .cloned()
        .collect();
    let string = |key: &str| -> Result<Option<String>, ApiError> {
        match obj.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.clone())),
            Some(_) => Err(ApiError::bad_request(
                ErrorCode::BadField,
                format!("`{key}` must be a string"),
            )),
        }
    };
    let id = match string("id")? {
        Some(id) if !valid_id(&id) => {
            return Err(ApiError::bad_request(
                ErrorCode::BadField,
                "`id` must be 1-64 characters of A-Z a-z 0-9 - _ . and not start with a dot",
            ));
        }
        Some(id) => id,
        None => format!("s{}", app.next_stream.fetch_add(1, Ordering::SeqCst)),
    };
    let name = string("name")?.unwrap_or_else(|| id.clone());
    // Replay detectors read DIR/NAME.txt: a name is one file stem, never a path.
    if name.is_empty()
        || name.len() > 256
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
    {
        return Err(ApiError::bad_request(
            ErrorCode::BadField,
            "`name` must be 1-256 characters, without / or \\, and not . or ..",
        ));
    }
    // Overrides: `config` (sections or dotted keys), then the shorthand fields.
    let mut overrides = toml::Table::new();
    match obj.get("config") {
        None | Some(Value::Null) => {}
        Some(Value::Object(map)) => {
            for (k, v) in map {
                // The service's own settings, and those that name programs, models or folders
                // on the server, are the operator's.
                if let Some(section) = OPERATOR_SECTIONS
                    .iter()
                    .find(|s| k == *s || k.starts_with(&format!("{s}.")))
                {
                    return Err(ApiError::bad_request(
                        ErrorCode::BadField,
                        format!(
                            "`config.{section}` cannot be set per stream (it is the operator's: the service's own config)"
                        ),
                    ));
                }
                let v = toml::Value::try_from(v).map_err(|e| {
                    ApiError::bad_request(
                        ErrorCode::BadField,
                        format!("config `{k}`: {e} (null is not a value)"),
                    )
                })?;
                overrides.insert(k.clone(), v);
            }
        }
        Some(_) => {
            return Err(ApiError::bad_request(
                ErrorCode::BadField,
                "`config` must be an object of config sections, e.g. {\"mdtc\": {\"det_thresh\": 0.3}}",
            ));
        }
    }
    if let Some(t) = string("tracker")? {
        overrides.insert("pipeline.tracker".into(), toml::Value::String(t));
    }
    if let Some(s) = string("input_size")? {
        overrides.insert("detector.input_size".into(), toml::Value::String(s));
    }
    match obj.get("target_classes") {
        None | Some(Value::Null) => {}
        Some(Value::Array(a)) if a.iter().all(Value::is_string) => {
            let v = toml::Value::try_from(a).expect("strings convert");
            overrides.insert("mdtc.target_classes".into(), v);
        }
        Some(_) => {
            return Err(ApiError::bad_request(
                ErrorCode::BadField,
                "`target_classes` must be an array of class names",
            ));
        }
    }
    let config = match app.config.with_overrides(&overrides) {
        Ok(c) => Some(c),
        Err(ConfigError::UnknownKeys(keys)) => {
            unknown.extend(keys.into_iter().map(|k| format!("config.{k}")));
            None
        }
        Err(e) => return Err(ApiError::bad_request(ErrorCode::BadConfig, e.to_string())),
    };
    if !unknown.is_empty() {
        return Err(ApiError::bad_request(
            ErrorCode::UnknownKeys,
            format!(
                "unknown keys: {} (stream keys: {})",
                unknown.join(", "),
                STREAM_KEYS.join(", ")
            ),
        ));
    }
    let config = config.expect("no unknown keys means a config");
    let tracker = config.pipeline.tracker.clone();
    if let Err(e) = track::entry(&tracker) {
        return Err(ApiError::bad_request(ErrorCode::BadTracker, e.to_string()));
    }
    let detector = string("detector")?
        .filter(|d| !d.is_empty())
        .or_else(|| Some(app.config.server.default_detector.clone()).filter(|d| !d.is_empty()))
        .ok_or_else(|| {
            ApiError::bad_request(
                ErrorCode::BadDetector,
                "`detector` is required (no server.default_detector is configured), e.g. \"replay:DIR\"",
            )
        })?;
    let detector_spec = DetectorSpec::from_str(&detector)
        .map_err(|e| ApiError::bad_request(ErrorCode::BadDetector, e.to_string()))?;
    let source = match string("source")? {
        None => {
            for k in ["pace", "loop", "fps"] {
                if obj.get(k).is_some_and(|v| !v.is_null()) {
                    return Err(ApiError::bad_request(
                        ErrorCode::BadField,
                        format!("`{k}` applies only to a stream with a `source`"),
                    ));
                }
            }
            None
        }
        Some(url) => {
            let pace = match string("pace")?.as_deref() {
                None | Some("realtime") => Pace::Realtime,
                Some("max") => Pace::Max,
                Some(other) => {
                    return Err(ApiError::bad_request(
                        ErrorCode::BadField,
                        format!("`pace` is realtime or max, not `{other}`"),
                    ));
                }
            };
            let looped = match obj.get("loop") {
                None | Some(Value::Null) => false,
                Some(Value::Bool(b)) => *b,
                Some(_) => {
                    return Err(ApiError::bad_request(
                        ErrorCode::BadField,
                        "`loop` must be true or false",
                    ));
                }
            };
            let fps = match obj.get("fps") {
                None | Some(Value::Null) => None,
                Some(v) => Some(
                    v.as_f64()
                        .filter(|f| f.is_finite() && *f > 0.0)
                        .ok_or_else(|| {
                            ApiError::bad_request(
                                ErrorCode::BadField,
                                "`fps` must be a positive number",
                            )
                        })?,
                ),
            };
            crate::server::policy::check_scheme(&url)?;
            Some(SourceSpec {
                url,
                open_as: String::new(),
                pace,
                looped,
                fps,
            })
        }
    };
    // Permission last, once the definition is well formed.
    if !trusted {
        app.policy.detector(&detector, &detector_spec)?;
    }
    let source = match source {
        Some(s) if trusted => Some(SourceSpec {
            open_as: s.url.clone(),
            ..s
        }),
        Some(s) => Some(SourceSpec {
            open_as: app.policy.source(&s.url)?,
            ..s
        }),
        None => None,
    };
    Ok(StreamSpec {
        id,
        name,
        tracker,
        detector,
        config,
        source,
    })
}
