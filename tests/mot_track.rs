//! `uavtrack track` on MOTChallenge sequence folders: detections-only and with images, the
//! folder's own det.txt as default detector, MOTChallenge output, and the clear errors.

use std::path::Path;
use std::process::{Command, Output};

fn uavtrack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_uavtrack"))
        .args(args)
        .output()
        .expect("run uavtrack")
}

/// A MOT sequence folder: two objects moving right for `n` frames, in det/det.txt.
fn write_mot_sequence(dir: &Path, n: u32, with_images: bool) {
    std::fs::create_dir_all(dir.join("det")).unwrap();
    std::fs::write(
        dir.join("seqinfo.ini"),
        format!(
            "[Sequence]\nname=x\nimDir=img1\nframeRate=10\nseqLength={n}\nimWidth=64\n\
             imHeight=48\nimExt=.png\n"
        ),
    )
    .unwrap();
    let mut det = String::new();
    for f in 1..=n {
        det += &format!("{f},-1,{},5,6,10,0.9,-1,-1,-1\n", 2 + f);
        det += &format!("{f},-1,{},25,6,10,0.8,-1,-1,-1\n", 3 + f);
    }
    std::fs::write(dir.join("det/det.txt"), det).unwrap();
    if with_images {
        std::fs::create_dir_all(dir.join("img1")).unwrap();
        for f in 1..=n {
            image::GrayImage::from_pixel(64, 48, image::Luma([40]))
                .save(dir.join(format!("img1/{f:06}.png")))
                .unwrap();
        }
    }
}

#[test]
fn detections_only_folders_run_motion_trackers_and_write_mot_text() {
    let tmp = tempfile::tempdir().unwrap();
    let seqs = tmp.path().join("mot");
    write_mot_sequence(&seqs.join("SEQ-A"), 12, false);
    write_mot_sequence(&seqs.join("SEQ-B"), 8, true);
    for tracker in ["sort", "bytetrack", "ocsort", "botsort", "oada"] {
        let out = tmp.path().join(format!("out-{tracker}"));
        let o = uavtrack(&[
            "track",
            "--input",
            seqs.to_str().unwrap(),
            "--tracker",
            tracker,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "{tracker}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        for (name, frames) in [("SEQ-A", 12), ("SEQ-B", 8)] {
            let text = std::fs::read_to_string(out.join(format!("{name}.txt"))).unwrap();
            let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
            assert!(!rows.is_empty(), "{tracker} {name}");
            for r in &rows {
                assert_eq!(r.len(), 10, "{tracker}: {r:?}");
                assert_eq!(&r[7..], ["-1", "-1", "-1"]);
                let frame: u32 = r[0].parse().unwrap();
                assert!((1..=frames).contains(&frame));
            }
            // Two objects, two ids, from 1.
            let mut ids: Vec<&str> = rows.iter().map(|r| r[1]).collect();
            ids.sort();
            ids.dedup();
            assert_eq!(ids, ["1", "2"], "{tracker} {name}");
            assert!(!out.join(format!("{name}.json")).exists());
        }
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(
            summary["SEQ-A"]["frames"], 12,
            "seqLength frames without images"
        );
        assert_eq!(summary["SEQ-B"]["frames"], 8);
    }
    // `--detector replay:` says the same as leaving it out.
    let out = tmp.path().join("out-explicit");
    let o = uavtrack(&[
        "track",
        "--input",
        seqs.join("SEQ-A").to_str().unwrap(),
        "--tracker",
        "sort",
        "--detector",
        "replay:",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(out.join("SEQ-A.txt")).unwrap(),
        std::fs::read(tmp.path().join("out-sort/SEQ-A.txt")).unwrap()
    );
}

#[test]
fn pixel_trackers_need_images_and_other_inputs_need_a_detector() {
    let tmp = tempfile::tempdir().unwrap();
    let blank = tmp.path().join("BLANK");
    let pixels = tmp.path().join("PIXELS");
    write_mot_sequence(&blank, 5, false);
    write_mot_sequence(&pixels, 5, true);
    let out = tmp.path().join("out");
    let o = uavtrack(&[
        "track",
        "--input",
        blank.to_str().unwrap(),
        pixels.to_str().unwrap(),
        "--tracker",
        "mdtc",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("BLANK: FAILED") && stderr.contains("needs pixels"),
        "{stderr}"
    );
    // With images MDTC runs and writes the single-target format.
    assert!(out.join("PIXELS.json").exists(), "{stderr}");
    assert!(!out.join("BLANK.json").exists());

    // A plain image folder has no detections of its own, and no default model is configured.
    let clip = tmp.path().join("clip");
    std::fs::create_dir_all(&clip).unwrap();
    image::GrayImage::new(8, 8)
        .save(clip.join("0.png"))
        .unwrap();
    let o = uavtrack(&[
        "track",
        "--input",
        clip.to_str().unwrap(),
        "--set",
        "onnx.model=\"\"",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("--detector is required for clip"),
        "{stderr}"
    );
}

#[test]
fn appearance_trackers_run_on_sequences_with_images_and_refuse_detections_only_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let (blank, pixels) = (tmp.path().join("BLANK"), tmp.path().join("PIXELS"));
    write_mot_sequence(&blank, 6, false);
    write_mot_sequence(&pixels, 12, true);
    for tracker in ["strongsort", "deepsort"] {
        let out = tmp.path().join(format!("out-{tracker}"));
        let o = uavtrack(&[
            "track",
            "--input",
            blank.to_str().unwrap(),
            pixels.to_str().unwrap(),
            "--tracker",
            tracker,
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{tracker}: {stderr}");
        assert!(
            stderr.contains("BLANK: FAILED") && stderr.contains("needs pixels"),
            "{tracker}: {stderr}"
        );
        let text = std::fs::read_to_string(out.join("PIXELS.txt")).unwrap();
        let mut ids: Vec<&str> = text.lines().map(|l| l.split(',').nth(1).unwrap()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids, ["1", "2"], "{tracker}: two objects, two ids");
        // Confirmed from the third match on (n_init = 3): frames 3..12 of both objects.
        assert_eq!(text.lines().count(), 20, "{tracker}: {text}");
    }
}
