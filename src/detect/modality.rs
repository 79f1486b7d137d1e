//! `auto`: the detector picked per frame by what the frame is. Grey and 16-bit frames (thermal
//! cameras) go to `onnx.model`, colour frames (visible-light cameras) to `onnx.colour_model`, so
//! no stream needs its model chosen by hand, and a camera that switches between its colour day
//! mode and its grey night mode keeps working (the pipeline's frame history restarts at the
//! switch, as at any change of pixel format).

use super::{DetectError, Detector, DetectorOutput};
use crate::core::{FrameWindow, InputSize};

pub struct ModalityDetector {
    grey: Box<dyn Detector>,
    colour: Box<dyn Detector>,
}

impl ModalityDetector {
    /// Both detectors must name the same classes in the same order: tracks and events carry
    /// class ids, which must mean one thing whichever model saw the frame.
    pub fn new(grey: Box<dyn Detector>, colour: Box<dyn Detector>) -> Result<Self, DetectError> {
        if grey.class_names() != colour.class_names() {
            return Err(DetectError::Model {
                path: "onnx.colour_model".into(),
                message: format!(
                    "its classes {:?} differ from onnx.model's {:?}; `auto` needs the same \
                     classes in the same order",
                    colour.class_names(),
                    grey.class_names()
                ),
            });
        }
        Ok(Self { grey, colour })
    }
}

impl Detector for ModalityDetector {
    fn class_names(&self) -> &[String] {
        self.grey.class_names()
    }

    /// The grey model's; each call reports the size it actually used.
    fn native_size(&self) -> Option<InputSize> {
        self.grey.native_size()
    }

    fn history(&self) -> usize {
        self.grey.history().max(self.colour.history())
    }

    fn detect(
        &mut self,
        window: FrameWindow<'_>,
        input_size: Option<InputSize>,
    ) -> Result<DetectorOutput, DetectError> {
        if window.current.pixels().is_colour() {
            self.colour.detect(window, input_size)
        } else {
            self.grey.detect(window, input_size)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Detection, Frame, Pixels};

    /// Answers one box whose score says which detector ran.
    struct Marker {
        names: Vec<String>,
        score: f32,
    }

    impl Detector for Marker {
        fn class_names(&self) -> &[String] {
            &self.names
        }
        fn native_size(&self) -> Option<InputSize> {
            None
        }
        fn detect(
            &mut self,
            _: FrameWindow<'_>,
            _: Option<InputSize>,
        ) -> Result<DetectorOutput, DetectError> {
            Ok(DetectorOutput {
                detections: vec![Detection::new(
                    BBox::from_xyxy(0.0, 0.0, 1.0, 1.0),
                    self.score,
                    0,
                )],
                ..Default::default()
            })
        }
    }

    fn marker(names: &[&str], score: f32) -> Box<dyn Detector> {
        Box::new(Marker {
            names: names.iter().map(|s| s.to_string()).collect(),
            score,
        })
    }

    #[test]
    fn grey_frames_go_to_the_grey_model_and_colour_frames_to_the_colour_model() {
        let mut det =
            ModalityDetector::new(marker(&["drone"], 0.1), marker(&["drone"], 0.9)).unwrap();
        let grey = Frame::new(0, 2, 1, Pixels::Gray8(vec![1, 2])).unwrap();
        let g16 = Frame::new(1, 2, 1, Pixels::Gray16(vec![1, 2])).unwrap();
        let colour = Frame::new(2, 2, 1, Pixels::Rgb8(vec![200, 10, 10, 0, 0, 0])).unwrap();
        let score = |det: &mut ModalityDetector, f: &Frame| {
            det.detect(FrameWindow::still(f), None).unwrap().detections[0].score
        };
        assert_eq!(score(&mut det, &grey), 0.1);
        assert_eq!(score(&mut det, &g16), 0.1);
        assert_eq!(score(&mut det, &colour), 0.9);
        assert_eq!(score(&mut det, &grey), 0.1);
    }

    #[test]
    fn models_with_different_classes_are_refused() {
        let err = ModalityDetector::new(marker(&["drone", "bird"], 0.1), marker(&["bird"], 0.9))
            .err()
            .unwrap();
        assert!(err.to_string().contains("same classes"), "{err}");
    }
}
