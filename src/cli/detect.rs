//! `uavtrack detect`: raw detections of every sequence in the replay format, computed once and
//! replayed into any tracker with `--detector replay:DIR`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;

use super::ConfigArgs;
use super::track::progress_bar;
use crate::config::Config;
use crate::core::InputSize;
use crate::deblur::Deblurrer;
use crate::detect::replay::CLASSES_FILE;
use crate::detect::{self, DetectorSpec};
use crate::eval::detection::median_p95;
use crate::pipeline::DetectStage;
use crate::source::{self, Sequence};

#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Videos, image folders, single images, or folders containing them.
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub input: Vec<PathBuf>,
    /// Detector: auto (onnx.model for grey frames, onnx.colour_model for colour ones; the
    /// default), models/NAME.onnx, a model NAME, or replay:DIR.
    #[arg(long, value_name = "SPEC")]
    pub detector: Option<DetectorSpec>,
    /// Detector input size (default: detector.input_size, "native" = the model's own).
    #[arg(long, value_name = "WxH")]
    pub size: Option<InputSize>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Output folder: NAME.txt per sequence (NAME.frames.txt for images), classes.txt,
    /// summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `summary.json` entry of one sequence.
#[derive(Debug, Serialize)]
struct SequenceSummary {
    frames: u64,
    detections: usize,
    seconds: f64,
    input_size: Option<String>,
    detector_ms_mean: f64,
    detector_ms_median: f64,
    detector_ms_p95: f64,
}

pub fn run(args: &DetectArgs) -> anyhow::Result<ExitCode> {
    let config = args.config.load()?;
    let spec = DetectorSpec::or_default(args.detector.as_ref(), &config)?;
    let size = args.size.or(config.input_size());
    let sequences = source::discover(&args.input)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut summary = serde_json::Map::new();
    let mut failed = Vec::new();
    let mut classes: Option<Vec<String>> = None;
    for seq in &sequences {
        match detect_sequence(seq, &spec, size, &config, &args.out) {
            Ok((s, names)) => {
                eprintln!(
                    "{}: {} frames, {} detections ({:.2} ms median, {:.2} ms p95 per frame)",
                    seq.name, s.frames, s.detections, s.detector_ms_median, s.detector_ms_p95
                );
                summary.insert(seq.name.clone(), serde_json::to_value(s)?);
                classes.get_or_insert(names);
            }
            Err(err) => {
                eprintln!("{}: FAILED: {err:#}", seq.name);
                failed.push(seq.name.clone());
            }
        }
    }
    if let Some(names) = classes {
        // Class ids in NAME.txt index this file; the replay detector reads it.
        let path = args.out.join(CLASSES_FILE);
        std::fs::write(&path, names.join("\n") + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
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

fn detect_sequence(
    seq: &Sequence,
    spec: &DetectorSpec,
    size: Option<InputSize>,
    config: &Config,
    out: &Path,
) -> anyhow::Result<(SequenceSummary, Vec<String>)> {
    let detector = detect::build(spec, &seq.name, config)?;
    let files = source::image_files(seq)?;
    let mut frames = source::open(seq, &config.source)?;
    let mut stage = DetectStage::new(detector, size, config.detector.history_max_gap_s)
        .with_stills(frames.info().stills)
        .with_deblur(Deblurrer::from_config(&config.deblur));
    let bar = progress_bar(frames.info().frames, &seq.name);
    let mut text = String::new();
    let (mut n, mut count) = (0u64, 0usize);
    let mut times = Vec::new();
    let mut used_size = None;
    let start = Instant::now();
    for frame in &mut frames {
        let frame = frame?;
        let result = stage
            .detect(&frame)
            .with_context(|| format!("frame {}", frame.index + 1))?;
        times.push(result.elapsed.as_secs_f64() * 1e3);
        used_size = used_size.or(result.input_size);
        for d in &result.detections {
            let [x, y, w, h] = d.bbox.xywh();
            let _ = writeln!(
                text,
                "{},-1,{x:.2},{y:.2},{w:.2},{h:.2},{:.5},{}",
                frame.index + 1,
                d.score,
                d.class
            );
        }
        count += result.detections.len();
        n += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    if n == 0 {
        bail!("{}: no frames", seq.path().display());
    }
    let path = out.join(format!("{}.txt", seq.name));
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    if let Some(files) = files {
        let names: Vec<String> = files
            .iter()
            .map(|f| {
                f.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default()
            })
            .collect();
        let path = out.join(format!("{}.frames.txt", seq.name));
        std::fs::write(&path, names.join("\n") + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let (median, p95) = median_p95(&times).unwrap_or_default();
    Ok((
        SequenceSummary {
            frames: n,
            detections: count,
            seconds: start.elapsed().as_secs_f64(),
            input_size: used_size.map(|s| s.to_string()),
            detector_ms_mean: times.iter().sum::<f64>() / n as f64,
            detector_ms_median: median,
            detector_ms_p95: p95,
        },
        stage.detector().class_names().to_vec(),
    ))
}
