//! Frame sources end to end: image folders written here, videos generated with ffmpeg at test
//! time (broken ones too), and a real thermal video from the shared data set.
//!
//! Tests needing ffmpeg or the shared data print `SKIPPED: ...` when those are absent, and fail
//! instead when `CI=true`, so CI cannot pass by skipping.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use image::{ImageBuffer, Luma, Rgb, Rgba};
use uavtrack::config::{Config, ImageFolderMode, SourceConfig, VideoPixelFormat};
use uavtrack::core::{Frame, Pixels};
use uavtrack::source::{self, Sequence, SequenceKind, SourceError};

// ---------------------------------------------------------------------------------------------
// Helpers

fn skip(reason: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{reason} (CI=true: this test must run)");
    }
    eprintln!("\n*** SKIPPED: {reason} ***\n");
}

/// True when `ffmpeg` and `ffprobe` run from PATH; otherwise skips (or panics under CI).
fn have_ffmpeg() -> bool {
    let runs = |p: &str| {
        Command::new(p)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if runs("ffmpeg") && runs("ffprobe") {
        true
    } else {
        skip("ffmpeg/ffprobe not found on PATH (Debian: apt-get install ffmpeg)");
        false
    }
}

/// `$UAVTRACK_SHARED`, else `<crate root>/../shared`; `None` (after a skip notice) when absent.
fn shared_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("UAVTRACK_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"));
    if dir.join("data/ir-drone").is_dir() {
        Some(dir)
    } else {
        skip(&format!(
            "shared data not found at {} (set UAVTRACK_SHARED)",
            dir.join("data/ir-drone").display()
        ));
        None
    }
}

fn config(format: VideoPixelFormat) -> SourceConfig {
    let mut c = Config::defaults().source;
    c.video_pixel_format = format;
    c
}

fn gray() -> SourceConfig {
    config(VideoPixelFormat::Gray)
}

/// Runs ffmpeg to make a test video: `testsrc` at 64x48, 10 fps, `frames` frames.
fn make_video(out: &Path, frames: u32, extra: &[&str]) {
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y", "-f", "lavfi", "-i"])
        .arg("testsrc=size=64x48:rate=10")
        .args(["-frames:v", &frames.to_string(), "-pix_fmt", "yuv420p"])
        .args(extra)
        .arg(out)
        .status()
        .expect("run ffmpeg");
    assert!(status.success(), "ffmpeg could not write {}", out.display());
}

/// A copy of `src` holding only its first half.
fn cut_in_half(src: &Path, dst: &Path) {
    let bytes = fs::read(src).unwrap();
    fs::write(dst, &bytes[..bytes.len() / 2]).unwrap();
}

fn seq(kind: SequenceKind) -> Sequence {
    let name = kind_path(&kind)
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    Sequence { name, kind }
}

fn kind_path(kind: &SequenceKind) -> &Path {
    match kind {
        SequenceKind::Video(p)
        | SequenceKind::ImageFolder(p)
        | SequenceKind::Image(p)
        | SequenceKind::Mot(p) => p,
    }
}

fn open(kind: SequenceKind) -> Result<Box<dyn source::FrameSource>, SourceError> {
    source::open(&seq(kind), &gray())
}

/// Drains a source: the frames before the first error, the error, and whether it then ended.
fn drain(mut src: Box<dyn source::FrameSource>) -> (Vec<Frame>, Option<SourceError>, bool) {
    let mut frames = Vec::new();
    let mut error = None;
    for item in src.by_ref() {
        match item {
            Ok(f) => frames.push(f),
            Err(e) => {
                error = Some(e);
                break;
            }
        }
    }
    let ended = src.next().is_none() && src.next().is_none();
    (frames, error, ended)
}

fn gray8(f: &Frame) -> &[u8] {
    match f.pixels() {
        Pixels::Gray8(p) => p,
        other => panic!("expected Gray8, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Images

#[test]
fn png_folders_round_trip_8_and_16_bit_grey_and_rgb() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (5u32, 4u32);

    let g8 = tmp.path().join("g8");
    fs::create_dir(&g8).unwrap();
    // Written out of order: the source must sort by name.
    for i in [2u8, 0, 1] {
        let img = ImageBuffer::from_fn(w, h, |x, y| Luma([i * 50 + (y * w + x) as u8]));
        img.save(g8.join(format!("frame_{i:03}.png"))).unwrap();
    }
    fs::write(g8.join("notes.txt"), "not a frame").unwrap();
    let src = open(SequenceKind::ImageFolder(g8.clone())).unwrap();
    let info = src.info().clone();
    assert_eq!(
        (info.width, info.height, info.frames, info.fps),
        (w, h, Some(3), None)
    );
    let (frames, err, ended) = drain(src);
    assert!(err.is_none() && ended);
    assert_eq!(frames.len(), 3);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.index, i as u64);
        assert_eq!((f.width(), f.height()), (w, h));
        let want: Vec<u8> = (0..w * h).map(|k| i as u8 * 50 + k as u8).collect();
        assert_eq!(gray8(f), want.as_slice());
    }

    let g16 = tmp.path().join("g16");
    fs::create_dir(&g16).unwrap();
    let values = |i: u16| -> Vec<u16> { (0..(w * h) as u16).map(|k| 60000 + i + k * 97).collect() };
    for i in 0..2u16 {
        let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(w, h, values(i)).unwrap();
        img.save(g16.join(format!("{i:02}.png"))).unwrap();
    }
    let (frames, err, _) = drain(open(SequenceKind::ImageFolder(g16)).unwrap());
    assert!(err.is_none());
    assert_eq!(frames.len(), 2);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(
            f.pixels(),
            &Pixels::Gray16(values(i as u16)),
            "16-bit counts kept as is"
        );
    }

    let rgb = tmp.path().join("rgb");
    fs::create_dir(&rgb).unwrap();
    let rgba = ImageBuffer::from_fn(w, h, |x, y| Rgba([x as u8 * 10, y as u8 * 20, 200, 7]));
    rgba.save(rgb.join("a.png")).unwrap();
    let opaque = ImageBuffer::from_fn(w, h, |x, y| Rgb([x as u8, y as u8, 3]));
    opaque.save(rgb.join("b.png")).unwrap();
    let (frames, err, _) = drain(open(SequenceKind::ImageFolder(rgb)).unwrap());
    assert!(err.is_none());
    let want_a: Vec<u8> = rgba.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
    assert_eq!(frames[0].pixels(), &Pixels::Rgb8(want_a), "alpha dropped");
    assert_eq!(frames[1].pixels(), &Pixels::Rgb8(opaque.into_raw()));
}

#[test]
fn jpeg_tiff_and_pgm_decode_to_their_depth() {
    let tmp = tempfile::tempdir().unwrap();
    // Flat images: JPEG is lossy, but a constant block comes back (nearly) exact.
    let jpg_gray = tmp.path().join("g.jpg");
    ImageBuffer::from_pixel(16, 16, Luma([120u8]))
        .save(&jpg_gray)
        .unwrap();
    let (frames, err, _) = drain(open(SequenceKind::Image(jpg_gray)).unwrap());
    assert!(err.is_none());
    assert_eq!(frames.len(), 1);
    assert!(gray8(&frames[0]).iter().all(|&v| v.abs_diff(120) <= 2));

    let jpg_rgb = tmp.path().join("c.jpeg");
    ImageBuffer::from_pixel(16, 16, Rgb([200u8, 40, 90]))
        .save(&jpg_rgb)
        .unwrap();
    let (frames, _, _) = drain(open(SequenceKind::Image(jpg_rgb)).unwrap());
    let Pixels::Rgb8(p) = frames[0].pixels() else {
        panic!("colour JPEG should be Rgb8")
    };
    assert_eq!(p.len(), 16 * 16 * 3);
    assert!(p[0].abs_diff(200) <= 6 && p[1].abs_diff(40) <= 6 && p[2].abs_diff(90) <= 6);

    let tif = tmp.path().join("t.tiff");
    let counts: Vec<u16> = (0..12).map(|k| 1000 + k * 5000).collect();
    ImageBuffer::<Luma<u16>, _>::from_raw(4, 3, counts.clone())
        .unwrap()
        .save(&tif)
        .unwrap();
    let (frames, _, _) = drain(open(SequenceKind::Image(tif)).unwrap());
    assert_eq!(frames[0].pixels(), &Pixels::Gray16(counts));

    let pgm = tmp.path().join("p.pgm");
    fs::write(&pgm, b"P5\n3 1\n255\n\x01\x02\x03").unwrap();
    let (frames, _, _) = drain(open(SequenceKind::Image(pgm)).unwrap());
    assert_eq!(frames[0].pixels(), &Pixels::Gray8(vec![1, 2, 3]));
}

#[test]
fn a_frame_of_another_size_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seq");
    fs::create_dir(&dir).unwrap();
    ImageBuffer::from_pixel(8, 6, Luma([1u8]))
        .save(dir.join("0.png"))
        .unwrap();
    ImageBuffer::from_pixel(8, 6, Luma([2u8]))
        .save(dir.join("1.png"))
        .unwrap();
    ImageBuffer::from_pixel(9, 6, Luma([3u8]))
        .save(dir.join("2.png"))
        .unwrap();
    ImageBuffer::from_pixel(8, 6, Luma([4u8]))
        .save(dir.join("3.png"))
        .unwrap();
    let mut sequence = gray();
    sequence.image_folders = ImageFolderMode::Sequence;
    let src = source::open(&seq(SequenceKind::ImageFolder(dir.clone())), &sequence).unwrap();
    assert!(!src.info().stills);
    let (frames, err, ended) = drain(src);
    assert_eq!(frames.len(), 2);
    let err = err.expect("size mismatch is an error");
    assert!(
        matches!(err, SourceError::FrameSize { width: 9, .. }),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("2.png") && err.to_string().contains("8x6"),
        "{err}"
    );
    assert!(ended, "after an error the source ends");

    // Read as stills (auto: the sizes differ), every image is its own frame at its own size.
    let src = open(SequenceKind::ImageFolder(dir)).unwrap();
    assert!(src.info().stills);
    let (frames, err, _) = drain(src);
    assert!(err.is_none(), "{err:?}");
    let sizes: Vec<(u32, u32)> = frames.iter().map(|f| (f.width(), f.height())).collect();
    assert_eq!(sizes, [(8, 6), (8, 6), (9, 6), (8, 6)]);
}

#[test]
fn yolo_image_folders_and_single_images_are_stills() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("images").join("val");
    fs::create_dir_all(&dir).unwrap();
    for i in 0..2u8 {
        ImageBuffer::from_pixel(8, 6, Luma([i]))
            .save(dir.join(format!("{i}.png")))
            .unwrap();
    }
    assert!(
        open(SequenceKind::ImageFolder(dir.clone()))
            .unwrap()
            .info()
            .stills
    );
    let mut sequence = gray();
    sequence.image_folders = ImageFolderMode::Sequence;
    let src = source::open(&seq(SequenceKind::ImageFolder(dir.clone())), &sequence).unwrap();
    assert!(!src.info().stills, "the config overrides the folder's name");
    assert!(
        open(SequenceKind::Image(dir.join("0.png")))
            .unwrap()
            .info()
            .stills
    );
    // Same-size frames in an ordinary folder are a video's frames.
    let plain = tmp.path().join("clip");
    fs::create_dir(&plain).unwrap();
    for i in 0..2u8 {
        ImageBuffer::from_pixel(8, 6, Luma([i]))
            .save(plain.join(format!("{i}.png")))
            .unwrap();
    }
    assert!(
        !open(SequenceKind::ImageFolder(plain))
            .unwrap()
            .info()
            .stills
    );
}

#[test]
fn a_corrupt_image_is_a_decode_error_once_then_the_end() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seq");
    fs::create_dir(&dir).unwrap();
    ImageBuffer::from_pixel(8, 6, Luma([1u8]))
        .save(dir.join("a.png"))
        .unwrap();
    // A valid header over missing pixel data, and a file that is no image at all.
    let good = fs::read(dir.join("a.png")).unwrap();
    fs::write(dir.join("b.png"), &good[..good.len() / 2]).unwrap();
    fs::write(dir.join("c.png"), "plain text").unwrap();
    let (frames, err, ended) = drain(open(SequenceKind::ImageFolder(dir.clone())).unwrap());
    assert_eq!(frames.len(), 1);
    let err = err.expect("corrupt image is an error");
    assert!(matches!(err, SourceError::Decode { .. }), "{err:?}");
    assert!(err.to_string().contains("b.png"), "{err}");
    assert!(ended);

    // When the first file is unreadable, opening already fails.
    let err = open(SequenceKind::Image(dir.join("c.png"))).err().unwrap();
    assert!(matches!(err, SourceError::Decode { .. }), "{err:?}");
    assert!(err.to_string().contains("c.png"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Videos

#[test]
fn generated_video_decodes_in_grey_and_rgb() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("testsrc.mp4");
    make_video(&video, 12, &[]);

    let src = open(SequenceKind::Video(video.clone())).unwrap();
    let info = src.info().clone();
    assert_eq!((info.width, info.height, info.frames), (64, 48, Some(12)));
    assert_eq!(info.fps, Some(10.0));
    let (frames, err, ended) = drain(src);
    assert!(err.is_none(), "{err:?}");
    assert!(ended);
    assert_eq!(frames.len(), 12);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.index, i as u64);
        assert_eq!((f.width(), f.height()), (64, 48));
        assert!((f.timestamp.unwrap() - i as f64 / 10.0).abs() < 1e-9);
        let p = gray8(f);
        assert_eq!(p.len(), 64 * 48);
        // testsrc: bright and dark bars, so the range is wide.
        let (lo, hi) = (p.iter().min().unwrap(), p.iter().max().unwrap());
        assert!(*lo < 60 && *hi > 180, "frame {i}: grey range {lo}..{hi}");
    }
    assert_ne!(frames[0], frames[11], "testsrc moves between frames");

    let rgb = source::open(
        &seq(SequenceKind::Video(video)),
        &config(VideoPixelFormat::Rgb),
    )
    .unwrap();
    let (frames, err, _) = drain(rgb);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames.len(), 12);
    let Pixels::Rgb8(p) = frames[0].pixels() else {
        panic!("rgb config gives Rgb8 frames")
    };
    assert_eq!(p.len(), 64 * 48 * 3);
    // Colour bars: some pixel is far from grey.
    assert!(p.chunks(3).any(|c| c[0].abs_diff(c[2]) > 100));
}

#[test]
fn auto_pixel_format_keeps_colour_video_in_colour_and_grey_video_grey() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let colour = tmp.path().join("colour.mp4");
    make_video(&colour, 3, &[]);
    // a thermal camera's video: grey content, H.264 with flat chroma, as ../shared's IR videos
    let grey = tmp.path().join("grey.mp4");
    make_video(&grey, 3, &["-vf", "format=gray,format=yuv420p"]);
    let auto = config(VideoPixelFormat::Auto);

    let (frames, err, _) = drain(source::open(&seq(SequenceKind::Video(colour)), &auto).unwrap());
    assert!(err.is_none(), "{err:?}");
    assert!(
        frames.iter().all(|f| f.pixels().is_colour()),
        "colour bars stay colour"
    );

    let (frames, err, _) =
        drain(source::open(&seq(SequenceKind::Video(grey.clone())), &auto).unwrap());
    assert!(err.is_none(), "{err:?}");
    let (luma, _, _) = drain(source::open(&seq(SequenceKind::Video(grey)), &gray()).unwrap());
    assert_eq!(frames.len(), 3);
    for (f, g) in frames.iter().zip(&luma) {
        assert_eq!(
            gray8(f),
            gray8(g),
            "grey video: exactly the luma-only decode"
        );
    }
}

#[test]
fn truncated_mp4_with_index_at_the_end_fails_at_open() {
    if !have_ffmpeg() {
        return;
    }
    // ffmpeg's default mp4 puts the index (moov) after the data; half a file has none, so
    // ffprobe fails with "moov atom not found".
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("full.mp4");
    make_video(&video, 12, &[]);
    let cut = tmp.path().join("cut.mp4");
    cut_in_half(&video, &cut);
    let err = open(SequenceKind::Video(cut)).err().expect("open fails");
    let msg = err.to_string();
    assert!(matches!(err, SourceError::Video { .. }), "{err:?}");
    assert!(
        msg.contains("cut.mp4") && msg.contains("truncated"),
        "{msg}"
    );
}

#[test]
fn truncated_mp4_with_index_first_errors_after_the_frames_it_has() {
    if !have_ffmpeg() {
        return;
    }
    // With the index first (+faststart, as streaming tools write), half a file probes fine and
    // ffmpeg exits 0 after decoding the frames present; the count shortfall gives it away.
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("full.mp4");
    make_video(&video, 120, &["-movflags", "+faststart"]);
    let cut = tmp.path().join("cut.mp4");
    cut_in_half(&video, &cut);
    let src = open(SequenceKind::Video(cut)).unwrap();
    assert_eq!(src.info().frames, Some(120));
    let (frames, err, ended) = drain(src);
    let err = err.expect("a truncated video is an error");
    let msg = err.to_string();
    assert!(matches!(err, SourceError::Truncated { .. }), "{err:?}");
    assert!(
        msg.contains("cut.mp4") && msg.contains(&format!("decoded {} frames", frames.len())),
        "{msg}"
    );
    assert!(msg.contains("120"), "{msg}");
    assert!(frames.len() < 100);
    assert!(ended);
}

#[test]
fn truncated_mkv_is_caught_by_its_duration() {
    if !have_ffmpeg() {
        return;
    }
    // Matroska has no frame count, but its header keeps the full duration.
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("full.mkv");
    make_video(&video, 120, &[]);
    let (frames, err, _) = drain(open(SequenceKind::Video(video.clone())).unwrap());
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames.len(), 120);

    let cut = tmp.path().join("cut.mkv");
    cut_in_half(&video, &cut);
    let (frames, err, ended) = drain(open(SequenceKind::Video(cut)).unwrap());
    let err = err.expect("a truncated video is an error");
    assert!(matches!(err, SourceError::Truncated { .. }), "{err:?}");
    assert!(err.to_string().contains("cut.mkv"), "{err}");
    assert!(frames.len() < 100 && ended);
}

#[test]
fn a_text_file_named_mp4_is_a_clear_error() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let fake = tmp.path().join("notes.mp4");
    fs::write(&fake, "this is not a video\n".repeat(50)).unwrap();
    let err = open(SequenceKind::Video(fake)).err().expect("open fails");
    let msg = err.to_string();
    assert!(matches!(err, SourceError::Video { .. }), "{err:?}");
    assert!(
        msg.contains("notes.mp4") && msg.contains("not a readable video"),
        "{msg}"
    );
    assert!(
        msg.contains("Invalid data"),
        "ffprobe's reason is quoted: {msg}"
    );
}

#[test]
fn missing_ffmpeg_or_ffprobe_is_ffmpeg_missing() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("v.mp4");
    make_video(&video, 3, &[]);
    let mut c = gray();
    c.ffmpeg = "/nonexistent/ffmpeg".into();
    let err = source::open(&seq(SequenceKind::Video(video.clone())), &c)
        .err()
        .unwrap();
    match &err {
        SourceError::FfmpegMissing { program } => assert_eq!(program, "/nonexistent/ffmpeg"),
        other => panic!("expected FfmpegMissing, got {other:?}"),
    }
    assert!(err.to_string().contains("apt-get install ffmpeg"));

    let mut c = gray();
    c.ffprobe = "/nonexistent/ffprobe".into();
    let err = source::open(&seq(SequenceKind::Video(video)), &c)
        .err()
        .unwrap();
    assert!(
        matches!(&err, SourceError::FfmpegMissing { program } if program == "/nonexistent/ffprobe"),
        "{err:?}"
    );
}

/// Writes an executable shell script standing in for ffmpeg.
#[cfg(unix)]
fn fake_ffmpeg(dir: &Path, body: &str) -> String {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(format!("fake-ffmpeg-{}", body.len()));
    fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
    fs::set_permissions(&path, fs::Permissions::from_mode(0o755)).unwrap();
    path.to_string_lossy().into_owned()
}

#[cfg(unix)]
#[test]
fn ffmpeg_failures_mid_stream_are_errors_not_hangs() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("v.mp4");
    make_video(&video, 12, &[]); // probed for real: 64x48 grey = 3072 bytes a frame
    let run = |body: &str| {
        let mut c = gray();
        c.ffmpeg = fake_ffmpeg(tmp.path(), body);
        drain(source::open(&seq(SequenceKind::Video(video.clone())), &c).unwrap())
    };

    // Non-zero exit after a megabyte of stderr (more than a pipe holds: must not deadlock).
    let (frames, err, ended) = run(
        "head -c 1000000 /dev/zero | tr '\\0' 'x' >&2; echo >&2; echo 'decoder exploded' >&2; \
         head -c 5000 /dev/zero; exit 3",
    );
    let err = err.expect("non-zero exit is an error");
    let msg = err.to_string();
    assert!(matches!(err, SourceError::Video { .. }), "{err:?}");
    assert!(
        msg.contains("v.mp4") && msg.contains("decoder exploded"),
        "{msg}"
    );
    assert!(
        msg.contains("after 1 frames") && msg.len() < 10_000,
        "{msg}"
    );
    assert_eq!(frames.len(), 1);
    assert!(ended);

    // Exit 0 with output ending mid-frame.
    let (frames, err, ended) = run("head -c 5000 /dev/zero; exit 0");
    let err = err.expect("a short read is an error");
    assert!(matches!(err, SourceError::Truncated { .. }), "{err:?}");
    assert!(err.to_string().contains("1928 bytes into frame 1"), "{err}");
    assert_eq!(frames.len(), 1);
    assert!(ended);

    // Exit 0 with whole frames but far fewer than the 12 the container claims.
    let (frames, err, _) = run("head -c 12288 /dev/zero");
    let msg = err.expect("shortfall is an error").to_string();
    assert!(
        msg.contains("decoded 4 frames") && msg.contains("claims 12"),
        "{msg}"
    );
    assert_eq!(frames.len(), 4);

    // Within the allowed slack of 2 frames: fine.
    let (frames, err, _) = run("head -c 30720 /dev/zero");
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames.len(), 10);
}

#[cfg(unix)]
#[test]
fn dropping_a_source_early_stops_ffmpeg() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("v.mp4");
    make_video(&video, 12, &[]);
    let mut c = gray();
    // One frame, then hang as a stuck decoder would.
    c.ffmpeg = fake_ffmpeg(tmp.path(), "head -c 3072 /dev/zero; exec sleep 600");
    let mut src = source::open(&seq(SequenceKind::Video(video)), &c).unwrap();
    assert!(src.next().unwrap().is_ok());
    let t = Instant::now();
    drop(src);
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "drop must kill, not wait"
    );
}

// ---------------------------------------------------------------------------------------------
// Discovery + opening together

#[test]
fn discover_nested_folders_then_open_each() {
    if !have_ffmpeg() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("inputs");
    fs::create_dir_all(root.join("videos/day1")).unwrap();
    fs::create_dir_all(root.join("frames/seq_b")).unwrap();
    make_video(&root.join("videos/day1/clip_a.mp4"), 5, &[]);
    make_video(&root.join("videos/clip_c.mkv"), 4, &[]);
    fs::write(root.join("videos/clip_a.json"), "{}").unwrap();
    for i in 0..3 {
        ImageBuffer::from_pixel(7, 5, Luma([i as u8]))
            .save(root.join(format!("frames/seq_b/{i:04}.png")))
            .unwrap();
    }
    let single = tmp.path().join("still.bmp");
    ImageBuffer::from_pixel(3, 3, Rgb([1u8, 2, 3]))
        .save(&single)
        .unwrap();

    let seqs = source::discover(&[root.clone(), single.clone()]).unwrap();
    let names: Vec<&str> = seqs.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["clip_a", "clip_c", "seq_b", "still"]);
    assert_eq!(
        seqs[2].kind,
        SequenceKind::ImageFolder(root.join("frames/seq_b"))
    );
    assert_eq!(seqs[3].kind, SequenceKind::Image(single));
    let counts: Vec<usize> = seqs
        .iter()
        .map(|s| {
            let (frames, err, _) = drain(source::open(s, &gray()).unwrap());
            assert!(err.is_none(), "{}: {err:?}", s.name);
            frames.len()
        })
        .collect();
    assert_eq!(counts, [5, 4, 3, 1]);
}

// ---------------------------------------------------------------------------------------------
// Real data

#[test]
fn real_thermal_video_decodes_to_its_labelled_frame_count() {
    let Some(shared) = shared_dir() else { return };
    if !have_ffmpeg() {
        return;
    }
    let val = shared.join("data/ir-drone/val");
    let video = val.join("IR_DRONE_022.mp4");
    let meta: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(val.join("IR_DRONE_022.json")).unwrap()).unwrap();
    let labelled = meta["frames"].as_u64().unwrap();
    let in_video = meta["video_frames"].as_u64().unwrap();

    let src = open(SequenceKind::Video(video)).unwrap();
    assert_eq!((src.info().width, src.info().height), (320, 256));
    assert_eq!(src.info().frames, Some(in_video));
    assert_eq!(src.info().fps, Some(30.0));
    let (frames, err, ended) = drain(src);
    assert!(err.is_none(), "{err:?}");
    assert!(ended);
    assert_eq!(frames.len() as u64, in_video);
    assert!(frames.len() as u64 >= labelled);
    for f in &frames {
        assert_eq!(gray8(f).len(), 320 * 256);
    }
    assert_eq!(frames.last().unwrap().index, in_video - 1);

    // Discovery over the split finds every video, named as its label file, and nothing else.
    let seqs = source::discover(std::slice::from_ref(&val)).unwrap();
    let videos = fs::read_dir(&val)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "mp4")
        })
        .count();
    assert_eq!(seqs.len(), videos);
    for s in &seqs {
        assert!(val.join(format!("{}.json", s.name)).is_file(), "{}", s.name);
    }
}
