//! What adaptive resolution adds per frame and per window, beside a detector call (~9 ms at
//! 320x256): the state's per-frame update (Laplacian variance of a 320x256 frame, the light
//! association of 3 boxes) and one decision of the committed learned policy through ONNX
//! Runtime.
//!
//!     cargo bench --bench soar_policy

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use uavtrack::core::{BBox, Detection, Frame, Pixels};
use uavtrack::detect::DetectorOutput;
use uavtrack::soar::learned::LearnedPolicy;
use uavtrack::soar::state::WindowObserver;

fn bench(c: &mut Criterion) {
    // A textured 320x256 frame and three boxes moving a pixel per frame.
    let px: Vec<u8> = (0..320u32 * 256)
        .map(|i| ((i % 320) * 7 + (i / 320) * 13) as u8)
        .collect();
    let frame = Frame::new(0, 320, 256, Pixels::Gray8(px)).unwrap();
    let out = |t: f64| DetectorOutput {
        detections: (0..3)
            .map(|k| {
                let b = BBox::from_xywh(40.0 + 80.0 * k as f64 + t, 100.0, 14.0, 9.0);
                Detection::new(b, 0.7, 0)
            })
            .collect(),
        ..DetectorOutput::default()
    };
    let mut observer = WindowObserver::new(0.25);
    let mut t = 0.0;
    c.bench_function("soar state: one 320x256 frame, 3 boxes", |b| {
        b.iter(|| {
            t += 1.0;
            observer.observe(black_box(&frame), &out(t % 20.0));
        })
    });
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/soar-conservative.onnx");
    let mut policy = LearnedPolicy::load(std::path::Path::new(path)).unwrap();
    let state = observer.finish().state(2, 2, 3);
    c.bench_function("soar-conservative: one decision", |b| {
        b.iter(|| policy.action(black_box(&state)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
