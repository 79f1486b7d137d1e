//! `uavtrack gmc`: the camera motion between two images, as the pipeline would estimate it, to
//! check any pair of frames (and the estimator against OpenCV: benchmarks/gmc_parity.py).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use crate::core::Frame;
use crate::motion::{self, GmcMethod};
use crate::source::ImageSource;

#[derive(Debug, Args)]
pub struct GmcArgs {
    /// The estimator (`gmc_method`).
    #[arg(long, value_enum, default_value = "ecc")]
    pub method: GmcMethod,
    /// The previous frame (an image file).
    pub prev: PathBuf,
    /// The current frame (same size).
    pub curr: PathBuf,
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

pub fn run(args: &GmcArgs) -> anyhow::Result<ExitCode> {
    let (prev, curr) = (load(&args.prev)?, load(&args.curr)?);
    let mut estimator = motion::build(args.method);
    estimator.estimate(Some(&prev), &[]);
    let start = Instant::now();
    let warp = estimator.estimate(Some(&curr), &[]);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let rejected = estimator.last_rejection();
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
