//! The detector's preprocessing (frame window -> `[1, 3, H, W]` tensor) of uavdet_ir's input, a
//! grey frame and its two predecessors at 320x256, without and with the card's Gaussian
//! smoothing (`input.smooth_sigma`), from frames at the input size and from 640x512 frames (a
//! resize first). Generated noise frames: the cost does not depend on the content.
//!
//!     cargo bench --bench preprocess

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uavtrack::core::{Frame, FrameWindow, InputSize, Pixels};
use uavtrack::detect::onnx::card::ModelCard;
use uavtrack::detect::onnx::preprocess::Preprocessor;

const CARD: &str = r#"
    classes = ["drone"]
    licence = "MIT"
    provenance = "bench"
    [input]
    colour = "rgb"
    scale = "unit"
    resize = "letterbox"
    native_size = "320x256"
    dynamic = true
    history = 2
"#;

fn frames(w: u32, h: u32) -> Vec<Frame> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..3)
        .map(|i| {
            let px = (0..w * h).map(|_| rng.random::<u8>()).collect();
            Frame::new(i, w, h, Pixels::Gray8(px)).unwrap()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let input = InputSize {
        width: 320,
        height: 256,
    };
    for (fw, fh) in [(320, 256), (640, 512)] {
        let f = frames(fw, fh);
        let window = FrameWindow {
            current: &f[2],
            previous: &f[..2],
        };
        for sigma in [0.0, 1.0] {
            let mut spec = ModelCard::from_toml(CARD).unwrap().input;
            spec.smooth_sigma = sigma;
            let mut pre = Preprocessor::new();
            let mut tensor = Vec::new();
            c.bench_function(
                &format!("preprocess history 2, {fw}x{fh} -> 320x256, smooth_sigma {sigma}"),
                |b| {
                    b.iter(|| {
                        pre.run(black_box(window), &spec, input, &mut tensor)
                            .unwrap()
                    })
                },
            );
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
