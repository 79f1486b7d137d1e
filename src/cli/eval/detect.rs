//! `uavtrack eval detect`: run a detector over labelled videos or image folders and report
//! per-class AP50 / AP50-95, P/R/F1 at `detector.score_thresh`, and latency.
//!
//! Labels (searched recursively under `--labels`):
//! - the `ir-drone` layout: `NAME.json` per sequence with `objects[t]` = `[{id, cls, box}]`
//!   (frame t 0-based, box `[x, y, w, h]` in pixels); frames past the labelled ones are ignored;
//! - YOLO: `STEM.txt` per image (`class cx cy w h`, normalised to the image size; an empty or
//!   missing file = no object), with `--class-map ID=NAME` naming the ids (default: the
//!   detector's class order).
//!
//! Label class names match detector classes case-insensitively; a label class the detector does
//! not have is still scored (AP 0: it can never be found) and reported with a warning.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Args;
use serde::Deserialize;

use crate::cli::ConfigArgs;
use crate::cli::track::progress_bar;
use crate::core::{BBox, ClassId, InputSize};
use crate::deblur::{DeblurStats, Deblurrer};
use crate::detect::{self, DetectorSpec};
use crate::eval::detection::{ClassMetrics, DetectionEvaluator, GroundTruth, median_p95};
use crate::pipeline::DetectStage;
use crate::source::{self, Sequence};

#[derive(Debug, Args)]
pub struct DetectEvalArgs {
    /// Videos, image folders, single images, or folders containing them.
    #[arg(long, required = true, num_args = 1.., value_name = "PATH")]
    pub input: Vec<PathBuf>,
    /// Labels: NAME.json per sequence (ir-drone `objects`) or YOLO STEM.txt per image.
    #[arg(long, value_name = "DIR")]
    pub labels: PathBuf,
    /// Detector: auto (onnx.model for grey frames, onnx.colour_model for colour ones; the
    /// default), models/NAME.onnx, a model NAME, or replay:DIR.
    #[arg(long, value_name = "SPEC")]
    pub detector: Option<DetectorSpec>,
    /// Detector input size (default: detector.input_size, "native" = the model's own).
    #[arg(long, value_name = "WxH")]
    pub size: Option<InputSize>,
    /// Names of YOLO label ids, e.g. --class-map 0=drone,1=bird (default: detector class order).
    #[arg(long = "class-map", value_name = "ID=NAME", value_delimiter = ',')]
    pub class_map: Vec<String>,
    /// Detect in every frame alone, without the frames before it (a temporal detector's
    /// still-image mode), also in videos.
    #[arg(long)]
    pub stills: bool,
    /// Print only the scores as JSON (undefined values as null).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub config: ConfigArgs,
}

#[derive(Deserialize)]
struct JsonLabels {
    objects: Vec<Vec<JsonObject>>,
}

#[derive(Deserialize)]
struct JsonObject {
    cls: String,
    #[serde(rename = "box")]
    bbox: [f64; 4],
}

/// Label files under `--labels`, by file stem.
#[derive(Default)]
struct LabelIndex {
    json: HashMap<String, Vec<PathBuf>>,
    txt: HashMap<String, Vec<PathBuf>>,
}

impl LabelIndex {
    fn scan(dir: &Path) -> anyhow::Result<Self> {
        let mut index = Self::default();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            let entries =
                std::fs::read_dir(&d).with_context(|| format!("cannot read {}", d.display()))?;
            for entry in entries {
                let path = entry?.path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                let (Some(stem), Some(ext)) = (path.file_stem(), path.extension()) else {
                    continue;
                };
                let stem = stem.to_string_lossy().into_owned();
                match ext.to_string_lossy().to_ascii_lowercase().as_str() {
                    "json" => index.json.entry(stem).or_default().push(path),
                    "txt" => index.txt.entry(stem).or_default().push(path),
                    _ => {}
                }
            }
        }
        Ok(index)
    }

    /// The one file named `stem`; with several, the one whose parent folder is named like
    /// `like`'s (YOLO's `images/val/x.jpg` <-> `labels/val/x.txt`).
    fn pick<'a>(
        files: Option<&'a Vec<PathBuf>>,
        like: Option<&Path>,
    ) -> anyhow::Result<Option<&'a PathBuf>> {
        let Some(files) = files else {
            return Ok(None);
        };
        if files.len() == 1 {
            return Ok(files.first());
        }
        let parent = |p: &Path| p.parent().and_then(|q| q.file_name()).map(|n| n.to_owned());
        let want = like.and_then(parent);
        let same: Vec<&PathBuf> = files
            .iter()
            .filter(|f| want.is_some() && parent(f) == want)
            .collect();
        match same.as_slice() {
            [one] => Ok(Some(one)),
            _ => bail!(
                "several label files could be meant: {}",
                files
                    .iter()
                    .map(|f| f.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

/// Class names of the evaluation: the detector's, then label classes it does not have.
struct Classes {
    names: Vec<String>,
    known: usize,
}

impl Classes {
    fn id(&mut self, name: &str) -> ClassId {
        if let Some(i) = self.names.iter().position(|n| n.eq_ignore_ascii_case(name)) {
            return i as ClassId;
        }
        self.names.push(name.to_string());
        (self.names.len() - 1) as ClassId
    }
}

/// Where one sequence's labels come from.
enum SequenceLabels {
    Json(Vec<Vec<JsonObject>>),
    /// Per frame: the YOLO file, if any.
    Yolo(Vec<Option<PathBuf>>),
}

fn sequence_labels(seq: &Sequence, index: &LabelIndex) -> anyhow::Result<SequenceLabels> {
    if let Some(path) = LabelIndex::pick(index.json.get(&seq.name), None)? {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let labels: JsonLabels = serde_json::from_str(&text)
            .with_context(|| format!("{}: not an ir-drone label file", path.display()))?;
        return Ok(SequenceLabels::Json(labels.objects));
    }
    if let Some(files) = source::image_files(seq)? {
        let mut per_frame = Vec::with_capacity(files.len());
        for f in &files {
            let stem = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            per_frame.push(LabelIndex::pick(index.txt.get(&stem), Some(f))?.cloned());
        }
        if per_frame.iter().any(Option::is_some) {
            return Ok(SequenceLabels::Yolo(per_frame));
        }
    }
    bail!(
        "no labels for sequence `{}` (looked for {}.json and, for images, per-image .txt files)",
        seq.name,
        seq.name
    )
}

/// Parses one YOLO label file against an image of `width` x `height`.
fn yolo_objects(
    path: &Path,
    width: u32,
    height: u32,
    id_names: &HashMap<u32, String>,
    classes: &mut Classes,
) -> anyhow::Result<Vec<GroundTruth>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let bad = || {
            format!(
                "{} line {}: expected `class cx cy w h`",
                path.display(),
                n + 1
            )
        };
        if fields.len() < 5 {
            bail!(bad());
        }
        let id: u32 = fields[0].parse().with_context(bad)?;
        let v: Vec<f64> = fields[1..5]
            .iter()
            .map(|f| f.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .with_context(bad)?;
        let name = match id_names.get(&id) {
            Some(name) => name.clone(),
            None if (id as usize) < classes.known => classes.names[id as usize].clone(),
            None => bail!(
                "{} line {}: class id {id} has no name (the detector has {} classes; use \
                 --class-map {id}=NAME)",
                path.display(),
                n + 1,
                classes.known
            ),
        };
        let (w, h) = (width as f64, height as f64);
        out.push(GroundTruth {
            bbox: BBox::from_cxcywh(v[0] * w, v[1] * h, v[2] * w, v[3] * h),
            class: classes.id(&name),
        });
    }
    Ok(out)
}

fn parse_class_map(items: &[String]) -> anyhow::Result<HashMap<u32, String>> {
    items
        .iter()
        .map(|item| {
            let (id, name) = item
                .split_once('=')
                .filter(|(_, n)| !n.trim().is_empty())
                .with_context(|| format!("--class-map `{item}` is not ID=NAME (e.g. 0=drone)"))?;
            let id = id
                .trim()
                .parse::<u32>()
                .with_context(|| format!("--class-map `{item}`: `{id}` is not a class id"))?;
            Ok((id, name.trim().to_string()))
        })
        .collect()
}

pub fn run(args: &DetectEvalArgs) -> anyhow::Result<ExitCode> {
    let config = args.config.load()?;
    let spec = DetectorSpec::or_default(args.detector.as_ref(), &config)?;
    let size = args.size.or(config.input_size());
    let id_names = parse_class_map(&args.class_map)?;
    let index = LabelIndex::scan(&args.labels)?;
    let sequences = source::discover(&args.input)?;
    let mut evaluator = DetectionEvaluator::new(0);
    let mut classes: Option<Classes> = None;
    let mut times = Vec::new();
    let mut deblur: Option<DeblurStats> = None;
    for seq in &sequences {
        let labels = sequence_labels(seq, &index)?;
        let detector = detect::build(&spec, &seq.name, &config)?;
        let classes = classes.get_or_insert_with(|| Classes {
            names: detector.class_names().to_vec(),
            known: detector.class_names().len(),
        });
        let mut frames = source::open(seq, &config.source)?;
        let mut stage = DetectStage::new(detector, size, config.detector.history_max_gap_s)
            .with_stills(frames.info().stills || args.stills)
            .with_deblur(Deblurrer::from_config(&config.deblur));
        let bar = progress_bar(frames.info().frames, &seq.name);
        for frame in &mut frames {
            let frame = frame.with_context(|| seq.name.clone())?;
            let t = frame.index as usize;
            let truth: Vec<GroundTruth> = match &labels {
                // Frames past the labelled ones (videos run 1-2 frames long) are not scored.
                SequenceLabels::Json(objects) => match objects.get(t) {
                    Some(objs) => objs
                        .iter()
                        .map(|o| GroundTruth {
                            bbox: BBox::from_xywh(o.bbox[0], o.bbox[1], o.bbox[2], o.bbox[3]),
                            class: classes.id(&o.cls),
                        })
                        .collect(),
                    None => break,
                },
                SequenceLabels::Yolo(files) => match files.get(t).cloned().flatten() {
                    Some(path) => {
                        yolo_objects(&path, frame.width(), frame.height(), &id_names, classes)?
                    }
                    None => Vec::new(),
                },
            };
            let out = stage
                .detect(&frame)
                .with_context(|| format!("{}: frame {}", seq.name, t + 1))?;
            times.push(out.elapsed.as_secs_f64() * 1e3);
            evaluator.add_frame(&truth, &out.detections);
            bar.inc(1);
        }
        bar.finish_and_clear();
        if let Some(s) = stage.deblur_stats() {
            *deblur.get_or_insert_with(DeblurStats::default) += s;
        }
    }
    let Some(classes) = classes else {
        bail!("no sequences");
    };
    let metrics = evaluator.finish(config.detector.score_thresh);
    for (i, name) in classes.names.iter().enumerate().skip(classes.known) {
        let gt = metrics.get(i).map_or(0, |m| m.gt);
        eprintln!(
            "warning: label class `{name}` ({gt} objects) is not a class of the detector \
             ({}...): scored as never found",
            classes.names[..classes.known.min(4)].join(", ")
        );
    }
    let rows: Vec<(&str, &ClassMetrics)> = classes
        .names
        .iter()
        .zip(&metrics)
        .filter(|(_, m)| m.gt > 0 || m.detections > 0)
        .map(|(n, m)| (n.as_str(), m))
        .collect();
    let (median, p95) = median_p95(&times).unwrap_or_default();
    if args.json {
        let classes: serde_json::Map<String, serde_json::Value> = rows
            .iter()
            .map(|(n, m)| Ok((n.to_string(), serde_json::to_value(m)?)))
            .collect::<Result<_, serde_json::Error>>()?;
        let mut report = serde_json::json!({
            "classes": classes,
            "latency_ms": {"median": median, "p95": p95},
            "frames": times.len(),
        });
        if let Some(d) = deblur {
            report["deblur"] = serde_json::to_value(d)?;
        }
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!(
            "{}",
            render_table(
                &rows,
                config.detector.score_thresh,
                times.len(),
                median,
                p95
            )
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn render_table(
    rows: &[(&str, &ClassMetrics)],
    thresh: f32,
    frames: usize,
    median: f64,
    p95: f64,
) -> String {
    let f = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.4}"));
    let name_w = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(5).max(5);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<name_w$}  {:>6}  {:>6}  {:>7}  {:>7}  {:>7}  {:>7}  {:>7}  {:>7}  {:>6}  {:>7}",
        "class", "gt", "dets", "AP50", "AP50-95", "prec", "recall", "f1", "mIoU", "FP", "FP/100f"
    );
    for (name, m) in rows {
        let per_100 = 100.0 * m.false_positives as f64 / frames.max(1) as f64;
        let _ = writeln!(
            out,
            "{name:<name_w$}  {:>6}  {:>6}  {:>7}  {:>7}  {:>7}  {:>7}  {:>7}  {:>7}  {:>6}  {:>7.2}",
            m.gt,
            m.detections,
            f(m.ap50),
            f(m.ap50_95),
            f(m.precision),
            f(m.recall),
            f(m.f1),
            f(m.mean_iou),
            m.false_positives,
            per_100
        );
    }
    let _ = writeln!(
        out,
        "{frames} frames; precision/recall/F1, mean IoU of the matches and false positives (FP, \
         per 100 frames) at score >= {thresh}, IoU 0.5; detector latency {median:.2} ms median, \
         {p95:.2} ms p95"
    );
    out
}
