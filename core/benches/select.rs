//! Action selection on the study's large N = 6 scenes (4.2): the fast planner, and the
//! straightforward reference (copy x̃, apply, re-trace every ray) on a sample of actions, both
//! with element throughput so the per-action ratio shows in one run.
//!
//! `cargo bench -p gpmp-core --bench select`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gpmp_core::belief::camera::Camera;
use gpmp_core::belief::Belief;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::plan::reference;
use gpmp_core::plan::select::{
    evaluate_actions, select_greedy, PlannerConfig, Scored, Scratch, TieBreak,
};
use gpmp_core::scenes::tabletop::{camera_for, grid_for, random_objects, scene_seed, Size};
use gpmp_core::task::singulation::Singulation;
use rand_chacha::rand_core::SeedableRng;
use std::hint::black_box;

use gpmp_core::capacity::{CELLS, RAYS};
/// The experiment's default seed.
const SEED: u64 = 1;

struct Case {
    belief: Box<Belief<CELLS>>,
    known: ObjectSet,
    camera: Camera,
}

/// The belief after the first view of study scene `index`, as the simulator builds it: rays
/// traced against the true objects, the objects some ray struck known.
fn case(index: usize) -> Case {
    let grid = grid_for(Size::Large);
    let camera = camera_for(&grid);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene_seed(SEED, Size::Large, 6, index));
    let objects = random_objects(Size::Large, 6, &mut rng).expect("study scene");
    let mut truth = ObjectSet::new();
    for (_, p) in &objects {
        truth.push(Object::single(*p)).unwrap();
    }
    let (belief, known) =
        gpmp_core::scenes::tabletop::first_view::<CELLS>(grid, &camera, &truth).unwrap();
    let belief = Box::new(belief);
    Case {
        belief,
        known,
        camera,
    }
}

fn bench(c: &mut Criterion) {
    let task = Singulation::default();
    let cfg = PlannerConfig::default();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let cases: Vec<Case> = (0..5).map(case).collect();
    eprintln!(
        "working state: belief {} B + scratch {} B + objects {} B",
        core::mem::size_of::<Belief<CELLS>>(),
        core::mem::size_of::<Scratch<CELLS, RAYS>>(),
        core::mem::size_of::<ObjectSet>()
    );

    let mut g = c.benchmark_group("select_large6");
    for (i, cs) in cases.iter().enumerate() {
        let n = evaluate_actions(
            &cs.belief,
            &cs.known,
            &cs.camera,
            &task,
            &cfg,
            &mut scratch,
            |_| {},
        )
        .unwrap();
        eprintln!(
            "scene {i}: {} known objects, {n} actions, {} occluded voxels",
            cs.known.len(),
            cs.belief.occluded_count()
        );
        g.bench_with_input(BenchmarkId::new("gpmp", i), cs, |b, cs| {
            b.iter(|| {
                black_box(
                    select_greedy(
                        &cs.belief,
                        &cs.known,
                        &cs.camera,
                        &task,
                        &cfg,
                        &mut scratch,
                        TieBreak::<rand_chacha::ChaCha8Rng>::First,
                    )
                    .unwrap(),
                )
            })
        });
    }
    g.finish();

    // Per action: all of scene 0's actions by the fast path, a sample by the reference.
    let cs = &cases[0];
    let mut actions: Vec<Scored> = Vec::new();
    let n = evaluate_actions(
        &cs.belief,
        &cs.known,
        &cs.camera,
        &task,
        &cfg,
        &mut scratch,
        |s| actions.push(*s),
    )
    .unwrap();
    let sample: Vec<Scored> = actions.iter().step_by((n / 8).max(1)).copied().collect();
    let mut g = c.benchmark_group("per_action_large6_scene0");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("fast_all_actions", |b| {
        b.iter(|| {
            black_box(
                evaluate_actions(
                    &cs.belief,
                    &cs.known,
                    &cs.camera,
                    &task,
                    &cfg,
                    &mut scratch,
                    |_| {},
                )
                .unwrap(),
            )
        })
    });
    g.throughput(Throughput::Elements(sample.len() as u64));
    g.sample_size(10);
    g.bench_function("reference_sampled_actions", |b| {
        b.iter(|| {
            for s in &sample {
                black_box(reference::reward(
                    &cs.belief, &cs.known, &cs.camera, &task, &s.action,
                ));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
