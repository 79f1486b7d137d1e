//! `uavtrack deblur`: Richardson-Lucy restoration of one grey image by a given linear motion
//! blur, the pipeline's classical deblurring, to look at a restoration and to check it against
//! a reference (benchmarks/deblur_parity.py).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;

use crate::deblur::richardson_lucy::{MotionPsf, deconvolve};
use crate::source::ImageSource;

#[derive(Debug, Args)]
pub struct DeblurArgs {
    /// The blurred image (grey; colour is converted to its luma).
    pub input: PathBuf,
    /// The restored image: `.png` (8-bit, rounded and clipped) or `.f32` (raw little-endian
    /// 32-bit floats, row by row, the values before rounding).
    pub output: PathBuf,
    /// The camera's displacement during the exposure, `DX,DY` in pixels.
    #[arg(long, value_parser = parse_motion, allow_hyphen_values = true)]
    pub motion: (f64, f64),
    /// Richardson-Lucy iterations.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=200))]
    pub iterations: u32,
}

fn parse_motion(s: &str) -> Result<(f64, f64), String> {
    let parse = |v: &str| v.trim().parse::<f64>().ok().filter(|v| v.abs() <= 100.0);
    match s.split_once(',').map(|(x, y)| (parse(x), parse(y))) {
        Some((Some(x), Some(y))) => Ok((x, y)),
        _ => Err(format!("`{s}` is not DX,DY with |DX|, |DY| <= 100 px")),
    }
}

fn write(path: &Path, plane: &[f32], w: u32, h: u32) -> anyhow::Result<()> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("f32") => {
            let bytes: Vec<u8> = plane.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(path, bytes)?;
        }
        Some("png") => {
            let px = plane
                .iter()
                .map(|v| v.round().clamp(0.0, 255.0) as u8)
                .collect();
            image::GrayImage::from_raw(w, h, px)
                .context("image size")?
                .save(path)?;
        }
        _ => bail!("the output must end in .png or .f32"),
    }
    Ok(())
}

pub fn run(args: &DeblurArgs) -> anyhow::Result<ExitCode> {
    let frame = ImageSource::single(&args.input)?
        .next()
        .context("no frame")?
        .with_context(|| format!("reading {}", args.input.display()))?;
    let (w, h) = (frame.width(), frame.height());
    let gray = frame.gray();
    let mut plane = vec![0f32; (w * h) as usize];
    for (y, row) in plane.chunks_exact_mut(w as usize).enumerate() {
        gray.row_into(y as u32, row);
    }
    let start = Instant::now();
    let psf = MotionPsf::linear(args.motion.0, args.motion.1);
    deconvolve(
        &mut plane,
        w as usize,
        h as usize,
        &psf,
        args.iterations as usize,
    );
    let ms = start.elapsed().as_secs_f64() * 1e3;
    write(&args.output, &plane, w, h)?;
    println!(
        "{}",
        serde_json::json!({ "width": w, "height": h, "taps": psf.taps().len(), "ms": ms })
    );
    Ok(ExitCode::SUCCESS)
}
