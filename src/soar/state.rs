//! The policy's view of a window of frames: nine numbers, the paper's indirect perception
//! (what the frames and the detector's answers say, never the labels).
//!
//! Box motion and lost tracks come from a light association of the window's own detections
//! (nearest centre, frame to frame), not from the stream's tracker: the policy sits in the
//! detection stage and so works the same under every tracker.

use serde::{Deserialize, Serialize};

use crate::core::{BBox, Frame, Pixels};
use crate::detect::DetectorOutput;

/// Number of state features.
pub const FEATURES: usize = 9;

/// Names of the features, in order (the policy cards and `soar collect` use them).
pub const FEATURE_NAMES: [&str; FEATURES] = [
    "size_index",
    "laplacian_var",
    "activation",
    "conf_mean",
    "conf_min",
    "objects",
    "motion_px",
    "lost_frac",
    "prev_action",
];

/// A window's state, raw (sizes as indices scaled to 0..1, the rest in their own units).
pub type State = [f32; FEATURES];

/// A track of the light association that is unseen this many frames counts as lost.
const LOST_AFTER: u32 = 3;
/// Chains unseen this long are forgotten.
const FORGET_AFTER: u32 = 30;
/// Chains kept at most (the oldest unseen go first).
const MAX_CHAINS: usize = 32;

#[derive(Debug, Clone)]
struct Chain {
    centre: [f64; 2],
    size: f64,
    unseen: u32,
}

/// What the frames of the current window showed; [`WindowObserver::finish`] turns it into the
/// observed part of a [`State`].
#[derive(Debug, Clone)]
pub struct WindowObserver {
    score_floor: f32,
    chains: Vec<Chain>,
    frames: u32,
    laplacian_sum: f64,
    activation_sum: f64,
    conf_sum: f64,
    conf_min: f32,
    objects: u64,
    motion_sum: f64,
    motion_n: u64,
}

/// The seven observed features of a window (the two size features come from the policy).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub laplacian_var: f32,
    pub activation: f32,
    pub conf_mean: f32,
    pub conf_min: f32,
    pub objects: f32,
    pub motion_px: f32,
    pub lost_frac: f32,
}

impl Observation {
    /// The full state with the window's size index and the previous action, each out of
    /// `sizes` choices.
    pub fn state(&self, size_index: usize, prev_action: usize, sizes: usize) -> State {
        let scale = |i: usize| i as f32 / (sizes.max(2) - 1) as f32;
        [
            scale(size_index),
            self.laplacian_var,
            self.activation,
            self.conf_mean,
            self.conf_min,
            self.objects,
            self.motion_px,
            self.lost_frac,
            scale(prev_action),
        ]
    }
}

impl WindowObserver {
    pub fn new(score_floor: f32) -> Self {
        Self {
            score_floor,
            chains: Vec::new(),
            frames: 0,
            laplacian_sum: 0.0,
            activation_sum: 0.0,
            conf_sum: 0.0,
            conf_min: f32::INFINITY,
            objects: 0,
            motion_sum: 0.0,
            motion_n: 0,
        }
    }

    /// Frames observed in the current window.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Adds one frame and what the detector returned for it.
    pub fn observe(&mut self, frame: &Frame, output: &DetectorOutput) {
        self.frames += 1;
        self.laplacian_sum += laplacian_variance(frame);
        self.activation_sum += output.activation.unwrap_or(0.0) as f64;
        let boxes: Vec<BBox> = output
            .detections
            .iter()
            .filter(|d| d.score >= self.score_floor)
            .map(|d| {
                self.conf_sum += d.score as f64;
                self.conf_min = self.conf_min.min(d.score);
                d.bbox
            })
            .collect();
        self.objects += boxes.len() as u64;
        self.associate(&boxes);
    }

    /// Nearest-centre matching of the frame's boxes to the chains, greedily by distance; a box
    /// further than twice its size (plus 4 px) from every chain starts a new one.
    fn associate(&mut self, boxes: &[BBox]) {
        for c in &mut self.chains {
            c.unseen += 1;
        }
        let mut pairs = Vec::new();
        for (bi, b) in boxes.iter().enumerate() {
            let [x, y] = b.centre();
            for (ci, c) in self.chains.iter().enumerate() {
                let d = (x - c.centre[0]).hypot(y - c.centre[1]);
                if d <= 2.0 * c.size.max(b.w.max(b.h)) + 4.0 {
                    pairs.push((d, bi, ci));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut box_used = vec![false; boxes.len()];
        let mut chain_used = vec![false; self.chains.len()];
        for (d, bi, ci) in pairs {
            if box_used[bi] || chain_used[ci] {
                continue;
            }
            box_used[bi] = true;
            chain_used[ci] = true;
            self.motion_sum += d;
            self.motion_n += 1;
            let b = &boxes[bi];
            self.chains[ci] = Chain {
                centre: b.centre(),
                size: b.w.max(b.h),
                unseen: 0,
            };
        }
        self.chains.retain(|c| c.unseen <= FORGET_AFTER);
        for (b, _) in boxes.iter().zip(&box_used).filter(|(_, used)| !**used) {
            if self.chains.len() >= MAX_CHAINS {
                let oldest = (0..self.chains.len())
                    .max_by_key(|&i| self.chains[i].unseen)
                    .expect("chains is not empty");
                self.chains.swap_remove(oldest);
            }
            self.chains.push(Chain {
                centre: b.centre(),
                size: b.w.max(b.h),
                unseen: 0,
            });
        }
    }

    /// The window's observation; starts the next window (the association carries on).
    pub fn finish(&mut self) -> Observation {
        let n = self.frames.max(1) as f64;
        let conf_n = self.objects.max(1) as f64;
        let o = Observation {
            laplacian_var: (self.laplacian_sum / n) as f32,
            activation: (self.activation_sum / n) as f32,
            conf_mean: (self.conf_sum / conf_n) as f32,
            conf_min: if self.objects == 0 {
                0.0
            } else {
                self.conf_min
            },
            objects: (self.objects as f64 / n) as f32,
            motion_px: if self.motion_n == 0 {
                0.0
            } else {
                (self.motion_sum / self.motion_n as f64) as f32
            },
            // The paper's: the share of tracks lost (unmatched > 3 frames) at the window's end.
            lost_frac: if self.chains.is_empty() {
                0.0
            } else {
                let lost = self.chains.iter().filter(|c| c.unseen > LOST_AFTER).count();
                lost as f32 / self.chains.len() as f32
            },
        };
        let chains = std::mem::take(&mut self.chains);
        *self = Self::new(self.score_floor);
        self.chains = chains;
        o
    }

    /// The stream restarted: forget everything.
    pub fn reset(&mut self) {
        *self = Self::new(self.score_floor);
    }
}

/// Variance of the 4-neighbour Laplacian of the grey frame (values on a 0..255 scale), sampled
/// on every second row and column: a blur/texture measure that costs a few microseconds.
pub fn laplacian_variance(frame: &Frame) -> f64 {
    let g = frame.gray();
    let (w, h) = (g.width(), g.height());
    if w < 3 || h < 3 {
        return 0.0;
    }
    let scale = match frame.pixels() {
        Pixels::Gray16(_) => 255.0 / 65535.0,
        _ => 1.0,
    };
    let (mut sum, mut sq, mut n) = (0.0f64, 0.0f64, 0u64);
    for y in (1..h - 1).step_by(2) {
        for x in (1..w - 1).step_by(2) {
            let l = g.get(x - 1, y) + g.get(x + 1, y) + g.get(x, y - 1) + g.get(x, y + 1)
                - 4.0 * g.get(x, y);
            let l = l as f64 * scale;
            sum += l;
            sq += l * l;
            n += 1;
        }
    }
    let mean = sum / n as f64;
    (sq / n as f64 - mean * mean).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::Detection;

    fn frame(pixels: Vec<u8>, w: u32, h: u32) -> Frame {
        Frame::new(0, w, h, Pixels::Gray8(pixels)).unwrap()
    }

    fn output(boxes: &[(f64, f64, f32)]) -> DetectorOutput {
        DetectorOutput {
            detections: boxes
                .iter()
                .map(|&(x, y, s)| Detection::new(BBox::from_xywh(x, y, 10.0, 10.0), s, 0))
                .collect(),
            ..DetectorOutput::default()
        }
    }

    #[test]
    fn a_flat_frame_has_no_laplacian_and_a_sharp_edge_more_than_a_blurred_one() {
        assert_eq!(laplacian_variance(&frame(vec![90; 64], 8, 8)), 0.0);
        // A sharp edge: the samples beside it see +-255, the rest 0.
        let edge: Vec<u8> = (0..64).map(|i| if i % 8 < 4 { 255 } else { 0 }).collect();
        let sharp = laplacian_variance(&frame(edge, 8, 8));
        // The same edge blurred over three columns.
        let ramp = [255, 255, 255, 191, 64, 0, 0, 0];
        let soft: Vec<u8> = (0..64).map(|i| ramp[i % 8]).collect();
        let blurred = laplacian_variance(&frame(soft, 8, 8));
        assert!(sharp > 1e4 && blurred < sharp / 4.0, "{sharp} {blurred}");
    }

    #[test]
    fn a_window_reports_confidence_objects_motion_and_lost_tracks() {
        let f = frame(vec![0; 64], 8, 8);
        let mut w = WindowObserver::new(0.3);
        // One object moving 3 px per frame, a low-score box that must not count, then gone.
        w.observe(&f, &output(&[(10.0, 10.0, 0.9), (50.0, 50.0, 0.1)]));
        w.observe(&f, &output(&[(13.0, 10.0, 0.7)]));
        for _ in 0..4 {
            w.observe(&f, &output(&[]));
        }
        let o = w.finish();
        assert_eq!(w.frames(), 0);
        assert!((o.conf_mean - 0.8).abs() < 1e-6, "{o:?}");
        assert!((o.conf_min - 0.7).abs() < 1e-6);
        assert!((o.objects - 2.0 / 6.0).abs() < 1e-6);
        assert!((o.motion_px - 3.0).abs() < 1e-6);
        // Unseen for the window's last 4 frames: lost (> 3) at its end.
        assert_eq!(o.lost_frac, 1.0, "{o:?}");
        // An empty window: no confidence, no objects, no motion; the chain is still lost. A
        // track seen again is no longer lost.
        w.observe(&f, &output(&[]));
        let o = w.finish();
        assert_eq!(
            (o.conf_mean, o.conf_min, o.objects, o.motion_px),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!(o.lost_frac, 1.0);
        w.observe(&f, &output(&[(14.0, 11.0, 0.9)]));
        assert_eq!(w.finish().lost_frac, 0.0);
        w.observe(&f, &output(&[(60.0, 60.0, 0.9)]));
        w.reset();
        w.observe(&f, &output(&[]));
        assert_eq!(w.finish().lost_frac, 0.0);
    }

    #[test]
    fn the_state_scales_size_indices_to_unit_range() {
        let o = Observation {
            laplacian_var: 1.0,
            activation: 2.0,
            conf_mean: 0.5,
            conf_min: 0.4,
            objects: 1.0,
            motion_px: 2.5,
            lost_frac: 0.0,
        };
        let s = o.state(2, 1, 3);
        assert_eq!(s[0], 1.0);
        assert_eq!(s[8], 0.5);
        assert_eq!(&s[1..8], &[1.0, 2.0, 0.5, 0.4, 1.0, 2.5, 0.0]);
    }
}
