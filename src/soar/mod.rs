//! Adaptive input resolution (SOAR): a policy picks the detector's input size for each frame of
//! a stream from what the detector saw before. The pipeline's detection stage owns one policy
//! per stream and asks it before every detector call; the learnt policy of the SOAR issue plugs
//! in here. Today there is one policy, [`FixedResolution`]: the configured size on every frame.

use crate::core::InputSize;
use crate::detect::DetectorOutput;

pub trait ResolutionPolicy: Send {
    /// The detector input size for the stream's next frame (`None` = the model's native size).
    fn input_size(&mut self) -> Option<InputSize>;

    /// What the detector returned for the frame (its detections and the size it used).
    fn observe(&mut self, _output: &DetectorOutput) {}

    /// The stream restarted (its start, a gap, a still image): forget the frames before.
    fn reset(&mut self) {}
}

/// The same input size on every frame: `detector.input_size` of the config, or `--size`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedResolution(pub Option<InputSize>);

impl ResolutionPolicy for FixedResolution {
    fn input_size(&mut self) -> Option<InputSize> {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_resolution_answers_its_size_whatever_it_observed() {
        let size = InputSize {
            width: 320,
            height: 256,
        };
        let mut p = FixedResolution(Some(size));
        assert_eq!(p.input_size(), Some(size));
        p.observe(&DetectorOutput {
            input_size: Some(InputSize {
                width: 640,
                height: 512,
            }),
            ..DetectorOutput::default()
        });
        p.reset();
        assert_eq!(p.input_size(), Some(size));
        assert_eq!(FixedResolution(None).input_size(), None);
    }
}
