//! The service's frame decoding (`server::decode::decode`, what `POST /v1/streams/{id}/frames`
//! runs on every JPEG/PNG/raw body) on a real 320x256 thermal frame: frame 1 of
//! `val/IR_DRONE_054.mp4` of the shared data, as grey JPEG (ffmpeg `-q:v 3`, as
//! benchmarks/service_bench.sh posts it), grey PNG and raw gray8; and a video source's
//! `pixel_format = "auto"` frame (planar YCbCr 4:4:4 from ffmpeg into `Pixels::from_ycbcr`), grey
//! and colour, at 640x512.
//!
//!     cargo bench --bench frame_decode

use std::hint::black_box;
use std::process::Command;

use criterion::{Criterion, criterion_group, criterion_main};
use uavtrack::config::VideoPixelFormat;
use uavtrack::core::Pixels;
use uavtrack::server::decode::{self, FrameDesc, FrameFormat, FrameLimits};

/// Frame 1 of the video through ffmpeg in `codec` (`mjpeg`, `png`, `rawvideo`).
fn frame(codec: &str) -> Vec<u8> {
    let video = uavtrack::config::shared_dir().join("data/ir-drone/val/IR_DRONE_054.mp4");
    assert!(
        video.is_file(),
        "{} missing (set UAVTRACK_SHARED)",
        video.display()
    );
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&video)
        .args([
            "-frames:v",
            "1",
            "-pix_fmt",
            "gray",
            "-q:v",
            "3",
            "-c:v",
            codec,
        ])
        .args(["-f", "image2pipe", "-"])
        .output()
        .expect("ffmpeg");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn bench_decode(c: &mut Criterion) {
    let limits = FrameLimits {
        max_width: 4096,
        max_height: 4096,
        max_pixels: 1 << 24,
    };
    let mut g = c.benchmark_group("decode_320x256");
    for (name, codec, format) in [
        ("jpeg", "mjpeg", FrameFormat::Jpeg),
        ("png", "png", FrameFormat::Png),
        ("gray8", "rawvideo", FrameFormat::Gray8),
    ] {
        let body = frame(codec);
        let desc = FrameDesc {
            format,
            width: Some(320),
            height: Some(256),
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                decode::decode(&desc, black_box(&body), &limits, VideoPixelFormat::Gray, 0).unwrap()
            })
        });
    }
    g.finish();
}

fn bench_ycbcr(c: &mut Criterion) {
    let n = 640 * 512;
    // A thermal video's frame: flat chroma. A colour frame: every pixel's chroma off neutral.
    let luma: Vec<u8> = (0..n).map(|i| (i % 251) as u8).collect();
    let grey = [luma.clone(), vec![128; 2 * n]].concat();
    let colour = [luma, vec![90; n], vec![170; n]].concat();
    let mut g = c.benchmark_group("ycbcr_640x512");
    for (name, planes) in [("grey", grey), ("colour", colour)] {
        g.bench_function(name, |b| {
            b.iter_batched(
                || planes.clone(),
                |p| Pixels::from_ycbcr(black_box(p)),
                criterion::BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench_decode, bench_ycbcr);
criterion_main!(benches);
