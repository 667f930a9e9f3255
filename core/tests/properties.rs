//! Property tests of the geometry the rewards rest on.

use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::{Pose, Vec3};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;

fn shape() -> impl Strategy<Value = Shape> {
    prop_oneof![
        (0.01f32..0.2).prop_map(|radius| Shape::Sphere { radius }),
        (0.01f32..0.15, 0.02f32..0.3)
            .prop_map(|(radius, height)| Shape::Cylinder { radius, height }),
        (0.01f32..0.3, 0.01f32..0.3, 0.01f32..0.3)
            .prop_map(|(x, y, z)| Shape::Box { size: [x, y, z] }),
    ]
}

fn primitive() -> impl Strategy<Value = Primitive> {
    (
        shape(),
        -0.5f32..0.5,
        -0.5f32..0.5,
        -0.5f32..0.5,
        -3.2f32..3.2,
        -1.6f32..1.6,
        -3.2f32..3.2,
    )
        .prop_map(|(s, x, y, z, r, p, w)| {
            Primitive::new(
                s,
                Pose::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_euler_angles(r, p, w),
                ),
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// GJK's distance is symmetric, never below the bounding-ball bound, never above the
    /// distance of any two points of the shapes, and 0 when a point of one lies in the other.
    #[test]
    fn gjk_distance_is_bounded_by_sampled_points(a in primitive(), b in primitive(), dirs in prop::collection::vec((-1f32..1.0, -1f32..1.0, -1f32..1.0), 16)) {
        let d = gjk_distance(&a, &b);
        let back = gjk_distance(&b, &a);
        prop_assert!(d >= 0.0);
        prop_assert!((d - back).abs() <= 1e-3 * (1.0 + d), "asymmetric: {d} vs {back}");
        let (ca, ra) = a.bounding_ball();
        let (cb, rb) = b.bounding_ball();
        prop_assert!(d >= (ca - cb).norm() - ra - rb - 1e-4);
        for (x, y, z) in dirs {
            let v = Vec3::new(x, y, z);
            if v.norm() < 1e-3 {
                continue;
            }
            let pa = a.support(&v);
            let pb = b.support(&-v);
            // Two points of the shapes are at least the distance apart.
            prop_assert!(d <= (pa - pb).norm() + 1e-4, "{d} above a pair of points {}", (pa - pb).norm());
            if b.shape.offset(-1e-4).contains_local(&b.pose.inverse_transform_point(&pa)) {
                prop_assert!(d <= 1e-4, "a point of A inside B but d = {d}");
            }
        }
    }

    /// Translating both shapes together leaves their distance alone.
    #[test]
    fn gjk_distance_is_translation_invariant(a in primitive(), b in primitive(), t in (-2f32..2.0, -2f32..2.0, -2f32..2.0)) {
        let t = Vec3::new(t.0, t.1, t.2);
        let d0 = gjk_distance(&a, &b);
        let d1 = gjk_distance(&a.translated(&t), &b.translated(&t));
        prop_assert!((d0 - d1).abs() <= 1e-3 * (1.0 + d0));
    }
}
