//! Trackers: one trait for single-target (MDTC) and multi-object trackers, and the registry that
//! builds them by name. Shared pieces live beside the algorithms, each in one place: Kalman
//! filters (`kalman`), assignment (`assign`), association costs (`cost`), the track
//! lifecycle (`lifecycle`); the BYTE association shared by ByteTrack, BoT-SORT and OADA (`byte`)
//! and the DeepSORT association shared by DeepSORT and StrongSORT (`deep`).

pub mod assign;
pub mod best_detection;
pub mod botsort;
pub mod byte;
pub mod bytetrack;
pub mod cost;
pub mod deep;
pub mod deepsort;
pub mod kalman;
pub mod lifecycle;
pub mod mdtc;
pub mod oada;
pub mod ocsort;
pub mod sort;
pub mod strongsort;

pub use lifecycle::{EndReason, EndedTrack, MultiOutput, Track, TrackState};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::appearance::Embedding;
use crate::config::TrackerConfigs;
use crate::core::{BBox, ClassId, Detection, Frame, FrameMeta};
use crate::motion::{Affine, GmcMethod, MotionCompensator};

/// What a tracker sees of the frame besides the detections.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameContext<'a> {
    /// 0-based frame index in the stream.
    pub index: u64,
    pub width: u32,
    pub height: u32,
    /// The pixels, when the source has them (MOT detections-only sequences have none).
    pub frame: Option<&'a Frame>,
    /// Seconds since the start of the stream, when the source knows it.
    pub timestamp: Option<f64>,
    /// Seconds since the stream's previous frame, when both timestamps are known.
    pub dt: Option<f64>,
    /// The camera's motion from the previous frame to this one, as the stream's
    /// [`crate::motion::MotionCompensator`] estimated it; `None` = none known (identity).
    pub camera_motion: Option<Affine>,
    /// One appearance vector per detection, in the detections' order, when the stream has an
    /// [`crate::appearance::Embedder`] and the frame has pixels.
    pub embeddings: Option<&'a [Embedding]>,
}

impl<'a> FrameContext<'a> {
    pub fn from_frame(frame: &'a Frame) -> Self {
        Self {
            index: frame.index,
            width: frame.width(),
            height: frame.height(),
            frame: Some(frame),
            timestamp: frame.timestamp,
            ..Self::default()
        }
    }

    /// A frame of a detections-only sequence: position and declared size, no pixels.
    pub fn from_meta(meta: &FrameMeta) -> Self {
        Self {
            index: meta.index,
            width: meta.width,
            height: meta.height,
            timestamp: meta.timestamp,
            ..Self::default()
        }
    }
}

/// Per-frame state of a single-target tracker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetState {
    /// A detection at or above the confidence threshold.
    Confirmed,
    /// A low-score candidate matched to the motion prediction with high IoU.
    Associated,
    /// A low-score candidate with medium IoU accepted by appearance (NCC) verification.
    Verified,
    /// No candidate, the prediction kept alive by appearance (an improvement, off by default).
    Coasted,
    /// The target is reported absent.
    Absent,
}

/// One frame's answer of a single-target tracker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetResult {
    /// The target's box, `None` when absent.
    pub bbox: Option<BBox>,
    pub state: TargetState,
    pub score: Option<f32>,
    pub class: Option<ClassId>,
    /// NCC value when verification ran on this frame.
    pub ncc: Option<f64>,
}

impl TargetResult {
    pub fn absent() -> Self {
        Self {
            bbox: None,
            state: TargetState::Absent,
            score: None,
            class: None,
            ncc: None,
        }
    }
}

/// What a tracker returns for one frame.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackerOutput {
    /// A single-target tracker's answer (MDTC): the target's box or absent.
    Single(TargetResult),
    /// A multi-object tracker's reported tracks (by id) and the tracks that ended this frame.
    Multi(MultiOutput),
}

/// A tracker keeps the state of one stream; build one per stream.
pub trait Tracker: Send {
    /// Consumes one frame's detections; called on every frame, with or without detections.
    fn update(&mut self, ctx: &FrameContext<'_>, detections: &[Detection]) -> TrackerOutput;

    /// Whether the tracker reads pixels (then `FrameContext::frame` must be present).
    fn needs_pixels(&self) -> bool;

    /// The lowest detection score the tracker compares by appearance: the pipeline embeds only
    /// detections at or above it (the rest get zero vectors, "no likeness known"), so a frame
    /// of low-score candidates costs no network runs.
    fn appearance_floor(&self) -> f32 {
        0.0
    }
}

#[derive(Debug, Error)]
pub enum TrackerError {
    #[error("unknown tracker `{0}` (known: {known})", known = names().join(", "))]
    Unknown(String),
    #[error("tracker config: {0}")]
    Config(String),
}

/// Config check shared by the tracker sections: `Ok` when `v` is in [0, 1], else an error naming
/// `key`.
pub(crate) fn unit(key: &'static str, v: f64) -> Result<(), (&'static str, String)> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err((key, format!("{v} is not in [0, 1]")))
    }
}

/// What the source declares about a stream that a tracker may use.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StreamInfo {
    /// Frames per second (MOTChallenge `seqinfo.ini` `frameRate`, a video's rate); `None` when
    /// unknown, then trackers use their configured `frame_rate`.
    pub frame_rate: Option<f64>,
}

type BuildFn =
    fn(&TrackerConfigs<'_>, &[String], &StreamInfo) -> Result<Box<dyn Tracker>, TrackerError>;

/// One tracker the CLI and the server can build by name.
pub struct TrackerEntry {
    pub name: &'static str,
    /// Single-target (one answer per frame: a box or absent) or multi-object (tracks with ids).
    pub single_target: bool,
    /// Whether it reads pixels with its default config (then detections-only sequences cannot
    /// feed it).
    pub needs_pixels: bool,
    build: BuildFn,
    /// The camera-motion compensation the pipeline runs for it (its config's `gmc_method`).
    motion: fn(&TrackerConfigs<'_>) -> GmcMethod,
    /// Whether the pipeline embeds the detections for it (its config's `with_reid`).
    appearance: fn(&TrackerConfigs<'_>) -> bool,
}

fn no_motion(_: &TrackerConfigs<'_>) -> GmcMethod {
    GmcMethod::None
}

fn no_appearance(_: &TrackerConfigs<'_>) -> bool {
    false
}

/// Every tracker, by name: the one table behind `--tracker`, the server's `tracker` key, their
/// error messages and the docs.
pub const REGISTRY: &[TrackerEntry] = &[
    TrackerEntry {
        name: "mdtc",
        single_target: true,
        needs_pixels: true,
        build: |c, names, _| Ok(Box::new(mdtc::Mdtc::new(c.mdtc.clone(), names)?)),
        motion: |c| c.mdtc.gmc_method,
        appearance: no_appearance,
    },
    TrackerEntry {
        name: "best_detection",
        single_target: true,
        needs_pixels: false,
        build: |c, names, _| Ok(Box::new(best_detection::BestDetection::new(c.mdtc, names)?)),
        motion: no_motion,
        appearance: no_appearance,
    },
    TrackerEntry {
        name: "sort",
        single_target: false,
        needs_pixels: false,
        build: |c, _, _| Ok(Box::new(sort::Sort::new(c.sort.clone()))),
        motion: no_motion,
        appearance: no_appearance,
    },
    TrackerEntry {
        name: "bytetrack",
        single_target: false,
        needs_pixels: false,
        build: |c, _, s| Ok(Box::new(bytetrack::new(c.bytetrack, s.frame_rate))),
        motion: no_motion,
        appearance: no_appearance,
    },
    TrackerEntry {
        name: "ocsort",
        single_target: false,
        needs_pixels: false,
        build: |c, _, _| Ok(Box::new(ocsort::OcSort::new(c.ocsort.clone()))),
        motion: no_motion,
        appearance: no_appearance,
    },
    TrackerEntry {
        name: "botsort",
        single_target: false,
        needs_pixels: false,
        build: |c, _, s| Ok(Box::new(botsort::new(c.botsort, s.frame_rate))),
        motion: |c| c.botsort.gmc_method,
        appearance: |c| c.botsort.with_reid,
    },
    TrackerEntry {
        name: "oada",
        single_target: false,
        needs_pixels: false,
        build: |c, _, s| Ok(Box::new(oada::new(c.oada, s.frame_rate))),
        motion: |c| c.oada.gmc_method,
        appearance: |c| c.oada.with_reid,
    },
    TrackerEntry {
        name: "strongsort",
        single_target: false,
        needs_pixels: true,
        build: |c, _, _| Ok(Box::new(strongsort::new(c.strongsort))),
        motion: |c| c.strongsort.gmc_method,
        appearance: |_| true,
    },
    TrackerEntry {
        name: "deepsort",
        single_target: false,
        needs_pixels: true,
        build: |c, _, _| Ok(Box::new(deepsort::new(c.deepsort))),
        motion: |c| c.deepsort.gmc_method,
        appearance: |_| true,
    },
];

/// The registry entry of `name`, or the error that lists the known ones.
pub fn entry(name: &str) -> Result<&'static TrackerEntry, TrackerError> {
    #[cfg(test)]
    let extra = test_trackers::REGISTRY;
    #[cfg(not(test))]
    let extra: &[TrackerEntry] = &[];
    REGISTRY
        .iter()
        .chain(extra)
        .find(|e| e.name == name)
        .ok_or_else(|| TrackerError::Unknown(name.to_string()))
}

/// Trackers that exist only in unit-test builds, to drive failure paths of their callers.
#[cfg(test)]
pub mod test_trackers {
    use super::*;

    /// Panics on frames 2 and 4 (a stand-in for a tracker bug); otherwise reports nothing.
    pub const PANICS_ON_2_AND_4: &str = "test_panics_on_2_and_4";

    struct PanicsOn2And4;

    impl Tracker for PanicsOn2And4 {
        fn update(&mut self, ctx: &FrameContext<'_>, _: &[Detection]) -> TrackerOutput {
            assert!(
                ![2, 4].contains(&ctx.index),
                "tracker bug on frame {}",
                ctx.index
            );
            TrackerOutput::Multi(MultiOutput::default())
        }

        fn needs_pixels(&self) -> bool {
            false
        }
    }

    pub const REGISTRY: &[TrackerEntry] = &[TrackerEntry {
        name: PANICS_ON_2_AND_4,
        single_target: false,
        needs_pixels: false,
        build: |_, _, _| Ok(Box::new(PanicsOn2And4)),
        motion: no_motion,
        appearance: no_appearance,
    }];
}

/// The camera-motion compensator the pipeline runs for the tracker `name` (per its config).
pub fn motion_for(
    name: &str,
    config: &TrackerConfigs<'_>,
) -> Result<Box<dyn MotionCompensator>, TrackerError> {
    Ok(crate::motion::build((entry(name)?.motion)(config)))
}

/// The embedder the pipeline runs for the tracker `name` (`appearance.embedder`), if the
/// tracker uses appearance with its config.
pub fn embedder_for(
    name: &str,
    config: &crate::config::Config,
) -> Result<Option<Box<dyn crate::appearance::Embedder>>, TrackerError> {
    if !(entry(name)?.appearance)(&config.trackers()) {
        return Ok(None);
    }
    crate::appearance::build(&config.appearance.embedder, &config.onnx)
        .map(Some)
        .map_err(TrackerError::Config)
}

/// Every tracker name, in registry order.
pub fn names() -> Vec<&'static str> {
    REGISTRY.iter().map(|e| e.name).collect()
}

/// The multi-object trackers that run without pixels, for "use one of these" messages.
pub fn motion_only() -> String {
    REGISTRY
        .iter()
        .filter(|e| !e.needs_pixels && !e.single_target)
        .map(|e| e.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Builds the tracker `name` for one stream of unknown frame rate; see [`build_for_stream`].
pub fn build(
    name: &str,
    config: &TrackerConfigs<'_>,
    class_names: &[String],
) -> Result<Box<dyn Tracker>, TrackerError> {
    build_for_stream(name, config, class_names, &StreamInfo::default())
}

/// Builds the tracker `name` for one stream. `class_names` are the detector's classes, so trackers
/// configured with class names can resolve them to ids; `stream` carries the declared frame rate
/// (ByteTrack-family buffers scale with it).
pub fn build_for_stream(
    name: &str,
    config: &TrackerConfigs<'_>,
    class_names: &[String],
    stream: &StreamInfo,
) -> Result<Box<dyn Tracker>, TrackerError> {
    (entry(name)?.build)(config, class_names, stream)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_registry_builds_every_tracker_it_names() {
        let defaults = crate::config::Config::defaults();
        let config = defaults.trackers();
        let classes = ["drone".to_string(), "bird".to_string()];
        let mut seen = Vec::new();
        for e in REGISTRY {
            assert!(!seen.contains(&e.name), "{} twice", e.name);
            seen.push(e.name);
            let t = build(e.name, &config, &classes).unwrap();
            // The table says what the default-configured tracker does.
            assert_eq!(t.needs_pixels(), e.needs_pixels, "{}", e.name);
        }
        let err = build("deepsort2", &config, &classes)
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("deepsort2") && err.contains("mdtc, best_detection, sort"),
            "{err}"
        );
        assert_eq!(motion_only(), "sort, bytetrack, ocsort, botsort, oada");
    }
}
