//! GPMP's action selection for the put-away-groceries task (3.8) on the experiment's five
//! nine-grocery scenes (the most objects: scenes 3, 7, 11, 15 and 19 of seed 1) at their first
//! view, as the simulator builds it: rays traced against the true objects and the cabinet,
//! what some ray struck known. Every (grocery, surface, place) is scored with Eq. 3.20.
//!
//! `cargo bench -p gpmp-core --bench groceries`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gpmp_core::belief::camera::Camera;
use gpmp_core::belief::Belief;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::plan::select::{evaluate_actions, select_greedy, PlannerConfig, Scratch, TieBreak};
use gpmp_core::scenes::cabinet as gs;
use gpmp_core::task::groceries::Groceries;
use rand_chacha::rand_core::SeedableRng;
use std::hint::black_box;

use gpmp_core::capacity::{CELLS, RAYS};
/// The experiment's default seed.
const SEED: u64 = 1;

struct Case {
    belief: Box<Belief<CELLS>>,
    known: ObjectSet,
    camera: Camera,
    task: Groceries,
}

fn case(index: usize) -> Case {
    let (n, seed) = gs::study_scene(index, SEED);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut truth = ObjectSet::new();
    for (_, p) in gs::random_groceries(n, &mut rng).expect("groceries scene") {
        truth.push(Object::single(p)).unwrap();
    }
    truth.push(gs::cabinet()).unwrap();
    let camera = gs::camera();
    let mut cabinet = ObjectSet::new();
    cabinet.push(gs::cabinet()).unwrap();
    let unobservable =
        gpmp_core::task::groceries::unobservable_cells::<CELLS>(gs::grid(), &camera, &cabinet)
            .unwrap();
    let (belief, known) =
        gpmp_core::scenes::tabletop::first_view::<CELLS>(gs::grid(), &camera, &truth).unwrap();
    Case {
        belief: Box::new(belief),
        known,
        camera,
        task: gs::task(unobservable),
    }
}

/// One benchmark group: GPMP's choice on every case with the task `task_of` makes of its own.
fn group(
    c: &mut Criterion,
    name: &str,
    cases: &[(usize, Case)],
    cfg: &PlannerConfig,
    scratch: &mut Scratch<CELLS, RAYS>,
    task_of: impl Fn(&Groceries) -> Groceries,
) {
    let mut g = c.benchmark_group(name);
    for (i, cs) in cases {
        let task = task_of(&cs.task);
        let n = evaluate_actions(
            &cs.belief,
            &cs.known,
            &cs.camera,
            &task,
            cfg,
            scratch,
            |_| {},
        )
        .unwrap();
        eprintln!(
            "{name} scene {i}: {} known objects (the cabinet one), {n} actions, {} occluded voxels",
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
                        cfg,
                        scratch,
                        TieBreak::<rand_chacha::ChaCha8Rng>::First,
                    )
                    .unwrap(),
                )
            })
        });
    }
    g.finish();
}

fn bench(c: &mut Criterion) {
    let cfg = PlannerConfig {
        supports: gs::supports(),
        ..PlannerConfig::default()
    };
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let cases: Vec<(usize, Case)> = [3, 7, 11, 15, 19]
        .into_iter()
        .map(|i| (i, case(i)))
        .collect();
    group(c, "select_groceries9", &cases, &cfg, &mut scratch, |t| *t);
    // What the fresh view of the shelves (β's term) costs: the same with β = 0.
    group(
        c,
        "select_groceries9_beta0",
        &cases,
        &cfg,
        &mut scratch,
        |t| Groceries { beta: 0.0, ..*t },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
