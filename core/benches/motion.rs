//! Planning one pick-and-place (grasp candidates, IK, RRT-connect, shortcuts) on the study's
//! large N = 6 scenes: for each scene, GPMP's first choice, planned from the arm's home; and
//! the whole decision of one step with the arm — every action scored and ranked, then planned
//! down the ranked list until one can be carried out.
//!
//! `cargo bench -p gpmp-core --bench motion`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::motion::pickplace::{plan_pick_place, PlanScratch};
use gpmp_core::plan::select::{select_greedy, PlannerConfig, Scratch, TieBreak};
use gpmp_core::scenes::tabletop::{
    arm_for, camera_for, grid_for, random_objects, scene_seed, Size,
};
use gpmp_core::task::singulation::Singulation;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

use gpmp_core::capacity::{CELLS, RAYS};

/// The camera's first view of the study's large N = 6 scene `index` (seed 1): the belief and
/// the objects it knows.
fn first_view(
    index: usize,
    camera: &gpmp_core::belief::camera::Camera,
) -> (Box<gpmp_core::belief::Belief<CELLS>>, ObjectSet) {
    let objs = random_objects(
        Size::Large,
        6,
        &mut ChaCha8Rng::seed_from_u64(scene_seed(1, Size::Large, 6, index)),
    )
    .unwrap();
    let mut truth = ObjectSet::new();
    for (_, p) in &objs {
        truth.push(Object::single(*p)).unwrap();
    }
    let (belief, known) =
        gpmp_core::scenes::tabletop::first_view::<CELLS>(grid_for(Size::Large), camera, &truth)
            .unwrap();
    (Box::new(belief), known)
}

fn bench(c: &mut Criterion) {
    let grid = grid_for(Size::Large);
    let camera = camera_for(&grid);
    let arm = arm_for(&grid, &mut ChaCha8Rng::seed_from_u64(1)).expect("home reachable");
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut plan: Box<PlanScratch<CELLS, 4096>> = Box::new(PlanScratch::new());
    let mut g = c.benchmark_group("pick_place_large6");
    g.sample_size(20);
    for index in 0..5 {
        let (belief, known) = first_view(index, &camera);
        let (best, _) = select_greedy(
            &belief,
            &known,
            &camera,
            &Singulation::default(),
            &PlannerConfig::default(),
            &mut scratch,
            TieBreak::<ChaCha8Rng>::First,
        )
        .unwrap()
        .unwrap();
        let a = best.action;
        let ok = plan_pick_place(
            &arm,
            &belief,
            &known,
            a.object,
            &a.translation,
            &mut ChaCha8Rng::seed_from_u64(2),
            &mut plan,
        );
        eprintln!(
            "scene {index}: object {} → {:?}",
            a.object,
            ok.as_ref().map(|p| (p.tried, p.waypoints.len()))
        );
        g.bench_function(BenchmarkId::from_parameter(index), |b| {
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            b.iter(|| {
                black_box(
                    plan_pick_place(
                        &arm,
                        &belief,
                        &known,
                        a.object,
                        &a.translation,
                        &mut rng,
                        &mut plan,
                    )
                    .is_ok(),
                )
            })
        });
    }
    g.finish();
}

fn decision(c: &mut Criterion) {
    use gpmp_core::motion::first_feasible::plan_first;
    use gpmp_core::plan::rank::best_first;
    use gpmp_core::plan::select::{scored_actions, Action};
    let grid = grid_for(Size::Large);
    let camera = camera_for(&grid);
    let arm = arm_for(&grid, &mut ChaCha8Rng::seed_from_u64(1)).expect("home reachable");
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut plan: Box<PlanScratch<CELLS, 4096>> = Box::new(PlanScratch::new());
    let task = Singulation::default();
    let cfg = PlannerConfig::default();
    let mut g = c.benchmark_group("decision_large6");
    g.sample_size(20);
    for index in 0..5 {
        let (belief, known) = first_view(index, &camera);
        let mut scored = Vec::new();
        let mut ranked: Vec<Action> = Vec::new();
        g.bench_function(BenchmarkId::from_parameter(index), |b| {
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            b.iter(|| {
                scored.clear();
                scored_actions(
                    &belief,
                    &known,
                    &camera,
                    &task,
                    &cfg,
                    &mut scratch,
                    &mut scored,
                )
                .unwrap();
                best_first(&mut scored);
                ranked.clear();
                ranked.extend(scored.iter().map(|s| s.action));
                let (found, tries) =
                    plan_first(&arm, &belief, &known, &ranked, 60, &mut rng, &mut plan);
                black_box((found.is_some(), tries.tried))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, decision);
criterion_main!(benches);
