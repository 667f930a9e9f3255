//! Property tests of the adapter's file formats against themselves: what it writes, it reads
//! back to the same — 16-bit depth PNGs value for value, camera_info YAML to the same
//! intrinsics, primitives JSON to the same primitives and inlier counts.

use gpmp_adapter::formats::{camera_info, depth_png, primitives_json};
use gpmp_core::belief::camera::Intrinsics;
use gpmp_core::geometry::math::Pose;
use gpmp_core::geometry::primitive::{Primitive, Shape};
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;

fn primitive() -> impl Strategy<Value = Primitive> {
    (
        prop_oneof![
            (0.005f32..0.5).prop_map(|radius| Shape::Sphere { radius }),
            (0.005f32..0.5, 0.005f32..0.8)
                .prop_map(|(radius, height)| Shape::Cylinder { radius, height }),
            prop::array::uniform3(0.005f32..0.8).prop_map(|size| Shape::Box { size }),
        ],
        prop::array::uniform3(-2.0f32..2.0),
        prop::array::uniform3(-3.2f32..3.2),
    )
        .prop_map(|(shape, t, r)| {
            Primitive::new(
                shape,
                Pose::from_parts(
                    Translation3::new(t[0], t[1], t[2]),
                    UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
                ),
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn a_depth_png_reads_back_value_for_value(
        (w, h, data) in (1u32..40, 1u32..30).prop_flat_map(|(w, h)| {
            (Just(w), Just(h), prop::collection::vec(any::<u16>(), (w * h) as usize))
        })
    ) {
        let dir = std::env::temp_dir().join(format!("gpmp-png-prop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{w}x{h}.png"));
        depth_png::write(&path, w, h, &data).unwrap();
        let back = depth_png::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        prop_assert_eq!((back.width, back.height), (w, h));
        prop_assert_eq!(back.data, data);
    }

    #[test]
    fn camera_info_yaml_reads_back_to_the_same_intrinsics(
        width in 1u16..4096,
        height in 1u16..4096,
        f in prop::array::uniform2(1.0f32..5000.0),
        c in prop::array::uniform2(-100.0f32..4000.0),
    ) {
        let k = Intrinsics { width, height, fx: f[0], fy: f[1], cx: c[0], cy: c[1] };
        let back = camera_info::parse(&camera_info::to_yaml(&k, "prop")).unwrap();
        prop_assert_eq!(back, k);
    }

    #[test]
    fn primitives_json_reads_back_to_the_same_primitives(
        prims in prop::collection::vec((primitive(), any::<u32>()), 0..8)
    ) {
        let back = primitives_json::from_json(&primitives_json::to_json(&prims)).unwrap();
        prop_assert_eq!(back.len(), prims.len());
        for ((a, n), (b, m)) in prims.iter().zip(&back) {
            prop_assert_eq!(n, m);
            prop_assert_eq!(a.shape, b.shape);
            let d = a.pose.translation.vector - b.pose.translation.vector;
            prop_assert!(d.norm() == 0.0, "{:?} → {:?}", a, b);
            prop_assert!(a.pose.rotation.angle_to(&b.pose.rotation) < 1e-5, "{:?} → {:?}", a, b);
        }
    }
}
