//! Replays detections from MOTChallenge `det.txt` files:
//! `frame(1-based),-1,x,y,w,h,score[,class[,...]]`, so detections computed once feed any tracker.
//! Class ids index `DIR/classes.txt` (one name per line, as `uavtrack detect` writes it) when
//! that file exists, else the configured `detector.replay_class_names`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{DetectError, Detector, DetectorOutput};
use crate::core::{ClassId, Detection, FrameMeta, FrameWindow, InputSize};
use crate::eval::mot::format::parse_mot;

pub struct ReplayDetector {
    class_names: Vec<String>,
    /// Detections by 0-based frame index.
    by_frame: HashMap<u64, Vec<Detection>>,
}

impl ReplayDetector {
    /// Opens `DIR/NAME.txt`, else `DIR/NAME/det/det.txt`; class names from `DIR/classes.txt`
    /// if present, else `class_names`.
    pub fn open(dir: &Path, sequence: &str, class_names: Vec<String>) -> Result<Self, DetectError> {
        let class_names = read_class_names(dir)?.unwrap_or(class_names);
        let candidates: [PathBuf; 2] = [
            dir.join(format!("{sequence}.txt")),
            dir.join(sequence).join("det").join("det.txt"),
        ];
        let path = candidates
            .iter()
            .find(|p| p.is_file())
            .ok_or_else(|| DetectError::Replay {
                path: dir.display().to_string(),
                message: format!(
                    "no detections for sequence `{sequence}` (looked for {} and {})",
                    candidates[0].display(),
                    candidates[1].display()
                ),
            })?;
        Self::open_file(path, class_names)
    }

    /// Opens one det.txt file (a MOTChallenge folder's own `det/det.txt`).
    pub fn open_file(path: &Path, class_names: Vec<String>) -> Result<Self, DetectError> {
        let text = std::fs::read_to_string(path).map_err(|e| DetectError::Replay {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let by_frame =
            parse_det_txt(&text, class_names.len()).map_err(|message| DetectError::Replay {
                path: path.display().to_string(),
                message,
            })?;
        Ok(Self {
            class_names,
            by_frame,
        })
    }

    pub fn from_text(text: &str, class_names: Vec<String>) -> Result<Self, String> {
        let by_frame = parse_det_txt(text, class_names.len())?;
        Ok(Self {
            class_names,
            by_frame,
        })
    }
}

impl ReplayDetector {
    /// The stored detections of 0-based frame `index`.
    fn lookup(&self, index: u64) -> DetectorOutput {
        let start = Instant::now();
        let detections = self.by_frame.get(&index).cloned().unwrap_or_default();
        DetectorOutput {
            detections,
            elapsed: start.elapsed(),
            input_size: None,
            ..Default::default()
        }
    }
}

/// `DIR/classes.txt`: one class name per line (line i = class id i); `None` if absent.
pub fn read_class_names(dir: &Path) -> Result<Option<Vec<String>>, DetectError> {
    let path = dir.join(CLASSES_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(DetectError::Replay {
                path: path.display().to_string(),
                message: e.to_string(),
            });
        }
    };
    let mut names: Vec<String> = text.lines().map(|l| l.trim().to_string()).collect();
    // Trailing blank lines are not classes; any other blank line would shift the ids.
    while names.last().is_some_and(|n| n.is_empty()) {
        names.pop();
    }
    if names.is_empty() || names.iter().any(|n| n.is_empty()) {
        return Err(DetectError::Replay {
            path: path.display().to_string(),
            message: "expected one non-empty class name per line".into(),
        });
    }
    Ok(Some(names))
}

/// The class-name file beside replay files.
pub const CLASSES_FILE: &str = "classes.txt";

/// Parses det.txt (MOTChallenge rows) into detections by 0-based frame. Class ids outside
/// `0..num_classes` (MOTChallenge writes -1) map to class 0; invalid boxes are dropped.
fn parse_det_txt(text: &str, num_classes: usize) -> Result<HashMap<u64, Vec<Detection>>, String> {
    let rows = parse_mot(text, "det.txt").map_err(|e| format!("line {}: {}", e.line, e.message))?;
    let mut by_frame: HashMap<u64, Vec<Detection>> = HashMap::new();
    for row in rows.into_iter().filter(|r| r.bbox.is_valid()) {
        let class = row
            .class
            .filter(|c| (0..num_classes as i64).contains(c))
            .unwrap_or(0);
        by_frame
            .entry(row.frame as u64 - 1)
            .or_default()
            .push(Detection::new(row.bbox, row.conf as f32, class as ClassId));
    }
    Ok(by_frame)
}

impl Detector for ReplayDetector {
    fn class_names(&self) -> &[String] {
        &self.class_names
    }

    fn native_size(&self) -> Option<InputSize> {
        None
    }

    fn detect(
        &mut self,
        window: FrameWindow<'_>,
        _input_size: Option<InputSize>,
    ) -> Result<DetectorOutput, DetectError> {
        Ok(self.lookup(window.current.index))
    }

    fn detect_meta(&mut self, frame: &FrameMeta) -> Result<DetectorOutput, DetectError> {
        Ok(self.lookup(frame.index))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{BBox, Frame, Pixels};

    fn names() -> Vec<String> {
        ["drone", "bird"].map(String::from).to_vec()
    }

    #[test]
    fn reads_frames_classes_and_mot_rows() {
        let text = "1,-1,10,20,5,6,0.9,1\r\n1,-1,0,0,2,2,0.1\n3,-1,1,1,4,4,0.5,-1,-1,-1\n";
        let mut det = ReplayDetector::from_text(text, names()).unwrap();
        let frame = |i| Frame::new(i, 4, 4, Pixels::Gray8(vec![0; 16])).unwrap();
        let f0 = det
            .detect(FrameWindow::still(&frame(0)), None)
            .unwrap()
            .detections;
        assert_eq!(f0.len(), 2);
        assert_eq!(f0[0].bbox, BBox::from_xywh(10.0, 20.0, 5.0, 6.0));
        assert_eq!((f0[0].class, f0[1].class), (1, 0));
        assert!(
            det.detect(FrameWindow::still(&frame(1)), None)
                .unwrap()
                .detections
                .is_empty()
        );
        assert_eq!(
            det.detect(FrameWindow::still(&frame(2)), None)
                .unwrap()
                .detections[0]
                .class,
            0
        );
    }

    #[test]
    fn bad_rows_name_the_line() {
        let err = ReplayDetector::from_text("1,-1,a,2,3,4,0.5\n", names())
            .err()
            .unwrap();
        assert!(err.contains("line 1:") && err.contains("field 3"), "{err}");
        assert!(ReplayDetector::from_text("0,-1,1,2,3,4,0.5\n", names()).is_err());
        assert!(ReplayDetector::from_text("1,-1,1,2\n", names()).is_err());
    }

    #[test]
    fn classes_file_overrides_configured_names() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("seq.txt"), "1,-1,1,1,4,4,0.5,1\n").unwrap();
        std::fs::write(dir.path().join(CLASSES_FILE), "person\nfrisbee\n\n").unwrap();
        let det = ReplayDetector::open(dir.path(), "seq", names()).unwrap();
        assert_eq!(det.class_names(), ["person", "frisbee"]);
        std::fs::write(dir.path().join(CLASSES_FILE), "a\n\nb\n").unwrap();
        assert!(ReplayDetector::open(dir.path(), "seq", names()).is_err());
    }

    #[test]
    fn missing_file_names_both_places() {
        let dir = tempfile::tempdir().unwrap();
        let err = ReplayDetector::open(dir.path(), "seq", names())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("seq.txt") && err.contains("det.txt"), "{err}");
    }
}
