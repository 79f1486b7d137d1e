//! Detection accuracy: per-class AP50 and AP50-95 computed as pycocotools' `COCOeval` does for
//! boxes (one area range, `maxDets` = 100 per image and class, no crowd regions), plus
//! precision / recall / F1 at one operating score threshold (IoU 0.5).
//!
//! Per frame and class, detections are taken in descending score order and each is matched to
//! the still-unmatched ground-truth box with the highest IoU, if that IoU >= t (for each of the
//! ten thresholds t = 0.50, 0.55, ..., 0.95). Over the whole set, detections are sorted by score
//! (stable: frame order breaks ties), precision is made monotone from the right, and AP is the
//! mean of the precision at the 101 recall points 0.00, 0.01, ..., 1.00 (the first detection at
//! which recall reaches the point; 0 where recall never does).

use crate::core::{BBox, ClassId, Detection};

/// IoU thresholds 0.50:0.05:0.95, computed as numpy's `linspace` does (pycocotools'
/// `iouThrs`), so boundary cases match it exactly.
pub fn iou_thresholds() -> [f64; 10] {
    let step = (0.95 - 0.5) / 9.0;
    std::array::from_fn(|i| if i == 9 { 0.95 } else { i as f64 * step + 0.5 })
}

/// COCO keeps at most this many detections per image and class.
pub const MAX_DETS: usize = 100;

/// One labelled object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    pub bbox: BBox,
    pub class: ClassId,
}

/// Scores of one class. `None` where a value is undefined (no ground truth for AP and recall,
/// no detections above the threshold for precision).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassMetrics {
    pub ap50: Option<f64>,
    pub ap50_95: Option<f64>,
    pub precision: Option<f64>,
    pub recall: Option<f64>,
    pub f1: Option<f64>,
    /// Mean IoU of the detections at or above the threshold that match an object at IoU 0.5
    /// (how tight the reported boxes are); `None` without such matches.
    pub mean_iou: Option<f64>,
    /// Ground-truth objects.
    pub gt: usize,
    /// Detections at or above the threshold that match no object of their class at IoU 0.5.
    pub false_positives: usize,
    /// Detections (all scores) and those at or above the threshold.
    #[serde(skip)]
    pub detections: usize,
    #[serde(skip)]
    pub reported: usize,
}

/// One detection's record: its score, whether it matched at each IoU threshold, and the IoU of
/// its match at 0.5 (0 when unmatched).
#[derive(Debug, Clone, Copy)]
struct DetRecord {
    score: f32,
    matched: [bool; 10],
    iou50: f64,
}

#[derive(Debug, Clone, Default)]
struct ClassRecord {
    gt: usize,
    /// In frame order.
    dets: Vec<DetRecord>,
}

/// Accumulates frames, then scores every class.
#[derive(Debug, Clone)]
pub struct DetectionEvaluator {
    classes: Vec<ClassRecord>,
    thresholds: [f64; 10],
}

impl DetectionEvaluator {
    pub fn new(num_classes: usize) -> Self {
        Self {
            classes: vec![ClassRecord::default(); num_classes],
            thresholds: iou_thresholds(),
        }
    }

    pub fn num_classes(&self) -> usize {
        self.classes.len()
    }

    /// Adds one frame; classes beyond `num_classes` are added as they appear.
    pub fn add_frame(&mut self, truth: &[GroundTruth], detections: &[Detection]) {
        let top = truth
            .iter()
            .map(|g| g.class)
            .chain(detections.iter().map(|d| d.class))
            .max();
        if let Some(top) = top
            && top as usize >= self.classes.len()
        {
            self.classes
                .resize(top as usize + 1, ClassRecord::default());
        }
        for (class, record) in self.classes.iter_mut().enumerate() {
            let class = class as ClassId;
            let gts: Vec<&BBox> = truth
                .iter()
                .filter(|g| g.class == class)
                .map(|g| &g.bbox)
                .collect();
            let mut dets: Vec<&Detection> =
                detections.iter().filter(|d| d.class == class).collect();
            record.gt += gts.len();
            if dets.is_empty() {
                continue;
            }
            // Stable sort, as pycocotools' mergesort: equal scores keep their order.
            dets.sort_by(|a, b| b.score.total_cmp(&a.score));
            dets.truncate(MAX_DETS);
            let ious: Vec<Vec<f64>> = dets
                .iter()
                .map(|d| gts.iter().map(|g| d.bbox.iou(g)).collect())
                .collect();
            let mut matched = vec![[false; 10]; dets.len()];
            let mut iou50 = vec![0.0; dets.len()];
            for (t, &thresh) in self.thresholds.iter().enumerate() {
                let mut taken = vec![false; gts.len()];
                for (d, row) in ious.iter().enumerate() {
                    // pycocotools: best unmatched gt with IoU >= min(t, 1 - 1e-10).
                    let mut best = thresh.min(1.0 - 1e-10);
                    let mut hit = None;
                    for (g, &iou) in row.iter().enumerate() {
                        if taken[g] || iou < best {
                            continue;
                        }
                        best = iou;
                        hit = Some(g);
                    }
                    if let Some(g) = hit {
                        taken[g] = true;
                        matched[d][t] = true;
                        if t == 0 {
                            iou50[d] = best;
                        }
                    }
                }
            }
            record.dets.extend(
                dets.iter()
                    .zip(matched)
                    .zip(iou50)
                    .map(|((d, matched), iou50)| DetRecord {
                        score: d.score,
                        matched,
                        iou50,
                    }),
            );
        }
    }

    /// Scores every class; P/R/F1 count detections with `score >= score_thresh` at IoU 0.5.
    pub fn finish(&self, score_thresh: f32) -> Vec<ClassMetrics> {
        self.classes
            .iter()
            .map(|r| score_class(r, score_thresh))
            .collect()
    }
}

fn score_class(record: &ClassRecord, score_thresh: f32) -> ClassMetrics {
    let mut order: Vec<usize> = (0..record.dets.len()).collect();
    order.sort_by(|&a, &b| record.dets[b].score.total_cmp(&record.dets[a].score));
    let aps: Option<Vec<f64>> = (record.gt > 0).then(|| {
        (0..10)
            .map(|t| {
                let hits: Vec<bool> = order.iter().map(|&i| record.dets[i].matched[t]).collect();
                average_precision(&hits, record.gt)
            })
            .collect()
    });
    let above: Vec<&DetRecord> = record
        .dets
        .iter()
        .filter(|d| d.score >= score_thresh)
        .collect();
    let hits: Vec<f64> = above
        .iter()
        .filter(|d| d.matched[0])
        .map(|d| d.iou50)
        .collect();
    let tp = hits.len();
    let precision = (!above.is_empty()).then(|| tp as f64 / above.len() as f64);
    let recall = (record.gt > 0).then(|| tp as f64 / record.gt as f64);
    let f1 = match (precision, recall) {
        (Some(p), Some(r)) if p + r > 0.0 => Some(2.0 * p * r / (p + r)),
        (Some(_), Some(_)) => Some(0.0),
        _ => None,
    };
    ClassMetrics {
        ap50: aps.as_ref().map(|a| a[0]),
        ap50_95: aps.as_ref().map(|a| a.iter().sum::<f64>() / a.len() as f64),
        precision,
        recall,
        f1,
        mean_iou: (tp > 0).then(|| hits.iter().sum::<f64>() / tp as f64),
        gt: record.gt,
        false_positives: above.len() - tp,
        detections: record.dets.len(),
        reported: above.len(),
    }
}

/// COCO 101-point interpolated AP of detections in descending score order (`hits[i]` = the
/// i-th is a true positive) against `num_gt` objects.
pub fn average_precision(hits: &[bool], num_gt: usize) -> f64 {
    if num_gt == 0 {
        return 0.0;
    }
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut recall = Vec::with_capacity(hits.len());
    let mut precision = Vec::with_capacity(hits.len());
    for &hit in hits {
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        recall.push(tp as f64 / num_gt as f64);
        // pycocotools adds np.spacing(1) to the denominator.
        precision.push(tp as f64 / ((tp + fp) as f64 + f64::EPSILON));
    }
    // Monotone envelope from the right.
    for i in (1..precision.len()).rev() {
        if precision[i] > precision[i - 1] {
            precision[i - 1] = precision[i];
        }
    }
    let mut sum = 0.0;
    for k in 0..=100 {
        // numpy's linspace(0, 1, 101): k * 0.01, with the end point exactly 1.
        let r = if k == 100 { 1.0 } else { k as f64 * 0.01 };
        // searchsorted(side = "left"): the first index with recall >= r.
        let i = recall.partition_point(|&x| x < r);
        if i < precision.len() {
            sum += precision[i];
        }
    }
    sum / 101.0
}

/// Median and 95th percentile of `values` (see [`quantiles`]); `None` when empty.
pub fn median_p95(values: &[f64]) -> Option<(f64, f64)> {
    quantiles(values, &[0.5, 0.95]).map(|q| (q[0], q[1]))
}

/// The `ps` quantiles of `values` (linear interpolation between order statistics, as numpy's
/// default); `None` when empty.
pub fn quantiles(values: &[f64], ps: &[f64]) -> Option<Vec<f64>> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let pos = p.clamp(0.0, 1.0) * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    Some(ps.iter().map(|&p| q(p)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(x: f64, y: f64, w: f64, h: f64, class: ClassId) -> GroundTruth {
        GroundTruth {
            bbox: BBox::from_xywh(x, y, w, h),
            class,
        }
    }

    fn det(x: f64, y: f64, w: f64, h: f64, score: f32, class: ClassId) -> Detection {
        Detection::new(BBox::from_xywh(x, y, w, h), score, class)
    }

    /// The worked example (class 0 = drone, 1 = bird, 2 = a class with no objects), with the
    /// answer derived by hand below and confirmed with pycocotools 2.0 `COCOeval` (bbox, one
    /// area range, maxDets 100): drone AP50 = 0.950495..., AP50-95 = 0.557755...; bird 1.0.
    ///
    /// Frame 1: drone A (0,0,10,10), drone B (20,20,10,10), bird (0,0,10,10).
    ///   d1 0.9 on A (IoU 1); d2 0.8 at (21,21,10,10): IoU with B = 81/119 = 0.681; d3 0.3 far
    ///   away (FP); a bird 0.95 on the bird (matches only the bird: classes never mix).
    /// Frame 2: drone C (0,0,20,20). d4 0.7 (0,0,20,18): IoU 0.9; d5 0.6 (1,1,20,20): IoU 0.822
    ///   but C is taken by d4, so a duplicate (FP).
    /// Frame 3: drone D (5,5,10,10). d6 0.5 (5,5,10,5): IoU exactly 0.5 (TP at t = 0.50 only).
    ///
    /// By score: d1 d2 d4 d5 d6 d3, 4 objects.
    /// - t = 0.50: TP TP TP FP TP FP. Recall .25 .5 .75 .75 1 1; precision after the envelope
    ///   1 1 1 .8 .8 .667. Recall points 0.00-0.75 (76 of them) take 1, 0.76-1.00 (25) take
    ///   0.8: AP = (76 + 20) / 101 = 96/101.
    /// - t = 0.55-0.65 (d6 now FP): recall stops at .75: AP = 76/101.
    /// - t = 0.70-0.90 (d2 FP too): TP FP TP FP FP FP, recall .25 .25 .5 .5 .5 .5, envelope
    ///   1 .667 .667 .5 .4 .333: points 0-0.25 (26) take 1, 0.26-0.50 (25) take 2/3:
    ///   AP = (26 + 50/3) / 101.
    /// - t = 0.95 (d4 FP too): only d1: AP = 26/101.
    ///   AP50-95 = (96 + 3*76 + 5*(26 + 50/3) + 26) / 1010 = 169/303.
    ///
    /// At score >= 0.25 all six drone detections count: TP (IoU 0.5) = 4, P = 4/6, R = 1,
    /// F1 = 0.8; at >= 0.55: d1 d2 d4 d5, P = R = 0.75.
    #[test]
    fn worked_example_matches_pycocotools() {
        let mut ev = DetectionEvaluator::new(3);
        ev.add_frame(
            &[
                gt(0.0, 0.0, 10.0, 10.0, 0),
                gt(20.0, 20.0, 10.0, 10.0, 0),
                gt(0.0, 0.0, 10.0, 10.0, 1),
            ],
            &[
                det(50.0, 50.0, 10.0, 10.0, 0.3, 0),
                det(0.0, 0.0, 10.0, 10.0, 0.9, 0),
                det(21.0, 21.0, 10.0, 10.0, 0.8, 0),
                det(0.0, 0.0, 10.0, 10.0, 0.95, 1),
            ],
        );
        ev.add_frame(
            &[gt(0.0, 0.0, 20.0, 20.0, 0)],
            &[
                det(1.0, 1.0, 20.0, 20.0, 0.6, 0),
                det(0.0, 0.0, 20.0, 18.0, 0.7, 0),
            ],
        );
        ev.add_frame(
            &[gt(5.0, 5.0, 10.0, 10.0, 0)],
            &[
                det(5.0, 5.0, 10.0, 5.0, 0.5, 0),
                det(70.0, 0.0, 5.0, 5.0, 0.9, 2),
            ],
        );
        let m = ev.finish(0.25);
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
        assert!(close(m[0].ap50, 96.0 / 101.0), "{:?}", m[0]);
        assert!(close(m[0].ap50, 0.950_495_049_504_950_4));
        assert!(close(m[0].ap50_95, 169.0 / 303.0), "{:?}", m[0]);
        assert!(close(m[0].ap50_95, 0.557_755_775_577_557_7));
        assert!(close(m[0].precision, 4.0 / 6.0) && close(m[0].recall, 1.0));
        assert!(close(m[0].f1, 0.8));
        assert_eq!((m[0].gt, m[0].detections, m[0].reported), (4, 6, 6));
        // Matched at 0.5: d2 (IoU 1), d3 (81/119), d5 (360/400), d6 (50/100); d1, d4 unmatched.
        assert!(close(m[0].mean_iou, (1.0 + 81.0 / 119.0 + 0.9 + 0.5) / 4.0));
        assert_eq!(m[0].false_positives, 2);
        assert!(close(m[1].ap50, 1.0) && close(m[1].ap50_95, 1.0));
        assert!(close(m[1].precision, 1.0) && m[1].gt == 1);
        // No objects of class 2: AP and recall undefined, its one detection is a false alarm.
        assert_eq!((m[2].ap50, m[2].recall, m[2].f1), (None, None, None));
        assert!(close(m[2].precision, 0.0));
        assert_eq!((m[2].mean_iou, m[2].false_positives), (None, 1));

        let m = ev.finish(0.55);
        assert!(close(m[0].precision, 0.75) && close(m[0].recall, 0.75));
        assert_eq!(m[0].reported, 4);
        // Nothing above the threshold: precision undefined, recall 0.
        let m = ev.finish(0.99);
        assert_eq!(m[0].precision, None);
        assert!(close(m[0].recall, 0.0));
    }

    #[test]
    fn ap_edge_cases() {
        assert_eq!(average_precision(&[], 3), 0.0);
        assert!((average_precision(&[true, true], 2) - 1.0).abs() < 1e-12);
        // One of two found, first: recall points 0-0.5 (51) at precision 1.
        assert!((average_precision(&[true], 2) - 51.0 / 101.0).abs() < 1e-12);
        // A false alarm ranked first halves the precision at every recall point.
        assert!((average_precision(&[false, true], 1) - 0.5).abs() < 1e-12);
        assert!((iou_thresholds()[3] - 0.65).abs() < 1e-15 && iou_thresholds()[9] == 0.95);
    }

    #[test]
    fn percentiles_interpolate() {
        assert_eq!(median_p95(&[]), None);
        assert_eq!(median_p95(&[3.0]), Some((3.0, 3.0)));
        let v: Vec<f64> = (1..=21).map(f64::from).collect();
        assert_eq!(median_p95(&v), Some((11.0, 20.0)));
        let (m, p) = median_p95(&[4.0, 1.0, 2.0, 3.0]).unwrap();
        assert!((m - 2.5).abs() < 1e-12 && (p - 3.85).abs() < 1e-12);
    }
}
