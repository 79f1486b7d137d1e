//! `uavtrack gmc` on two generated images: a shift it must recover, and a flat pair it must
//! refuse with a reason instead of guessing.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// A textured scene (sum of smooth bumps) seen by a camera moved by (dx, dy).
fn write_scene(path: &Path, dx: f64, dy: f64) {
    let (w, h) = (320u32, 256u32);
    let img = image::GrayImage::from_fn(w, h, |x, y| {
        let (sx, sy) = (x as f64 - dx, y as f64 - dy);
        let v = (sx / 17.0).sin() * (sy / 23.0).cos() * 50.0
            + ((sx + sy) / 31.0).sin() * 40.0
            + ((sx - 2.0 * sy) / 13.0).cos() * 20.0;
        image::Luma([(128.0 + v).clamp(0.0, 255.0) as u8])
    });
    img.save(path).unwrap();
}

/// `uavtrack gmc ARGS...`'s standard output; it must succeed.
fn run_gmc(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .arg("gmc")
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn gmc(method: &str, prev: &Path, curr: &Path) -> Value {
    let args = [
        "--method".as_ref(),
        method.as_ref(),
        "--json".as_ref(),
        prev.as_os_str(),
        curr.as_os_str(),
    ];
    serde_json::from_str(&run_gmc(&args)).unwrap()
}

#[test]
fn gmc_recovers_a_pan_and_refuses_a_flat_pair() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    write_scene(&a, 0.0, 0.0);
    write_scene(&b, 7.0, -5.0);
    let r = gmc("ecc", &a, &b);
    let t = (
        r["warp"][0][2].as_f64().unwrap(),
        r["warp"][1][2].as_f64().unwrap(),
    );
    assert!((t.0 - 7.0).abs() < 0.5 && (t.1 + 5.0).abs() < 0.5, "{r}");
    assert!(r["rejected"].is_null() && r["ms"].as_f64().unwrap() >= 0.0);
    let flat = dir.path().join("flat.png");
    image::GrayImage::from_pixel(320, 256, image::Luma([40]))
        .save(&flat)
        .unwrap();
    // Every estimator that reads pixels refuses a flat pair, by the name users configure it by.
    for method in ["ecc", "sparseOptFlow", "orb", "orb_adalam"] {
        let r = gmc(method, &flat, &flat);
        assert!(r["warp"].is_null(), "{r}");
        assert_eq!(r["rejected"], "textureless", "{method}");
        assert_eq!(r["method"], method);
    }
}

#[test]
fn gmc_video_gives_one_line_per_frame_with_the_pan_between_them() {
    let dir = tempfile::tempdir().unwrap();
    for (k, dx) in [0.0, 4.0, 8.0].iter().enumerate() {
        write_scene(&dir.path().join(format!("{k:06}.png")), *dx, 0.0);
    }
    for method in ["ecc", "sparseOptFlow"] {
        let args = [
            "--method".as_ref(),
            method.as_ref(),
            "--video".as_ref(),
            dir.path().as_os_str(),
        ];
        let lines: Vec<Value> = run_gmc(&args)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3, "{method}");
        assert_eq!(lines[0]["rejected"], "no_previous_frame");
        for l in &lines[1..] {
            let tx = l["warp"][0][2].as_f64().unwrap();
            assert!((tx - 4.0).abs() < 0.5, "{method}: {l}");
        }
    }
}
