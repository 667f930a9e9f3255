//! Pick-and-place planning with the reference arm beside a table.

use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::motion::kinematics::{ik, ur5e, IkParams, MAX_JOINTS};
use gpmp_core::motion::pickplace::{plan_pick_place, ArmSetup, PickPlaceError, PlanScratch};
use gpmp_core::motion::rrt::{motion_valid, Validity, Q};
use nalgebra::{Translation3, UnitQuaternion};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn setup() -> (ArmSetup, GridSpec, Camera) {
    let grid = GridSpec::covering(Point3::origin(), Vec3::new(0.5, 0.5, 0.4), 0.02).unwrap();
    let cam = Camera::new(
        Intrinsics::from_fov(160, 120, 60f32.to_radians()),
        Camera::look_at(
            Point3::new(0.25, -0.7, 0.7),
            Point3::new(0.25, 0.25, 0.1),
            Vec3::z(),
        )
        .unwrap(),
    )
    .unwrap();
    // The arm stands 0.25 m behind the table's back edge, facing it.
    let base = Pose::from_parts(
        Translation3::new(0.25, 0.75, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f32::consts::FRAC_PI_2),
    );
    let chain = ur5e(base, Pose::translation(0.0, 0.0, 0.15));
    // Home: the tool 0.45 m above the table's middle, pointing down.
    let down = Pose::from_parts(
        Translation3::new(0.25, 0.45, 0.45),
        UnitQuaternion::from_euler_angles(std::f32::consts::PI, 0.0, 0.0),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let seed = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    let q = ik(
        &chain,
        &down,
        &seed,
        &IkParams {
            attempts: 30,
            ..IkParams::default()
        },
        &mut rng,
    )
    .expect("home reachable");
    let mut home = [0.0; MAX_JOINTS];
    home[..6].copy_from_slice(&q);
    let arm = ArmSetup::new(chain, home, 0.0);
    (arm, grid, cam)
}

/// Object 0 of `objects`, as `cam` sees them, planned to move 15 cm towards the camera.
fn plan_forward(
    arm: &ArmSetup,
    grid: GridSpec,
    cam: &Camera,
    objects: &ObjectSet,
    seed: u64,
) -> Result<gpmp_core::motion::pickplace::PickPlacePlan, PickPlaceError> {
    let (belief, _) = Belief::<16384>::init(grid, cam, objects).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut scratch = Box::new(PlanScratch::<16384, 4096>::new());
    plan_pick_place(
        arm,
        &belief,
        objects,
        0,
        &Vec3::new(0.0, -0.15, 0.0),
        &mut rng,
        &mut scratch,
    )
}

#[test]
fn a_box_is_picked_and_placed_along_a_collision_free_path() {
    let (arm, grid, cam) = setup();
    let mut objects = ObjectSet::new();
    objects
        .push(Object::single(Primitive::new(
            Shape::Box {
                size: [0.05, 0.05, 0.12],
            },
            Pose::translation(0.15, 0.25, 0.06),
        )))
        .unwrap();
    let (belief, _) = Belief::<16384>::init(grid, &cam, &objects).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scratch = Box::new(PlanScratch::<16384, 4096>::new());
    let plan = plan_pick_place(
        &arm,
        &belief,
        &objects,
        0,
        &Vec3::new(0.2, 0.0, 0.0),
        &mut rng,
        &mut scratch,
    )
    .unwrap();
    assert!(plan.close_at < plan.open_at && plan.open_at < plan.waypoints.len());
    // The tool moves straight next to the object: along the approach axis into the grasp and
    // out of the release, straight up from the grasp and straight down onto the placement.
    let grasp = plan.grasp.pose;
    let place = Pose::translation(0.2, 0.0, 0.0) * grasp;
    let axis = |p: &Pose| p.rotation * Vec3::z();
    let w = &plan.waypoints;
    for (edge, through, dir) in [
        (plan.close_at - 1, grasp, axis(&grasp)),
        (plan.close_at, grasp, Vec3::z()),
        (plan.open_at - 1, place, Vec3::z()),
        (plan.open_at, place, axis(&place)),
    ] {
        for k in 0..=20 {
            let t = k as f32 / 20.0;
            let mut q = [0.0; MAX_JOINTS];
            for i in 0..MAX_JOINTS {
                q[i] = w[edge][i] + (w[edge + 1][i] - w[edge][i]) * t;
            }
            let d = arm.chain.fk(&q[..6]).translation.vector - through.translation.vector;
            let off = (d - dir * d.dot(&dir)).norm();
            assert!(
                off <= 1.5 * arm.straight.position_tol,
                "edge {edge}: the tool {off} m off its line"
            );
        }
    }
    // Re-check every edge with states a tenth of the planner's least spacing apart (no point
    // of the arm moves more than margin / 20 between two), against the belief, with the object
    // in the gripper between the jaws closing and opening: each keeps nearly half the margin.
    let mut grip = objects.get(0).aabb();
    grip.min -= Vec3::repeat(0.02);
    grip.max += Vec3::repeat(0.02);
    let world = gpmp_core::motion::collision::Obstacles {
        belief: &belief,
        ignore: Some(0),
        margin: 0.45 * arm.margin,
        ignore_box: Some(grip),
        heights: None,
        field: None,
        objects: None,
    };
    let obj = objects.get(0).clone();
    let tool_from_object = plan.grasp.pose.inverse() * obj.pose;
    for (i, w) in plan.waypoints.windows(2).enumerate() {
        let carrying = i >= plan.close_at && i < plan.open_at;
        let held = carrying.then_some((&obj, &tool_from_object));
        let mut fine = Fine {
            arm: &arm,
            obstacles: world,
            held,
            levers: gpmp_core::motion::collision::levers(&arm.chain, 0.3),
            states: 0,
        };
        assert!(motion_valid(&w[0], &w[1], &mut fine), "edge {i} collides");
        assert!(fine.states >= 2);
    }
}

#[test]
fn too_wide_or_out_of_reach_is_refused() {
    let (arm, grid, cam) = setup();
    let mut objects = ObjectSet::new();
    objects
        .push(Object::single(Primitive::new(
            Shape::Sphere { radius: 0.1 },
            Pose::translation(0.25, 0.25, 0.1),
        )))
        .unwrap();
    let (belief, _) = Belief::<16384>::init(grid, &cam, &objects).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scratch = Box::new(PlanScratch::<16384, 256>::new());
    assert_eq!(
        plan_pick_place(
            &arm,
            &belief,
            &objects,
            0,
            &Vec3::x(),
            &mut rng,
            &mut scratch,
        )
        .unwrap_err(),
        PickPlaceError::NoGrasp
    );
    // A can 2 m away from the arm: no candidate can be reached.
    let mut far = ObjectSet::new();
    far.push(Object::single(Primitive::new(
        Shape::Cylinder {
            radius: 0.03,
            height: 0.1,
        },
        Pose::translation(0.25, -1.6, 0.0),
    )))
    .unwrap();
    let quick = ArmSetup {
        max_candidates: 4,
        ik: IkParams {
            attempts: 2,
            ..IkParams::default()
        },
        ..arm
    };
    assert_eq!(
        plan_pick_place(&quick, &belief, &far, 0, &Vec3::x(), &mut rng, &mut scratch,).unwrap_err(),
        PickPlaceError::NotGraspable(0)
    );
}

/// The exact state test, looked at every `margin / 20` of the arm's motion.
struct Fine<'a, const N: usize> {
    arm: &'a ArmSetup,
    obstacles: gpmp_core::motion::collision::Obstacles<'a, N>,
    held: Option<(&'a Object, &'a Pose)>,
    levers: [f32; MAX_JOINTS],
    states: usize,
}

impl<const N: usize> Validity for Fine<'_, N> {
    fn free_fraction(&mut self, q: &Q, delta: &Q) -> Option<f32> {
        self.states += 1;
        let hit = gpmp_core::motion::collision::config_collides(
            &self.arm.chain,
            &self.arm.shape,
            &q[..6],
            &self.obstacles,
            -0.001,
            self.held,
        );
        // The coarse, configuration-free bound of how far any point moves.
        let sweep: f32 = (0..6).map(|i| self.levers[i] * delta[i].abs()).sum();
        (!hit).then_some(self.arm.margin / 20.0 / sweep.max(1e-9))
    }
}

/// Random short moves among the objects of a cluttered study scene: every move the planner's
/// checker passes keeps nearly half the margin at every state a tenth of its least spacing
/// apart. (Measured: a checker that steps 30 times as far fails it; the bounds hold with room.)
#[test]
fn moves_judged_free_are_free_in_between() {
    use gpmp_core::belief::distance_field::DistanceField;
    use gpmp_core::motion::collision::{ArmValidity, Obstacles};
    use gpmp_core::scenes::tabletop::{
        arm_for, camera_for, grid_for, random_objects, scene_seed, Size,
    };
    use rand_chacha::rand_core::RngCore;
    let grid = grid_for(Size::Large);
    let camera = camera_for(&grid);
    let arm = arm_for(&grid, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
    let scene = scene_seed(1, Size::Large, 6, 0);
    let objs = random_objects(Size::Large, 6, &mut ChaCha8Rng::seed_from_u64(scene)).unwrap();
    let mut truth = ObjectSet::new();
    for (_, p) in &objs {
        truth.push(Object::single(*p)).unwrap();
    }
    let (belief, _) =
        gpmp_core::scenes::tabletop::first_view::<32768>(grid, &camera, &truth).unwrap();
    let belief = Box::new(belief);
    let exact = Obstacles {
        belief: &belief,
        ignore: None,
        margin: arm.margin,
        ignore_box: None,
        heights: None,
        field: None,
        objects: None,
    };
    let mut field = Box::new(DistanceField::<32768>::new());
    exact.fill_field(&mut field);
    let fast = Obstacles {
        field: Some(&field),
        ..exact
    };
    let recheck = Obstacles {
        margin: 0.45 * arm.margin,
        ..exact
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut draws = ChaCha8Rng::seed_from_u64(12);
    let mut u = move || (draws.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
    let (mut passed, mut refused) = (0, 0);
    for _ in 0..4000 {
        if passed >= 200 {
            break;
        }
        // A free start with the tool pointing down among the objects, a move of up to 0.3 rad
        // per joint from there.
        let target = Pose::from_parts(
            Translation3::new(u(), u() * 0.5, 0.05 + 0.2 * u()),
            UnitQuaternion::from_euler_angles(std::f32::consts::PI, 0.0, 0.0),
        );
        let Ok(sol) = ik(&arm.chain, &target, &arm.home[..6], &arm.ik, &mut rng) else {
            continue;
        };
        let mut a = arm.home;
        a[..6].copy_from_slice(&sol);
        let mut b = a;
        for i in 0..6 {
            b[i] = a[i] + (u() - 0.5) * 0.6;
        }
        let mut checker = ArmValidity::new(&arm.chain, &arm.shape, fast, arm.table_z, None);
        if !checker.valid(&a) {
            continue;
        }
        if !motion_valid(&a, &b, &mut checker) {
            refused += 1;
            continue;
        }
        passed += 1;
        let mut fine = Fine {
            arm: &arm,
            obstacles: recheck,
            held: None,
            levers: gpmp_core::motion::collision::levers(&arm.chain, 0.1),
            states: 0,
        };
        assert!(motion_valid(&a, &b, &mut fine), "{a:?} → {b:?}");
    }
    assert!(
        passed >= 25 && refused > 0,
        "{passed} passed, {refused} refused"
    );
}

/// A placement that is not a number, or far out of reach, is refused with an error.
#[test]
fn a_bad_placement_is_an_error_not_a_panic() {
    let (arm, grid, cam) = setup();
    let mut objects = ObjectSet::new();
    objects
        .push(Object::single(Primitive::new(
            Shape::Box {
                size: [0.05, 0.05, 0.12],
            },
            Pose::translation(0.15, 0.25, 0.06),
        )))
        .unwrap();
    let (belief, _) = Belief::<16384>::init(grid, &cam, &objects).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scratch = Box::new(PlanScratch::<16384, 1024>::new());
    for t in [
        Vec3::new(f32::NAN, 0.0, 0.0),
        Vec3::new(0.0, f32::INFINITY, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
    ] {
        let r = plan_pick_place(&arm, &belief, &objects, 0, &t, &mut rng, &mut scratch);
        assert_eq!(r.unwrap_err(), PickPlaceError::NoPlacement, "{t:?}");
    }
}

/// A box standing 6 mm from another (less than the 1 cm margin) is lifted straight up beside
/// it: the lift keeps the room it stood in less the straight move's tolerance, and the carried
/// box never comes nearer its neighbour than the least lift margin.
#[test]
fn a_box_close_beside_another_is_lifted_along_it() {
    use gpmp_core::geometry::distance::gjk_distance;
    use gpmp_core::motion::pickplace::MIN_LIFT_MARGIN;
    let (arm, grid, _) = setup();
    // From straight above, so that nothing beside the boxes is unseen.
    let above = Camera::new(
        Intrinsics::from_fov(160, 120, 60f32.to_radians()),
        Camera::look_at(
            Point3::new(0.25, 0.25, 1.2),
            Point3::new(0.25, 0.25, 0.0),
            Vec3::y(),
        )
        .unwrap(),
    )
    .unwrap();
    let block = |x: f32| {
        Object::single(Primitive::new(
            Shape::Box {
                size: [0.05, 0.05, 0.12],
            },
            Pose::translation(x, 0.25, 0.06),
        ))
    };
    let mut objects = ObjectSet::new();
    objects.push(block(0.15)).unwrap();
    objects.push(block(0.15 + 0.05 + 0.006)).unwrap();
    let plan = plan_forward(&arm, grid, &above, &objects, 3).unwrap();
    let held = objects.get(0).clone();
    let tool_from_object = plan.grasp.pose.inverse() * held.pose;
    let neighbour = objects.get(1).primitive(0);
    let mut nearest = f32::INFINITY;
    for w in plan.waypoints[plan.close_at..=plan.open_at].windows(2) {
        for k in 0..=40 {
            let mut q = [0.0; MAX_JOINTS];
            for i in 0..MAX_JOINTS {
                q[i] = w[0][i] + (w[1][i] - w[0][i]) * k as f32 / 40.0;
            }
            let pose = arm.chain.fk(&q[..6]) * tool_from_object;
            let d = gjk_distance(&Primitive::new(held.primitive(0).shape, pose), &neighbour);
            nearest = nearest.min(d);
        }
    }
    assert!(
        nearest >= 0.5 * MIN_LIFT_MARGIN,
        "the carried box came {nearest} m from its neighbour"
    );
    assert!(
        nearest < 0.01,
        "it never came within the margin ({nearest} m)"
    );
}

/// A can lower than the fingers' reach above the table (3.3 cm, a tuna can) is held by its
/// upper part: its grasps are raised until the fingers clear the table by the margin, and the
/// fingertips still reach below its top.
#[test]
fn a_low_can_is_held_above_the_table() {
    use gpmp_core::motion::collision::{capsules, Capsule, MAX_CAPSULES};
    use gpmp_core::motion::pickplace::{clear_of_table, JAW_CLEARANCE, MIN_HOLD};
    let (arm, grid, cam) = setup();
    let can = Object::single(Primitive::new(
        Shape::Cylinder {
            radius: 0.0425,
            height: 0.033,
        },
        Pose::translation(0.25, 0.3, 0.0),
    ));
    let mut objects = ObjectSet::new();
    objects.push(can.clone()).unwrap();
    let plan = plan_forward(&arm, grid, &cam, &objects, 5).expect("the can is taken");
    // The grasp holds the can: the fingertips are below its top by MIN_HOLD at least.
    let tip = plan.grasp.pose.translation.vector;
    assert!(tip.z <= 0.033 - MIN_HOLD + 1e-5, "fingertips at {}", tip.z);
    // At the grasp, no finger comes within the margin of the table.
    let shape = arm.shape.opened(plan.opening);
    let mut caps = [Capsule {
        a: Point3::origin(),
        b: Point3::origin(),
        radius: 0.0,
    }; MAX_CAPSULES];
    let n = capsules(
        &arm.chain,
        &shape,
        &plan.waypoints[plan.close_at][..6],
        &mut caps,
    );
    for c in &caps[n - 2..n] {
        assert!(c.a.z.min(c.b.z) - c.radius >= arm.margin, "{c:?}");
    }
    // A grasp that would need raising past the top to clear the table is dropped; one clear of
    // it is kept as it is.
    let g = plan.grasp;
    assert_eq!(clear_of_table(&g, 0.033, &arm), Some(g));
    let mut deep = g;
    deep.pose.translation.vector.z = 0.0;
    let raised = clear_of_table(&deep, 0.033, &arm).expect("raised");
    assert!(raised.pose.translation.vector.z > 0.015);
    assert_eq!(clear_of_table(&deep, 0.02, &arm), None);
    assert!(plan.opening <= g.width + JAW_CLEARANCE + 1e-6);
}

/// A box fitted to a depth frame reaches 4 mm into the table it stands on: it is lifted,
/// carried and put down at that height, not refused as sinking into the table; one reaching
/// deeper than that along the way is still refused (the bound is where it stood).
#[test]
fn an_object_fitted_into_the_table_is_lifted_from_where_it_stands() {
    use gpmp_core::motion::collision::{lowest_carried, TABLE_SINK};
    let (arm, grid, cam) = setup();
    let sunk = Object::single(Primitive::new(
        Shape::Box {
            size: [0.05, 0.05, 0.12],
        },
        Pose::translation(0.25, 0.3, 0.06 - 0.004),
    ));
    let mut objects = ObjectSet::new();
    objects.push(sunk.clone()).unwrap();
    plan_forward(&arm, grid, &cam, &objects, 7).expect("lifted from where it stands");
    assert!((lowest_carried(&sunk, 0.0) - (-0.004 - TABLE_SINK)).abs() < 1e-6);
    let resting = Object::single(Primitive::new(
        Shape::Box {
            size: [0.05, 0.05, 0.12],
        },
        Pose::translation(0.25, 0.3, 0.06),
    ));
    assert!((lowest_carried(&resting, 0.0) + TABLE_SINK).abs() < 1e-6);
}

/// The study's large N = 5 scene 2 (seed 1): the cracker box, 21 cm tall, can be closed on
/// only across its 6 cm depth, with the far jaw behind it in its own shadow, which begins a
/// little below its top edge. It is taken by its top: the fingertips reach only
/// `SHALLOW_HOLD` below it.
#[test]
fn a_tall_box_with_its_back_in_shadow_is_taken_by_its_top() {
    use gpmp_core::motion::pickplace::{lowest_finger, SHALLOW_HOLD};
    use gpmp_core::scenes::tabletop::{
        arm_for, camera_for, first_view, grid_for, random_objects, scene_seed, Size,
    };
    let grid = grid_for(Size::Large);
    let camera = camera_for(&grid);
    let arm = arm_for(&grid, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
    let scene = scene_seed(1, Size::Large, 5, 2);
    let objs = random_objects(Size::Large, 5, &mut ChaCha8Rng::seed_from_u64(scene)).unwrap();
    assert_eq!(objs[0].0, "cracker box");
    let mut truth = ObjectSet::new();
    for (_, p) in &objs {
        truth.push(Object::single(*p)).unwrap();
    }
    let (belief, _) = first_view::<32768>(grid, &camera, &truth).unwrap();
    let belief = Box::new(belief);
    let mut scratch = Box::new(PlanScratch::<32768, 4096>::new());
    let top = truth.get(0).aabb().max.z;
    let mut taken = 0;
    // Towards the camera, to the left, to the right.
    for d in [
        Vec3::new(0.0, -0.12, 0.0),
        Vec3::new(-0.15, 0.0, 0.0),
        Vec3::new(0.15, 0.0, 0.0),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let Ok(plan) = plan_pick_place(&arm, &belief, &truth, 0, &d, &mut rng, &mut scratch) else {
            continue;
        };
        taken += 1;
        let lowest = lowest_finger(&plan.grasp, &arm);
        assert!(
            (lowest - (top - SHALLOW_HOLD)).abs() < 2e-3,
            "fingertips at {lowest}, the top at {top}"
        );
    }
    assert!(taken > 0, "the cracker box was not taken");
}
