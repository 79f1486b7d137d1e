//! The ONNX detector end to end: synthetic models in our own export layout (preprocessing,
//! letterbox, colour order, sizes, errors) and the two third-party COCO models on a real photo.

mod common;

use std::sync::Arc;

use uavtrack::config::Config;
use uavtrack::core::{BBox, Detection, Frame, FrameWindow, InputSize, Pixels};
use uavtrack::detect::onnx::{OnnxDetector, OnnxModel};
use uavtrack::detect::{DetectError, Detector, DetectorSpec};

fn size(w: u32, h: u32) -> InputSize {
    InputSize {
        width: w,
        height: h,
    }
}

fn tiny(name: &str) -> OnnxDetector {
    let config = Config::defaults();
    let path = common::onnx_fixture(&format!("{name}.onnx"));
    OnnxDetector::open(path.to_str().unwrap(), &config.onnx).unwrap()
}

/// A black 320x256 grey frame with a white 8x8 square at (160, 96).
fn grey_square() -> Frame {
    let mut px = vec![0u8; 320 * 256];
    for y in 96..104 {
        for x in 160..168 {
            px[y * 320 + x] = 255;
        }
    }
    Frame::new(0, 320, 256, Pixels::Gray8(px)).unwrap()
}

/// Union of the boxes of `dets`.
fn union(dets: &[Detection]) -> BBox {
    let [mut x1, mut y1, mut x2, mut y2] = dets[0].bbox.xyxy();
    for d in dets {
        let [a, b, c, e] = d.bbox.xyxy();
        (x1, y1, x2, y2) = (x1.min(a), y1.min(b), x2.max(c), y2.max(e));
    }
    BBox::from_xyxy(x1, y1, x2, y2)
}

fn near(a: &BBox, b: &BBox, tol: f64) -> bool {
    a.xywh()
        .iter()
        .zip(b.xywh())
        .all(|(p, q)| (p - q).abs() <= tol)
}

#[test]
fn tiny_model_finds_the_square_at_every_size_and_maps_boxes_back() {
    if !common::have_onnxruntime() {
        return;
    }
    let want = BBox::from_xywh(160.0, 96.0, 8.0, 8.0);
    for name in ["tiny_ultralytics", "tiny_transposed"] {
        let mut det = tiny(name);
        assert_eq!(det.native_size(), Some(size(320, 256)));
        assert_eq!(det.class_names()[0], "drone");
        // Native (no padding), centred letterbox with 32 pad rows above and below, and 2x.
        for (s, tol) in [
            (None, 1e-6),
            (Some(size(320, 320)), 1e-6),
            (Some(size(640, 512)), 0.5),
        ] {
            let out = det.detect(FrameWindow::still(&grey_square()), s).unwrap();
            assert_eq!(out.input_size, Some(s.unwrap_or(size(320, 256))));
            let dets = &out.detections;
            assert!(!dets.is_empty(), "{name} at {s:?}: nothing found");
            assert!(
                dets.iter().all(|d| d.class == 0 && d.score > 0.8),
                "{dets:?}"
            );
            let got = union(dets);
            assert!(near(&got, &want, tol), "{name} at {s:?}: {got:?}");
        }
    }
}

#[test]
fn sixteen_bit_frames_are_stretched_before_detection() {
    if !common::have_onnxruntime() {
        return;
    }
    // Raw counts: background 7000-7099 (noise pattern), a hot 8x8 target at 9000.
    let mut px: Vec<u16> = (0..320 * 256)
        .map(|i| 7000 + (i * 37 % 100) as u16)
        .collect();
    for y in 96..104 {
        for x in 160..168 {
            px[y * 320 + x] = 9000;
        }
    }
    let frame = Frame::new(0, 320, 256, Pixels::Gray16(px)).unwrap();
    let dets = tiny("tiny_ultralytics")
        .detect(FrameWindow::still(&frame), None)
        .unwrap()
        .detections;
    assert_eq!(dets.len(), 1, "{dets:?}");
    assert!(near(
        &dets[0].bbox,
        &BBox::from_xywh(160.0, 96.0, 8.0, 8.0),
        1e-6
    ));
}

#[test]
fn colour_order_of_the_card_is_applied() {
    if !common::have_onnxruntime() {
        return;
    }
    // Red square -> drone (channel 0 bright), blue square -> bird (channel 2 > channel 0).
    let mut px = vec![0u8; 320 * 256 * 3];
    for y in 64..72 {
        for x in 32..40 {
            px[(y * 320 + x) * 3] = 255;
        }
        for x in 256..264 {
            px[(y * 320 + x) * 3 + 2] = 255;
        }
    }
    let frame = Frame::new(0, 320, 256, Pixels::Rgb8(px)).unwrap();
    let mut dets = tiny("tiny_ultralytics")
        .detect(FrameWindow::still(&frame), None)
        .unwrap()
        .detections;
    dets.sort_by(|a, b| a.bbox.x.total_cmp(&b.bbox.x));
    assert_eq!(dets.len(), 2, "{dets:?}");
    assert_eq!((dets[0].class, dets[1].class), (0, 1));
    assert!(near(
        &dets[1].bbox,
        &BBox::from_xywh(256.0, 64.0, 8.0, 8.0),
        1e-6
    ));
}

#[test]
fn wrong_input_sizes_are_rejected_clearly() {
    if !common::have_onnxruntime() {
        return;
    }
    let err = tiny("tiny_ultralytics")
        .detect(FrameWindow::still(&grey_square()), Some(size(330, 256)))
        .unwrap_err();
    assert!(matches!(err, DetectError::InputSize { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("330x256") && msg.contains("stride 32"),
        "{msg}"
    );

    let mut fixed = tiny("tiny_fixed64");
    assert_eq!(fixed.native_size(), Some(size(64, 64)));
    let msg = fixed
        .detect(FrameWindow::still(&grey_square()), Some(size(320, 256)))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("320x256") && msg.contains("fixed input size of 64x64"),
        "{msg}"
    );
    // Its own size works: the 320x256 frame is letterboxed to 64x51 with 6 pad rows above.
    assert!(
        fixed
            .detect(FrameWindow::still(&grey_square()), None)
            .is_ok()
    );
}

#[test]
fn unexpected_output_shape_is_rejected_at_load() {
    if !common::have_onnxruntime() {
        return;
    }
    let config = Config::defaults();
    let path = common::onnx_fixture("tiny_badshape.onnx");
    let err = OnnxDetector::open(path.to_str().unwrap(), &config.onnx)
        .err()
        .expect("a rank-2 output must be refused");
    let msg = err.to_string();
    assert!(
        msg.contains("tiny_badshape.onnx")
            && msg.contains("unexpected output")
            && msg.contains("[1, 8, N]"),
        "{msg}"
    );
}

#[test]
fn bad_model_paths_and_files_are_named() {
    let config = Config::defaults();
    let msg = OnnxDetector::open("no/such/model.onnx", &config.onnx)
        .err()
        .unwrap()
        .to_string();
    assert!(
        msg.contains("no/such/model.onnx") && msg.contains("not found"),
        "{msg}"
    );
    let msg = OnnxDetector::open("no_such_model_name", &config.onnx)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("models/no_such_model_name.onnx"), "{msg}");

    let dir = tempfile::tempdir().unwrap();
    // No card anywhere.
    let lonely = dir.path().join("lonely.onnx");
    std::fs::copy(common::onnx_fixture("tiny_ultralytics.onnx"), &lonely).unwrap();
    let msg = OnnxDetector::open(lonely.to_str().unwrap(), &config.onnx)
        .err()
        .unwrap()
        .to_string();
    assert!(
        msg.contains("no model card") && msg.contains("lonely.toml"),
        "{msg}"
    );
    if !common::have_onnxruntime() {
        return;
    }
    // A card, but the file is not an ONNX model.
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"not a model").unwrap();
    std::fs::copy(
        common::onnx_fixture("tiny_ultralytics.toml"),
        dir.path().join("junk.toml"),
    )
    .unwrap();
    let msg = OnnxDetector::open(junk.to_str().unwrap(), &config.onnx)
        .err()
        .unwrap()
        .to_string();
    assert!(
        msg.contains("junk.onnx") && msg.contains("cannot load the model"),
        "{msg}"
    );
}

#[test]
fn a_model_is_loaded_once_and_shared() {
    if !common::have_onnxruntime() {
        return;
    }
    let config = Config::defaults();
    let path = common::onnx_fixture("tiny_ultralytics.onnx");
    let a = OnnxModel::load(&path, &config.onnx).unwrap();
    let b = OnnxModel::load(&path, &config.onnx).unwrap();
    assert!(Arc::ptr_eq(&a, &b));
    // Through the registry, as `track` builds one detector per sequence.
    let spec: DetectorSpec = path.to_str().unwrap().parse().unwrap();
    let d1 = uavtrack::detect::build(&spec, "seq1", &config).unwrap();
    let d2 = uavtrack::detect::build(&spec, "seq2", &config).unwrap();
    assert_eq!(d1.class_names(), d2.class_names());
    // Other session options are another session.
    let mut other = config.onnx.clone();
    other.intra_threads = 1;
    let c = OnnxModel::load(&path, &other).unwrap();
    assert!(!Arc::ptr_eq(&a, &c));
}

/// The four people of `sample_people.jpg` (500x335), boxes placed by eye on the photo and
/// checked against an independent numpy decode of both models (README's formulas): left to
/// right the man in blue, the woman in white, the man in red, the man lying on the right.
const PEOPLE: [[f64; 4]; 4] = [
    [40.0, 63.0, 180.0, 300.0],
    [162.0, 137.0, 252.0, 260.0],
    [232.0, 136.0, 315.0, 280.0],
    [289.0, 140.0, 490.0, 300.0],
];

fn sample_frame() -> Option<Frame> {
    let path = common::shared_path("models/coco/sample_people.jpg")?;
    let img = image::open(&path).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    Some(Frame::new(0, w, h, Pixels::Rgb8(img.into_raw())).unwrap())
}

fn check_people(name: &str, dets: &[Detection], classes: &[String]) {
    let person: Vec<&Detection> = dets
        .iter()
        .filter(|d| classes[d.class as usize] == "person")
        .collect();
    for want in PEOPLE {
        let want = BBox::from_xyxy(want[0], want[1], want[2], want[3]);
        let best = person
            .iter()
            .map(|d| (d.bbox.iou(&want), d.score))
            .fold((0.0, 0.0f32), |a, b| if b.0 > a.0 { b } else { a });
        assert!(
            best.0 >= 0.7 && best.1 >= 0.3,
            "{name}: person {want:?} best match IoU {:.2} score {:.2}; people found: {person:?}",
            best.0,
            best.1
        );
    }
}

#[test]
fn coco_models_find_the_four_people() {
    if !common::have_onnxruntime() {
        return;
    }
    let Some(frame) = sample_frame() else {
        return;
    };
    let config = Config::defaults();
    // By name: the models are found in ../shared/models/coco, their cards in models/cards.
    for name in ["fastestdet", "yolox_nano"] {
        let mut det = OnnxDetector::open(name, &config.onnx).unwrap();
        let out = det.detect(FrameWindow::still(&frame), None).unwrap();
        let classes = det.class_names().to_vec();
        check_people(name, &out.detections, &classes);
        assert!(
            out.detections
                .iter()
                .all(|d| d.bbox.clip(500, 335) == Some(d.bbox))
        );
        if name == "yolox_nano" {
            let frisbees = out
                .detections
                .iter()
                .filter(|d| classes[d.class as usize] == "frisbee" && d.score > 0.5)
                .count();
            assert!(
                frisbees >= 3,
                "YOLOX finds the frisbees: {:?}",
                out.detections
            );
        }
        // Fixed-size models refuse other sizes.
        let err = det
            .detect(FrameWindow::still(&frame), Some(size(640, 640)))
            .unwrap_err();
        assert!(err.to_string().contains("fixed input size"), "{err}");
    }
}

#[test]
fn unavailable_cuda_is_a_clear_error() {
    if !common::have_onnxruntime() {
        return;
    }
    let mut config = Config::defaults();
    config.onnx.execution_provider = uavtrack::config::ExecutionProviderName::Cuda;
    let path = common::onnx_fixture("tiny_ultralytics.onnx");
    // The CPU wheel has no CUDA; with onnxruntime-gpu but no GPU, registering it fails instead.
    let Err(err) = OnnxDetector::open(path.to_str().unwrap(), &config.onnx) else {
        eprintln!("SKIPPED: CUDA is available here");
        return;
    };
    let msg = err.to_string();
    assert!(
        msg.contains("CUDA") && msg.contains("onnxruntime-gpu") && msg.contains("\"cpu\""),
        "{msg}"
    );
}
