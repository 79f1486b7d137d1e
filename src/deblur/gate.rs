//! Which frames are blurred: a frame whose sharpness (variance of the Laplacian) falls below a
//! fraction of the stream's recent median. The threshold comes from the stream itself, online:
//! DC-MOT's PSNR threshold needs ground truth, and an absolute Laplacian threshold would differ
//! from camera to camera and from sky to ground.

use std::collections::VecDeque;

#[derive(Debug, Clone)]
pub struct SharpnessGate {
    recent: VecDeque<f64>,
    window: usize,
    ratio: f64,
}

impl SharpnessGate {
    /// `window` frames of history (the gate decides from half of it on), `ratio` of their median.
    pub fn new(window: usize, ratio: f64) -> Self {
        Self {
            recent: VecDeque::with_capacity(window.max(2)),
            window: window.max(2),
            ratio,
        }
    }

    /// Whether a frame of this sharpness is blurred; then remembers it.
    pub fn observe(&mut self, sharpness: f64) -> bool {
        let blurred =
            self.recent.len() >= self.window / 2 && sharpness < self.ratio * self.median();
        if self.recent.len() == self.window {
            self.recent.pop_front();
        }
        self.recent.push_back(sharpness);
        blurred
    }

    fn median(&self) -> f64 {
        let mut v: Vec<f64> = self.recent.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    pub fn reset(&mut self) {
        self.recent.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drop_against_the_streams_own_level_is_blurred() {
        let mut gate = SharpnessGate::new(10, 0.6);
        // Too little history to judge: never blurred.
        assert!(!gate.observe(1.0));
        for _ in 0..4 {
            assert!(!gate.observe(100.0));
        }
        assert!(gate.observe(50.0));
        assert!(!gate.observe(70.0));
        // The level is the stream's own: a soft camera at 10 is sharp at 9.
        let mut soft = SharpnessGate::new(10, 0.6);
        for _ in 0..10 {
            soft.observe(10.0);
        }
        assert!(!soft.observe(9.0) && soft.observe(5.0));
        soft.reset();
        assert!(!soft.observe(0.1));
    }
}
