//! The planner on odd inputs, and a task of the caller's own plugged in.

mod common;

use common::*;
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::{Point3, Vec3};
use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::plan::select::{
    evaluate_actions, select_greedy, select_random, PlanError, PlannerConfig, Scratch, TieBreak,
};
use gpmp_core::task::singulation::Singulation;
use gpmp_core::task::{Prediction, Task};
use rand_chacha::ChaCha8Rng;

/// A task that only wants object 0 as far along +x as it can go.
struct PushRight;
impl Task for PushRight {
    fn reward<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        if p.moved == 0 {
            p.moved_to.pose.translation.vector.x
        } else {
            f32::NEG_INFINITY
        }
    }
    fn is_complete<const N: usize>(&self, _: &Belief<N>, _: &ObjectSet) -> bool {
        false
    }
}

#[test]
fn a_new_task_plugs_in_without_touching_the_planner() {
    let (grid, cam) = small_world();
    let mut rng = Rng::new(9);
    let objects = random_objects(&mut rng, 3, &grid);
    let (belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let cfg = PlannerConfig::default();
    let (best, _) = select_greedy(
        &belief,
        &objects,
        &cam,
        &PushRight,
        &cfg,
        &mut scratch,
        TieBreak::<ChaCha8Rng>::First,
    )
    .unwrap()
    .unwrap();
    assert_eq!(best.action.object, 0);
    let mut max_x = f32::NEG_INFINITY;
    evaluate_actions(
        &belief,
        &objects,
        &cam,
        &PushRight,
        &cfg,
        &mut scratch,
        |s| {
            if s.action.object == 0 {
                max_x = max_x.max(s.action.target(&objects).pose.translation.vector.x);
            }
        },
    )
    .unwrap();
    assert_eq!(best.reward, max_x);
}

#[test]
fn no_objects_means_no_action() {
    let (grid, cam) = small_world();
    let objects = ObjectSet::new();
    let (belief, struck) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
    assert_eq!(struck, 0);
    assert_eq!(
        belief.occluded_count(),
        0,
        "the small world's camera sees all of its empty grid"
    );
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let task = Singulation::default();
    let got = select_greedy(
        &belief,
        &objects,
        &cam,
        &task,
        &PlannerConfig::default(),
        &mut scratch,
        TieBreak::<ChaCha8Rng>::First,
    )
    .unwrap();
    assert!(got.is_none());
    assert!(task.is_complete(&belief, &objects));
    let mut r = Rng::new(1);
    assert!(select_random(
        &belief,
        &objects,
        &PlannerConfig::default(),
        &mut scratch,
        &mut r.0
    )
    .unwrap()
    .is_none());
}

#[test]
fn a_camera_looking_away_sees_nothing_and_the_planner_still_answers() {
    let (grid, _) = small_world();
    let away = Camera::new(
        Intrinsics::from_fov(64, 48, 1.0),
        Camera::look_at(
            Point3::new(0.2, -0.5, 0.5),
            Point3::new(0.2, -2.0, 0.5),
            Vec3::z(),
        )
        .unwrap(),
    )
    .unwrap();
    let mut rng = Rng::new(4);
    let objects = random_objects(&mut rng, 2, &grid);
    let (belief, struck) = Belief::<CELLS>::init(grid, &away, &objects).unwrap();
    assert_eq!(struck, 0);
    // Everything but the stamped objects is unseen, so nothing can be placed.
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let n = evaluate_actions(
        &belief,
        &objects,
        &away,
        &Singulation::default(),
        &PlannerConfig::default(),
        &mut scratch,
        |_| {},
    )
    .unwrap();
    assert_eq!(n, 0);
}

#[test]
fn capacities_are_errors_not_panics() {
    let (grid, _) = small_world();
    // A camera with more rays than the scratch holds.
    let big = Camera::new(Intrinsics::from_fov(640, 480, 1.0), small_world().1.pose).unwrap();
    let objects = ObjectSet::new();
    let (belief, _) = Belief::<CELLS>::init(grid, &big, &objects).unwrap();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let e = evaluate_actions(
        &belief,
        &objects,
        &big,
        &Singulation::default(),
        &PlannerConfig::default(),
        &mut scratch,
        |_| {},
    );
    assert_eq!(
        e,
        Err(PlanError::TooManyRays {
            pixels: 640 * 480,
            capacity: RAYS
        })
    );
    // A grid larger than the belief's storage.
    let huge = gpmp_core::belief::grid::GridSpec::covering(
        Point3::origin(),
        Vec3::new(2.0, 2.0, 1.0),
        0.02,
    )
    .unwrap();
    assert!(Belief::<CELLS>::unseen(huge).is_err());
}
