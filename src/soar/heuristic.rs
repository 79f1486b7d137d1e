//! A transparent baseline for the learned policy, on the same state: search at the largest size
//! while nothing is seen, step up one size when the window was uncertain (a weak box, or tracks
//! being lost), step down one size when every box was confident and nothing was lost.

use super::Decider;
use super::state::State;

/// Below this mean confidence a window is not "confident" enough to step down.
const STEP_DOWN_CONF: f32 = 0.7;
/// A box below this, or this share of tracks lost, makes a window "uncertain".
const UNCERTAIN_CONF: f32 = 0.4;
const UNCERTAIN_LOST: f32 = 0.25;

#[derive(Debug, Clone, Copy, Default)]
pub struct Heuristic;

impl Decider for Heuristic {
    fn decide(&mut self, s: &State, sizes: usize) -> usize {
        let largest = sizes - 1;
        let current = (s[0] * largest as f32).round() as usize;
        let (conf_mean, conf_min, objects, lost) = (s[3], s[4], s[5], s[7]);
        if objects == 0.0 {
            largest
        } else if conf_min < UNCERTAIN_CONF || lost > UNCERTAIN_LOST {
            (current + 1).min(largest)
        } else if conf_mean >= STEP_DOWN_CONF && lost == 0.0 {
            current.saturating_sub(1)
        } else {
            current
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state at size `index` of 3 with the given confidence, objects and lost share.
    fn state(index: usize, conf_mean: f32, conf_min: f32, objects: f32, lost: f32) -> State {
        [
            index as f32 / 2.0,
            0.0,
            0.0,
            conf_mean,
            conf_min,
            objects,
            0.0,
            lost,
            0.0,
        ]
    }

    #[test]
    fn it_searches_large_steps_up_when_unsure_and_down_when_confident() {
        let mut h = Heuristic;
        assert_eq!(h.decide(&state(0, 0.0, 0.0, 0.0, 0.0), 3), 2);
        assert_eq!(h.decide(&state(0, 0.8, 0.3, 1.0, 0.0), 3), 1);
        assert_eq!(h.decide(&state(1, 0.8, 0.6, 1.0, 0.5), 3), 2);
        assert_eq!(h.decide(&state(2, 0.9, 0.8, 1.0, 0.0), 3), 1);
        assert_eq!(h.decide(&state(0, 0.9, 0.8, 1.0, 0.0), 3), 0);
        assert_eq!(h.decide(&state(1, 0.6, 0.5, 1.0, 0.1), 3), 1);
    }
}
