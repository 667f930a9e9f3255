//! The groceries task (3.8) on the planner: places on every shelf from the same footprint
//! convolution, Eq. 3.20's terms as defined, and the fast rewards equal to the ones computed
//! the straightforward way (copy x̃, move the object, re-trace every ray, trace the fresh
//! view of the shelves whole).

use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::Pose;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::plan::reference;
use gpmp_core::plan::select::{evaluate_actions, PlannerConfig, Scored, Scratch};
use gpmp_core::scenes::cabinet::{self as gs, random_groceries};
use gpmp_core::task::groceries::{food_of, Food, Groceries};
use rand_core::SeedableRng;

const CELLS: usize = 30_000;
use gpmp_core::capacity::RAYS;

fn scene(seed: u64, n: usize) -> ObjectSet {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut set = ObjectSet::new();
    for (_, p) in random_groceries(n, &mut rng).unwrap() {
        set.push(Object::single(p)).unwrap();
    }
    set.push(gs::cabinet()).unwrap();
    set
}

fn task(beta: f32) -> Groceries {
    let mut t = gs::task(0);
    t.beta = beta;
    t
}

fn cfg() -> PlannerConfig {
    PlannerConfig {
        supports: gs::supports(),
        ..PlannerConfig::default()
    }
}

/// Eq. 3.20 by brute force for one action: x̃′ from the reference prediction, R_shelf over its
/// objects, C_table its occluded count, R_visibility its fresh view traced whole.
fn reference_reward(
    belief: &Belief<CELLS>,
    objects: &ObjectSet,
    t: &Groceries,
    s: &Scored,
) -> (f32, u32) {
    let cam = gs::camera();
    let (next, after) = reference::predict(belief, objects, &cam, &s.action);
    let r = t.shelf_reward(&after) - t.alpha * next.occluded_count() as f32
        + t.beta * t.visibility(&next);
    (r, belief.occluded_count() - next.occluded_count())
}

#[test]
fn fast_rewards_equal_eq_3_20_less_the_same_constant_on_random_scenes() {
    let cam = gs::camera();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut compared = 0;
    let mut on_shelves = [0usize; 3];
    let mut shadowing = 0;
    for seed in 0..6u64 {
        let mut objects = scene(seed, 6 + (seed % 4) as usize);
        let (mut belief, _) = Belief::<CELLS>::init(gs::grid(), &cam, &objects).unwrap();
        let t = task(0.01);
        for step in 0..3 {
            let mut scored: Vec<Scored> = Vec::new();
            evaluate_actions(&belief, &objects, &cam, &t, &cfg(), &mut scratch, |s| {
                scored.push(*s)
            })
            .unwrap();
            assert!(!scored.is_empty());
            let base = t.visibility(&belief);
            let stride = (scored.len() / 120).max(1);
            for (i, s) in scored.iter().enumerate() {
                let moved = s.action.target(&objects);
                assert!(!objects.get(s.action.object).is_fixed(), "a fixture picked");
                let sup = gs::supports().get(&gs::grid(), s.action.support as usize);
                assert!(
                    (moved.aabb().min.z - sup.z(&gs::grid())).abs() < 1e-4,
                    "seed {seed}: set down on its surface"
                );
                if s.action.support > 0 {
                    on_shelves[s.action.support as usize - 1] += 1;
                }
                if i % stride != 0 {
                    continue;
                }
                let (r, v) = reference_reward(&belief, &objects, &t, s);
                assert_eq!(s.revealed, v, "seed {seed} step {step}: revealed");
                let fast = s.reward + t.shelf_reward(&objects) + t.beta * base;
                assert!(
                    (fast - r).abs() <= 1e-3 * r.abs().max(1.0),
                    "seed {seed} step {step} {:?}: {fast} vs {r}",
                    s.action
                );
                let p = gpmp_core::task::Prediction::direct(
                    &belief,
                    &objects,
                    s.action.object,
                    &moved,
                    s.revealed,
                    0.0,
                );
                // reward_of gives Eq. 3.20's value itself: the planner's reward plus that constant.
                assert!(
                    (t.reward_of(&p) - fast).abs() <= 1e-4 * fast.abs().max(1.0),
                    "reward_of {} vs {fast}",
                    t.reward_of(&p)
                );
                if t.visibility_change(&p) < 0.0 {
                    shadowing += 1;
                }
                compared += 1;
            }
            // Execute the best action (as the planner would) and go on from there.
            let best = scored
                .iter()
                .max_by(|a, b| a.reward.total_cmp(&b.reward))
                .unwrap();
            let k = best.action.object;
            let to = best.action.target(&objects);
            belief.clear(k, objects.get(k));
            *objects.get_mut(k) = to.clone();
            belief.stamp(k, &to);
            belief.observe(&cam, &objects);
        }
    }
    assert!(compared > 1500, "{compared}");
    assert!(on_shelves.iter().all(|&n| n > 100), "{on_shelves:?}");
    assert!(
        shadowing > 20,
        "some placements hide shelf cells: {shadowing}"
    );
}

fn at(shape: Shape, x: f32, y: f32, z: f32) -> Object {
    Object::single(Primitive::new(shape, Pose::translation(x, y, z)))
}

#[test]
fn on_correct_shelf_is_the_share_of_the_footprint_over_its_own_shelf() {
    let t = task(0.0);
    let g = gs::grid();
    let can = Shape::Cylinder {
        radius: 0.03,
        height: 0.1,
    };
    let can_z = t.shelf_of(Food::Can).z(&g);
    let x0 = gs::CABINET[0];
    // Wholly over the can shelf, half over it, on the wrong shelf, and on the table.
    assert!((t.on_correct_shelf(&at(can, x0 + 0.1, 0.15, can_z)) - 1.0).abs() < 1e-5);
    assert!((t.on_correct_shelf(&at(can, x0, 0.15, can_z)) - 0.5).abs() < 1e-5);
    let box_z = t.shelf_of(Food::Box).z(&g);
    assert_eq!(t.on_correct_shelf(&at(can, x0 + 0.1, 0.15, box_z)), 0.0);
    assert_eq!(t.on_correct_shelf(&at(can, 0.2, 0.15, 0.0)), 0.0);
    // A fruit on the fruit shelf; the cabinet itself is no grocery.
    let fruit_z = t.shelf_of(Food::Fruit).z(&g);
    let apple = at(
        Shape::Sphere { radius: 0.03 },
        x0 + 0.1,
        0.15,
        fruit_z + 0.03,
    );
    assert_eq!(food_of(&apple), Some(Food::Fruit));
    assert!((t.on_correct_shelf(&apple) - 1.0).abs() < 1e-5);
    assert_eq!(food_of(&gs::cabinet()), None);
    let mut set = ObjectSet::new();
    set.push(apple).unwrap();
    set.push(gs::cabinet()).unwrap();
    assert_eq!(Groceries::grocery_count(&set), 1);
    assert!(t.all_put_away(&set));
    set.push(at(can, 0.2, 0.15, 0.0)).unwrap();
    assert!(!t.all_put_away(&set));
}

/// The fresh view: a can at the front of its shelf hides every cell of its rows behind it;
/// moved to the back it hides none; a second can behind the first is hidden and hides more
/// only where it is not behind the first.
#[test]
fn the_fresh_view_counts_what_lies_behind_the_first_object_of_each_row() {
    let t = task(1.0);
    let g = gs::grid();
    let cam = gs::camera();
    let shelf = *t.shelf_of(Food::Can);
    let can = Shape::Cylinder {
        radius: 0.03,
        height: 0.1,
    };
    let front_y = shelf.area(&g).min.y + 0.04;
    let back_y = shelf.area(&g).max.y - 0.04;
    let x = gs::CABINET[0] + 0.1;
    let vis = |objs: &[Object]| {
        let mut set = ObjectSet::new();
        for o in objs {
            set.push(o.clone()).unwrap();
        }
        set.push(gs::cabinet()).unwrap();
        let (b, _) = Belief::<CELLS>::init(g, &cam, &set).unwrap();
        t.visibility(&b)
    };
    assert_eq!(vis(&[]), 0.0);
    let front = vis(&[at(can, x, front_y, 0.0)]);
    let back = vis(&[at(can, x, back_y, 0.0)]);
    assert!(front < -100.0, "{front}");
    assert!(back > front / 4.0, "{back} vs {front}");
    // A row behind the front can: cells past it that are not it, the back can's included.
    let both = vis(&[at(can, x, front_y, 0.0), at(can, x, back_y, 0.0)]);
    assert_eq!(
        both, front,
        "the back can lies wholly in the front one's shadow"
    );
    let beside = vis(&[at(can, x, front_y, 0.0), at(can, x + 0.1, back_y, 0.0)]);
    assert!(
        (beside - (front + back)).abs() < 1e-3,
        "{beside} {front} {back}"
    );
}

/// Bad input: a planner given a surface the object is too tall for offers no place on it, and a
/// fixture is never picked, even when it is the only object.
#[test]
fn a_fixture_alone_gives_no_action_and_a_too_tall_object_no_shelf_place() {
    let cam = gs::camera();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut set = ObjectSet::new();
    set.push(gs::cabinet()).unwrap();
    let (b, _) = Belief::<CELLS>::init(gs::grid(), &cam, &set).unwrap();
    let t = task(0.002);
    let n = evaluate_actions(&b, &set, &cam, &t, &cfg(), &mut scratch, |_| {}).unwrap();
    assert_eq!(n, 0);
    let tall = at(
        Shape::Box {
            size: [0.06, 0.06, 0.3],
        },
        0.2,
        0.2,
        0.15,
    );
    set.push(tall).unwrap();
    let (b, _) = Belief::<CELLS>::init(gs::grid(), &cam, &set).unwrap();
    let mut supports = Vec::new();
    evaluate_actions(&b, &set, &cam, &t, &cfg(), &mut scratch, |s| {
        supports.push(s.action.support)
    })
    .unwrap();
    assert!(!supports.is_empty());
    // Taller than the room of every shelf (0.18 m under the boards, 0.2 m on top).
    assert!(supports.iter().all(|&s| s == 0), "{supports:?}");
}

#[test]
fn a_task_with_a_bad_shelf_or_weight_is_refused() {
    use gpmp_core::task::groceries::GroceriesError;
    assert_eq!(gs::task(0).check(), Ok(()));
    let mut t = gs::task(0);
    t.alpha = f32::NAN;
    assert_eq!(t.check(), Err(GroceriesError::BadWeight));
    let mut t = gs::task(0);
    t.beta = -1.0;
    assert_eq!(t.check(), Err(GroceriesError::BadWeight));
    let mut t = gs::task(0);
    t.shelves[1].i1 = 60;
    assert_eq!(
        t.check(),
        Err(GroceriesError::ShelfOutsideGrid { shelf: 1 })
    );
    let mut t = gs::task(0);
    t.grid = gpmp_core::belief::grid::GridSpec::new(
        gpmp_core::geometry::math::Point3::origin(),
        [50, 200, 30],
        0.02,
    )
    .unwrap();
    t.shelves[2].j1 = 150;
    assert_eq!(t.check(), Err(GroceriesError::ShelfTooDeep { shelf: 2 }));
}
