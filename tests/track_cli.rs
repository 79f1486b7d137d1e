//! `uavtrack track` end to end on generated image folders: outputs, summary, failures, config errors.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn uavtrack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .args(args)
        .output()
        .expect("run uavtrack")
}

/// A folder of `n` grey PNG frames with a bright square moving right by 2 px per frame.
fn write_clip(dir: &Path, n: u32) {
    std::fs::create_dir_all(dir).unwrap();
    for t in 0..n {
        let img = image::GrayImage::from_fn(64, 48, |x, y| {
            let inside = (10 + 2 * t..22 + 2 * t).contains(&x) && (20..30).contains(&y);
            image::Luma([if inside { 200 } else { 30 + (x as u8 % 7) }])
        });
        img.save(dir.join(format!("{t:03}.png"))).unwrap();
    }
}

#[test]
fn tracks_every_sequence_and_reports_failures_after_finishing_the_others() {
    let tmp = tempfile::tempdir().unwrap();
    let (clips, dets, out) = (
        tmp.path().join("clips"),
        tmp.path().join("dets"),
        tmp.path().join("out"),
    );
    write_clip(&clips.join("good"), 5);
    write_clip(&clips.join("nodets"), 3);
    std::fs::create_dir_all(&dets).unwrap();
    // Frame 1 confident, frame 2 a low score on the predicted path, frame 3 nothing, 4-5 confident.
    let rows = "1,-1,10,20,12,10,0.9,0\n2,-1,12,20,12,10,0.1,0\n4,-1,16,20,12,10,0.8,0\n5,-1,18,20,12,10,0.8,0\n";
    std::fs::write(dets.join("good.txt"), rows).unwrap();
    let spec = format!("replay:{}", dets.display());
    let o = uavtrack(&[
        "track",
        "--input",
        clips.to_str().unwrap(),
        "--detector",
        &spec,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a failed sequence makes the exit code non-zero"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("nodets: FAILED") && stderr.contains("nodets.txt"),
        "{stderr}"
    );

    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("good.json")).unwrap()).unwrap();
    let res = res["res"].as_array().unwrap();
    assert_eq!(res.len(), 5);
    assert_eq!(res[0], serde_json::json!([10.0, 20.0, 12.0, 10.0]));
    assert_eq!(
        res[1],
        serde_json::json!([12.0, 20.0, 12.0, 10.0]),
        "associated by motion"
    );
    assert_eq!(res[2], serde_json::json!([]), "no candidate: absent");
    let states: Vec<String> = std::fs::read_to_string(out.join("good.states.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["state"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(
        states,
        [
            "confirmed",
            "associated",
            "absent",
            "confirmed",
            "confirmed"
        ]
    );

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["good"]["frames"], 5);
    for key in [
        "seconds",
        "fps",
        "detector_ms_mean",
        "tracker_us_mean",
        "tracker_us_p99",
    ] {
        assert!(
            summary["good"][key].as_f64().is_some(),
            "summary lacks {key}"
        );
    }
    assert!(summary.get("nodets").is_none());
    assert!(!out.join("nodets.json").exists());
}

#[test]
fn bad_config_tracker_and_inputs_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    write_clip(&clip, 1);
    let out = tmp.path().join("out");
    let base = [
        "track",
        "--input",
        clip.to_str().unwrap(),
        "--detector",
        "replay:/nonexistent",
        "--out",
        out.to_str().unwrap(),
    ];
    let run = |extra: &[&str]| {
        let o = uavtrack(&[&base[..], extra].concat());
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let e = run(&["--set", "mdtc.sigma_q=0.3"]);
    assert!(e.contains("sigma_q"), "{e}");
    let e = run(&["--tracker", "nosuch"]);
    assert!(e.contains("nosuch") && e.contains("mdtc"), "{e}");
    let o = uavtrack(&[
        "track",
        "--input",
        "/nonexistent/video.mp4",
        "--detector",
        "replay:x",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/video.mp4"));
    let o = uavtrack(&[
        "track",
        "--input",
        clip.to_str().unwrap(),
        "--detector",
        "bogus:x",
        "--out",
        "x",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("replay:DIR"));
    // A bare name is a model looked up in models/: its absence is named per sequence.
    let o = uavtrack(&[
        "track",
        "--input",
        clip.to_str().unwrap(),
        "--detector",
        "nosuch_model",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("models/nosuch_model.onnx"));
}

#[test]
fn without_detector_the_bundled_model_runs() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (clip, out) = (tmp.path().join("clip"), tmp.path().join("out"));
    write_clip(&clip, 3);
    let o = uavtrack(&[
        "track",
        "--input",
        clip.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("clip.json")).unwrap()).unwrap();
    assert_eq!(res["res"].as_array().unwrap().len(), 3);
}

#[test]
fn summary_reports_the_compute_and_the_frames_run_at_each_size() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    write_clip(&clip, 6);
    let summary = |out: &Path, sets: &[&str]| {
        let mut args = vec![
            "track",
            "--input",
            clip.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        for s in sets {
            args.extend(["--set", s]);
        }
        let o = uavtrack(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        s["clip"].clone()
    };
    // Fixed at the native size: the card's GFLOPs on every frame.
    let fixed = summary(&tmp.path().join("fixed"), &[]);
    assert_eq!(fixed["frames_at_size"], serde_json::json!({"320x256": 6}));
    let card: toml::Table = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/uavdet_ir.toml"),
    )
    .unwrap()
    .parse()
    .unwrap();
    let per_frame = card["gflops"].as_float().unwrap();
    assert!((fixed["detector_gflops"].as_f64().unwrap() - 6.0 * per_frame).abs() < 1e-9);
    // Fixed at a quarter of the area: a quarter of the compute.
    let small = summary(&tmp.path().join("small"), &["detector.input_size=160x128"]);
    assert_eq!(small["frames_at_size"], serde_json::json!({"160x128": 6}));
    assert!((small["detector_gflops"].as_f64().unwrap() - 1.5 * per_frame).abs() < 1e-9);
    // A windowed policy: every frame at one of soar.sizes, the first window at the largest.
    let adaptive = summary(
        &tmp.path().join("adaptive"),
        &["soar.policy=heuristic", "soar.window=2"],
    );
    let at = adaptive["frames_at_size"].as_object().unwrap();
    assert_eq!(at.values().map(|v| v.as_u64().unwrap()).sum::<u64>(), 6);
    assert!(at["320x256"].as_u64().unwrap() >= 2, "{at:?}");
    assert!(
        at.keys()
            .all(|k| ["160x128", "256x192", "320x256"].contains(&k.as_str()))
    );
}
