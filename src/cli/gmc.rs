//! `uavtrack gmc`: the camera motion between two images, as the pipeline would estimate it, to
//! check any pair of frames (and the estimator against OpenCV: benchmarks/gmc_parity.py); or
//! between every pair of consecutive frames of a video (`--video`, one JSON line per frame:
//! benchmarks/gmc_slew.py).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;

use crate::config::Config;
use crate::core::Frame;
use crate::motion::{self, GmcMethod, MotionCompensator};
use crate::source::{self, ImageSource};

#[derive(Debug, Args)]
pub struct GmcArgs {
    /// The estimator (`gmc_method`).
    #[arg(long, value_enum, default_value = "ecc")]
    pub method: GmcMethod,
    /// The previous frame (an image file).
    #[arg(required_unless_present = "video")]
    pub prev: Option<PathBuf>,
    /// The current frame (same size).
    #[arg(required_unless_present = "video")]
    pub curr: Option<PathBuf>,
    /// Every consecutive pair of this video (or image folder) instead, as JSON lines.
    #[arg(long, conflicts_with_all = ["prev", "curr"])]
    pub video: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn load(path: &Path) -> anyhow::Result<Frame> {
    ImageSource::single(path)?
        .next()
        .context("no frame")?
        .with_context(|| format!("reading {}", path.display()))
}

/// The estimate for `frame` after the previous one, timed.
fn step(
    estimator: &mut dyn MotionCompensator,
    frame: &Frame,
) -> (Option<motion::Affine>, Option<&'static str>, f64) {
    let start = Instant::now();
    let warp = estimator.estimate(Some(frame), &[]);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    (warp, estimator.last_rejection(), ms)
}

fn run_video(args: &GmcArgs, video: &Path) -> anyhow::Result<ExitCode> {
    let seqs = source::discover(&[video.to_path_buf()])?;
    let [seq] = seqs.as_slice() else {
        bail!("{} is not one video or image folder", video.display());
    };
    let frames = source::open(seq, &Config::defaults().source)?;
    let mut estimator = motion::build(args.method);
    let mut stdout = std::io::stdout().lock();
    for (index, frame) in frames.enumerate() {
        let frame = frame?;
        let (warp, rejected, ms) = step(estimator.as_mut(), &frame);
        let out =
            serde_json::json!({ "frame": index, "warp": warp, "rejected": rejected, "ms": ms });
        // A reader that stops early (`| head`) ends the run, not as an error.
        match writeln!(stdout, "{out}") {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => break,
            other => other?,
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: &GmcArgs) -> anyhow::Result<ExitCode> {
    if let Some(video) = &args.video {
        return run_video(args, video);
    }
    let (Some(prev), Some(curr)) = (&args.prev, &args.curr) else {
        bail!("give two images, or --video");
    };
    let (prev, curr) = (load(prev)?, load(curr)?);
    let mut estimator = motion::build(args.method);
    estimator.estimate(Some(&prev), &[]);
    let (warp, rejected, ms) = step(estimator.as_mut(), &curr);
    if args.json {
        let out = serde_json::json!({
            "method": args.method,
            "warp": warp,
            "rejected": rejected,
            "ms": ms,
        });
        println!("{out}");
    } else {
        match warp {
            Some(m) => println!(
                "[[{:.6}, {:.6}, {:.3}], [{:.6}, {:.6}, {:.3}]]  ({ms:.2} ms)",
                m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2]
            ),
            None => println!(
                "identity ({}; {ms:.2} ms)",
                rejected.unwrap_or("the method estimates no motion")
            ),
        }
    }
    Ok(ExitCode::SUCCESS)
}
