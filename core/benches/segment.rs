//! Perception on the study's large N = 6 scenes, one noisy 640 × 480 frame each (rendered by
//! `gpmp-hil render --size large --objects 6 --seed 1 --index I` into `benches/frames/`):
//! the whole segmentation (Algorithm 2 with gpmp's improvements, and plain), and the belief of
//! a frame on the 50 × 25 × 25 grid of 2 cm cells.
//!
//! `cargo bench -p gpmp-core --bench segment`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gpmp_core::camera::Camera;
use gpmp_core::math::{Point3, Pose, Vec3};
use gpmp_core::perception::cloud::{DepthFrame, NO_POINT};
use gpmp_core::perception::free_space::{belief_from_depth, belief_from_depth_reference};
use gpmp_core::perception::segment::{segment, SegmentConfig, Work, NO_SEGMENT};
use gpmp_core::study::{depth_intrinsics, grid_for, Size};
use rand_chacha::rand_core::SeedableRng;
use std::hint::black_box;

fn load(i: usize) -> (Vec<u16>, Camera) {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("benches/frames/large6_{i}"));
    let file = std::fs::File::open(dir.join("depth.png")).expect("bench frame");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("png");
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png data");
    let depth: Vec<u16> = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    let pose_text = std::fs::read_to_string(dir.join("camera_pose.txt")).expect("pose");
    let v: Vec<f32> = pose_text
        .trim()
        .split(',')
        .map(|t| t.parse().unwrap())
        .collect();
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        v[6], v[3], v[4], v[5],
    ));
    let pose = Pose::from_parts(nalgebra::Translation3::new(v[0], v[1], v[2]), q);
    (depth, Camera::new(depth_intrinsics(), pose).unwrap())
}

struct Bufs {
    points: Vec<Point3>,
    normals: Vec<Vec3>,
    integral: Vec<f64>,
    edge: Vec<u16>,
    mask: Vec<u8>,
    active: Vec<u32>,
    queue: Vec<u32>,
    seg: Vec<u8>,
    tol: Vec<f32>,
}

impl Bufs {
    fn new() -> Self {
        let n = 640 * 480;
        Bufs {
            points: vec![NO_POINT; n],
            normals: vec![Vec3::zeros(); n],
            integral: vec![0.0; 4 * 641 * 481],
            edge: vec![0; n],
            mask: vec![0; n],
            active: vec![0; n],
            queue: vec![0; n],
            seg: vec![NO_SEGMENT; n],
            tol: vec![0.0; n],
        }
    }
    fn work(&mut self) -> Work<'_> {
        Work {
            points: &mut self.points,
            normals: &mut self.normals,
            integral: &mut self.integral,
            edge_dist: &mut self.edge,
            mask: &mut self.mask,
            active: &mut self.active,
            queue: &mut self.queue,
            segment_of: &mut self.seg,
            tolerance: &mut self.tol,
        }
    }
}

fn bench(c: &mut Criterion) {
    let frames: Vec<(Vec<u16>, Camera)> = (0..5).map(load).collect();
    let mut bufs = Bufs::new();
    let mut g = c.benchmark_group("segment_large6");
    for (i, (depth, cam)) in frames.iter().enumerate() {
        let frame = DepthFrame {
            depth,
            camera: *cam,
            scale: 0.001,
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
