//! MDTC on real thermal videos of `../shared/data/ir-drone/val`, with detections simulated from
//! the labels (jitter, misses, low scores, class confusion, decoys): the default must beat the
//! detector-only baseline ("best box per frame >= theta_d") on the Anti-UAV ACC, and
//! `config/mdtc-paper.toml` must still give the paper run's figures.

mod common;

use std::path::Path;
use std::process::Command;

const VIDEOS: &[&str] = &[
    "IR_DRONE_022",
    "IR_DRONE_054",
    "IR_DRONE_093",
    "IR_DRONE_131",
    "IR_BIRD_002",
    "IR_HELICOPTER_008",
];

fn uavtrack(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .args(args)
        .output()
        .expect("run uavtrack");
    assert!(
        out.status.success(),
        "uavtrack {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

fn acc(tracker: &str, config: Option<&str>, val: &Path, dets: &Path, gt: &Path, tmp: &Path) -> f64 {
    let out = tmp.join(format!("{tracker}-{}", config.is_some()));
    let mut args = vec!["track", "--tracker", tracker];
    if let Some(c) = config {
        args.extend(["--config", c]);
    }
    let inputs: Vec<String> = VIDEOS
        .iter()
        .map(|v| val.join(format!("{v}.mp4")).display().to_string())
        .collect();
    args.push("--input");
    args.extend(inputs.iter().map(String::as_str));
    let det_spec = format!("replay:{}", dets.display());
    args.extend([
        "--detector",
        &det_spec,
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    uavtrack(&args);
    let json = uavtrack(&[
        "eval",
        "antiuav",
        "--pred",
        out.to_str().unwrap(),
        "--gt",
        gt.to_str().unwrap(),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(&json).expect("eval --json is JSON");
    assert_eq!(report["overall"]["sequences"], VIDEOS.len());
    report["overall"]["acc"].as_f64().expect("acc is a number")
}

/// Simulated detections and the labels of [`VIDEOS`] in `tmp`; `None` when the data is missing.
fn setup(tmp: &Path) -> Option<(std::path::PathBuf, std::path::PathBuf, std::path::PathBuf)> {
    let shared = common::shared_dir()?;
    if !common::have_ffmpeg() {
        return None;
    }
    let val = shared.join("data/ir-drone/val");
    let (dets, gt) = (tmp.join("dets"), tmp.join("gt"));
    uavtrack(&[
        "simulate-detections",
        "--labels",
        val.to_str().unwrap(),
        "--out",
        dets.to_str().unwrap(),
    ]);
    std::fs::create_dir_all(&gt).unwrap();
    for v in VIDEOS {
        std::fs::copy(val.join(format!("{v}.json")), gt.join(format!("{v}.json"))).unwrap();
    }
    Some((val, dets, gt))
}

#[test]
fn mdtc_beats_best_box_per_frame_on_real_videos() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((val, dets, gt)) = setup(tmp.path()) else {
        return;
    };
    let best = acc("best_detection", None, &val, &dets, &gt, tmp.path());
    let mdtc = acc("mdtc", None, &val, &dets, &gt, tmp.path());
    eprintln!("ACC best_detection {best:.4}, mdtc {mdtc:.4}");
    assert!(
        mdtc > best,
        "MDTC ACC {mdtc} should beat best-box-per-frame {best}"
    );
}

/// ACC of the paper's MDTC on these videos and detections, as measured when the paper's
/// behaviour was the default (commit 1bb7376; the same run gives val ACC 0.755 with the first
/// uavdet_ir, benchmarks/README.md): the paper config must keep giving it.
const PAPER_ACC: f64 = 0.608_021_246_077_170_9;

#[test]
fn the_paper_config_reproduces_the_paper_run() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((val, dets, gt)) = setup(tmp.path()) else {
        return;
    };
    let paper = concat!(env!("CARGO_MANIFEST_DIR"), "/config/mdtc-paper.toml");
    let got = acc("mdtc", Some(paper), &val, &dets, &gt, tmp.path());
    assert!(
        (got - PAPER_ACC).abs() < 1e-12,
        "paper MDTC ACC {got}, the paper run gave {PAPER_ACC}"
    );
}
