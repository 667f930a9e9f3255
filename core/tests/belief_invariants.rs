//! Property tests of the belief's bookkeeping under random sequences of what the planner and
//! the state update do to it: the occluded count always equals a recount of the labels, and
//! what only sees or places things (stamping, clearing, claiming, seeing through, observing)
//! never turns a free cell back into an occluded one.

use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::{primitive_label, Belief, FREE, OCCLUDED};
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::geometry::ray::Ray;
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;

const DIMS: [u16; 3] = [12, 12, 8];
const VOXEL: f32 = 0.05;
const CELLS: usize = 12 * 12 * 8;

fn object() -> impl Strategy<Value = Object> {
    (
        prop_oneof![
            (0.03f32..0.15).prop_map(|radius| Shape::Sphere { radius }),
            (0.03f32..0.12, 0.05f32..0.3)
                .prop_map(|(radius, height)| Shape::Cylinder { radius, height }),
            (0.03f32..0.3, 0.03f32..0.3, 0.03f32..0.3)
                .prop_map(|(x, y, z)| Shape::Box { size: [x, y, z] }),
        ],
        0.0f32..0.6,
        0.0f32..0.6,
        0.0f32..0.3,
        -3.2f32..3.2,
    )
        .prop_map(|(s, x, y, z, yaw)| {
            Object::single(Primitive::new(
                s,
                Pose::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                ),
            ))
        })
}

#[derive(Clone, Debug)]
enum Op {
    Stamp(usize),
    Clear(usize),
    UnknownAgain(usize),
    MarkUnseen(usize),
    Claim(usize, usize),
    MarkSeen(usize),
    RevealAlong([f32; 6], f32),
    UnknownBehind([f32; 6], f32, f32),
    Observe,
}

impl Op {
    /// Whether the operation may make a free cell occluded.
    fn may_hide(&self) -> bool {
        matches!(
            self,
            Op::UnknownAgain(_) | Op::MarkUnseen(_) | Op::UnknownBehind(..)
        )
    }
}

fn ray() -> impl Strategy<Value = [f32; 6]> {
    prop::array::uniform6(-1.0f32..1.0).prop_map(|mut r| {
        for v in &mut r[..3] {
            *v = 0.3 + 0.6 * *v;
        }
        r
    })
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (0usize..6).prop_map(Op::Stamp),
        (0usize..6).prop_map(Op::Clear),
        (0usize..6).prop_map(Op::UnknownAgain),
        (0usize..CELLS).prop_map(Op::MarkUnseen),
        (0usize..CELLS, 0usize..6).prop_map(|(c, o)| Op::Claim(c, o)),
        (0usize..CELLS).prop_map(Op::MarkSeen),
        (ray(), 0.0f32..1.5).prop_map(|(r, t)| Op::RevealAlong(r, t)),
        (ray(), 0.0f32..1.5, 0.0f32..0.3).prop_map(|(r, t, d)| Op::UnknownBehind(r, t, d)),
        Just(Op::Observe),
    ]
}

fn as_ray(r: &[f32; 6]) -> Option<Ray> {
    let dir = Vec3::new(r[3], r[4], r[5]);
    (dir.norm() > 1e-3).then(|| Ray::new(Point3::new(r[0], r[1], r[2]), dir))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn occluded_count_is_a_recount_and_only_hiding_steps_hide(
        objects in prop::collection::vec(object(), 1..6),
        ops in prop::collection::vec(op(), 1..40),
    ) {
        let grid = GridSpec::new(Point3::origin(), DIMS, VOXEL).unwrap();
        let mut set = ObjectSet::new();
        for o in &objects {
            set.push(o.clone()).unwrap();
        }
        let camera = Camera::new(
            Intrinsics { width: 24, height: 18, fx: 20.0, fy: 20.0, cx: 11.5, cy: 8.5 },
            Pose::from_parts(
                Translation3::new(0.3, -0.6, 0.7),
                UnitQuaternion::face_towards(&Vec3::new(0.0, 0.9, -0.6), &Vec3::new(0.0, 0.0, -1.0)),
            ),
        )
        .unwrap();
        let mut b = Belief::<CELLS>::unseen(grid).unwrap();
        for op in &ops {
            let before: Vec<u8> = b.labels().to_vec();
            let k = |i: usize| i % set.len();
            match op {
                Op::Stamp(i) => b.stamp(k(*i), set.get(k(*i))),
                Op::Clear(i) => b.clear(k(*i), set.get(k(*i))),
                Op::UnknownAgain(i) => b.unknown_again(k(*i), set.get(k(*i))),
                Op::MarkUnseen(c) => {
                    b.mark_unseen(*c);
                }
                Op::Claim(c, o) => {
                    b.claim(*c, primitive_label(k(*o), 0).unwrap());
                }
                Op::MarkSeen(c) => {
                    b.mark_seen(*c);
                }
                Op::RevealAlong(r, t) => {
                    if let Some(r) = as_ray(r) {
                        b.reveal_along(&r, *t);
                    }
                }
                Op::UnknownBehind(r, t, d) => {
                    if let Some(r) = as_ray(r) {
                        b.unknown_behind(&r, *t, *d);
                    }
                }
                Op::Observe => {
                    b.observe(&camera, &set);
                }
            }
            let recount = b.labels()[..grid.cells()].iter().filter(|&&l| l == OCCLUDED).count();
            prop_assert_eq!(recount as u32, b.occluded_count(), "after {:?}", op);
            if !op.may_hide() {
                for (c, (&was, &now)) in before.iter().zip(b.labels()).enumerate() {
                    prop_assert!(
                        !(was == FREE && now == OCCLUDED),
                        "{:?} made free cell {} occluded", op, c
                    );
                }
            }
        }
    }
}
