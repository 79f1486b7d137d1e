//! `uavtrack soar collect`: the offline data the SOAR policies learn from (see
//! [`crate::soar::collect`]). Each video is decoded once and run through one pipeline per size.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::json;

use super::ConfigArgs;
use super::track::{DetectorArg, detector_for, progress_bar};
use crate::config::Config;
use crate::detect::DetectorSpec;
use crate::eval::antiuav::files::read_labels;
use crate::pipeline::{DetectStage, Pipeline};
use crate::soar::collect::{Recorder, WindowRecord, window_scores};
use crate::soar::state::{FEATURE_NAMES, Observation};
use crate::source::{self, Sequence};
use crate::track::{self, StreamInfo, TrackerOutput};

#[derive(Debug, Args)]
pub struct SoarArgs {
    #[command(subcommand)]
    pub command: SoarCommand,
}

#[derive(Debug, Subcommand)]
pub enum SoarCommand {
    /// Run labelled videos at every size of soar.sizes and write, per window, each size's
    /// Anti-UAV score, compute and state features (JSON lines; training/soar/ learns from them).
    Collect(CollectArgs),
}

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Videos or image folders (or folders containing them).
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub input: Vec<PathBuf>,
    /// Folder with each sequence's NAME.json labels (`exist`, `gt_rect`).
    #[arg(long, value_name = "DIR")]
    pub labels: PathBuf,
    /// Single-target tracker (default: pipeline.tracker).
    #[arg(long)]
    pub tracker: Option<String>,
    /// Detector (default: onnx.model); as `uavtrack track --detector`.
    #[arg(long, value_name = "SPEC")]
    pub detector: Option<String>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output file (JSON lines: a header, then one line per window).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

pub fn run(args: &SoarArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        SoarCommand::Collect(a) => collect(a),
    }
}

fn collect(args: &CollectArgs) -> anyhow::Result<ExitCode> {
    let config = args.config.load()?;
    let tracker = args
        .tracker
        .clone()
        .unwrap_or_else(|| config.pipeline.tracker.clone());
    if !track::entry(&tracker)?.single_target {
        bail!(
            "soar collect scores windows with the Anti-UAV metric: use a single-target tracker (mdtc)"
        );
    }
    let detector: Option<DetectorArg> = args.detector.as_deref().map(str::parse).transpose()?;
    let spec = match &detector {
        Some(DetectorArg::Spec(s)) => Some(s),
        Some(DetectorArg::OwnDetections) | None => None,
    };
    let sequences = source::discover(&args.input)?;
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(&args.out)
            .with_context(|| format!("cannot create {}", args.out.display()))?,
    );
    let header = json!({
        "sizes": config.soar.sizes,
        "window": config.soar.window,
        "score_floor": config.soar.score_floor,
        "tracker": tracker,
        "detector": args.detector.clone().unwrap_or_else(|| config.onnx.model.clone()),
        "features": FEATURE_NAMES,
    });
    writeln!(out, "{header}")?;
    let mut windows = 0;
    for seq in &sequences {
        let records = collect_sequence(seq, &tracker, spec, &config, args)
            .with_context(|| seq.name.clone())?;
        windows += records.len();
        for r in &records {
            writeln!(out, "{}", serde_json::to_string(r)?)?;
        }
        eprintln!("{}: {} windows", seq.name, records.len());
    }
    out.flush()?;
    eprintln!(
        "{windows} windows of {} sequences -> {}",
        sequences.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// One size's pipeline over the sequence and what it produced per frame.
struct SizeRun {
    pipeline: Pipeline,
    observations: Arc<Mutex<Vec<Observation>>>,
    res: Vec<Vec<f64>>,
    gflops: Vec<f64>,
    ms: Vec<f64>,
}

fn collect_sequence(
    seq: &Sequence,
    tracker_name: &str,
    spec: Option<&DetectorSpec>,
    config: &Config,
    args: &CollectArgs,
) -> anyhow::Result<Vec<WindowRecord>> {
    let labels = read_labels(&args.labels.join(format!("{}.json", seq.name)))?;
    let mut frames = source::open_stream(seq, &config.source)?;
    let stream = StreamInfo {
        frame_rate: frames.info().fps,
    };
    let soar = &config.soar;
    let mut runs = Vec::new();
    for size in soar.input_sizes() {
        let detector = detector_for(seq, spec, config)?;
        let tracker = track::build_for_stream(
            tracker_name,
            &config.trackers(),
            detector.class_names(),
            &stream,
        )?;
        let (recorder, observations) = Recorder::new(size, soar.window, soar.score_floor);
        let stage = DetectStage::with_policy(
            detector,
            Box::new(recorder),
            config.detector.history_max_gap_s,
        );
        let motion = track::motion_for(tracker_name, &config.trackers())?;
        runs.push(SizeRun {
            pipeline: Pipeline::new(stage, motion, tracker),
            observations,
            res: Vec::new(),
            gflops: Vec::new(),
            ms: Vec::new(),
        });
    }
    let bar = progress_bar(frames.info().frames, &seq.name);
    for frame in &mut frames {
        let frame = frame?;
        for run in &mut runs {
            let r = run.pipeline.process_stream_frame(&frame)?;
            let TrackerOutput::Single(t) = r.output else {
                bail!("the tracker returned multi-object output");
            };
            run.res
                .push(t.bbox.map_or_else(Vec::new, |b| b.xywh().to_vec()));
            run.gflops.push(r.gflops.unwrap_or(0.0));
            let ms = r.resize_time + r.session_wait + r.detect_time;
            run.ms.push(ms.as_secs_f64() * 1e3);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let w = soar.window as usize;
    let scores: Vec<_> = runs
        .iter()
        .map(|r| window_scores(&r.res, &labels, w))
        .collect();
    let observations: Vec<_> = runs
        .iter()
        .map(|r| r.observations.lock().expect("recorder lock").clone())
        .collect();
    let n = scores
        .iter()
        .map(Vec::len)
        .chain(observations.iter().map(Vec::len))
        .min()
        .unwrap_or(0);
    let sum = |v: &[f64], k: usize| v[k * w..(k + 1) * w].iter().sum::<f64>();
    Ok((0..n)
        .map(|k| WindowRecord {
            video: seq.name.clone(),
            window: k,
            start: k * w,
            frames: w,
            present: scores[0][k].1,
            acc: scores.iter().map(|s| s[k].0).collect(),
            gflops: runs.iter().map(|r| sum(&r.gflops, k)).collect(),
            detector_ms: runs.iter().map(|r| sum(&r.ms, k)).collect(),
            obs: observations.iter().map(|o| o[k]).collect(),
        })
        .collect())
}
