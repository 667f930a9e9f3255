//! The state update after one action (Algorithm 3) on the study's large N = 6 scenes: the
//! frame before (`benches/frames/large6_I`) and after one object was moved on the table
//! (`large6_I_after`, rendered by `gpmp-hil render … --moved $(cat moved.txt) --noise-seed 99`,
//! so the noise differs too); the known objects and the belief come from the first frame.
//!
//! `cargo bench -p gpmp-core --bench update`

mod common;

use common::{load, Bufs};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::{segment, SegmentConfig};
use gpmp_core::perception::update::{update_state, Observation, UpdateConfig, UpdateWork};
use gpmp_core::scenes::tabletop::{grid_for, Size};
use rand_chacha::rand_core::SeedableRng;
use std::hint::black_box;

use gpmp_core::capacity::CELLS;

fn bench(c: &mut Criterion) {
    let grid = grid_for(Size::Large);
    let mut bufs = Bufs::new();
    let (mut moved, mut tmp) = (vec![0u8; 640 * 480], vec![0u8; 640 * 480]);
    let mut g = c.benchmark_group("update_large6");
    for i in 0..5 {
        let (d0, cam) = load(&format!("large6_{i}"));
        let (d1, _) = load(&format!("large6_{i}_after"));
        let f0 = DepthFrame {
            depth: &d0,
            camera: cam,
            scale: 0.001,
            free_to: &[],
        };
        let f1 = DepthFrame { depth: &d1, ..f0 };
        let mut fits = heapless::Vec::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        segment(
            &f0,
            &SegmentConfig::default(),
            bufs.work(),
            &mut rng,
            &mut fits,
        )
        .unwrap();
        let belief0 = Box::new(belief_from_depth::<CELLS>(&f0, &bufs.mask, grid, &fits).unwrap());
        let mut known0 = ObjectSet::new();
        for f in &fits {
            known0.push(Object::single(f.primitive)).unwrap();
        }
        let cfg = UpdateConfig::default();
        let (mut belief, mut known) = (belief0.clone(), known0.clone());
        let mut run = |known: &mut ObjectSet, belief: &mut Box<_>| {
            let obs = Observation {
                before: f0,
                after: f1,
                acted: None,
            };
            let work = UpdateWork {
                moved: &mut moved,
                tmp: &mut tmp,
                segment: bufs.work(),
            };
            update_state(&obs, known, belief, &cfg, work, &mut rng).unwrap()
        };
        eprintln!("scene {i}: {:?}", run(&mut known, &mut belief));
        g.bench_function(BenchmarkId::from_parameter(i), |b| {
            b.iter(|| {
                belief.clone_from(&belief0);
                known.clone_from(&known0);
                black_box(run(&mut known, &mut belief))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
