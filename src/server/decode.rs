//! Frame decoding for ingest: JPEG, PNG and raw grey (8-bit, 16-bit little-endian), with the
//! size limits checked before any pixel buffer is allocated. Pure functions (fuzzed in `fuzz/`).

use std::io::Cursor;

use image::{DynamicImage, ImageFormat, ImageReader};
use thiserror::Error;

use crate::config::VideoPixelFormat;
use crate::core::{Frame, Pixels};

/// How a frame's bytes are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    Jpeg,
    Png,
    Gray8,
    Gray16Le,
}

impl FrameFormat {
    pub fn name(self) -> &'static str {
        match self {
            Self::Jpeg => "jpeg",
            Self::Png => "png",
            Self::Gray8 => "gray8",
            Self::Gray16Le => "gray16le",
        }
    }

    /// `jpeg`, `png`, `gray8`, `gray16le`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "jpeg" | "jpg" => Some(Self::Jpeg),
            "png" => Some(Self::Png),
            "gray8" => Some(Self::Gray8),
            "gray16le" => Some(Self::Gray16Le),
            _ => None,
        }
    }

    /// The format a body's first bytes announce (JPEG and PNG only).
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
            Some(Self::Jpeg)
        } else if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(Self::Png)
        } else {
            None
        }
    }
}

/// What a frame is: its format and, for raw formats, its size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameDesc {
    pub format: FrameFormat,
    /// Required for raw formats; ignored (read from the file) for JPEG/PNG.
    pub width: Option<u32>,
    pub height: Option<u32>,
}

/// Largest frame accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLimits {
    pub max_width: u32,
    pub max_height: u32,
    pub max_pixels: u64,
}

#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    #[error(
        "content type `{0}` is not a frame (use image/jpeg, image/png or application/octet-stream)"
    )]
    ContentType(String),
    #[error("header {header}: {message}")]
    Header {
        header: &'static str,
        message: String,
    },
    #[error(
        "frame of {width}x{height} exceeds the limits ({max_width}x{max_height}, {max_pixels} pixels)"
    )]
    TooLarge {
        width: u32,
        height: u32,
        max_width: u32,
        max_height: u32,
        max_pixels: u64,
    },
    #[error("raw {format} frame of {width}x{height} needs {expected} bytes, got {got}")]
    RawSize {
        format: &'static str,
        width: u32,
        height: u32,
        expected: u64,
        got: usize,
    },
    #[error("cannot decode {format}: {message}")]
    Image {
        format: &'static str,
        message: String,
    },
    #[error("frame body is empty")]
    Empty,
}

/// Reads the frame description from the request's headers: `Content-Type`
/// (`image/jpeg`, `image/png`, `application/octet-stream`) and, for octet streams,
/// `X-Frame-Format` (`gray8`|`gray16le`), `X-Frame-Width`, `X-Frame-Height`.
pub fn describe(
    content_type: Option<&str>,
    x_format: Option<&str>,
    x_width: Option<&str>,
    x_height: Option<&str>,
) -> Result<FrameDesc, DecodeError> {
    let ct = content_type
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let dim = |header: &'static str, v: Option<&str>| -> Result<Option<u32>, DecodeError> {
        v.map(|s| {
            s.trim()
                .parse::<u32>()
                .ok()
                .filter(|n| *n > 0)
                .ok_or_else(|| DecodeError::Header {
                    header,
                    message: format!("`{s}` is not a positive integer"),
                })
        })
        .transpose()
    };
    let format = match ct.as_str() {
        "image/jpeg" | "image/jpg" => FrameFormat::Jpeg,
        "image/png" => FrameFormat::Png,
        "application/octet-stream" => {
            let f = x_format.ok_or_else(|| DecodeError::Header {
                header: "X-Frame-Format",
                message: "required for application/octet-stream (gray8 or gray16le)".into(),
            })?;
            match FrameFormat::parse(f) {
                Some(f @ (FrameFormat::Gray8 | FrameFormat::Gray16Le)) => f,
                _ => {
                    return Err(DecodeError::Header {
                        header: "X-Frame-Format",
                        message: format!("`{f}` is not gray8 or gray16le"),
                    });
                }
            }
        }
        "" => return Err(DecodeError::ContentType("(none)".into())),
        other => return Err(DecodeError::ContentType(other.into())),
    };
    let width = dim("X-Frame-Width", x_width)?;
    let height = dim("X-Frame-Height", x_height)?;
    if matches!(format, FrameFormat::Gray8 | FrameFormat::Gray16Le) {
        if width.is_none() {
            return Err(DecodeError::Header {
                header: "X-Frame-Width",
                message: "required for raw frames".into(),
            });
        }
        if height.is_none() {
            return Err(DecodeError::Header {
                header: "X-Frame-Height",
                message: "required for raw frames".into(),
            });
        }
    }
    Ok(FrameDesc {
        format,
        width,
        height,
    })
}

fn check_size(width: u32, height: u32, limits: &FrameLimits) -> Result<(), DecodeError> {
    if width == 0
        || height == 0
        || width > limits.max_width
        || height > limits.max_height
        || width as u64 * height as u64 > limits.max_pixels
    {
        return Err(DecodeError::TooLarge {
            width,
            height,
            max_width: limits.max_width,
            max_height: limits.max_height,
            max_pixels: limits.max_pixels,
        });
    }
    Ok(())
}

/// Decodes one frame. Colour images become grey when `color` is `Gray` (as videos do);
/// 16-bit grey PNGs stay 16-bit.
pub fn decode(
    desc: &FrameDesc,
    body: &[u8],
    limits: &FrameLimits,
    color: VideoPixelFormat,
    index: u64,
) -> Result<Frame, DecodeError> {
    if body.is_empty() {
        return Err(DecodeError::Empty);
    }
    let (width, height, pixels) = match desc.format {
        FrameFormat::Gray8 | FrameFormat::Gray16Le => {
            let (w, h) = match (desc.width, desc.height) {
                (Some(w), Some(h)) => (w, h),
                _ => {
                    return Err(DecodeError::Header {
                        header: "X-Frame-Width",
                        message: "raw frames need a width and a height".into(),
                    });
                }
            };
            check_size(w, h, limits)?;
            let bytes_per = if desc.format == FrameFormat::Gray8 {
                1
            } else {
                2
            };
            let expected = w as u64 * h as u64 * bytes_per;
            if body.len() as u64 != expected {
                return Err(DecodeError::RawSize {
                    format: desc.format.name(),
                    width: w,
                    height: h,
                    expected,
                    got: body.len(),
                });
            }
            let pixels = if bytes_per == 1 {
                Pixels::Gray8(body.to_vec())
            } else {
                Pixels::Gray16(
                    body.chunks_exact(2)
                        .map(|c| u16::from_le_bytes([c[0], c[1]]))
                        .collect(),
                )
            };
            (w, h, pixels)
        }
        FrameFormat::Jpeg | FrameFormat::Png => decode_image(desc.format, body, limits, color)?,
    };
    Frame::new(index, width, height, pixels).map_err(|e| DecodeError::Image {
        format: desc.format.name(),
        message: e.to_string(),
    })
}

fn decode_image(
    format: FrameFormat,
    body: &[u8],
    limits: &FrameLimits,
    color: VideoPixelFormat,
) -> Result<(u32, u32, Pixels), DecodeError> {
    let name = format.name();
    let image_err = |e: image::ImageError| DecodeError::Image {
        format: name,
        message: e.to_string(),
    };
    let fmt = match format {
        FrameFormat::Jpeg => ImageFormat::Jpeg,
        _ => ImageFormat::Png,
    };
    if FrameFormat::sniff(body) != Some(format) {
        return Err(DecodeError::Image {
            format: name,
            message: "the body does not start with this format's signature".into(),
        });
    }
    if format == FrameFormat::Jpeg && !jpeg_has_end(body) {
        // The JPEG decoder fills a cut-off image with grey rather than failing; a frame that
        // lost its end is an error here, not a half-grey frame the tracker would believe.
        return Err(DecodeError::Image {
            format: name,
            message: "truncated: no end-of-image marker".into(),
        });
    }
    if format == FrameFormat::Jpeg
        && color != VideoPixelFormat::Rgb
        && let Some(decoded) = decode_jpeg_luma(body, limits, color == VideoPixelFormat::Auto)
    {
        return decoded;
    }
    let (w, h) = ImageReader::with_format(Cursor::new(body), fmt)
        .into_dimensions()
        .map_err(image_err)?;
    check_size(w, h, limits)?;
    let mut reader = ImageReader::with_format(Cursor::new(body), fmt);
    let mut lim = image::Limits::default();
    lim.max_image_width = Some(limits.max_width);
    lim.max_image_height = Some(limits.max_height);
    // Room for a 16-bit RGBA decode of the largest frame allowed, and the decoder's scratch.
    lim.max_alloc = Some(limits.max_pixels.saturating_mul(8).saturating_add(1 << 20));
    reader.limits(lim);
    let img = reader.decode().map_err(image_err)?;
    let (w, h) = (img.width(), img.height());
    let pixels = match img {
        DynamicImage::ImageLuma8(g) => Pixels::Gray8(g.into_raw()),
        DynamicImage::ImageLuma16(g) => Pixels::Gray16(g.into_raw()),
        DynamicImage::ImageLumaA16(_) => Pixels::Gray16(img.to_luma16().into_raw()),
        other => match color {
            VideoPixelFormat::Gray => Pixels::Gray8(other.to_luma8().into_raw()),
            VideoPixelFormat::Rgb => Pixels::Rgb8(other.to_rgb8().into_raw()),
            VideoPixelFormat::Auto => Pixels::from_rgb(other.to_rgb8().into_raw()),
        },
    };
    Ok((w, h, pixels))
}

/// A JPEG straight to its luma plane (zune-jpeg keeps Y and skips chroma upsampling and colour
/// conversion): ~4x faster than decoding to RGB and converting back to grey, which is what
/// ffmpeg's "grey" MJPEG (three channels, flat chroma) would otherwise cost. With `keep_colour`
/// (`auto`) a YCbCr JPEG is decoded to YCbCr instead: flat chroma (a thermal camera's MJPEG)
/// still gives the luma plane as it is, real colour is converted to RGB. `None` for colour
/// spaces it does not take this way (CMYK, YCCK...): the general path handles them.
fn decode_jpeg_luma(
    body: &[u8],
    limits: &FrameLimits,
    keep_colour: bool,
) -> Option<Result<(u32, u32, Pixels), DecodeError>> {
    use zune_core::colorspace::ColorSpace;
    let err = |message: String| DecodeError::Image {
        format: "jpeg",
        message,
    };
    let options = |out| {
        zune_core::options::DecoderOptions::default()
            .set_strict_mode(false)
            // The frame limits are checked below with the service's own error.
            .set_max_width(usize::from(u16::MAX))
            .set_max_height(usize::from(u16::MAX))
            .jpeg_set_out_colorspace(out)
    };
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(
        zune_core::bytestream::ZCursor::new(body),
        options(ColorSpace::Luma),
    );
    if let Err(e) = decoder.decode_headers() {
        return Some(Err(err(e.to_string())));
    }
    let input = decoder.input_colorspace();
    if !matches!(input, Some(ColorSpace::YCbCr | ColorSpace::Luma)) {
        return None;
    }
    let (w, h) = decoder.dimensions()?;
    let (w, h) = (w as u32, h as u32);
    if let Err(e) = check_size(w, h, limits) {
        return Some(Err(e));
    }
    if keep_colour && input == Some(ColorSpace::YCbCr) {
        let mut decoder = zune_jpeg::JpegDecoder::new_with_options(
            zune_core::bytestream::ZCursor::new(body),
            options(ColorSpace::YCbCr),
        );
        return Some(
            decoder
                .decode()
                .map(|ycc| (w, h, ycbcr_pixels(&ycc)))
                .map_err(|e| err(e.to_string())),
        );
    }
    Some(
        decoder
            .decode()
            .map(|luma| (w, h, Pixels::Gray8(luma)))
            .map_err(|e| err(e.to_string())),
    )
}

/// Interleaved YCbCr (zune-jpeg's output) as the frame it is ([`Pixels::from_ycbcr`]).
fn ycbcr_pixels(ycc: &[u8]) -> Pixels {
    let planar = (0..3)
        .flat_map(|k| ycc.iter().skip(k).step_by(3).copied())
        .collect();
    Pixels::from_ycbcr(planar)
}

/// Whether a JPEG ends with its EOI marker (trailing padding bytes allowed).
fn jpeg_has_end(body: &[u8]) -> bool {
    let trimmed = body
        .iter()
        .rposition(|&b| b != 0x00 && b != b'\n' && b != b'\r' && b != b' ')
        .map_or(&body[..0], |i| &body[..=i]);
    trimmed.ends_with(&[0xFF, 0xD9])
}

/// Encodes a frame as JPEG for the web page's preview (16-bit grey is scaled to its range).
pub fn encode_jpeg(frame: &Frame, quality: u8) -> Result<Vec<u8>, String> {
    use image::codecs::jpeg::JpegEncoder;
    let (w, h) = (frame.width(), frame.height());
    let mut out = Vec::new();
    let mut enc = JpegEncoder::new_with_quality(&mut out, quality);
    let result = match frame.pixels() {
        Pixels::Gray8(p) => enc.encode(p, w, h, image::ExtendedColorType::L8),
        Pixels::Rgb8(p) => enc.encode(p, w, h, image::ExtendedColorType::Rgb8),
        Pixels::Gray16(p) => {
            let (lo, hi) = p
                .iter()
                .fold((u16::MAX, 0u16), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            let span = (hi.saturating_sub(lo)).max(1) as f32;
            let g: Vec<u8> = p
                .iter()
                .map(|&v| ((v - lo) as f32 * 255.0 / span) as u8)
                .collect();
            enc.encode(&g, w, h, image::ExtendedColorType::L8)
        }
    };
    result.map_err(|e| e.to_string())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: FrameLimits = FrameLimits {
        max_width: 64,
        max_height: 64,
        max_pixels: 64 * 64,
    };

    fn jpeg(w: u32, h: u32) -> Vec<u8> {
        let f = Frame::new(
            0,
            w,
            h,
            Pixels::Gray8((0..w * h).map(|i| i as u8).collect()),
        )
        .unwrap();
        encode_jpeg(&f, 90).unwrap()
    }

    /// The grey fast path gives the JPEG's own luma (Y, BT.601 — what ffmpeg's `-pix_fmt gray`
    /// gives for videos): on grey content that is what the general path gives; on colour content
    /// it is Y of the decoded RGB. Colour output still decodes colour.
    #[test]
    fn jpeg_luma_path_matches_the_general_decoder() {
        let desc = FrameDesc {
            format: FrameFormat::Jpeg,
            width: None,
            height: None,
        };
        let (w, h) = (40u32, 24u32);
        // Smooth colour (no clipping after chroma subsampling).
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| [(i % w * 5) as u8, (i / w * 8) as u8, 100])
            .collect();
        let mut colour = Vec::new();
        image::RgbImage::from_raw(w, h, rgb)
            .unwrap()
            .write_to(&mut Cursor::new(&mut colour), ImageFormat::Jpeg)
            .unwrap();
        for body in [&jpeg(w, h), &colour] {
            let fast = decode(&desc, body, &LIMITS, VideoPixelFormat::Gray, 0).unwrap();
            let general = image::load_from_memory_with_format(body, ImageFormat::Jpeg)
                .unwrap()
                .to_rgb8();
            assert_eq!((fast.width(), fast.height()), (w, h));
            let Pixels::Gray8(fast) = fast.pixels() else {
                panic!("grey output")
            };
            let worst = fast
                .iter()
                .zip(general.pixels())
                .map(|(a, p)| {
                    let [r, g, b] = p.0.map(f64::from);
                    let y = (0.299 * r + 0.587 * g + 0.114 * b).round() as u8;
                    a.abs_diff(y)
                })
                .max()
                .unwrap();
            assert!(worst <= 3, "luma differs by {worst}");
        }
        let rgb = decode(&desc, &colour, &LIMITS, VideoPixelFormat::Rgb, 0).unwrap();
        assert!(matches!(rgb.pixels(), Pixels::Rgb8(_)));
        // auto: colour kept; a 3-channel JPEG of a grey (thermal) picture comes back grey
        let auto = decode(&desc, &colour, &LIMITS, VideoPixelFormat::Auto, 0).unwrap();
        let Pixels::Rgb8(fast) = auto.pixels() else {
            panic!("colour kept")
        };
        let general = image::load_from_memory_with_format(&colour, ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        let worst = fast
            .iter()
            .zip(general.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .max();
        assert!(worst <= Some(3), "RGB differs by {worst:?}");
        let grey_rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i % w * 5) as u8; 3]).collect();
        let mut grey_jpeg = Vec::new();
        image::RgbImage::from_raw(w, h, grey_rgb)
            .unwrap()
            .write_to(&mut Cursor::new(&mut grey_jpeg), ImageFormat::Jpeg)
            .unwrap();
        let auto = decode(&desc, &grey_jpeg, &LIMITS, VideoPixelFormat::Auto, 0).unwrap();
        assert!(
            matches!(auto.pixels(), Pixels::Gray8(_)),
            "{:?}",
            auto.pixels()
        );
        let big = decode(&desc, &jpeg(80, 8), &LIMITS, VideoPixelFormat::Gray, 0).unwrap_err();
        assert!(matches!(big, DecodeError::TooLarge { .. }), "{big:?}");
    }

    fn raw(format: FrameFormat, w: u32, h: u32) -> FrameDesc {
        FrameDesc {
            format,
            width: Some(w),
            height: Some(h),
        }
    }

    #[test]
    fn headers_are_checked() {
        let d = describe(Some("image/jpeg"), None, None, None).unwrap();
        assert_eq!(d.format, FrameFormat::Jpeg);
        let d = describe(
            Some("application/octet-stream"),
            Some("gray16le"),
            Some("4"),
            Some("2"),
        )
        .unwrap();
        assert_eq!(d, raw(FrameFormat::Gray16Le, 4, 2));
        assert!(matches!(
            describe(Some("text/plain"), None, None, None),
            Err(DecodeError::ContentType(_))
        ));
        assert!(describe(None, None, None, None).is_err());
        assert!(describe(Some("application/octet-stream"), None, Some("4"), Some("2")).is_err());
        assert!(
            describe(
                Some("application/octet-stream"),
                Some("rgb"),
                Some("4"),
                Some("2")
            )
            .is_err()
        );
        assert!(
            describe(
                Some("application/octet-stream"),
                Some("gray8"),
                Some("-4"),
                Some("2")
            )
            .is_err()
        );
        assert!(
            describe(
                Some("application/octet-stream"),
                Some("gray8"),
                Some("4"),
                None
            )
            .is_err()
        );
    }

    #[test]
    fn raw_frames_decode_and_sizes_are_checked() {
        let g = Pixels::Gray8(vec![1, 2, 3, 4, 5, 6]);
        let f = decode(
            &raw(FrameFormat::Gray8, 3, 2),
            &[1, 2, 3, 4, 5, 6],
            &LIMITS,
            VideoPixelFormat::Gray,
            7,
        )
        .unwrap();
        assert_eq!((f.width(), f.height(), f.index), (3, 2, 7));
        assert_eq!(f.pixels(), &g);
        let f = decode(
            &raw(FrameFormat::Gray16Le, 1, 2),
            &[1, 0, 0, 1],
            &LIMITS,
            VideoPixelFormat::Gray,
            0,
        )
        .unwrap();
        assert_eq!(f.pixels(), &Pixels::Gray16(vec![1, 256]));
        assert!(matches!(
            decode(
                &raw(FrameFormat::Gray8, 3, 2),
                &[0; 5],
                &LIMITS,
                VideoPixelFormat::Gray,
                0
            ),
            Err(DecodeError::RawSize {
                expected: 6,
                got: 5,
                ..
            })
        ));
        assert!(matches!(
            decode(
                &raw(FrameFormat::Gray8, 65, 1),
                &[0; 65],
                &LIMITS,
                VideoPixelFormat::Gray,
                0
            ),
            Err(DecodeError::TooLarge { .. })
        ));
        assert_eq!(
            decode(
                &raw(FrameFormat::Gray8, 1, 1),
                &[],
                &LIMITS,
                VideoPixelFormat::Gray,
                0
            ),
            Err(DecodeError::Empty)
        );
    }

    #[test]
    fn images_decode_and_truncation_is_an_error() {
        let desc = FrameDesc {
            format: FrameFormat::Jpeg,
            width: None,
            height: None,
        };
        let j = jpeg(16, 8);
        let f = decode(&desc, &j, &LIMITS, VideoPixelFormat::Gray, 0).unwrap();
        assert_eq!((f.width(), f.height()), (16, 8));
        assert!(matches!(f.pixels(), Pixels::Gray8(_)));
        for cut in [j.len() / 2, j.len() - 2, 10, 3] {
            assert!(
                decode(&desc, &j[..cut], &LIMITS, VideoPixelFormat::Gray, 0).is_err(),
                "cut {cut}"
            );
        }
        let big = jpeg(80, 8);
        assert!(matches!(
            decode(&desc, &big, &LIMITS, VideoPixelFormat::Gray, 0),
            Err(DecodeError::TooLarge { width: 80, .. })
        ));
        let mut png = Vec::new();
        image::GrayImage::from_raw(4, 4, vec![9; 16])
            .unwrap()
            .write_to(&mut Cursor::new(&mut png), ImageFormat::Png)
            .unwrap();
        let pdesc = FrameDesc {
            format: FrameFormat::Png,
            width: None,
            height: None,
        };
        assert_eq!(
            decode(&pdesc, &png, &LIMITS, VideoPixelFormat::Gray, 0)
                .unwrap()
                .width(),
            4
        );
        assert!(
            decode(
                &pdesc,
                &png[..png.len() - 8],
                &LIMITS,
                VideoPixelFormat::Gray,
                0
            )
            .is_err()
        );
        assert!(
            decode(&pdesc, &j, &LIMITS, VideoPixelFormat::Gray, 0).is_err(),
            "JPEG sent as PNG"
        );
    }
}
