//! What appearance costs per frame: the embedders on 10 and 1 boxes of a 320x256 frame (the
//! grey patch; the bundled thermal network `uavemb_ir`, one ONNX Runtime batch on one thread).
//!
//!     cargo bench --bench appearance

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use uavtrack::appearance::onnx::OnnxEmbedder;
use uavtrack::appearance::{Embedder, GreyPatch};
use uavtrack::core::{BBox, Frame, Pixels};

fn bench(c: &mut Criterion) {
    let px: Vec<u8> = (0..320u32 * 256)
        .map(|i| ((i % 320) * 7 + (i / 320) * 13) as u8)
        .collect();
    let frame = Frame::new(0, 320, 256, Pixels::Gray8(px)).unwrap();
    let boxes: Vec<BBox> = (0..10)
        .map(|k| BBox::from_xywh(20.0 + 28.0 * k as f64, 60.0 + 9.0 * k as f64, 14.0, 9.0))
        .collect();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/uavemb_ir.onnx");
    let mut network = OnnxEmbedder::load(std::path::Path::new(path)).unwrap();
    let mut patch = GreyPatch::default();
    for n in [10, 1] {
        c.bench_function(&format!("grey_patch: {n} boxes"), |b| {
            b.iter(|| patch.embed(black_box(&frame), &boxes[..n]))
        });
        c.bench_function(&format!("uavemb_ir: {n} boxes"), |b| {
            b.iter(|| network.embed(black_box(&frame), &boxes[..n]))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
