//! `uavtrack detect` and `uavtrack eval detect` end to end with a synthetic ONNX model
//! (tests/fixtures/onnx/tiny_ultralytics.onnx: an 8x8 bright square on a cell is a drone).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn uavtrack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .args(args)
        .output()
        .expect("run uavtrack")
}

fn model() -> String {
    common::onnx_fixture("tiny_ultralytics.onnx")
        .to_string_lossy()
        .into_owned()
}

/// Square positions per frame (x, y), `None` = empty frame.
const SQUARES: [Option<(u32, u32)>; 4] = [Some((80, 96)), Some((88, 96)), None, Some((104, 200))];

/// A folder of 320x256 grey PNGs with the squares, named f000.png...
fn write_frames(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for (t, sq) in SQUARES.iter().enumerate() {
        let img = image::GrayImage::from_fn(320, 256, |x, y| {
            let inside =
                sq.is_some_and(|(sx, sy)| (sx..sx + 8).contains(&x) && (sy..sy + 8).contains(&y));
            image::Luma([if inside { 250 } else { 20 }])
        });
        img.save(dir.join(format!("f{t:03}.png"))).unwrap();
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn detect_writes_replayable_detections() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (clip, out) = (tmp.path().join("clip"), tmp.path().join("dets"));
    write_frames(&clip);
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--detector",
        &model(),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("clip.txt")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3, "{text}");
    let want = [(1.0, 80.0, 96.0), (2.0, 88.0, 96.0), (4.0, 104.0, 200.0)];
    for (row, (frame, x, y)) in rows.iter().zip(want) {
        assert_eq!(row.len(), 8);
        assert_eq!(
            (row[0], row[1], row[2], row[3], row[4], row[5]),
            (frame, -1.0, x, y, 8.0, 8.0)
        );
        assert!(row[6] > 0.9 && row[7] == 0.0, "{row:?}");
    }
    let frames = std::fs::read_to_string(out.join("clip.frames.txt")).unwrap();
    assert_eq!(frames, "f000.png\nf001.png\nf002.png\nf003.png\n");
    let classes = std::fs::read_to_string(out.join("classes.txt")).unwrap();
    assert_eq!(classes, "drone\nbird\nairplane\nhelicopter\n");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["clip"]["frames"], 4);
    assert_eq!(summary["clip"]["input_size"], "320x256");

    // The replay detector reads them back, so a tracker runs on them.
    let tracks = tmp.path().join("tracks");
    let spec = format!("replay:{}", out.display());
    let o = uavtrack(&[
        "track",
        "--input",
        s(&clip),
        "--detector",
        &spec,
        "--out",
        s(&tracks),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let res: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tracks.join("clip.json")).unwrap()).unwrap();
    assert_eq!(res["res"][0], serde_json::json!([80.0, 96.0, 8.0, 8.0]));
}

/// Class ids of the detections in a replay file.
fn classes_in(path: &Path) -> Vec<u32> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn auto_detector_sends_colour_frames_to_the_colour_model() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    // The colour model: the same network, its card reading the channels as BGR, so a blue square
    // is a drone to it and a bird to the grey model (RGB).
    let models = tmp.path().join("models");
    std::fs::create_dir_all(&models).unwrap();
    std::fs::copy(model(), models.join("tiny_bgr.onnx")).unwrap();
    let card = std::fs::read_to_string(common::onnx_fixture("tiny_ultralytics.toml")).unwrap();
    let card = card
        .replace("\"tiny_ultralytics\"", "\"tiny_bgr\"")
        .replace("colour = \"rgb\"", "colour = \"bgr\"");
    std::fs::write(models.join("tiny_bgr.toml"), card).unwrap();
    let square = |x: u32, y: u32| (80..88).contains(&x) && (96..104).contains(&y);
    let grey = tmp.path().join("grey.png");
    image::GrayImage::from_fn(320, 256, |x, y| {
        image::Luma([if square(x, y) { 250 } else { 20 }])
    })
    .save(&grey)
    .unwrap();
    let colour = tmp.path().join("colour.png");
    image::RgbImage::from_fn(320, 256, |x, y| {
        image::Rgb(if square(x, y) {
            [0, 0, 250]
        } else {
            [20, 20, 20]
        })
    })
    .save(&colour)
    .unwrap();
    let grey_model = format!("onnx.model=\"{}\"", model());
    let run = |colour_model: &str, out: &Path| {
        let o = uavtrack(&[
            "detect",
            "--input",
            s(&grey),
            s(&colour),
            "--set",
            &grey_model,
            "--set",
            &format!("onnx.colour_model=\"{colour_model}\""),
            "--out",
            s(out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (routed, single) = (tmp.path().join("routed"), tmp.path().join("single"));
    run(s(&models.join("tiny_bgr.onnx")), &routed);
    assert_eq!(
        classes_in(&routed.join("grey.txt")),
        [0],
        "grey frame: grey model, drone"
    );
    assert_eq!(
        classes_in(&routed.join("colour.txt")),
        [0],
        "colour frame: BGR model, drone"
    );
    // without a colour model, onnx.model takes every frame: the blue square is a bird to it
    run("", &single);
    assert_eq!(classes_in(&single.join("colour.txt")), [1]);
}

#[test]
fn detect_reports_bad_sizes_and_models() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    write_frames(&clip);
    let out = tmp.path().join("out");
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--detector",
        &model(),
        "--size",
        "330x256",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("clip: FAILED") && err.contains("stride 32"),
        "{err}"
    );
    // At a larger allowed size it works (letterboxed 2x).
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--detector",
        &model(),
        "--size",
        "640x512",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--detector",
        "nosuch/model.onnx",
        "--out",
        s(&out),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("model not found"));
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--detector",
        "http:x",
        "--out",
        s(&out),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not understood"));
    // No --detector and no onnx.model configured.
    let o = uavtrack(&[
        "detect",
        "--input",
        s(&clip),
        "--set",
        "onnx.model=\"\"",
        "--out",
        s(&out),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no detector given"));
}

fn yolo_labels(dir: &Path, class_id: u32) -> PathBuf {
    let labels = dir.join("labels");
    std::fs::create_dir_all(&labels).unwrap();
    for (t, sq) in SQUARES.iter().enumerate() {
        let line = sq.map_or(String::new(), |(x, y)| {
            format!(
                "{class_id} {} {} {} {}\n",
                (x as f64 + 4.0) / 320.0,
                (y as f64 + 4.0) / 256.0,
                8.0 / 320.0,
                8.0 / 256.0
            )
        });
        // Frame 2 (empty) has no label file at all: YOLO's "background".
        if sq.is_some() {
            std::fs::write(labels.join(format!("f{t:03}.txt")), line).unwrap();
        }
    }
    labels
}

fn eval_json(args: &[&str]) -> serde_json::Value {
    let o = uavtrack(args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("--json prints JSON only")
}

#[test]
fn eval_detect_scores_yolo_and_json_labels() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("clip");
    write_frames(&clip);
    let model = model();
    let model = model.as_str();

    // YOLO labels, ids = the detector's class order.
    let labels = yolo_labels(tmp.path(), 0);
    let args = [
        "eval",
        "detect",
        "--input",
        s(&clip),
        "--labels",
        s(&labels),
        "--detector",
        model,
        "--json",
    ];
    let r = eval_json(&args);
    assert_eq!(r["frames"], 4);
    let drone = &r["classes"]["drone"];
    assert_eq!(drone["gt"], 3);
    for key in ["ap50", "ap50_95", "precision", "recall", "f1"] {
        assert!(
            (drone[key].as_f64().unwrap() - 1.0).abs() < 1e-9,
            "{key}: {r}"
        );
    }
    assert!(r["latency_ms"]["median"].as_f64().unwrap() > 0.0);
    assert!(
        r["latency_ms"]["p95"].as_f64().unwrap() >= r["latency_ms"]["median"].as_f64().unwrap()
    );
    assert_eq!(
        r["classes"].as_object().unwrap().len(),
        1,
        "only classes with objects or detections"
    );

    // Label id 7 named by --class-map; mapped to a class the detector lacks it is scored 0.
    let labels7 = yolo_labels(&tmp.path().join("other"), 7);
    let mut a: Vec<&str> = vec![
        "eval",
        "detect",
        "--input",
        s(&clip),
        "--labels",
        s(&labels7),
    ];
    a.extend(["--detector", model, "--json", "--class-map", "7=DRONE"]);
    let r = eval_json(&a);
    assert!((r["classes"]["drone"]["ap50"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    let o = uavtrack(&a[..a.len() - 2]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--class-map 7=NAME"));
    let mut b = a.clone();
    b.pop();
    b.push("7=ufo");
    let o = uavtrack(&b);
    assert!(o.status.success());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["classes"]["ufo"]["ap50"], 0.0);
    assert_eq!(r["classes"]["ufo"]["gt"], 3);
    assert!(String::from_utf8_lossy(&o.stderr).contains("`ufo`"));

    // ir-drone JSON labels; the last frame is unlabelled (videos run a frame long) and not scored.
    let jl = tmp.path().join("json_labels");
    std::fs::create_dir_all(&jl).unwrap();
    let objects: Vec<serde_json::Value> = SQUARES[..3]
        .iter()
        .map(|sq| match sq {
            Some((x, y)) => serde_json::json!([{"id": 1, "cls": "DRONE", "box": [x, y, 8, 8]}]),
            None => serde_json::json!([]),
        })
        .collect();
    std::fs::write(
        jl.join("clip.json"),
        serde_json::json!({"objects": objects}).to_string(),
    )
    .unwrap();
    let mut a: Vec<&str> = vec!["eval", "detect", "--input", s(&clip), "--labels", s(&jl)];
    a.extend(["--detector", model, "--json"]);
    let r = eval_json(&a);
    assert_eq!(r["frames"], 3);
    assert_eq!(r["classes"]["drone"]["gt"], 2);
    assert!((r["classes"]["drone"]["ap50"].as_f64().unwrap() - 1.0).abs() < 1e-9);

    // The readable table, and a raised operating threshold leaves nothing reported.
    let o = uavtrack(&[
        "eval",
        "detect",
        "--input",
        s(&clip),
        "--labels",
        s(&jl),
        "--detector",
        model,
        "--set",
        "detector.score_thresh=1.0",
    ]);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("AP50-95") && table.contains("drone") && table.contains("score >= 1"),
        "{table}"
    );

    // No labels for the sequence.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = uavtrack(&[
        "eval",
        "detect",
        "--input",
        s(&clip),
        "--labels",
        s(&empty),
        "--detector",
        model,
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no labels for sequence `clip`"));
}

#[test]
fn eval_detect_takes_a_yolo_folder_of_mixed_sizes_as_stills() {
    if !common::have_onnxruntime() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let images = tmp.path().join("images");
    let labels = tmp.path().join("labels");
    std::fs::create_dir_all(&images).unwrap();
    std::fs::create_dir_all(&labels).unwrap();
    // The same scene at 320x256 and at 640x512 (the square doubled): one size per image.
    for (name, k) in [("a", 1u32), ("b", 2u32)] {
        let (w, h) = (320 * k, 256 * k);
        let (sx, sy, side) = (80 * k, 96 * k, 8 * k);
        let img = image::GrayImage::from_fn(w, h, |x, y| {
            let inside = (sx..sx + side).contains(&x) && (sy..sy + side).contains(&y);
            image::Luma([if inside { 250 } else { 20 }])
        });
        img.save(images.join(format!("{name}.png"))).unwrap();
        let (cx, cy) = (
            (sx + side / 2) as f64 / w as f64,
            (sy + side / 2) as f64 / h as f64,
        );
        let line = format!(
            "0 {cx} {cy} {} {}\n",
            side as f64 / w as f64,
            side as f64 / h as f64
        );
        std::fs::write(labels.join(format!("{name}.txt")), line).unwrap();
    }
    let model = model();
    let r = eval_json(&[
        "eval",
        "detect",
        "--input",
        s(&images),
        "--labels",
        s(&labels),
        "--detector",
        &model,
        "--json",
    ]);
    assert_eq!(r["frames"], 2);
    let drone = &r["classes"]["drone"];
    assert_eq!(drone["gt"], 2);
    assert!((drone["ap50"].as_f64().unwrap() - 1.0).abs() < 1e-9, "{r}");
    assert!(drone["mean_iou"].as_f64().unwrap() > 0.5, "{r}");
    assert_eq!(drone["false_positives"], 0);
}
