//! `uavtrack deblur` on a generated image blurred by a known horizontal motion: the restoration
//! is closer to the sharp image than the blurred one, in both output formats; bad arguments are
//! refused.

use std::path::Path;
use std::process::{Command, Output};

use uavtrack::deblur::richardson_lucy::MotionPsf;

const W: usize = 96;
const H: usize = 32;

/// Bright bars 3 px wide every 12 px on a dark ground, the vertical ones blurred by `psf`.
fn bars() -> Vec<f32> {
    (0..W * H)
        .map(|i| if (i % W) % 12 < 3 { 200.0 } else { 40.0 })
        .collect()
}

fn deblur(input: &Path, output: &Path, motion: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .arg("deblur")
        .arg(input)
        .arg(output)
        .args(["--motion", motion, "--iterations", "20"])
        .output()
        .unwrap()
}

fn rms(a: &[f32], b: &[f32]) -> f32 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f32>() / a.len() as f32).sqrt()
}

#[test]
fn deblur_restores_a_known_motion_blur() {
    let dir = tempfile::tempdir().unwrap();
    let sharp = bars();
    let mut blurred = vec![0.0; W * H];
    MotionPsf::linear(7.0, 0.0).convolve(&sharp, W, H, false, &mut blurred);
    let input = dir.path().join("blurred.png");
    let px = blurred.iter().map(|v| v.round() as u8).collect();
    image::GrayImage::from_raw(W as u32, H as u32, px)
        .unwrap()
        .save(&input)
        .unwrap();
    let raw = dir.path().join("restored.f32");
    let out = deblur(&input, &raw, "7,0");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (summary["width"].as_u64(), summary["height"].as_u64()),
        (Some(W as u64), Some(H as u64))
    );
    let restored: Vec<f32> = std::fs::read(&raw)
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(restored.len(), W * H);
    let (before, after) = (rms(&blurred, &sharp), rms(&restored, &sharp));
    assert!(
        after < 0.6 * before,
        "rms {before} blurred, {after} restored"
    );
    // The PNG is the same restoration, rounded.
    let png = dir.path().join("restored.png");
    assert!(deblur(&input, &png, "7,0").status.success());
    let img = image::open(&png).unwrap().to_luma8();
    for (p, r) in img.as_raw().iter().zip(&restored) {
        assert!((*p as f32 - r.clamp(0.0, 255.0)).abs() <= 0.5 + 1e-3);
    }
}

#[test]
fn deblur_refuses_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.png");
    image::GrayImage::from_pixel(8, 8, image::Luma([9]))
        .save(&input)
        .unwrap();
    for (motion, output) in [
        ("7", "o.png"),
        ("x,1", "o.png"),
        ("500,0", "o.png"),
        ("1,0", "o.bmp"),
    ] {
        let out = deblur(&input, &dir.path().join(output), motion);
        assert!(!out.status.success(), "{motion} {output}");
    }
    let missing = deblur(
        &dir.path().join("none.png"),
        &dir.path().join("o.png"),
        "1,0",
    );
    assert!(!missing.status.success());
}
