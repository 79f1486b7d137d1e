//! SOAR through the Rust runtime: the committed learned policies choose what Python chose on the
//! recorded states of their cards, the pipeline runs them per window, and the bundled detector
//! reports the feature activation their state needs.

mod common;

use std::path::{Path, PathBuf};

use uavtrack::config::Config;
use uavtrack::core::{Frame, FrameWindow, Pixels};
use uavtrack::detect::Detector;
use uavtrack::detect::onnx::OnnxDetector;
use uavtrack::soar::learned::LearnedPolicy;
use uavtrack::soar::state::State;

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

#[test]
fn the_committed_policies_choose_what_python_chose() {
    if !common::have_onnxruntime() {
        return;
    }
    for name in ["soar-conservative", "soar-aggressive"] {
        let mut policy = LearnedPolicy::load(&model(&format!("{name}.onnx"))).unwrap();
        let check = policy
            .card()
            .check
            .clone()
            .expect("the card records its check states");
        assert!(check.states.len() >= 32, "{name}: too few check states");
        assert_eq!(check.states.len(), check.actions.len());
        let mut differ = Vec::new();
        for (s, &want) in check.states.iter().zip(&check.actions) {
            let state: State = s.as_slice().try_into().expect("9 features");
            let got = policy.action(&state).unwrap();
            if got != want {
                differ.push((s.clone(), got, want));
            }
        }
        assert!(differ.is_empty(), "{name}: {differ:?}");
    }
}

#[test]
fn a_policy_refuses_sizes_it_was_not_trained_for() {
    if !common::have_onnxruntime() {
        return;
    }
    let mut config = Config::defaults();
    config.soar.policy = uavtrack::soar::PolicyKind::Learned;
    config.soar.sizes = vec!["160x128".into(), "320x256".into()];
    let err = uavtrack::soar::build(&config.soar, None, &config.onnx)
        .err()
        .expect("other sizes are refused")
        .to_string();
    assert!(err.contains("trained for soar.sizes"), "{err}");
    config.soar.model = "no-such-policy".into();
    let err = uavtrack::soar::build(&config.soar, None, &config.onnx)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("no such policy") && !err.contains('/'),
        "{err}"
    );
}

#[test]
fn the_bundled_detector_reports_more_activation_on_a_busy_frame_than_a_flat_one() {
    if !common::have_onnxruntime() {
        return;
    }
    let config = Config::defaults();
    let path = model("uavdet_ir.onnx");
    let mut det = OnnxDetector::open(path.to_str().unwrap(), &config.onnx).unwrap();
    let flat = Frame::new(0, 320, 256, Pixels::Gray8(vec![60; 320 * 256])).unwrap();
    // Vertical bars of 4 px: edges everywhere.
    let bars: Vec<u8> = (0..320 * 256)
        .map(|i| if (i % 320) / 4 % 2 == 0 { 220 } else { 20 })
        .collect();
    let busy = Frame::new(1, 320, 256, Pixels::Gray8(bars)).unwrap();
    let a = |det: &mut OnnxDetector, f: &Frame| {
        det.detect(FrameWindow::still(f), None)
            .unwrap()
            .activation
            .expect("the card names activation_output")
    };
    let (flat_a, busy_a) = (a(&mut det, &flat), a(&mut det, &busy));
    assert!(flat_a.is_finite() && flat_a > 0.0);
    assert!(busy_a > flat_a, "flat {flat_a}, busy {busy_a}");
}
