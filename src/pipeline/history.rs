//! A stream's recent frames, for detectors with temporal input: bounded to what the detector
//! asks for, and dropped whenever the stream does not continue (a gap in frame numbers, a pause
//! longer than the configured gap, a change of size or pixel format), so a detector never mixes
//! frames from before a gap into its input.

use crate::core::{Frame, FrameWindow, Pixels};

#[derive(Debug, Clone)]
pub struct FrameHistory {
    /// Newest first, at most `depth`.
    frames: Vec<Frame>,
    /// The newest frame's position, size and kind (kept also when `depth` is 0, so continuity is
    /// known to every user of the stage).
    last: Option<Mark>,
    depth: usize,
    max_gap_s: f64,
}

/// What continuity is judged on.
#[derive(Debug, Clone, Copy)]
struct Mark {
    index: u64,
    timestamp: Option<f64>,
    size: (u32, u32),
    kind: std::mem::Discriminant<Pixels>,
}

impl Mark {
    fn of(frame: &Frame) -> Self {
        Self {
            index: frame.index,
            timestamp: frame.timestamp,
            size: (frame.width(), frame.height()),
            kind: std::mem::discriminant(frame.pixels()),
        }
    }
}

impl FrameHistory {
    pub fn new(depth: usize, max_gap_s: f64) -> Self {
        Self {
            frames: Vec::with_capacity(depth),
            last: None,
            depth,
            max_gap_s,
        }
    }

    pub fn depth(&self) -> usize {
        self.depth
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    pub fn clear(&mut self) {
        self.frames.clear();
        self.last = None;
    }

    /// Whether `frame` starts the stream afresh: the first frame, or one that does not continue
    /// the newest (a gap, a long pause, another size or pixel format).
    pub fn restarts_at(&self, frame: &Frame) -> bool {
        self.last.is_none_or(|last| !self.continues(&last, frame))
    }

    /// `frame` with the history that leads up to it; history that does not continue into
    /// `frame` is dropped first.
    pub fn window<'a>(&'a mut self, frame: &'a Frame) -> FrameWindow<'a> {
        if self.restarts_at(frame) {
            self.frames.clear();
        }
        FrameWindow {
            current: frame,
            previous: &self.frames,
        }
    }

    /// Remembers `frame` as the newest one (nothing is kept when the depth is 0).
    pub fn push(&mut self, frame: &Frame) {
        self.last = Some(Mark::of(frame));
        if self.depth == 0 {
            return;
        }
        if self.frames.len() == self.depth {
            self.frames.pop();
        }
        self.frames.insert(0, frame.clone());
    }

    fn continues(&self, last: &Mark, next: &Frame) -> bool {
        let in_time = match (last.timestamp, next.timestamp) {
            (Some(a), Some(b)) => b > a && b - a <= self.max_gap_s,
            _ => true,
        };
        next.index == last.index + 1
            && last.size == (next.width(), next.height())
            && last.kind == std::mem::discriminant(next.pixels())
            && in_time
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(index: u64, w: u32, value: u8) -> Frame {
        Frame::new(index, w, 2, Pixels::Gray8(vec![value; 2 * w as usize])).unwrap()
    }

    fn previous_indices(h: &mut FrameHistory, f: &Frame) -> Vec<u64> {
        h.window(f).previous.iter().map(|p| p.index).collect()
    }

    #[test]
    fn keeps_the_newest_frames_up_to_its_depth() {
        let mut h = FrameHistory::new(2, 1.0);
        for i in 0..5 {
            let f = frame(i, 2, i as u8);
            let want: Vec<u64> = (i.saturating_sub(2)..i).rev().collect();
            assert_eq!(previous_indices(&mut h, &f), want, "frame {i}");
            h.push(&f);
        }
        assert_eq!(h.len(), 2);
    }

    #[test]
    fn a_gap_a_pause_or_a_new_size_starts_afresh() {
        let mut h = FrameHistory::new(2, 0.5);
        h.push(&frame(0, 2, 0));
        h.push(&frame(1, 2, 0));
        // Frame 2 was dropped: frame 3 must not see 1 and 0 as its predecessors.
        assert!(previous_indices(&mut h, &frame(3, 2, 0)).is_empty());
        h.push(&frame(3, 2, 0));
        assert!(previous_indices(&mut h, &frame(4, 4, 0)).is_empty());
        h.push(&frame(4, 4, 0));
        let late = frame(5, 4, 0).with_timestamp(10.0);
        assert_eq!(previous_indices(&mut h, &late), [4]);
        h.push(&late);
        let after_pause = frame(6, 4, 0).with_timestamp(10.6);
        assert!(previous_indices(&mut h, &after_pause).is_empty());
        let rgb = Frame::new(7, 4, 2, Pixels::Rgb8(vec![0; 24])).unwrap();
        h.push(&frame(6, 4, 0));
        assert!(previous_indices(&mut h, &rgb).is_empty());
    }

    #[test]
    fn depth_zero_keeps_nothing() {
        let mut h = FrameHistory::new(0, 1.0);
        h.push(&frame(0, 2, 0));
        assert!(h.is_empty());
        assert!(previous_indices(&mut h, &frame(1, 2, 0)).is_empty());
    }
}
