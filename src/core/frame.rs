//! Decoded frames (8-bit grey, 16-bit grey, RGB) with a borrowed grey view.

use thiserror::Error;

/// Pixel buffer, row-major, no padding between rows.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    Gray8(Vec<u8>),
    /// Raw 16-bit thermal counts (radiometric cameras).
    Gray16(Vec<u16>),
    /// Interleaved R, G, B.
    Rgb8(Vec<u8>),
}

/// Largest difference between a pixel's R, G and B for the pixel to count as grey. Thermal video
/// decoded to RGB has all three exactly equal (flat chroma); a visible-light frame, even of a dull
/// overcast sky, has pixels 30+ apart (`../shared/data`: 0 vs >= 36 on every frame sampled).
const COLOURLESS_SPREAD: u8 = 2;

impl Pixels {
    /// Interleaved RGB as it should be kept: `Gray8` (BT.601 luma) when no pixel has colour, so a
    /// thermal camera delivered as RGB (an RTSP feed, a 3-channel JPEG) is treated as the grey
    /// frame it is and goes to the thermal detector; `Rgb8` otherwise. Colour frames usually
    /// answer within their first pixels; a grey one costs one pass.
    pub fn from_rgb(rgb: Vec<u8>) -> Self {
        let colourless = rgb.chunks_exact(3).all(|p| {
            let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
            hi - lo <= COLOURLESS_SPREAD
        });
        if !colourless {
            return Self::Rgb8(rgb);
        }
        Self::Gray8(
            rgb.chunks_exact(3)
                .map(|p| luma8(p[0], p[1], p[2]))
                .collect(),
        )
    }

    /// Full-range (JFIF) BT.601 YCbCr, planar (the Y plane, then Cb, then Cr), as the frame it
    /// is: the Y plane itself when the chroma is flat (within 1 of neutral: a thermal camera's
    /// video or MJPEG), so a grey frame is exactly what a luma-only decode gives (ffmpeg's `gray`,
    /// which our detectors are trained on); RGB otherwise, whose BT.601 luma is Y again up to
    /// rounding.
    pub fn from_ycbcr(mut planes: Vec<u8>) -> Self {
        let n = planes.len() / 3;
        let (y, chroma) = planes.split_at(n);
        let (cb, cr) = chroma.split_at(n);
        // Within 1 of 128 = 127..=129; checked in blocks without a per-byte exit, so that it
        // vectorises (a thermal video's frames are all checked to the end).
        let neutral = |block: &[u8]| {
            block
                .iter()
                .fold(true, |ok, c| ok & (c.wrapping_sub(127) <= 2))
        };
        if chroma.chunks(256).all(neutral) {
            planes.truncate(n);
            return Self::Gray8(planes);
        }
        // 16.16 fixed point: the float formula per pixel cost ~7 ms on a 640x512 frame
        const R_CR: i32 = 91_881; // 1.402
        const G_CB: i32 = 22_554; // 0.344136
        const G_CR: i32 = 46_802; // 0.714136
        const B_CB: i32 = 116_130; // 1.772
        let mut rgb = vec![0u8; 3 * n];
        for (out, ((&y, &cb), &cr)) in rgb.chunks_exact_mut(3).zip(y.iter().zip(cb).zip(cr)) {
            let (y, cb, cr) = (
                (i32::from(y) << 16) + (1 << 15),
                i32::from(cb) - 128,
                i32::from(cr) - 128,
            );
            let channel = |v: i32| (v >> 16).clamp(0, 255) as u8;
            out[0] = channel(y + R_CR * cr);
            out[1] = channel(y - G_CB * cb - G_CR * cr);
            out[2] = channel(y + B_CB * cb);
        }
        Self::Rgb8(rgb)
    }

    /// Whether the frame carries colour (what picks the visible-light detector).
    pub fn is_colour(&self) -> bool {
        matches!(self, Self::Rgb8(_))
    }
}

/// [`luma`] rounded to 8 bits, in 16.16 fixed point (hot: every history frame of a colour stream
/// is converted on every detector call).
#[inline]
pub fn luma8(r: u8, g: u8, b: u8) -> u8 {
    let [r, g, b] = [r, g, b].map(u32::from);
    ((19_595 * r + 38_470 * g + 7_471 * b + 32_768) >> 16) as u8
}

/// ITU-R BT.601 luma, as ffmpeg's and image's grey conversions use.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> f32 {
    0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b)
}

#[derive(Debug, Error, PartialEq)]
pub enum FrameError {
    #[error("frame is {width}x{height} but its buffer holds {got} samples, expected {expected}")]
    SizeMismatch {
        width: u32,
        height: u32,
        got: usize,
        expected: usize,
    },
    #[error("frame has zero width or height ({width}x{height})")]
    Empty { width: u32, height: u32 },
}

/// Where a frame sits in its sequence and its size, without pixels: what a detections-only
/// source (a MOTChallenge folder without `img1/`) yields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMeta {
    /// 0-based position in its sequence.
    pub index: u64,
    pub width: u32,
    pub height: u32,
    /// Seconds since the start of the sequence, when known.
    pub timestamp: Option<f64>,
}

/// One decoded frame of a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// 0-based position in its sequence.
    pub index: u64,
    /// Seconds since the start of the sequence, when known.
    pub timestamp: Option<f64>,
    width: u32,
    height: u32,
    pixels: Pixels,
}

impl Frame {
    pub fn new(index: u64, width: u32, height: u32, pixels: Pixels) -> Result<Self, FrameError> {
        if width == 0 || height == 0 {
            return Err(FrameError::Empty { width, height });
        }
        let n = width as usize * height as usize;
        let (got, expected) = match &pixels {
            Pixels::Gray8(p) => (p.len(), n),
            Pixels::Gray16(p) => (p.len(), n),
            Pixels::Rgb8(p) => (p.len(), 3 * n),
        };
        if got != expected {
            return Err(FrameError::SizeMismatch {
                width,
                height,
                got,
                expected,
            });
        }
        Ok(Self {
            index,
            timestamp: None,
            width,
            height,
            pixels,
        })
    }

    pub fn with_timestamp(mut self, seconds: f64) -> Self {
        self.timestamp = Some(seconds);
        self
    }

    /// Position, size and time of the frame, without the pixels.
    pub fn meta(&self) -> FrameMeta {
        FrameMeta {
            index: self.index,
            width: self.width,
            height: self.height,
            timestamp: self.timestamp,
        }
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn pixels(&self) -> &Pixels {
        &self.pixels
    }

    /// A grey view that borrows the pixels: no copy for grey frames, luma computed on access for RGB.
    pub fn gray(&self) -> GrayView<'_> {
        GrayView { frame: self }
    }
}

/// A frame with the frames before it in its stream, newest first: what a detector with temporal
/// input sees. `previous` holds at most what the detector asked for, and fewer (none) at a
/// stream's start, after a gap, or for a still image.
#[derive(Debug, Clone, Copy)]
pub struct FrameWindow<'a> {
    pub current: &'a Frame,
    pub previous: &'a [Frame],
}

impl<'a> FrameWindow<'a> {
    /// A frame with no history: a still image, or a stream's first frame.
    pub fn still(current: &'a Frame) -> Self {
        Self {
            current,
            previous: &[],
        }
    }

    /// The frame `k` steps back (0 = the current one); where the window holds fewer, the
    /// oldest it has (a still image is its own history).
    pub fn back(&self, k: usize) -> &'a Frame {
        match k.checked_sub(1) {
            None => self.current,
            Some(i) => self
                .previous
                .get(i)
                .or(self.previous.last())
                .unwrap_or(self.current),
        }
    }
}

/// Read-only grey access to a [`Frame`]. Values are in the frame's native range
/// (0..255 for 8-bit and RGB, 0..65535 for 16-bit); consumers that compare patches normalise.
#[derive(Clone, Copy)]
pub struct GrayView<'a> {
    frame: &'a Frame,
}

impl GrayView<'_> {
    pub fn width(&self) -> u32 {
        self.frame.width
    }

    pub fn height(&self) -> u32 {
        self.frame.height
    }

    /// The grey values of row `y` into `out` (the frame's width), one pixel-format match per
    /// row rather than per pixel. Panics if out of bounds.
    pub fn row_into(&self, y: u32, out: &mut [f32]) {
        let w = self.frame.width as usize;
        let start = y as usize * w;
        match &self.frame.pixels {
            Pixels::Gray8(p) => {
                for (o, &v) in out.iter_mut().zip(&p[start..start + w]) {
                    *o = v as f32;
                }
            }
            Pixels::Gray16(p) => {
                for (o, &v) in out.iter_mut().zip(&p[start..start + w]) {
                    *o = v as f32;
                }
            }
            Pixels::Rgb8(p) => {
                for (o, c) in out
                    .iter_mut()
                    .zip(p[3 * start..3 * (start + w)].chunks_exact(3))
                {
                    *o = luma(c[0], c[1], c[2]);
                }
            }
        }
    }

    /// Grey value at column `x`, row `y`. Panics if out of bounds (callers clip boxes first).
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> f32 {
        let i = y as usize * self.frame.width as usize + x as usize;
        match &self.frame.pixels {
            Pixels::Gray8(p) => p[i] as f32,
            Pixels::Gray16(p) => p[i] as f32,
            Pixels::Rgb8(p) => luma(p[3 * i], p[3 * i + 1], p[3 * i + 2]),
        }
    }
}

/// Detector input size in pixels (width x height), chosen per call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct InputSize {
    pub width: u32,
    pub height: u32,
}

impl std::fmt::Display for InputSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

impl std::str::FromStr for InputSize {
    type Err = String;

    /// Parses `WxH`, e.g. `320x256`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (w, h) = s
            .split_once(['x', 'X'])
            .ok_or_else(|| format!("size `{s}` is not WxH (e.g. 320x256)"))?;
        let parse = |v: &str| v.trim().parse::<u32>().ok().filter(|n| *n > 0);
        match (parse(w), parse(h)) {
            (Some(width), Some(height)) => Ok(Self { width, height }),
            _ => Err(format!("size `{s}` is not WxH with positive integers")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_buffer_size() {
        let err = Frame::new(0, 4, 2, Pixels::Rgb8(vec![0; 8 * 2])).unwrap_err();
        assert_eq!(
            err,
            FrameError::SizeMismatch {
                width: 4,
                height: 2,
                got: 16,
                expected: 24
            }
        );
        assert!(Frame::new(0, 0, 2, Pixels::Gray8(vec![])).is_err());
    }

    #[test]
    fn gray_view_of_each_format() {
        let g8 = Frame::new(0, 2, 1, Pixels::Gray8(vec![10, 20])).unwrap();
        assert_eq!(g8.gray().get(1, 0), 20.0);
        let g16 = Frame::new(0, 1, 2, Pixels::Gray16(vec![1000, 40000])).unwrap();
        assert_eq!(g16.gray().get(0, 1), 40000.0);
        let rgb = Frame::new(0, 1, 1, Pixels::Rgb8(vec![255, 255, 255])).unwrap();
        assert!((rgb.gray().get(0, 0) - 255.0).abs() < 1e-3);
    }

    #[test]
    fn gray_rows_match_the_pixels() {
        let frames = [
            Frame::new(0, 3, 2, Pixels::Gray8(vec![1, 2, 3, 4, 5, 6])).unwrap(),
            Frame::new(0, 3, 2, Pixels::Gray16(vec![7, 8, 9, 60000, 11, 12])).unwrap(),
            Frame::new(0, 3, 2, Pixels::Rgb8((0..18).map(|v| v * 13).collect())).unwrap(),
        ];
        for frame in &frames {
            let g = frame.gray();
            let mut row = [0f32; 3];
            for y in 0..2 {
                g.row_into(y, &mut row);
                assert_eq!(
                    row,
                    [0, 1, 2].map(|x| g.get(x, y)),
                    "{:?} row {y}",
                    frame.pixels()
                );
            }
        }
    }

    #[test]
    fn rgb_without_colour_is_kept_grey() {
        // flat chroma, and the +-1 of a lossy codec: grey, with the luma of each pixel
        let grey = Pixels::from_rgb(vec![10, 10, 10, 200, 201, 199, 0, 2, 1]);
        assert_eq!(grey, Pixels::Gray8(vec![10, 200, 1]));
        assert!(!grey.is_colour());
        // one coloured pixel anywhere makes the frame colour, kept as it came
        let mut rgb = vec![50; 3 * 100];
        rgb[3 * 99] = 60;
        assert_eq!(Pixels::from_rgb(rgb.clone()), Pixels::Rgb8(rgb));
        assert!(Pixels::Rgb8(vec![1, 2, 3]).is_colour());
    }

    #[test]
    fn ycbcr_with_flat_chroma_is_its_luma_plane() {
        let flat = vec![16, 128, 235, 128, 129, 127, 128, 128, 129];
        assert_eq!(Pixels::from_ycbcr(flat), Pixels::Gray8(vec![16, 128, 235]));
        // pure red, green and blue in JFIF YCbCr (the inverse of BT.601 luma)
        let planes = vec![76, 150, 29, 85, 44, 255, 255, 21, 107];
        let Pixels::Rgb8(rgb) = Pixels::from_ycbcr(planes) else {
            panic!("colour")
        };
        let want = [255, 0, 0, 0, 255, 0, 0, 0, 255];
        assert!(
            rgb.iter().zip(want).all(|(a, b)| a.abs_diff(b) <= 2),
            "{rgb:?}"
        );
        // A frame larger than the check's blocks: one chroma value 2 off neutral anywhere (first,
        // last, in the middle of a block) makes it colour; 1 off everywhere keeps it grey.
        let n = 1000;
        let near: Vec<u8> = (0..2 * n).map(|i| [127, 128, 129][i % 3]).collect();
        let grey = [vec![77; n], near.clone()].concat();
        assert_eq!(Pixels::from_ycbcr(grey), Pixels::Gray8(vec![77; n]));
        for (at, value) in [(0, 126), (2 * n - 1, 130), (700, 0), (1300, 255)] {
            let mut chroma = near.clone();
            chroma[at] = value;
            let planes = [vec![77; n], chroma].concat();
            assert!(Pixels::from_ycbcr(planes).is_colour(), "{value} at {at}");
        }
    }

    #[test]
    fn parses_input_size() {
        assert_eq!(
            "320x256".parse::<InputSize>(),
            Ok(InputSize {
                width: 320,
                height: 256
            })
        );
        assert!("320".parse::<InputSize>().is_err());
        assert!("0x256".parse::<InputSize>().is_err());
    }
}
