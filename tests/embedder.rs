//! The bundled appearance embedder through the Rust runtime: the crops and vectors are the ones
//! Python computed for its card's check boxes, it tells a target from a different one, and the
//! trackers run with it from the config.

mod common;

use std::path::{Path, PathBuf};

use uavtrack::appearance::onnx::{OnnxEmbedder, check_frame};
use uavtrack::appearance::{Embedder, cosine};
use uavtrack::config::Config;
use uavtrack::core::BBox;

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

#[test]
fn the_bundled_embedder_gives_the_vectors_python_gave() {
    if !common::have_onnxruntime() {
        return;
    }
    let mut e = OnnxEmbedder::load(&model("uavemb_ir.onnx")).unwrap();
    let check = e.card().check.clone().expect("the card records its check");
    assert!(check.boxes.len() >= 4);
    let frame = check_frame(check.width, check.height);
    let boxes: Vec<BBox> = check
        .boxes
        .iter()
        .map(|b| BBox::from_xywh(b[0], b[1], b[2], b[3]))
        .collect();
    let got = e.embed(&frame, &boxes);
    assert_eq!(got.len(), boxes.len());
    for (i, (g, want)) in got.iter().zip(&check.embeddings).enumerate() {
        assert_eq!(g.len(), e.dim());
        let err = g
            .iter()
            .zip(want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(err < 1e-4, "box {i}: largest difference {err}");
    }
    // Different crops look different; a box against itself is 1.
    assert!(cosine(&got[0], &got[1]) < 0.99);
    assert!((cosine(&got[0], &got[0]) - 1.0).abs() < 1e-5);
    // Batches beyond one run give the same vectors.
    let many: Vec<BBox> = (0..70).map(|i| boxes[i % boxes.len()]).collect();
    let again = e.embed(&frame, &many);
    assert_eq!(again.len(), 70);
    assert!((cosine(&again[68], &got[0]) - 1.0).abs() < 1e-5);
}

#[test]
fn the_config_names_the_embedder_and_unknown_ones_are_refused_without_a_path() {
    if !common::have_onnxruntime() {
        return;
    }
    let sets = |v: &str| vec![format!("appearance.embedder=\"{v}\"")];
    let config = Config::load(None, &sets("uavemb_ir")).unwrap();
    let e = uavtrack::track::embedder_for("strongsort", &config)
        .unwrap()
        .expect("strongsort uses appearance");
    assert_eq!(e.dim(), 32);
    assert!(
        uavtrack::track::embedder_for("oada", &config)
            .unwrap()
            .is_none()
    );
    let config = Config::load(None, &sets("no_such_model")).unwrap();
    let err = uavtrack::track::embedder_for("deepsort", &config)
        .err()
        .expect("an unknown embedder is an error")
        .to_string();
    assert!(err.contains("no_such_model") && !err.contains('/'), "{err}");
    let err = Config::load(None, &sets("../etc/model"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("appearance.embedder"), "{err}");
}
