//! The adapter's two latency targets, on this machine:
//!
//! - `frame_to_first_target/large6_I`: a rendered, noisy 640 × 480 frame of the study's large
//!   N = 6 scene I → segmentation and the belief (first view), action selection, motion
//!   planning of the first feasible action, its trajectory, and its first sample through the
//!   last-line clamp into drive counts: the first joint target the CAN cycle would send.
//! - `iceoryx2_path/640x480`: a frame published by a driver (loan, write, send) and taken by
//!   the adapter's camera link (receive, header checks) until its depth is readable in place.
//!
//! `cargo bench -p gpmp-tests --bench adapter`

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use gpmp_adapter::engine::arm_plan::{samples_for, Jaws};
use gpmp_adapter::engine::pipeline::{Depth, Pipeline};
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::frame_ipc::{now_ns, CameraLink, DepthFrameHeader, FramePublisher, Polled};
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::canopen::joint_guard::{clamp_targets, to_counts, JointLimit};
use gpmp_hil::world::render::{full_camera, render};
use gpmp_hil::world::tabletop::{random_scene, Size};
use rand::SeedableRng;

fn setup() -> Setup {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../adapter/robot.toml");
    Setup::load(&path).unwrap_or_else(|p| panic!("{p:?}"))
}

fn frame_to_first_target(c: &mut Criterion) {
    let s = setup();
    let mut pipe = Pipeline::new(&s).unwrap();
    let limits: Vec<JointLimit> = s.axes.iter().map(|a| a.limit).collect();
    let dof = s.arm.chain.dof();
    let mut home: Vec<f32> = s.arm.home[..dof].to_vec();
    home.push(s.file.robot.max_opening);
    let jaws = Jaws {
        speed: s.file.can.gripper.speed,
        squeeze: s.file.can.gripper.squeeze,
        settle: 0.25,
    };
    let dt = s.master.cycle_us as f32 * 1e-6;
    let mut g = c.benchmark_group("frame_to_first_target");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    for i in 0..3 {
        let scene = random_scene(Size::Large, 6, i, 1).unwrap();
        let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(40 + i as u64);
        let frame = render(
            &scene,
            &scene.object_set(),
            &full_camera(&scene),
            Some(&mut noise),
            &SensorModel::default(),
        );
        let mut buf = Vec::new();
        let mut out = vec![0.0f32; s.axes.len()];
        g.bench_function(BenchmarkId::from_parameter(format!("large6_{i}")), |b| {
            b.iter_batched(
                || Depth::Owned {
                    depth: frame.depth.clone(),
                    scale: 0.001,
                    free_to: Vec::new(),
                },
                |depth| {
                    pipe.first_view(depth).unwrap();
                    let planned = pipe.plan_next().unwrap().expect("an action");
                    let samples = samples_for(
                        &planned.plan,
                        pipe.arm(),
                        &jaws,
                        s.axes.len(),
                        s.file.robot.max_opening,
                        dt,
                        &mut buf,
                    )
                    .unwrap();
                    let first = &samples[0].q[..s.axes.len()];
                    clamp_targets(&limits, &home, first, dt, &mut out).unwrap();
                    let counts: Vec<i32> = out
                        .iter()
                        .zip(&s.axes)
                        .enumerate()
                        .map(|(j, (q, a))| to_counts(j, *q, a.counts_per_unit).unwrap())
                        .collect();
                    black_box(counts)
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn iceoryx2_path(c: &mut Criterion) {
    let k = gpmp_core::scenes::tabletop::depth_intrinsics();
    let svc = format!("gpmp/bench/{}", std::process::id());
    let mut link = CameraLink::new(&svc, k, Duration::from_millis(500)).unwrap();
    let mut publisher = FramePublisher::new(&svc, 640 * 480).unwrap();
    let depth: Vec<u16> = (0..640 * 480).map(|i| 500 + (i % 2500) as u16).collect();
    let mut rejects = Vec::new();
    let mut g = c.benchmark_group("iceoryx2_path");
    g.bench_function("640x480", |b| {
        b.iter(|| {
            let h = DepthFrameHeader::new(0, now_ns(), &k, 0.001);
            publisher.publish(h, &depth, false).unwrap();
            loop {
                if let Polled::Frame(f) = link.poll(&mut rejects) {
                    break black_box(f.depth()[640 * 240 + 320]);
                }
            }
        })
    });
    g.finish();
    assert!(rejects.is_empty(), "{rejects:?}");
}

criterion_group!(benches, iceoryx2_path, frame_to_first_target);
criterion_main!(benches);
