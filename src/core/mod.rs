//! Core value types shared by every stage: boxes and the IoU family, detections, frames.
//! No I/O and no dependency on the rest of the crate.

pub mod bbox;
pub mod detection;
pub mod frame;

pub use bbox::BBox;
pub use detection::{ClassId, Detection};
pub use frame::{Frame, FrameMeta, FrameWindow, GrayView, InputSize, Pixels};
