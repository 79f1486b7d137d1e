//! `uavtrack track`: run the pipeline over sequences and write one result file per sequence:
//! `NAME.json` (Anti-UAV format) for single-target trackers, `NAME.txt` (MOTChallenge) for
//! multi-object ones.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::ConfigArgs;
use crate::config::Config;
use crate::detect::{self, DetectError, Detector, DetectorSpec, replay::ReplayDetector};
use crate::eval::antiuav::files::{prediction_path, write_predictions};
use crate::eval::detection::quantiles;
use crate::eval::mot::format::{MotRow, write_mot_file};
use crate::pipeline::{DetectStage, Pipeline};
use crate::source::{self, Sequence};
use crate::track::{self, StreamInfo, TargetResult, TrackerOutput};

/// A `--detector` value: a detector spec, or `replay:` alone for each MOTChallenge folder's own
/// `det/det.txt` (the same as leaving `--detector` out).
#[derive(Debug, Clone, PartialEq)]
pub enum DetectorArg {
    Spec(DetectorSpec),
    OwnDetections,
}

impl std::str::FromStr for DetectorArg {
    type Err = DetectError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "replay:" {
            return Ok(Self::OwnDetections);
        }
        s.parse().map(Self::Spec)
    }
}

#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Videos, image folders, single images, or folders containing them.
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub input: Vec<PathBuf>,
    /// Tracker name (default: pipeline.tracker from the config).
    #[arg(long)]
    pub tracker: Option<String>,
    /// Detector: replay:DIR reads DIR/NAME.txt or DIR/NAME/det/det.txt; models/NAME.onnx or a
    /// model NAME runs an ONNX model (see models/README.md). May be left out (or given as
    /// `replay:`) for MOTChallenge sequence folders: each uses its own det/det.txt.
    #[arg(long, value_name = "SPEC")]
    pub detector: Option<DetectorArg>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output folder: per sequence NAME.json (single-target trackers) or NAME.txt (multi-object
    /// trackers, MOTChallenge format), and summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `summary.json` entry of one sequence.
#[derive(Debug, Serialize)]
struct SequenceSummary {
    frames: u64,
    seconds: f64,
    fps: f64,
    detector_ms_mean: f64,
    /// Detector compute over the sequence (when the model card gives `gflops`).
    #[serde(skip_serializing_if = "Option::is_none")]
    detector_gflops: Option<f64>,
    /// Frames the detector ran at each input size ("WxH"; the resolution policy's choices).
    frames_at_size: BTreeMap<String, u64>,
    tracker_us_mean: f64,
    tracker_us_p99: f64,
}

pub fn run(args: &TrackArgs) -> anyhow::Result<ExitCode> {
    let config = args.config.load()?;
    let tracker = args
        .tracker
        .clone()
        .unwrap_or_else(|| config.pipeline.tracker.clone());
    track::entry(&tracker)?;
    let sequences = source::discover(&args.input)?;
    let spec = match &args.detector {
        Some(DetectorArg::Spec(spec)) => Some(spec),
        Some(DetectorArg::OwnDetections) | None => None,
    };
    if spec.is_none() && config.onnx.model.is_empty() {
        let without: Vec<&str> = sequences
            .iter()
            .filter(|s| s.own_detections().is_none())
            .map(|s| s.name.as_str())
            .collect();
        if !without.is_empty() {
            bail!(
                "--detector is required for {} (onnx.model is empty): only MOTChallenge sequence \
                 folders (seqinfo.ini with det/det.txt) bring their own detections",
                without.join(", ")
            );
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut summary = serde_json::Map::new();
    let mut failed = Vec::new();
    for seq in &sequences {
        match track_sequence(seq, &tracker, spec, &config, &args.out) {
            Ok(s) => {
                eprintln!(
                    "{}: {} frames in {:.2} s ({:.0} fps; detector {:.2} ms, tracker {:.1} us per frame)",
                    seq.name, s.frames, s.seconds, s.fps, s.detector_ms_mean, s.tracker_us_mean
                );
                summary.insert(seq.name.clone(), serde_json::to_value(s)?);
            }
            Err(err) => {
                eprintln!("{}: FAILED: {err:#}", seq.name);
                failed.push(seq.name.clone());
            }
        }
    }
    let path = args.out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    if failed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "{} of {} sequences failed: {}",
            failed.len(),
            sequences.len(),
            failed.join(", ")
        );
        Ok(ExitCode::FAILURE)
    }
}

/// What a sequence's frames produced: single-target records or MOT rows.
enum Collected {
    None,
    Single {
        res: Vec<Option<[f64; 4]>>,
        states: String,
    },
    Multi(Vec<MotRow>),
}

/// The sequence's detector: `spec`, else its own `det/det.txt`, else `onnx.model`.
pub(crate) fn detector_for(
    seq: &Sequence,
    spec: Option<&DetectorSpec>,
    config: &Config,
) -> anyhow::Result<Box<dyn Detector>> {
    Ok(match (spec, seq.own_detections()) {
        (Some(spec), _) => detect::build(spec, &seq.name, config)?,
        (None, Some(path)) => Box::new(ReplayDetector::open_file(
            &path,
            config.detector.replay_class_names.clone(),
        )?),
        (None, None) => detect::build(&DetectorSpec::or_default(None, config)?, &seq.name, config)?,
    })
}

fn track_sequence(
    seq: &Sequence,
    tracker_name: &str,
    spec: Option<&DetectorSpec>,
    config: &Config,
    out: &Path,
) -> anyhow::Result<SequenceSummary> {
    let detector = detector_for(seq, spec, config)?;
    let mut frames = source::open_stream(seq, &config.source)?;
    let stream = StreamInfo {
        frame_rate: frames.info().fps,
    };
    let tracker = track::build_for_stream(
        tracker_name,
        &config.trackers(),
        detector.class_names(),
        &stream,
    )?;
    if tracker.needs_pixels() && !frames.has_pixels() {
        bail!(
            "tracker `{tracker_name}` needs pixels, but {} has no images (a detections-only \
             MOTChallenge sequence); use a motion-only tracker: {}",
            seq.path().display(),
            track::motion_only()
        );
    }
    let stage = DetectStage::from_config(detector, config)?.with_stills(frames.info().stills);
    let motion = track::motion_for(tracker_name, &config.trackers())?;
    let mut pipeline = Pipeline::new(stage, motion, tracker);
    if let Some(embedder) = track::embedder_for(tracker_name, config)? {
        pipeline = pipeline.with_embedder(embedder);
    }
    let bar = progress_bar(frames.info().frames, &seq.name);
    let mut collected = Collected::None;
    let mut n = 0u64;
    let (mut detect_time, mut track_time) = (Duration::ZERO, Duration::ZERO);
    let mut gflops: Option<f64> = None;
    let mut frames_at_size = BTreeMap::new();
    // Per-frame tracker times for the p99; one f64 per frame of a file, so bounded by its length.
    let mut track_us = Vec::new();
    let start = Instant::now();
    for frame in &mut frames {
        let frame = frame?;
        let result = pipeline.process_stream_frame(&frame)?;
        detect_time += result.detect_time;
        track_time += result.track_time;
        track_us.push(result.track_time.as_secs_f64() * 1e6);
        if let Some(g) = result.gflops {
            *gflops.get_or_insert(0.0) += g;
        }
        if let Some(size) = result.input_size {
            *frames_at_size.entry(size.to_string()).or_insert(0) += 1;
        }
        n += 1;
        collect(&mut collected, result.index, result.output)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    match collected {
        Collected::None => bail!("{}: no frames", seq.path().display()),
        Collected::Single { res, states } => {
            write_predictions(&prediction_path(out, &seq.name), &res)?;
            let path = out.join(format!("{}.states.jsonl", seq.name));
            std::fs::write(&path, states)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        Collected::Multi(rows) => {
            write_mot_file(&out.join(format!("{}.txt", seq.name)), &rows)?;
        }
    }
    Ok(SequenceSummary {
        frames: n,
        seconds,
        fps: n as f64 / seconds.max(1e-9),
        detector_ms_mean: detect_time.as_secs_f64() * 1e3 / n as f64,
        detector_gflops: gflops,
        frames_at_size,
        tracker_us_mean: track_time.as_secs_f64() * 1e6 / n as f64,
        tracker_us_p99: quantiles(&track_us, &[0.99]).map_or(0.0, |q| q[0]),
    })
}

/// Adds one frame's output to what the sequence has produced so far.
fn collect(collected: &mut Collected, index: u64, output: TrackerOutput) -> anyhow::Result<()> {
    match (collected, output) {
        (c @ Collected::None, TrackerOutput::Single(t)) => {
            *c = Collected::Single {
                res: vec![t.bbox.map(|b| b.xywh())],
                states: state_line(index, &t)?,
            };
        }
        (Collected::Single { res, states }, TrackerOutput::Single(t)) => {
            res.push(t.bbox.map(|b| b.xywh()));
            states.push_str(&state_line(index, &t)?);
        }
        (c @ Collected::None, TrackerOutput::Multi(m)) => {
            *c = Collected::Multi(Vec::new());
            collect(c, index, TrackerOutput::Multi(m))?;
        }
        (Collected::Multi(rows), TrackerOutput::Multi(m)) => {
            let frame = u32::try_from(index + 1).context("frame number beyond MOT's range")?;
            rows.extend(
                m.tracks
                    .iter()
                    .map(|t| MotRow::new(frame, t.id as i64, t.bbox, score_f64(t.score))),
            );
        }
        _ => bail!("the tracker mixed single-target and multi-object outputs"),
    }
    Ok(())
}

/// A score as the f64 with the f32's shortest decimal text (0.9 stays 0.9, not 0.899999976).
fn score_f64(score: f32) -> f64 {
    score.to_string().parse().unwrap_or(score as f64)
}

/// One line of `NAME.states.jsonl`: the frame's full single-target record.
fn state_line(index: u64, target: &TargetResult) -> anyhow::Result<String> {
    #[derive(Serialize)]
    struct Line<'a> {
        frame: u64,
        #[serde(flatten)]
        target: &'a TargetResult,
    }
    Ok(serde_json::to_string(&Line {
        frame: index,
        target,
    })? + "\n")
}

/// A bar on a terminal; hidden (indicatif's default) when stderr is not one.
pub(crate) fn progress_bar(len: Option<u64>, name: &str) -> ProgressBar {
    let bar = ProgressBar::new(len.unwrap_or(0));
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames {per_sec}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(name.to_string());
    bar
}
