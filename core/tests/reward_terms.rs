//! Reward terms against hand-computed cases: a box occluding a known volume (ray tracing
//! against its analytic shadow), and objects at known distances.

mod common;

use common::*;
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::{Belief, Cell};
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::geometry::ray::Ray;
use gpmp_core::plan::select::{evaluate_actions, PlannerConfig, Scored, Scratch};
use gpmp_core::task::singulation::Singulation;
use gpmp_core::task::Prediction;

const BIG: usize = 8192;

/// A far camera 45° above the table looking along +y: nearly parallel rays, 3 mm apart.
fn far_camera(grid: &GridSpec) -> Camera {
    let bb = grid.aabb();
    let c = nalgebra::center(&bb.min, &bb.max);
    let dir = Vec3::new(0.0, 1.0, -1.0).normalize();
    let eye = c - dir * 50.0;
    let pose = Camera::look_at(eye, c, Vec3::z()).unwrap();
    Camera::new(Intrinsics::from_fov(220, 220, (0.75f32).to_radians()), pose).unwrap()
}

fn shadowed(cam: &Camera, b: &Primitive, p: &Point3) -> bool {
    let o = cam.position();
    let d = p - o;
    let len = d.norm();
    match b.ray_entry(&Ray::new(o, d)) {
        Some(t) => t < len - 1e-6,
        None => false,
    }
}

#[test]
fn one_box_occludes_its_analytic_shadow() {
    let grid = GridSpec::covering(Point3::origin(), Vec3::new(0.4, 0.4, 0.2), 0.02).unwrap();
    let cam = far_camera(&grid);
    let a = 0.1f32;
    // Off the cell boundaries by a few millimetres so no face lies on a cell face.
    let cube = Primitive::new(
        Shape::Box { size: [a, a, a] },
        Pose::translation(0.203, 0.107, a * 0.5),
    );
    let mut objects = ObjectSet::new();
    objects.push(Object::single(cube)).unwrap();
    let (belief, struck) = Belief::<BIG>::init(grid, &cam, &objects).unwrap();
    assert_eq!(struck, 1);

    // Classify every cell by 5³ samples, its corners among them: wholly in the box's shadow,
    // wholly lit, or mixed.
    let (mut wholly_shadowed, mut mixed) = (0u32, 0u32);
    let [nx, ny, nz] = grid.dims();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let idx = grid.index(i, j, k);
                if let Cell::Primitive { .. } = belief.cell(idx) {
                    continue;
                }
                let cb = grid.cell_box(i, j, k);
                let (mut dark, mut lit) = (0, 0);
                for s in 0..125 {
                    let f = |n: usize| n as f32 / 4.0;
                    let p = cb.min
                        + (cb.max - cb.min).component_mul(&Vec3::new(
                            f(s % 5),
                            f((s / 5) % 5),
                            f(s / 25),
                        ));
                    if shadowed(&cam, &cube, &p) || cube.contains(&p) {
                        dark += 1;
                    } else {
                        lit += 1;
                    }
                }
                let occluded = belief.cell(idx) == Cell::Occluded;
                if lit == 0 {
                    wholly_shadowed += 1;
                    assert!(
                        occluded,
                        "cell ({i},{j},{k}) lies in the shadow but is not occluded"
                    );
                } else if dark == 0 {
                    assert!(
                        !occluded,
                        "cell ({i},{j},{k}) is in plain view but occluded"
                    );
                } else {
                    mixed += 1;
                }
            }
        }
    }
    let occ = belief.occluded_count();
    assert!(
        occ >= wholly_shadowed && occ <= wholly_shadowed + mixed,
        "{occ} outside [{wholly_shadowed}, {}]",
        wholly_shadowed + mixed
    );
    // By hand: seen at 45° with (nearly) parallel rays, the cube (x 0.153–0.253, y 0.057–0.157,
    // z 0–0.1) throws the prism below the plane z = 0.1 − (y − 0.157) behind it. Whole 2 cm
    // cells under that plane: in y-slice 0.16–0.18 the cells z < 0.06 (3), in 0.18–0.20 z < 0.04
    // (2), in 0.20–0.22 z < 0.02 (1): 6 per x-slice, in the 4 x-slices 0.16–0.24 the cube
    // spans whole: 24. Cells the shadow only clips are seen whole by some ray and stay free.
    assert_eq!(wholly_shadowed, 24);
    assert!(
        occ - wholly_shadowed <= 8,
        "{} partly shadowed cells left occluded",
        occ - wholly_shadowed
    );

    // Moving the box where it hides none of that reveals all of it: R_v = occluded, and a lone
    // object has d_eff = e_s, so R = e_s + β·R_v.
    let task = Singulation::default();
    let mut scratch: Box<Scratch<BIG, { 220 * 220 }>> = Box::new(Scratch::new());
    let mut scored: Vec<Scored> = Vec::new();
    evaluate_actions(
        &belief,
        &objects,
        &cam,
        &task,
        &PlannerConfig::default(),
        &mut scratch,
        |s| scored.push(*s),
    )
    .unwrap();
    let old = cam.rect_of(&objects.get(0).aabb());
    let clear: Vec<&Scored> = scored
        .iter()
        .filter(|s| {
            cam.rect_of(&s.action.target(&objects).aabb())
                .intersect(&old)
                .is_empty()
        })
        .collect();
    assert!(!clear.is_empty());
    for s in clear {
        assert_eq!(s.revealed, occ);
        assert!((s.reward - (task.e_s + task.beta * occ as f32)).abs() < 1e-3);
    }
    // And no action reveals more than there is.
    assert!(scored.iter().all(|s| s.revealed <= occ));
}

#[test]
fn effective_distance_of_objects_at_known_distances() {
    let task = Singulation::default();
    let sphere = |x: f32, r: f32| {
        Object::single(Primitive::new(
            Shape::Sphere { radius: r },
            Pose::translation(x, 0.1, r),
        ))
    };
    let bx = |x: f32| {
        Object::single(Primitive::new(
            Shape::Box {
                size: [0.04, 0.04, 0.04],
            },
            Pose::translation(x, 0.1, 0.02),
        ))
    };
    let set = |objs: &[Object]| {
        let mut s = ObjectSet::new();
        for o in objs {
            s.push(o.clone()).unwrap();
        }
        s
    };
    // Two spheres 3 cm apart: each sees the other at 0.03 → d_eff = 0.06.
    let two = set(&[sphere(0.1, 0.03), sphere(0.19, 0.03)]);
    assert!((task.effective_distance_of(&two) - 0.06).abs() < 1e-4);
    assert!(!task.singulated(&two));
    // Two boxes 7 cm apart: both capped at e_s → 0.1, singulated.
    let boxes = set(&[bx(0.1), bx(0.21)]);
    assert!((task.effective_distance_of(&boxes) - 0.1).abs() < 1e-5);
    assert!(task.singulated(&boxes));
    // Three in a row, 1 cm, 2 cm apart (sphere–box–sphere): 0.01 + 0.01 + 0.02.
    let row = set(&[sphere(0.05, 0.02), bx(0.1), sphere(0.16, 0.02)]);
    assert!((task.effective_distance_of(&row) - 0.04).abs() < 1e-4);
}

#[test]
fn predicted_distance_term_matches_closed_form_for_every_placement() {
    let (grid, cam) = small_world();
    let task = Singulation::default();
    let r = 0.03;
    let mut objects = ObjectSet::new();
    for x in [0.12f32, 0.2] {
        objects
            .push(Object::single(Primitive::new(
                Shape::Sphere { radius: r },
                Pose::translation(x, 0.15, r),
            )))
            .unwrap();
    }
    let (belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut n = 0;
    evaluate_actions(
        &belief,
        &objects,
        &cam,
        &task,
        &PlannerConfig::default(),
        &mut scratch,
        |s| {
            let moved = s.action.target(&objects);
            let other = objects.get(1 - s.action.object);
            let d =
                (moved.pose.translation.vector - other.pose.translation.vector).norm() - 2.0 * r;
            let want = 2.0 * d.min(task.e_s);
            let p = Prediction::direct(
                &belief,
                &objects,
                s.action.object,
                &moved,
                s.revealed,
                task.e_s,
            );
            assert!((task.effective_distance(&p) - want).abs() < 1e-4);
            assert!((s.reward - task.beta * s.revealed as f32 - want).abs() < 1e-3);
            n += 1;
        },
    )
    .unwrap();
    assert!(n > 50);
}

#[test]
fn free_cells_never_turn_occluded() {
    let (grid, cam) = small_world();
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for seed in 0..6 {
        let mut rng = Rng::new(seed);
        let mut objects = random_objects(&mut rng, 3, &grid);
        let (mut belief, _) = Belief::<CELLS>::init(grid, &cam, &objects).unwrap();
        for _ in 0..5 {
            let Some(a) = gpmp_core::plan::select::select_random(
                &belief,
                &objects,
                &PlannerConfig::default(),
                &mut scratch,
                &mut rng.0,
            )
            .unwrap() else {
                break;
            };
            let (next, after) = gpmp_core::plan::reference::predict(&belief, &objects, &cam, &a);
            for idx in 0..grid.cells() {
                if belief.cell(idx) == Cell::Free {
                    assert_ne!(next.cell(idx), Cell::Occluded);
                }
            }
            assert!(next.occluded_count() <= belief.occluded_count());
            belief = next;
            objects = after;
        }
    }
}
