//! Camera-motion estimation per frame: ECC, sparseOptFlow, orb and orb_adalam on real consecutive thermal frames
//! (frames 100 and 101 of `train/IR_DRONE_001.mp4` of the shared data), at the camera's 320x256
//! and scaled to 1280x720; each call estimates the motion from the previous frame (the two frames
//! alternate).
//!
//!     cargo bench --bench gmc

use std::hint::black_box;
use std::process::Command;

use criterion::{Criterion, criterion_group, criterion_main};
use uavtrack::core::{Frame, Pixels};
use uavtrack::motion::{self, GmcMethod};

/// Frames 100 and 101 of the video, grey, at `w` x `h` (ffmpeg).
fn pair(w: u32, h: u32) -> [Frame; 2] {
    let video = uavtrack::config::shared_dir().join("data/ir-drone/train/IR_DRONE_001.mp4");
    assert!(
        video.is_file(),
        "{} missing (set UAVTRACK_SHARED)",
        video.display()
    );
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&video)
        .args([
            "-vf",
            &format!("select=gte(n\\,100),scale={w}:{h}"),
            "-vsync",
            "0",
        ])
        .args(["-frames:v", "2", "-pix_fmt", "gray", "-f", "rawvideo", "-"])
        .output()
        .expect("ffmpeg");
    let n = (w * h) as usize;
    assert!(
        out.status.success() && out.stdout.len() == 2 * n,
        "ffmpeg failed"
    );
    let frame = |k: usize| {
        Frame::new(
            k as u64,
            w,
            h,
            Pixels::Gray8(out.stdout[k * n..(k + 1) * n].to_vec()),
        )
        .unwrap()
    };
    [frame(0), frame(1)]
}

fn bench(c: &mut Criterion) {
    for (w, h) in [(320, 256), (1280, 720)] {
        let frames = pair(w, h);
        for method in [
            GmcMethod::Ecc,
            GmcMethod::SparseOptFlow,
            GmcMethod::Orb,
            GmcMethod::OrbAdalam,
        ] {
            let mut gmc = motion::build(method);
            let mut k = 0;
            c.bench_function(&format!("{method:?} {w}x{h}"), |b| {
                b.iter(|| {
                    k += 1;
                    gmc.estimate(Some(black_box(&frames[k % 2])), &[])
                })
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
