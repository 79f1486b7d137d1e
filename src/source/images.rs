//! Images as a sequence: every image file directly in a folder, or one image file.
//!
//! A folder is either a video's frames (one size; temporal detectors see the history) or a set
//! of unrelated stills (any sizes, each frame alone, as in a YOLO dataset), by
//! [`ImageFolderMode`]; a single image file is a still.
//!
//! Files are ordered by a plain byte-wise sort of their names, so zero-padded numbering
//! (`000001.png`, `000002.png`, ...) is required for the natural order; `10.png` sorts before
//! `9.png`. The frame index is the position in that order. Decoding uses the `image` crate,
//! keeping the image's own depth: 8-bit grey -> `Gray8`, 16-bit grey (radiometric cameras) ->
//! `Gray16` with the raw counts, anything with colour -> `Rgb8` (unless no pixel has colour:
//! `Gray8`, see [`Pixels::from_rgb`]); alpha is dropped.

use std::fs;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageReader};

use super::{FrameSource, SourceError, SourceInfo, is_hidden, is_image, shown};
use crate::config::ImageFolderMode;
use crate::core::{Frame, Pixels};

/// Frames from image files, decoded one at a time as the iterator advances.
pub struct ImageSource {
    files: Vec<PathBuf>,
    next: usize,
    info: SourceInfo,
    done: bool,
}

/// Every image file directly inside `dir` (not below it), sorted by name.
pub fn image_files_in(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let io_err = |e: std::io::Error| SourceError::Io {
        path: shown(dir),
        message: format!("cannot list folder: {e}"),
    };
    let mut files = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err)? {
        let path = entry.map_err(io_err)?.path();
        if is_image(&path) && !is_hidden(&path) && path.is_file() {
            files.push(path);
        }
    }
    // PathBuf's order is byte-wise per component; all share the folder, so this is by name.
    files.sort();
    if files.is_empty() {
        return Err(SourceError::Input {
            path: shown(dir),
            message: "folder holds no image files".into(),
        });
    }
    Ok(files)
}

/// Whether `dir` is a YOLO dataset's image folder: `images/`, or a split folder inside one
/// (`images/val/`).
fn is_yolo_images(dir: &Path) -> bool {
    let named_images = |p: Option<&Path>| {
        p.and_then(Path::file_name)
            .is_some_and(|n| n.eq_ignore_ascii_case("images"))
    };
    named_images(Some(dir)) || named_images(dir.parent())
}

impl ImageSource {
    /// Every image file directly inside `dir` (not below it), sorted by name, read as `mode` says.
    pub fn folder(dir: &Path, mode: ImageFolderMode) -> Result<Self, SourceError> {
        let files = image_files_in(dir)?;
        let stills = match mode {
            ImageFolderMode::Sequence => false,
            ImageFolderMode::Stills => true,
            ImageFolderMode::Auto => {
                // Headers only: a folder of mixed sizes cannot be one video's frames. An
                // unreadable file is left for decoding to report, at its place in the order.
                is_yolo_images(dir) || {
                    let first = dimensions(&files[0])?;
                    files[1..]
                        .iter()
                        .any(|f| dimensions(f).is_ok_and(|d| d != first))
                }
            }
        };
        Self::from_files(files, stills)
    }

    /// One image as a one-frame sequence (a still).
    pub fn single(path: &Path) -> Result<Self, SourceError> {
        Self::from_files(vec![path.to_path_buf()], true)
    }

    /// The image files, in frame order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    fn from_files(files: Vec<PathBuf>, stills: bool) -> Result<Self, SourceError> {
        // Only the header: the size is known before decoding and fixes a sequence's size.
        let (width, height) = dimensions(&files[0])?;
        let info = SourceInfo {
            width,
            height,
            frames: Some(files.len() as u64),
            fps: None,
            stills,
        };
        Ok(Self {
            files,
            next: 0,
            info,
            done: false,
        })
    }
}

impl FrameSource for ImageSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
}

impl Iterator for ImageSource {
    type Item = Result<Frame, SourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let Some(path) = self.files.get(self.next) else {
            self.done = true;
            return None;
        };
        let index = self.next as u64;
        self.next += 1;
        let result = read_frame(path, index, &self.info);
        // One error ends the sequence: later frames would be misnumbered against the labels.
        self.done = result.is_err();
        Some(result)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = if self.done {
            0
        } else {
            self.files.len() - self.next
        };
        (0, Some(left))
    }
}

fn read_frame(path: &Path, index: u64, info: &SourceInfo) -> Result<Frame, SourceError> {
    let (width, height, pixels) = decode(path)?;
    if !info.stills && (width, height) != (info.width, info.height) {
        return Err(SourceError::FrameSize {
            path: shown(path),
            width,
            height,
            expected_width: info.width,
            expected_height: info.height,
        });
    }
    Frame::new(index, width, height, pixels).map_err(|e| decode_err(path, e))
}

fn decode_err(path: &Path, e: impl std::fmt::Display) -> SourceError {
    SourceError::Decode {
        path: shown(path),
        message: e.to_string(),
    }
}

fn reader(path: &Path) -> Result<ImageReader<std::io::BufReader<fs::File>>, SourceError> {
    // The content decides the format, so a mislabelled extension still decodes.
    ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| decode_err(path, e))
}

fn dimensions(path: &Path) -> Result<(u32, u32), SourceError> {
    reader(path)?
        .into_dimensions()
        .map_err(|e| decode_err(path, e))
}

/// Decodes one image file to its size and pixels.
pub(crate) fn decode(path: &Path) -> Result<(u32, u32, Pixels), SourceError> {
    let img = reader(path)?.decode().map_err(|e| decode_err(path, e))?;
    let (width, height) = (img.width(), img.height());
    Ok((width, height, to_pixels(img)))
}

fn to_pixels(img: DynamicImage) -> Pixels {
    match img {
        DynamicImage::ImageLuma8(b) => Pixels::Gray8(b.into_raw()),
        DynamicImage::ImageLuma16(b) => Pixels::Gray16(b.into_raw()),
        DynamicImage::ImageRgb8(b) => Pixels::from_rgb(b.into_raw()),
        other => {
            let color = other.color();
            if color.has_color() {
                Pixels::from_rgb(other.to_rgb8().into_raw())
            } else if color.bytes_per_pixel() / color.channel_count() > 1 {
                Pixels::Gray16(other.to_luma16().into_raw())
            } else {
                Pixels::Gray8(other.to_luma8().into_raw())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayAlphaImage, LumaA, Rgba, RgbaImage};

    #[test]
    fn alpha_is_dropped_and_depth_kept() {
        let la = DynamicImage::ImageLumaA8(GrayAlphaImage::from_pixel(2, 1, LumaA([7, 0])));
        assert_eq!(to_pixels(la), Pixels::Gray8(vec![7, 7]));
        let rgba = DynamicImage::ImageRgba8(RgbaImage::from_pixel(1, 1, Rgba([1, 20, 3, 4])));
        assert_eq!(to_pixels(rgba), Pixels::Rgb8(vec![1, 20, 3]));
        let la16 =
            DynamicImage::ImageLumaA16(image::ImageBuffer::from_pixel(1, 1, LumaA([40000u16, 1])));
        assert_eq!(to_pixels(la16), Pixels::Gray16(vec![40000]));
    }
}
