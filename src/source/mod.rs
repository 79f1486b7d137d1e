//! Frame sources: a folder of images, a single image, a video decoded by an ffmpeg child process,
//! a MOTChallenge sequence folder (its `img1/` frames, or detections only without pixels).
//! `discover` turns `--input` paths into named sequences; `open_stream` gives each one's frames
//! (`open` the pixel sources alone).

mod images;
pub mod mot;
mod video;

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::config::{ImageFolderMode, SourceConfig};
use crate::core::{Frame, FrameMeta};

pub use images::{ImageSource, image_files_in};
pub use video::{KillHandle, VideoSource};

/// File extensions (lower case) read as videos.
pub const VIDEO_EXTENSIONS: &[&str] = &[
    "mp4", "avi", "mkv", "mov", "webm", "m4v", "mpg", "mpeg", "ts",
];

/// File extensions (lower case) read as images.
pub const IMAGE_EXTENSIONS: &[&str] = &[
    "png", "jpg", "jpeg", "tif", "tiff", "bmp", "pgm", "ppm", "pnm",
];

/// Leaf names that say what a file or folder holds rather than which sequence it is
/// (MOTChallenge `NAME/img1/`, Anti-UAV `NAME/IR.mp4`, `NAME/RGB.mp4`): such a sequence takes
/// its parent folder's name, so outputs line up with the dataset's labels and detections.
const GENERIC_LEAF_NAMES: &[&str] = &["img1", "ir", "rgb"];

/// Folder nesting below an input that `discover` follows; a guard against symlink cycles.
const MAX_DEPTH: usize = 32;

/// What a source knows about its sequence before decoding it.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInfo {
    pub width: u32,
    pub height: u32,
    /// Frame count: exact for images; for videos the container's `nb_frames`, else duration x fps
    /// (may be off by one or two, and is only an estimate when the container has no count).
    pub frames: Option<u64>,
    pub fps: Option<f64>,
    /// The frames are unrelated still images (a single image file, a folder read as stills):
    /// each stands alone, no detector history spans two of them, and their sizes may differ
    /// (`width` and `height` are then the first one's).
    pub stills: bool,
}

/// Yields the frames of one sequence in order; `None` at the end, `Some(Err)` once on failure.
pub trait FrameSource: Iterator<Item = Result<Frame, SourceError>> + Send {
    fn info(&self) -> &SourceInfo;
}

/// Where a sequence's frames come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SequenceKind {
    Video(PathBuf),
    ImageFolder(PathBuf),
    Image(PathBuf),
    /// A MOTChallenge sequence folder (holds `seqinfo.ini`).
    Mot(PathBuf),
}

/// A named sequence found among the inputs; `name` names its outputs (`NAME.json`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sequence {
    pub name: String,
    pub kind: SequenceKind,
}

impl Sequence {
    pub fn path(&self) -> &Path {
        match &self.kind {
            SequenceKind::Video(p)
            | SequenceKind::ImageFolder(p)
            | SequenceKind::Image(p)
            | SequenceKind::Mot(p) => p,
        }
    }

    /// The sequence's own detections (a MOTChallenge folder's `det/det.txt`), when it has them.
    pub fn own_detections(&self) -> Option<PathBuf> {
        match &self.kind {
            SequenceKind::Mot(dir) => mot::own_detections(dir),
            _ => None,
        }
    }
}

#[derive(Debug, Error)]
pub enum SourceError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{path}: cannot decode image: {message}")]
    Decode { path: String, message: String },
    #[error(
        "ffmpeg not found (`{program}`): install it (Debian: apt-get install ffmpeg) or set source.ffmpeg"
    )]
    FfmpegMissing { program: String },
    #[error("{path}: {message}")]
    Video { path: String, message: String },
    /// The video ended early: a short read mid-frame, ffmpeg reporting a partial file, or far
    /// fewer frames than the container claims.
    #[error("{path}: video is truncated: {message}")]
    Truncated { path: String, message: String },
    /// An image whose size differs from the sequence's first frame.
    #[error(
        "{path}: image is {width}x{height} but the sequence's frames are \
         {expected_width}x{expected_height} (a folder of unrelated images of any size: set \
         source.image_folders = \"stills\")"
    )]
    FrameSize {
        path: String,
        width: u32,
        height: u32,
        expected_width: u32,
        expected_height: u32,
    },
    /// An `--input` path that names no usable sequence, or two sequences with one name.
    #[error("{path}: {message}")]
    Input { path: String, message: String },
}

pub(crate) fn shown(path: &Path) -> String {
    path.display().to_string()
}

fn has_extension(path: &Path, list: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| list.iter().any(|x| x.eq_ignore_ascii_case(e)))
}

/// True when `path`'s extension is one of [`VIDEO_EXTENSIONS`] (any case).
pub fn is_video(path: &Path) -> bool {
    has_extension(path, VIDEO_EXTENSIONS)
}

/// True when `path`'s extension is one of [`IMAGE_EXTENSIONS`] (any case).
pub fn is_image(path: &Path) -> bool {
    has_extension(path, IMAGE_EXTENSIONS)
}

/// Dot-files are skipped everywhere: editor and OS droppings (`._frame.png` from macOS) are not frames.
fn is_hidden(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.starts_with('.'))
}

/// Turns `--input` paths into named sequences, sorted by name (then path).
///
/// Each input is a video file, an image file, a MOTChallenge sequence folder (one holding
/// `seqinfo.ini`: one sequence named after the folder, not searched further), a folder that
/// directly contains images (one sequence named after the folder), or a folder of any of these
/// (searched recursively; a folder can be both). Names are the video's file stem or the folder's name,
/// except for the generic leaves `img1`, `IR`, `RGB`, which take their parent folder's name.
/// Two different sequences with the same name are an error (their outputs would collide); the
/// same path reached twice counts once.
pub fn discover(inputs: &[PathBuf]) -> Result<Vec<Sequence>, SourceError> {
    let mut found = Vec::new();
    for input in inputs {
        let meta = fs::metadata(input).map_err(|e| SourceError::Input {
            path: shown(input),
            message: format!("cannot read input: {e}"),
        })?;
        if meta.is_dir() && mot::is_mot_sequence(input) {
            found.push(sequence(input, SequenceKind::Mot(input.clone())));
        } else if meta.is_dir() {
            let before = found.len();
            let mut visited = HashSet::new();
            scan_dir(input, 0, &mut visited, &mut found)?;
            if found.len() == before {
                return Err(SourceError::Input {
                    path: shown(input),
                    message: format!(
                        "no videos ({}), image files ({}) or MOTChallenge sequences ({}) in this \
                         folder or below",
                        VIDEO_EXTENSIONS.join(", "),
                        IMAGE_EXTENSIONS.join(", "),
                        mot::SEQINFO
                    ),
                });
            }
        } else if is_video(input) {
            found.push(sequence(input, SequenceKind::Video(input.clone())));
        } else if is_image(input) {
            found.push(sequence(input, SequenceKind::Image(input.clone())));
        } else {
            return Err(SourceError::Input {
                path: shown(input),
                message: format!(
                    "not a video ({}) or image ({}) file",
                    VIDEO_EXTENSIONS.join(", "),
                    IMAGE_EXTENSIONS.join(", ")
                ),
            });
        }
    }
    found.sort_by(|a, b| a.name.cmp(&b.name).then_with(|| a.path().cmp(b.path())));

    let mut out: Vec<Sequence> = Vec::with_capacity(found.len());
    for seq in found {
        if let Some(prev) = out.last().filter(|p| p.name == seq.name) {
            if same_source(prev, &seq) {
                continue;
            }
            return Err(SourceError::Input {
                path: shown(prev.path()),
                message: format!(
                    "sequence name `{}` is also the name of {}; outputs are named after \
                     sequences, so rename one or pass only one of them",
                    seq.name,
                    seq.path().display()
                ),
            });
        }
        out.push(seq);
    }
    Ok(out)
}

fn same_source(a: &Sequence, b: &Sequence) -> bool {
    std::mem::discriminant(&a.kind) == std::mem::discriminant(&b.kind)
        && match (fs::canonicalize(a.path()), fs::canonicalize(b.path())) {
            (Ok(x), Ok(y)) => x == y,
            _ => a.path() == b.path(),
        }
}

fn scan_dir(
    dir: &Path,
    depth: usize,
    visited: &mut HashSet<PathBuf>,
    found: &mut Vec<Sequence>,
) -> Result<(), SourceError> {
    // Symlinked folders may form cycles; each real folder is scanned once.
    let real = fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    if depth > MAX_DEPTH || !visited.insert(real) {
        return Ok(());
    }
    let io_err = |e: std::io::Error| SourceError::Io {
        path: shown(dir),
        message: format!("cannot list folder: {e}"),
    };
    let mut entries = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err)? {
        entries.push(entry.map_err(io_err)?.path());
    }
    entries.sort();
    let mut has_images = false;
    for path in entries {
        if is_hidden(&path) {
            continue;
        }
        // Follows symlinks; a dangling link is not a frame source, so it is skipped.
        let Ok(meta) = fs::metadata(&path) else {
            continue;
        };
        if meta.is_dir() && mot::is_mot_sequence(&path) {
            found.push(sequence(&path, SequenceKind::Mot(path.clone())));
        } else if meta.is_dir() {
            scan_dir(&path, depth + 1, visited, found)?;
        } else if is_image(&path) {
            has_images = true;
        } else if is_video(&path) {
            found.push(sequence(&path, SequenceKind::Video(path.clone())));
        }
    }
    if has_images {
        found.push(sequence(dir, SequenceKind::ImageFolder(dir.to_path_buf())));
    }
    Ok(())
}

fn sequence(path: &Path, kind: SequenceKind) -> Sequence {
    let is_file = !matches!(kind, SequenceKind::ImageFolder(_) | SequenceKind::Mot(_));
    Sequence {
        name: sequence_name(path, is_file),
        kind,
    }
}

/// The file stem (files) or folder name; `.`/`..`/relative leaves are resolved via the real path.
fn sequence_name(path: &Path, is_file: bool) -> String {
    let real = fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let leaf = |p: &Path| {
        if is_file {
            p.file_stem()
        } else {
            p.file_name()
        }
        .map(|s| s.to_string_lossy().into_owned())
    };
    let name = leaf(path)
        .or_else(|| leaf(&real))
        .unwrap_or_else(|| shown(path));
    if GENERIC_LEAF_NAMES
        .iter()
        .any(|g| g.eq_ignore_ascii_case(&name))
        && let Some(parent) = real.parent().and_then(|p| p.file_name())
    {
        return parent.to_string_lossy().into_owned();
    }
    name
}

/// Opens a discovered sequence for decoding. Videos are probed and their ffmpeg started here,
/// so a missing ffmpeg or an unreadable file is reported before the first frame. A MOTChallenge
/// folder without images has no pixels to give: that is an error here; [`open_stream`] opens it.
pub fn open(seq: &Sequence, config: &SourceConfig) -> Result<Box<dyn FrameSource>, SourceError> {
    Ok(match &seq.kind {
        SequenceKind::Video(p) => Box::new(VideoSource::open(p, config)?),
        SequenceKind::ImageFolder(p) => Box::new(ImageSource::folder(p, config.image_folders)?),
        SequenceKind::Image(p) => Box::new(ImageSource::single(p)?),
        SequenceKind::Mot(dir) => {
            let info = mot::read_seqinfo(dir)?;
            match mot::image_dir(dir, &info) {
                // A MOTChallenge sequence's img1/ is a video's frames by definition.
                Some(img) => Box::new(ImageSource::folder(&img, ImageFolderMode::Sequence)?),
                None => {
                    return Err(SourceError::Input {
                        path: shown(dir),
                        message: format!(
                            "has no images in {}/ (a detections-only MOTChallenge sequence)",
                            info.im_dir
                        ),
                    });
                }
            }
        }
    })
}

/// One frame of a [`Stream`]: decoded pixels, or for a detections-only sequence its place and
/// declared size alone.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamFrame {
    Pixels(Frame),
    Blank(FrameMeta),
}

impl StreamFrame {
    pub fn meta(&self) -> FrameMeta {
        match self {
            Self::Pixels(f) => f.meta(),
            Self::Blank(m) => *m,
        }
    }
}

enum StreamInner {
    Pixels(Box<dyn FrameSource>),
    Blank(mot::BlankFrames),
}

/// The frames of any sequence, with or without pixels.
pub struct Stream {
    inner: StreamInner,
    info: SourceInfo,
}

impl Stream {
    /// Size, frame count and frame rate (a MOTChallenge `frameRate` overrides the images').
    pub fn info(&self) -> &SourceInfo {
        &self.info
    }

    /// False for a detections-only sequence.
    pub fn has_pixels(&self) -> bool {
        matches!(self.inner, StreamInner::Pixels(_))
    }
}

impl Iterator for Stream {
    type Item = Result<StreamFrame, SourceError>;

    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.inner {
            StreamInner::Pixels(src) => src.next().map(|f| f.map(StreamFrame::Pixels)),
            StreamInner::Blank(b) => b.next().map(|m| Ok(StreamFrame::Blank(m))),
        }
    }
}

/// Opens any discovered sequence: pixel sources as [`open`] does, and MOTChallenge folders with
/// their images when `img1/` has them, else as `seqLength` frames without pixels.
pub fn open_stream(seq: &Sequence, config: &SourceConfig) -> Result<Stream, SourceError> {
    if let SequenceKind::Mot(dir) = &seq.kind {
        let info = mot::read_seqinfo(dir)?;
        if mot::image_dir(dir, &info).is_none() {
            let blank = mot::BlankFrames::new(&info);
            return Ok(Stream {
                info: blank.info().clone(),
                inner: StreamInner::Blank(blank),
            });
        }
        let src = open(seq, config)?;
        let mut source_info = src.info().clone();
        source_info.fps = info.frame_rate.or(source_info.fps);
        return Ok(Stream {
            info: source_info,
            inner: StreamInner::Pixels(src),
        });
    }
    let src = open(seq, config)?;
    Ok(Stream {
        info: src.info().clone(),
        inner: StreamInner::Pixels(src),
    })
}

/// The image files of an image-folder or single-image sequence in frame order (the order
/// [`open`] decodes them in); `None` for videos and detections-only MOTChallenge folders.
pub fn image_files(seq: &Sequence) -> Result<Option<Vec<PathBuf>>, SourceError> {
    Ok(match &seq.kind {
        SequenceKind::Video(_) => None,
        SequenceKind::ImageFolder(p) => Some(image_files_in(p)?),
        SequenceKind::Image(p) => Some(vec![p.clone()]),
        SequenceKind::Mot(dir) => {
            let info = mot::read_seqinfo(dir)?;
            match mot::image_dir(dir, &info) {
                Some(img) => Some(image_files_in(&img)?),
                None => None,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(path: &Path) {
        if let Some(parent) = path.parent() {
            fs::create_dir_all(parent).unwrap();
        }
        fs::write(path, b"x").unwrap();
    }

    #[test]
    fn extensions_are_case_insensitive() {
        assert!(is_video(Path::new("a/B.MP4")));
        assert!(is_video(Path::new("x.ts")));
        assert!(is_image(Path::new("f.JPeG")));
        assert!(!is_image(Path::new("f.json")));
        assert!(!is_video(Path::new("mp4")));
    }

    #[test]
    fn discovers_nested_layouts_sorted_by_name() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        touch(&root.join("videos/b_clip.mp4"));
        touch(&root.join("videos/notes.txt"));
        touch(&root.join("videos/a_clip.MKV"));
        touch(&root.join("frames/seqA/000001.png"));
        touch(&root.join("frames/seqA/000002.png"));
        touch(&root.join("frames/seqA/.hidden.mp4"));
        touch(&root.join("mot/MOT-02/img1/000001.jpg"));
        touch(&root.join("mot/MOT-02/det/det.txt"));
        touch(&root.join("antiuav/20190925_seq/IR.mp4"));
        touch(&root.join("antiuav/20190925_seq/IR_label.json"));
        touch(&root.join("empty/readme.md"));
        let seqs = discover(&[root.to_path_buf()]).unwrap();
        let got: Vec<(&str, &SequenceKind)> =
            seqs.iter().map(|s| (s.name.as_str(), &s.kind)).collect();
        assert_eq!(
            got,
            vec![
                (
                    "20190925_seq",
                    &SequenceKind::Video(root.join("antiuav/20190925_seq/IR.mp4"))
                ),
                (
                    "MOT-02",
                    &SequenceKind::ImageFolder(root.join("mot/MOT-02/img1"))
                ),
                (
                    "a_clip",
                    &SequenceKind::Video(root.join("videos/a_clip.MKV"))
                ),
                (
                    "b_clip",
                    &SequenceKind::Video(root.join("videos/b_clip.mp4"))
                ),
                ("seqA", &SequenceKind::ImageFolder(root.join("frames/seqA"))),
            ]
        );
    }

    #[test]
    fn single_files_and_image_folder_inputs() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        touch(&root.join("one.png"));
        touch(&root.join("clip.avi"));
        touch(&root.join("seq/f1.bmp"));
        let seqs = discover(&[
            root.join("seq"),
            root.join("one.png"),
            root.join("clip.avi"),
        ])
        .unwrap();
        let names: Vec<&str> = seqs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["clip", "one", "seq"]);
        assert_eq!(seqs[1].kind, SequenceKind::Image(root.join("one.png")));
        assert_eq!(seqs[2].kind, SequenceKind::ImageFolder(root.join("seq")));
    }

    #[test]
    fn same_path_twice_counts_once_but_name_clash_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        touch(&root.join("a/clip.mp4"));
        touch(&root.join("b/clip.mkv"));
        let a = root.join("a/clip.mp4");
        assert_eq!(discover(&[a.clone(), a.clone()]).unwrap().len(), 1);
        let err = discover(&[a, root.join("b")]).unwrap_err().to_string();
        assert!(
            err.contains("a/clip.mp4") && err.contains("b/clip.mkv") && err.contains("`clip`"),
            "{err}"
        );
    }

    #[test]
    fn unusable_inputs_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let missing = root.join("nope.mp4");
        let err = discover(std::slice::from_ref(&missing)).unwrap_err();
        assert!(matches!(err, SourceError::Input { .. }));
        assert!(err.to_string().contains("nope.mp4"), "{err}");

        touch(&root.join("empty/notes.txt"));
        let err = discover(&[root.join("empty")]).unwrap_err().to_string();
        assert!(err.contains("empty") && err.contains("no videos"), "{err}");

        touch(&root.join("labels.json"));
        let err = discover(&[root.join("labels.json")])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("labels.json") && err.contains("not a video"),
            "{err}"
        );
    }

    #[test]
    fn mot_sequence_folders_are_one_sequence_each() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let seqinfo = "[Sequence]\nname=A\nframeRate=10\nseqLength=4\nimWidth=64\nimHeight=48\n";
        for name in ["mot/A", "mot/B"] {
            fs::create_dir_all(root.join(name).join("det")).unwrap();
            fs::write(root.join(name).join(mot::SEQINFO), seqinfo).unwrap();
            fs::write(root.join(name).join("det/det.txt"), "1,-1,1,1,2,2,0.9\n").unwrap();
        }
        // B has frames: still one sequence, named after the folder, not `img1`.
        let img = image::GrayImage::new(64, 48);
        fs::create_dir_all(root.join("mot/B/img1")).unwrap();
        img.save(root.join("mot/B/img1/000001.png")).unwrap();
        touch(&root.join("mot/README.md"));
        let seqs = discover(&[root.join("mot")]).unwrap();
        assert_eq!(
            seqs,
            vec![
                Sequence {
                    name: "A".into(),
                    kind: SequenceKind::Mot(root.join("mot/A"))
                },
                Sequence {
                    name: "B".into(),
                    kind: SequenceKind::Mot(root.join("mot/B"))
                },
            ]
        );
        // The folder itself as input, too.
        assert_eq!(discover(&[root.join("mot/A")]).unwrap(), seqs[..1]);
        assert_eq!(
            seqs[0].own_detections(),
            Some(root.join("mot/A/det/det.txt"))
        );

        let cfg = SourceConfig {
            video_pixel_format: crate::config::VideoPixelFormat::Gray,
            image_folders: ImageFolderMode::Auto,
            ffmpeg: "ffmpeg".into(),
            ffprobe: "ffprobe".into(),
            network_timeout_s: 0.0,
        };
        let blank = open_stream(&seqs[0], &cfg).unwrap();
        assert!(!blank.has_pixels());
        assert_eq!(blank.info().fps, Some(10.0));
        let frames: Vec<StreamFrame> = blank.map(|f| f.unwrap()).collect();
        assert_eq!(frames.len(), 4);
        assert!(matches!(frames[3], StreamFrame::Blank(m) if m.index == 3 && m.width == 64));
        let err = open(&seqs[0], &cfg).err().unwrap().to_string();
        assert!(err.contains("detections-only"), "{err}");

        let pixels = open_stream(&seqs[1], &cfg).unwrap();
        assert!(pixels.has_pixels());
        assert_eq!(pixels.info().fps, Some(10.0), "seqinfo frameRate");
        assert_eq!(pixels.count(), 1, "the images there are the frames");
    }

    #[test]
    fn dot_input_is_named_after_the_real_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let seq = tmp.path().join("my_seq");
        touch(&seq.join("0001.png"));
        fs::create_dir(seq.join("img1")).unwrap();
        assert_eq!(sequence_name(&seq.join("."), false), "my_seq");
        assert_eq!(sequence_name(&seq.join("img1/.."), false), "my_seq");
    }
}
