//! Simulated detector output made from ground-truth labels with the errors real detectors make,
//! so trackers can be measured on real videos before a trained detector exists.
//!
//! Per labelled object and frame: misses (independent, more for small objects, and bursts of
//! consecutive misses), centre and size jitter, a score drawn on the logit scale (so a share of
//! true detections fall below theta_d), class confusion that persists over a few frames (a bird
//! also reported as a drone at the same place, as a class-aware NMS lets through), and background
//! decoys of the target class, mostly at low scores. Everything is seeded: same seed, same output.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use serde::Deserialize;

use crate::core::{BBox, ClassId, Detection};

/// Error rates of the simulated detector; [`Default`] is the profile the benchmarks use.
#[derive(Debug, Clone)]
pub struct ErrorModel {
    /// Probability that a visible object is missed in a frame.
    pub miss_rate: f64,
    /// Objects with a smaller area (px^2) are missed more often ...
    pub small_area: f64,
    /// ... by this much more.
    pub small_extra_miss: f64,
    /// Per-frame probability that a run of consecutive misses starts (clutter, blur, occlusion).
    pub burst_start: f64,
    /// Probability that such a run continues into the next frame.
    pub burst_continue: f64,
    /// Standard deviation of the centre error, as a fraction of the box size.
    pub centre_jitter: f64,
    /// Standard deviation of the log size error.
    pub size_jitter: f64,
    /// Score of a correct detection: sigmoid(N(mean, sd)).
    pub score_logit: (f64, f64),
    /// Per-frame probability that a non-target object starts being reported as the target class.
    pub confusion_start: f64,
    pub confusion_continue: f64,
    /// Score of the confused (wrong-class) report.
    pub confused_logit: (f64, f64),
    /// Mean number of target-class background decoys per frame, and their score.
    pub decoys_per_frame: f64,
    pub decoy_logit: (f64, f64),
}

impl Default for ErrorModel {
    fn default() -> Self {
        Self {
            miss_rate: 0.08,
            small_area: 100.0,
            small_extra_miss: 0.12,
            burst_start: 0.02,
            burst_continue: 0.85,
            centre_jitter: 0.06,
            size_jitter: 0.08,
            score_logit: (0.6, 1.4),
            confusion_start: 0.06,
            confusion_continue: 0.8,
            confused_logit: (-0.3, 1.2),
            decoys_per_frame: 0.4,
            decoy_logit: (-3.0, 1.2),
        }
    }
}

/// One labelled object of an `ir-drone` label file (`objects[t]`).
#[derive(Debug, Clone, Deserialize)]
pub struct LabelledObject {
    pub id: u64,
    pub cls: String,
    #[serde(rename = "box")]
    pub bbox: [f64; 4],
}

/// The parts of an `ir-drone` `NAME.json` the simulation needs.
#[derive(Debug, Clone, Deserialize)]
pub struct ObjectLabels {
    pub width: u32,
    pub height: u32,
    pub objects: Vec<Vec<LabelledObject>>,
}

/// Per-object state carried from frame to frame.
#[derive(Default, Clone, Copy)]
struct ObjectState {
    in_burst: bool,
    confused: bool,
}

/// Simulated detections of one sequence as `(0-based frame, detection)`, in frame order.
/// `class_names` are the simulated detector's classes; label classes match them case-insensitively
/// and `target` is the class decoys and confusions are reported as.
pub fn simulate(
    labels: &ObjectLabels,
    class_names: &[String],
    target: ClassId,
    model: &ErrorModel,
    seed: u64,
) -> Vec<(u64, Detection)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let std_normal = Normal::new(0.0, 1.0).expect("unit normal");
    let decoys = Poisson::new(model.decoys_per_frame.max(1e-9)).expect("positive rate");
    let mut states: std::collections::HashMap<u64, ObjectState> = Default::default();
    let mut out = Vec::new();
    let score = |rng: &mut ChaCha8Rng, (mean, sd): (f64, f64)| {
        let z: f64 = std_normal.sample(rng);
        (1.0 / (1.0 + (-(mean + sd * z)).exp())) as f32
    };
    for (t, objects) in labels.objects.iter().enumerate() {
        let t = t as u64;
        for obj in objects {
            let Some(class) = class_names
                .iter()
                .position(|c| c.eq_ignore_ascii_case(&obj.cls))
            else {
                continue;
            };
            let class = class as ClassId;
            let [x, y, w, h] = obj.bbox;
            let st = states.entry(obj.id).or_default();
            st.in_burst = rng.random_bool(if st.in_burst {
                model.burst_continue
            } else {
                model.burst_start
            });
            st.confused = class != target
                && rng.random_bool(if st.confused {
                    model.confusion_continue
                } else {
                    model.confusion_start
                });
            let st = *st;
            let miss = model.miss_rate
                + if w * h < model.small_area {
                    model.small_extra_miss
                } else {
                    0.0
                };
            if st.in_burst || rng.random_bool(miss.clamp(0.0, 1.0)) {
                continue;
            }
            let jitter = |rng: &mut ChaCha8Rng, sd: f64| sd * std_normal.sample(rng);
            let (cx, cy) = (
                x + w / 2.0 + jitter(&mut rng, model.centre_jitter) * w,
                y + h / 2.0 + jitter(&mut rng, model.centre_jitter) * h,
            );
            let (sw, sh) = (
                w * jitter(&mut rng, model.size_jitter).exp(),
                h * jitter(&mut rng, model.size_jitter).exp(),
            );
            let bbox = BBox::from_cxcywh(cx, cy, sw, sh);
            out.push((
                t,
                Detection::new(bbox, score(&mut rng, model.score_logit), class),
            ));
            if st.confused {
                out.push((
                    t,
                    Detection::new(bbox, score(&mut rng, model.confused_logit), target),
                ));
            }
        }
        let n: f64 = decoys.sample(&mut rng);
        for _ in 0..n as usize {
            let (w, h) = (rng.random_range(5.0..20.0), rng.random_range(4.0..16.0));
            let x = rng.random_range(0.0..(labels.width as f64 - w).max(1.0));
            let y = rng.random_range(0.0..(labels.height as f64 - h).max(1.0));
            let bbox = BBox::from_xywh(x, y, w, h);
            out.push((
                t,
                Detection::new(bbox, score(&mut rng, model.decoy_logit), target),
            ));
        }
    }
    out
}

/// Formats detections as replay `det.txt` rows: `frame(1-based),-1,x,y,w,h,score,class`.
pub fn to_det_txt(detections: &[(u64, Detection)]) -> String {
    let mut s = String::new();
    for (t, d) in detections {
        let [x, y, w, h] = d.bbox.xywh();
        s.push_str(&format!(
            "{},-1,{x:.2},{y:.2},{w:.2},{h:.2},{:.4},{}\n",
            t + 1,
            d.score,
            d.class
        ));
    }
    s
}

/// A per-sequence seed: the base seed mixed with the name (FNV-1a), so sequences differ but
/// every run gives the same detections.
pub fn sequence_seed(base: u64, name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325 ^ base, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Frame, FrameWindow, Pixels};
    use crate::detect::Detector;
    use crate::detect::replay::ReplayDetector;

    fn names() -> Vec<String> {
        ["drone", "bird"].map(String::from).to_vec()
    }

    fn labels(cls: &str, frames: usize) -> ObjectLabels {
        let obj = LabelledObject {
            id: 1,
            cls: cls.into(),
            bbox: [100.0, 100.0, 16.0, 12.0],
        };
        ObjectLabels {
            width: 320,
            height: 256,
            objects: vec![vec![obj]; frames],
        }
    }

    #[test]
    fn deterministic_and_seed_dependent() {
        let l = labels("DRONE", 200);
        let a = simulate(&l, &names(), 0, &ErrorModel::default(), 1);
        assert_eq!(a, simulate(&l, &names(), 0, &ErrorModel::default(), 1));
        assert_ne!(a, simulate(&l, &names(), 0, &ErrorModel::default(), 2));
    }

    #[test]
    fn perfect_model_reproduces_labels() {
        let model = ErrorModel {
            miss_rate: 0.0,
            small_extra_miss: 0.0,
            burst_start: 0.0,
            centre_jitter: 0.0,
            size_jitter: 0.0,
            confusion_start: 0.0,
            decoys_per_frame: 0.0,
            ..ErrorModel::default()
        };
        let dets = simulate(&labels("DRONE", 50), &names(), 0, &model, 3);
        assert_eq!(dets.len(), 50);
        assert!(
            dets.iter()
                .all(|(_, d)| d.bbox == BBox::from_xywh(100.0, 100.0, 16.0, 12.0))
        );
    }

    #[test]
    fn default_model_has_misses_low_scores_confusions_and_decoys() {
        let model = ErrorModel::default();
        let drone = simulate(&labels("DRONE", 3000), &names(), 0, &model, 5);
        let near = |d: &Detection| d.bbox.iou(&BBox::from_xywh(100.0, 100.0, 16.0, 12.0)) > 0.3;
        let hits: Vec<_> = drone.iter().filter(|(_, d)| near(d)).collect();
        let missed = 1.0 - hits.len() as f64 / 3000.0;
        assert!((0.1..0.45).contains(&missed), "miss share {missed}");
        let low = hits.iter().filter(|(_, d)| d.score < 0.25).count() as f64 / hits.len() as f64;
        assert!((0.05..0.3).contains(&low), "low-score share {low}");
        let decoys = drone.iter().filter(|(_, d)| !near(d)).count() as f64 / 3000.0;
        assert!((0.3..0.5).contains(&decoys), "decoys per frame {decoys}");
        let bird = simulate(&labels("BIRD", 3000), &names(), 0, &model, 5);
        let as_drone = bird.iter().filter(|(_, d)| d.class == 0 && near(d)).count() as f64 / 3000.0;
        assert!(
            (0.1..0.4).contains(&as_drone),
            "bird reported as drone {as_drone}"
        );
    }

    #[test]
    fn det_txt_round_trips_through_replay() {
        let dets = simulate(&labels("BIRD", 20), &names(), 0, &ErrorModel::default(), 9);
        let text = to_det_txt(&dets);
        let mut replay = ReplayDetector::from_text(&text, names()).unwrap();
        let mut replayed = 0;
        for t in 0..20u64 {
            let frame = Frame::new(t, 2, 2, Pixels::Gray8(vec![0; 4])).unwrap();
            let got = replay
                .detect(FrameWindow::still(&frame), None)
                .unwrap()
                .detections;
            let want: Vec<_> = dets
                .iter()
                .filter(|(f, _)| *f == t)
                .map(|(_, d)| d)
                .collect();
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want) {
                assert_eq!(g.class, w.class);
                assert!((g.score - w.score).abs() < 1e-4 && (g.bbox.x - w.bbox.x).abs() < 0.01);
            }
            replayed += got.len();
        }
        assert_eq!(replayed, dets.len());
        assert!(text.lines().all(|l| l.split(',').count() == 8));
    }
}
