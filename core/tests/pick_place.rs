//! Pick-and-place planning with the reference arm beside a table.

use gpmp_core::belief::Belief;
use gpmp_core::camera::{Camera, Intrinsics};
use gpmp_core::collision::ArmShape;
use gpmp_core::grasp::GraspParams;
use gpmp_core::grid::GridSpec;
use gpmp_core::kinematics::{ik, ur5e, IkParams, MAX_JOINTS};
use gpmp_core::math::{Point3, Pose, Vec3};
use gpmp_core::object::{Object, ObjectSet};
use gpmp_core::pickplace::{plan_pick_place, ArmSetup, PickPlaceError};
use gpmp_core::primitive::{Primitive, Shape};
use gpmp_core::rrt::{motion_valid, RrtParams, Tree};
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
    let arm = ArmSetup {
        chain,
        shape: ArmShape::ur5e(),
        home,
        grasp: GraspParams::default(),
        ik: IkParams::default(),
        rrt: RrtParams::default(),
        approach: 0.08,
        lift: 0.12,
        margin: 0.01,
        table_z: 0.0,
        max_candidates: 40,
    };
    (arm, grid, cam)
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
    let (mut ta, mut tb) = (Box::new(Tree::<4096>::new()), Box::new(Tree::<4096>::new()));
    let plan = plan_pick_place(
        &arm,
        &belief,
        &objects,
        0,
        &Vec3::new(0.2, 0.0, 0.0),
        &mut rng,
        &mut ta,
        &mut tb,
        &mut gpmp_core::collision::HeightMap::new(),
    )
    .unwrap();
    assert!(plan.close_at < plan.open_at && plan.open_at < plan.waypoints.len());
    // Re-check every edge at a tenth of the planner's resolution, against the belief, with the
    // object in the gripper between the jaws closing and opening.
    let mut grip = objects.get(0).aabb();
    grip.min -= Vec3::repeat(0.02);
    grip.max += Vec3::repeat(0.02);
    let world = gpmp_core::collision::Obstacles {
        belief: &belief,
        ignore: Some(0),
        margin: 0.0,
        ignore_box: Some(grip),
        heights: None,
    };
    let obj = objects.get(0).clone();
    let tool_from_object = plan.grasp.pose.inverse() * obj.pose;
    for (i, w) in plan.waypoints.windows(2).enumerate() {
        let carrying = i >= plan.close_at && i < plan.open_at;
        let mut ok = |q: &[f32; MAX_JOINTS]| {
            !gpmp_core::collision::config_collides(
                &arm.chain,
                &arm.shape,
                &q[..6],
                &world,
                -0.001,
                if carrying {
                    Some((&obj, &tool_from_object))
                } else {
                    None
                },
            )
        };
        assert!(
            motion_valid(&w[0], &w[1], 6, arm.rrt.check / 10.0, &mut ok),
            "edge {i} collides"
        );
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
    let (mut ta, mut tb) = (Tree::<256>::new(), Tree::<256>::new());
    assert_eq!(
        plan_pick_place(
            &arm,
            &belief,
            &objects,
            0,
            &Vec3::x(),
            &mut rng,
            &mut ta,
            &mut tb,
            &mut gpmp_core::collision::HeightMap::new()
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
        plan_pick_place(
            &quick,
            &belief,
            &far,
            0,
            &Vec3::x(),
            &mut rng,
            &mut ta,
            &mut tb,
            &mut gpmp_core::collision::HeightMap::new()
        )
        .unwrap_err(),
        PickPlaceError::NotGraspable(0)
    );
}
