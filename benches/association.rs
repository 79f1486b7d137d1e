//! One tracker update (prediction, association, track management) at 10, 100 and 1000 objects
//! per frame, for every multi-object tracker with its default config.
//!
//! The scene: `n` boxes on a grid, each oscillating a few pixels per frame (a period of 100
//! frames, replayed in a loop so the state stays steady), every tenth detection at a low score
//! (0.3, for the BYTE stages). Trackers are warmed up on a full period first.
//!
//!     cargo bench --bench association

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use uavtrack::config::Config;
use uavtrack::core::{BBox, Detection};
use uavtrack::track::{self, FrameContext};

const PERIOD: usize = 100;

fn scene(n: usize) -> Vec<Vec<Detection>> {
    let cols = (n as f64).sqrt().ceil() as usize;
    (0..PERIOD)
        .map(|t| {
            let phase = 2.0 * std::f64::consts::PI * t as f64 / PERIOD as f64;
            (0..n)
                .map(|i| {
                    let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                    let dx = 8.0 * (phase + i as f64).sin();
                    let dy = 4.0 * (phase + 0.5 * i as f64).cos();
                    let b = BBox::from_xywh(40.0 * c + dx, 60.0 * r + dy, 20.0, 40.0);
                    let score = if i % 10 == 3 { 0.3 } else { 0.9 };
                    Detection::new(b, score, 0)
                })
                .collect()
        })
        .collect()
}

fn bench_updates(c: &mut Criterion) {
    let config = Config::defaults();
    let names = vec!["object".to_string()];
    let ctx = FrameContext {
        index: 0,
        width: 1920,
        height: 1080,
        frame: None,
        timestamp: None,
        dt: None,
        camera_motion: None,
        embeddings: None,
    };
    for tracker in uavtrack::track::REGISTRY
        .iter()
        .filter(|e| !e.single_target)
        .map(|e| e.name)
    {
        let mut group = c.benchmark_group(format!("update/{tracker}"));
        group.sample_size(20);
        group.measurement_time(std::time::Duration::from_secs(3));
        for n in [10usize, 100, 1000] {
            let frames = scene(n);
            group.throughput(Throughput::Elements(n as u64));
            group.bench_with_input(BenchmarkId::from_parameter(n), &frames, |b, frames| {
                let mut t =
                    track::build(tracker, &config.trackers(), &names).expect("known tracker");
                for dets in frames {
                    t.update(&ctx, dets);
                }
                let mut f = 0;
                b.iter(|| {
                    let out = t.update(&ctx, &frames[f % PERIOD]);
                    f += 1;
                    black_box(out)
                });
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_updates);
criterion_main!(benches);
