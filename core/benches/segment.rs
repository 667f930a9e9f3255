//! Perception on the study's large N = 6 scenes, one noisy 640 × 480 frame each (rendered by
//! `gpmp-hil render --size large --objects 6 --seed 1 --index I` into `benches/frames/`):
//! the whole segmentation (Algorithm 2 with gpmp's improvements, and plain), and the belief of
//! a frame on the 50 × 25 × 25 grid of 2 cm cells.
//!
//! `cargo bench -p gpmp-core --bench segment`

mod common;

use common::{load, Bufs};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gpmp_core::belief::camera::Camera;
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::{belief_from_depth, belief_from_depth_reference};
use gpmp_core::perception::segment::{segment, SegmentConfig};
use gpmp_core::scenes::tabletop::{grid_for, Size};
use rand_chacha::rand_core::SeedableRng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let frames: Vec<(Vec<u16>, Camera)> = (0..5).map(|i| load(&format!("large6_{i}"))).collect();
    let mut bufs = Bufs::new();
    let mut g = c.benchmark_group("segment_large6");
    for (i, (depth, cam)) in frames.iter().enumerate() {
        let frame = DepthFrame {
            depth,
            camera: *cam,
            scale: 0.001,
            free_to: &[],
        };
        for (name, cfg) in [
            ("gpmp", SegmentConfig::default()),
            ("plain", SegmentConfig::plain()),
        ] {
            g.bench_with_input(BenchmarkId::new(name, i), &frame, |b, frame| {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
                let mut fits = heapless::Vec::new();
                b.iter(|| {
                    black_box(segment(frame, &cfg, bufs.work(), &mut rng, &mut fits).unwrap())
                })
            });
        }
    }
    g.finish();

    let grid = grid_for(Size::Large);
    let mut g = c.benchmark_group("belief_from_depth_large6");
    for (i, (depth, cam)) in frames.iter().enumerate() {
        let frame = DepthFrame {
            depth,
            camera: *cam,
            scale: 0.001,
            free_to: &[],
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut fits = heapless::Vec::new();
        segment(
            &frame,
            &SegmentConfig::default(),
            bufs.work(),
            &mut rng,
            &mut fits,
        )
        .unwrap();
        g.bench_function(BenchmarkId::from_parameter(i), |b| {
            b.iter(|| {
                black_box(belief_from_depth::<32_768>(&frame, &bufs.mask, grid, &fits).unwrap())
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("belief_from_depth_reference_large6");
    g.sample_size(10);
    let (depth, cam) = &frames[0];
    let frame = DepthFrame {
        depth,
        camera: *cam,
        scale: 0.001,
        free_to: &[],
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut fits = heapless::Vec::new();
    segment(
        &frame,
        &SegmentConfig::default(),
        bufs.work(),
        &mut rng,
        &mut fits,
    )
    .unwrap();
    g.bench_function("0", |b| {
        b.iter(|| {
            black_box(
                belief_from_depth_reference::<32_768>(
                    &frame,
                    &bufs.points,
                    &bufs.mask,
                    grid,
                    &fits,
                )
                .unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
