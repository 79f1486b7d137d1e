//! MDTC's behaviour, frame by frame, on generated scenes.

use super::*;
use crate::config::Config;
use crate::core::Pixels;

const W: u32 = 96;
const H: u32 = 64;

fn names() -> Vec<String> {
    ["drone", "bird"].map(String::from).to_vec()
}

/// MDTC as the paper has it (config/mdtc-paper.toml), with `sets` on top.
fn mdtc(sets: &[&str]) -> Mdtc {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let paper = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/mdtc-paper.toml");
    Mdtc::new(Config::load(Some(&paper), &sets).unwrap().mdtc, &names()).unwrap()
}

/// A dark sky with a warm blob (drone-like) centred in `blob`, and optionally a flat square.
fn frame(index: u64, blob: Option<BBox>, square: Option<BBox>) -> Frame {
    let mut px = vec![20u8; (W * H) as usize];
    for y in 0..H {
        for x in 0..W {
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            let mut v = 20.0 + 0.1 * fx;
            if let Some(b) = blob {
                let [cx, cy] = b.centre();
                let d2 = ((fx - cx) / (b.w / 3.0)).powi(2) + ((fy - cy) / (b.h / 3.0)).powi(2);
                v += 200.0 * (-d2 / 2.0).exp();
            }
            if let Some(s) = square {
                let [x1, y1, x2, y2] = s.xyxy();
                // A checkerboard: nothing like a blob.
                if fx >= x1 && fx < x2 && fy >= y1 && fy < y2 && (x / 2 + y / 2) % 2 == 0 {
                    v = 230.0;
                }
            }
            px[(y * W + x) as usize] = v.min(255.0) as u8;
        }
    }
    Frame::new(index, W, H, Pixels::Gray8(px)).unwrap()
}

fn det(x: f64, y: f64, score: f32, class: ClassId) -> Detection {
    Detection::new(BBox::from_xywh(x, y, 12.0, 10.0), score, class)
}

fn step(t: &mut Mdtc, f: &Frame, dets: &[Detection]) -> TargetResult {
    let TrackerOutput::Single(r) = t.update(&FrameContext::from_frame(f), dets) else {
        panic!("single-target output")
    };
    r
}

/// Three confident frames moving +2 px/frame in x, so the filter has a velocity.
fn warm_up(t: &mut Mdtc) {
    for i in 0..3u64 {
        let d = det(20.0 + 2.0 * i as f64, 20.0, 0.9, 0);
        let r = step(t, &frame(i, Some(d.bbox), None), &[d]);
        assert_eq!(r.state, TargetState::Confirmed);
        assert_eq!(r.bbox, Some(d.bbox));
    }
}

#[test]
fn confident_detection_is_confirmed_and_non_targets_are_not_candidates() {
    let mut t = mdtc(&[]);
    warm_up(&mut t);
    // Non-target classes and sub-floor scores are not candidates.
    let r = step(
        &mut t,
        &frame(3, None, None),
        &[det(26.0, 20.0, 0.9, 1), det(26.0, 20.0, 0.04, 0)],
    );
    assert_eq!(r.state, TargetState::Absent);
}

#[test]
fn high_iou_low_score_is_associated() {
    let mut t = mdtc(&[]);
    warm_up(&mut t);
    let d = det(26.0, 20.0, 0.1, 0); // where the filter predicts: IoU ~ 1
    let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
    assert_eq!(r.state, TargetState::Associated);
    assert_eq!(r.bbox, Some(d.bbox));
    assert_eq!(r.ncc, None);
}

#[test]
fn medium_iou_passes_ncc_when_it_looks_like_the_target() {
    let mut t = mdtc(&[]);
    warm_up(&mut t);
    // Shifted 8 px from the prediction (x=26): IoU = 4*10 / (2*120 - 40) = 0.2.
    let d = det(34.0, 20.0, 0.1, 0);
    let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
    assert_eq!(r.state, TargetState::Verified, "ncc {:?}", r.ncc);
    assert!(r.ncc.unwrap() >= 0.7);
    assert_eq!(r.bbox, Some(d.bbox));
}

#[test]
fn medium_iou_fails_ncc_then_suspends_until_a_confident_detection() {
    let mut t = mdtc(&[]);
    warm_up(&mut t);
    let decoy = det(34.0, 20.0, 0.1, 0);
    let r = step(&mut t, &frame(3, None, Some(decoy.bbox)), &[decoy]);
    assert_eq!(r.state, TargetState::Absent);
    assert!(r.ncc.unwrap() < 0.7);
    // Suspended: even a perfectly placed low-score candidate is not associated.
    let d = det(28.0, 20.0, 0.2, 0);
    let r = step(&mut t, &frame(4, Some(d.bbox), None), &[d]);
    assert_eq!(r.state, TargetState::Absent);
    // Re-acquisition: a confident detection starts a new track anywhere.
    let d = det(60.0, 40.0, 0.8, 0);
    let r = step(&mut t, &frame(5, Some(d.bbox), None), &[d]);
    assert_eq!(r.state, TargetState::Confirmed);
    let d2 = det(60.0, 40.0, 0.1, 0);
    let r = step(&mut t, &frame(6, Some(d2.bbox), None), &[d2]);
    assert_eq!(r.state, TargetState::Associated);
}

#[test]
fn low_iou_or_no_candidates_is_absent_but_track_survives() {
    let mut t = mdtc(&[]);
    warm_up(&mut t);
    let far = det(70.0, 45.0, 0.2, 0);
    assert_eq!(
        step(&mut t, &frame(3, Some(far.bbox), None), &[far]).state,
        TargetState::Absent
    );
    assert_eq!(
        step(&mut t, &frame(4, None, None), &[]).state,
        TargetState::Absent
    );
    // The filter kept predicting (+2 px/frame): x = 24 + 3 * 2 = 30 at frame 5.
    let d = det(30.0, 20.0, 0.1, 0);
    assert_eq!(
        step(&mut t, &frame(5, Some(d.bbox), None), &[d]).state,
        TargetState::Associated
    );
}

#[test]
fn no_track_yet_is_absent() {
    let mut t = mdtc(&[]);
    let d = det(30.0, 20.0, 0.2, 0);
    assert_eq!(
        step(&mut t, &frame(0, Some(d.bbox), None), &[d]).state,
        TargetState::Absent
    );
    assert_eq!(
        step(&mut t, &frame(1, None, None), &[]),
        TargetResult::absent()
    );
}

#[test]
fn filter_waits_without_candidates_when_configured() {
    let mut t = mdtc(&["mdtc.predict_without_candidates=false"]);
    warm_up(&mut t);
    for i in 3..6 {
        step(&mut t, &frame(i, None, None), &[]);
    }
    // Frozen for three frames, then one step ahead of the last update: x = 24 + 2 = 26.
    let d = det(26.0, 20.0, 0.1, 0);
    assert_eq!(
        step(&mut t, &frame(6, Some(d.bbox), None), &[d]).state,
        TargetState::Associated
    );
}

#[test]
fn max_predict_frames_suspends() {
    let mut t = mdtc(&["mdtc.max_predict_frames=2"]);
    warm_up(&mut t);
    step(&mut t, &frame(3, None, None), &[]);
    step(&mut t, &frame(4, None, None), &[]);
    let d = det(30.0, 20.0, 0.1, 0);
    assert_eq!(
        step(&mut t, &frame(5, Some(d.bbox), None), &[d]).state,
        TargetState::Absent
    );
}

#[test]
fn verified_output_can_be_the_prediction() {
    let mut t = mdtc(&["mdtc.verified_output=\"predicted\""]);
    warm_up(&mut t);
    let d = det(34.0, 20.0, 0.1, 0);
    let r = step(&mut t, &frame(3, Some(d.bbox), None), &[d]);
    assert_eq!(r.state, TargetState::Verified);
    assert!((r.bbox.unwrap().x - 26.0).abs() < 0.5, "{:?}", r.bbox);
}

#[test]
fn confirmation_delays_a_new_track() {
    let mut t = mdtc(&["mdtc.confirm_frames=3"]);
    let states: Vec<_> = (0..4u64)
        .map(|i| {
            let d = det(20.0 + i as f64, 20.0, 0.9, 0);
            step(&mut t, &frame(i, Some(d.bbox), None), &[d]).state
        })
        .collect();
    use TargetState::*;
    assert_eq!(states, vec![Absent, Absent, Confirmed, Confirmed]);
    // A one-frame false alarm never reaches the output.
    let mut t = mdtc(&["mdtc.confirm_frames=2"]);
    let d = det(20.0, 20.0, 0.9, 0);
    assert_eq!(step(&mut t, &frame(0, None, None), &[d]).state, Absent);
    assert_eq!(step(&mut t, &frame(1, None, None), &[]).state, Absent);
    assert_eq!(step(&mut t, &frame(2, None, None), &[d]).state, Absent);
}

#[test]
fn class_veto_drops_a_box_another_class_claims() {
    let bird_and_drone = [det(20.0, 20.0, 0.4, 0), det(20.5, 20.0, 0.8, 1)];
    let mut t = mdtc(&[]);
    assert_eq!(
        step(&mut t, &frame(0, None, None), &bird_and_drone).state,
        TargetState::Confirmed
    );
    let mut t = mdtc(&["mdtc.class_veto_iou=0.5"]);
    assert_eq!(
        step(&mut t, &frame(0, None, None), &bird_and_drone).state,
        TargetState::Absent
    );
}

#[test]
fn coasting_follows_the_target_through_a_gap() {
    let mut t = mdtc(&["mdtc.coast_frames=2"]);
    warm_up(&mut t);
    // The blob keeps moving but the detector misses it: coast while it still looks right.
    let blob = |i: u64| Some(BBox::from_xywh(20.0 + 2.0 * i as f64, 20.0, 12.0, 10.0));
    assert_eq!(
        step(&mut t, &frame(3, blob(3), None), &[]).state,
        TargetState::Coasted
    );
    assert_eq!(
        step(&mut t, &frame(4, blob(4), None), &[]).state,
        TargetState::Coasted
    );
    assert_eq!(
        step(&mut t, &frame(5, blob(5), None), &[]).state,
        TargetState::Absent,
        "limit"
    );
    // Without the blob there is nothing to coast on.
    let mut t = mdtc(&["mdtc.coast_frames=2"]);
    warm_up(&mut t);
    assert_eq!(
        step(&mut t, &frame(3, None, None), &[]).state,
        TargetState::Absent
    );
}

#[test]
fn paper_lets_any_confident_box_take_over_an_owned_track_waits() {
    // A confident box far from the track (a bird across the frame) for three frames.
    let far = |i: u64| det(70.0, 40.0 + i as f64, 0.8, 0);
    let mut paper = mdtc(&[]);
    warm_up(&mut paper);
    let r = step(&mut paper, &frame(3, None, None), &[far(3)]);
    assert_eq!(
        (r.state, r.bbox),
        (TargetState::Confirmed, Some(far(3).bbox))
    );

    let mut owned = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
    warm_up(&mut owned);
    for i in 3..5 {
        let r = step(&mut owned, &frame(i, None, None), &[far(i)]);
        assert_eq!(
            r.state,
            TargetState::Absent,
            "frame {i}: the challenger waits"
        );
    }
    // The third consecutive frame replaces the track.
    let r = step(&mut owned, &frame(5, None, None), &[far(5)]);
    assert_eq!(
        (r.state, r.bbox),
        (TargetState::Confirmed, Some(far(5).bbox))
    );
    // Now the challenger owns the target: a box at the old place is the far one now.
    let r = step(
        &mut owned,
        &frame(6, None, None),
        &[det(32.0, 20.0, 0.9, 0)],
    );
    assert_eq!(r.state, TargetState::Absent);
}

#[test]
fn a_persistent_challenger_wins_even_when_clutter_outscores_it_now_and_then() {
    let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
    warm_up(&mut t);
    // The real drone sits at (70, 40); clutter elsewhere beats its score every other frame.
    let drone = det(70.0, 40.0, 0.6, 0);
    let states: Vec<TargetState> = (3..6u64)
        .map(|i| {
            let clutter = det(5.0 + 10.0 * i as f64, 50.0, 0.9, 0);
            let dets = if i % 2 == 0 {
                vec![drone, clutter]
            } else {
                vec![drone]
            };
            step(&mut t, &frame(i, None, None), &dets).state
        })
        .collect();
    assert_eq!(
        states,
        [
            TargetState::Absent,
            TargetState::Absent,
            TargetState::Confirmed
        ]
    );
}

#[test]
fn two_persistent_objects_do_not_trade_the_target() {
    let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
    warm_up(&mut t);
    // The tracked drone keeps being detected; a static hot spot far away is detected too,
    // a little less confidently.
    for i in 3..40u64 {
        let drone = det(20.0 + 0.5 * i as f64, 20.0, 0.6, 0);
        let spot = det(75.0, 45.0, 0.5, 0);
        let r = step(&mut t, &frame(i, Some(drone.bbox), None), &[drone, spot]);
        assert_eq!(r.bbox, Some(drone.bbox), "frame {i}");
    }
}

#[test]
fn a_clearly_stronger_persistent_object_wins_a_weakly_held_target() {
    let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
    // A clutter spot took the target first and keeps being detected at 0.3.
    let spot = det(75.0, 45.0, 0.3, 0);
    for i in 0..20u64 {
        step(&mut t, &frame(i, None, None), &[spot]);
    }
    // The drone appears elsewhere at 0.6: not at once, but after some frames it owns it.
    let states: Vec<bool> = (20..40u64)
        .map(|i| {
            let drone = det(20.0, 20.0, 0.6, 0);
            step(&mut t, &frame(i, None, None), &[spot, drone]).bbox == Some(drone.bbox)
        })
        .collect();
    assert!(!states[0] && !states[2], "{states:?}");
    assert!(states[15..].iter().all(|&b| b), "{states:?}");
}

#[test]
fn one_weak_frame_of_the_drone_does_not_hand_it_to_waiting_clutter() {
    let mut t = mdtc(&["mdtc.motion_gate=2.0", "mdtc.switch_frames=3"]);
    warm_up(&mut t);
    let spot = det(75.0, 45.0, 0.3, 0);
    for i in 3..12u64 {
        let drone = det(20.0 + 2.0 * i as f64, 20.0, 0.6, 0);
        // Every third frame the drone's box falls below theta_d (it looks like a bird then).
        let drone = if i % 3 == 0 {
            Detection {
                score: 0.2,
                ..drone
            }
        } else {
            drone
        };
        let r = step(&mut t, &frame(i, Some(drone.bbox), None), &[drone, spot]);
        assert_eq!(r.bbox, Some(drone.bbox), "frame {i}");
    }
    // Gone for good: the waiting spot takes over once the track has been unsupported for
    // switch_frames frames.
    let states: Vec<_> = (12..15u64)
        .map(|i| step(&mut t, &frame(i, None, None), &[spot]).bbox)
        .collect();
    assert_eq!(states.last(), Some(&Some(spot.bbox)));
}

#[test]
fn an_owned_track_takes_confident_boxes_in_its_gate_and_ignores_a_far_one() {
    let mut t = mdtc(&["mdtc.motion_gate=2.0"]);
    warm_up(&mut t);
    // The true drone where predicted, and a more confident bird-like box far away.
    let near = det(26.0, 20.0, 0.6, 0);
    let r = step(
        &mut t,
        &frame(3, Some(near.bbox), None),
        &[near, det(75.0, 45.0, 0.95, 0)],
    );
    assert_eq!((r.state, r.bbox), (TargetState::Confirmed, Some(near.bbox)));
    // A challenger that does not persist (it jumps) never takes over.
    for i in 4..10u64 {
        let near = det(20.0 + 2.0 * i as f64, 20.0, 0.6, 0);
        let jumpy = det(if i % 2 == 0 { 75.0 } else { 5.0 }, 50.0, 0.95, 0);
        let r = step(&mut t, &frame(i, Some(near.bbox), None), &[near, jumpy]);
        assert_eq!(r.bbox, Some(near.bbox), "frame {i}");
    }
}

#[test]
fn class_evidence_hides_a_track_the_detector_also_calls_a_bird() {
    let on = ["mdtc.class_evidence=true", "mdtc.evidence_thresh=3.0"];
    let mut t = mdtc(&on);
    // A 0.4 drone box that a 0.6 bird box claims, frame after frame: never reported.
    for i in 0..6u64 {
        let x = 20.0 + 2.0 * i as f64;
        let r = step(
            &mut t,
            &frame(i, None, None),
            &[det(x, 20.0, 0.4, 0), det(x + 0.5, 20.0, 0.6, 1)],
        );
        assert_eq!(r.state, TargetState::Absent, "frame {i}");
    }
    assert!(t.evidence().unwrap() < 0.0);
    // A confident drone nobody else claims is reported from its first box.
    let mut t = mdtc(&on);
    let d = det(20.0, 20.0, 0.8, 0);
    assert_eq!(
        step(&mut t, &frame(0, Some(d.bbox), None), &[d]).state,
        TargetState::Confirmed
    );
    // The paper reports the claimed box as the drone.
    let mut paper = mdtc(&[]);
    let r = step(
        &mut paper,
        &frame(0, None, None),
        &[det(20.0, 20.0, 0.4, 0), det(20.5, 20.0, 0.6, 1)],
    );
    assert_eq!(r.state, TargetState::Confirmed);
}

#[test]
fn low_score_boxes_never_raise_a_track_above_the_evidence_threshold() {
    let mut t = mdtc(&["mdtc.class_evidence=true", "mdtc.evidence_thresh=3.0"]);
    // One confident box (evidence ~2.1 < 3), then the same object at 0.15 frame after frame.
    let first = det(20.0, 20.0, 0.3, 0);
    assert_eq!(
        step(&mut t, &frame(0, None, None), &[first]).state,
        TargetState::Absent
    );
    for i in 1..10u64 {
        let weak = det(20.0 + 0.5 * i as f64, 20.0, 0.15, 0);
        let r = step(&mut t, &frame(i, None, None), &[weak]);
        assert_eq!(r.state, TargetState::Absent, "frame {i}");
    }
    // Confident boxes of it do: the second one in a row reaches the threshold.
    let r = step(&mut t, &frame(10, None, None), &[det(25.0, 20.0, 0.3, 0)]);
    let r2 = step(&mut t, &frame(11, None, None), &[det(25.5, 20.0, 0.3, 0)]);
    assert_eq!(
        (r.state, r2.state),
        (TargetState::Absent, TargetState::Confirmed)
    );
}

#[test]
fn unknown_target_class_is_a_config_error() {
    let mut c = Config::defaults().mdtc;
    c.target_classes = vec!["plane".into()];
    let err = Mdtc::new(c, &names()).err().unwrap().to_string();
    assert!(
        err.contains("plane") && err.contains("drone, bird"),
        "{err}"
    );
}

#[test]
fn the_prediction_follows_the_camera_when_the_pipeline_reports_its_motion() {
    // After the warm-up (target at x = 24, +2 px/frame) the camera pans so the target appears
    // 20 px further right. A low-score candidate there overlaps the motion prediction only if
    // the prediction was moved with the camera.
    let pan: Affine = [[1.0, 0.0, 20.0], [0.0, 1.0, 0.0]];
    let moved = det(26.0 + 20.0, 20.0, 0.2, 0);
    for (motion, want) in [
        (None, TargetState::Absent),
        (Some(pan), TargetState::Associated),
    ] {
        let mut t = mdtc(&[]);
        warm_up(&mut t);
        let f = frame(3, Some(moved.bbox), None);
        let ctx = FrameContext {
            camera_motion: motion,
            ..FrameContext::from_frame(&f)
        };
        let TrackerOutput::Single(r) = t.update(&ctx, &[moved]) else {
            panic!("single-target output")
        };
        assert_eq!(r.state, want, "camera motion {motion:?}");
    }
}
