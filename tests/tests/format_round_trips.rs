//! Property tests of the adapter's file formats against themselves: what it writes, it reads
//! back to the same — 16-bit depth PNGs value for value, camera_info YAML to the same
//! intrinsics, primitives JSON to the same primitives and inlier counts — and against another
//! writer: organized PCD clouds that `pcd-rs` writes in each encoding, point for point.

use gpmp_adapter::formats::{camera_info, depth_png, pcd, primitives_json};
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

/// An organized cloud: width, height, points (some without a return: NaN), and labels or
/// none.
type Cloud = (u16, u16, Vec<[f32; 3]>, Option<Vec<u32>>);

fn cloud() -> impl Strategy<Value = Cloud> {
    (1u16..24, 2u16..16, any::<bool>()).prop_flat_map(|(w, h, labelled)| {
        let n = w as usize * h as usize;
        let point = prop_oneof![
            1 => Just([f32::NAN; 3]),
            4 => prop::array::uniform3(-5.0f32..5.0),
            1 => prop::array::uniform3(any::<f32>().prop_filter("a number", |x| x.is_finite())),
        ];
        let labels = if labelled {
            prop::collection::vec(any::<u32>(), n)
                .prop_map(Some)
                .boxed()
        } else {
            Just(None).boxed()
        };
        (Just(w), Just(h), prop::collection::vec(point, n), labels)
    })
}

/// `cloud` as `pcd-rs` writes it in `kind`, with an `rgba` field the reader ignores.
fn pcd_bytes(c: &Cloud, kind: pcd_rs::DataKind) -> Vec<u8> {
    use pcd_rs::{DynRecord, Field, ValueKind};
    let (w, h, points, labels) = c;
    let mut schema = vec![
        ("x", ValueKind::F32, 1),
        ("y", ValueKind::F32, 1),
        ("z", ValueKind::F32, 1),
    ];
    schema.push(("rgba", ValueKind::U32, 1));
    if labels.is_some() {
        schema.push(("label", ValueKind::U32, 1));
    }
    let mut out = Vec::new();
    let mut writer = pcd_rs::WriterInit {
        width: *w as u64,
        height: *h as u64,
        viewpoint: Default::default(),
        data_kind: kind,
        schema: Some(schema.into_iter().collect()),
        version: None,
    }
    .build_from_writer(std::io::Cursor::new(&mut out))
    .unwrap();
    for (i, p) in points.iter().enumerate() {
        let mut rec = vec![
            Field::F32(vec![p[0]]),
            Field::F32(vec![p[1]]),
            Field::F32(vec![p[2]]),
            Field::U32(vec![0x00ff_8040 ^ i as u32]),
        ];
        if let Some(l) = labels {
            rec.push(Field::U32(vec![l[i]]));
        }
        writer.push(&DynRecord(rec)).unwrap();
    }
    writer.finish().unwrap();
    out
}

fn same_bits(a: &[[f32; 3]], b: &[[f32; 3]]) -> bool {
    a.len() == b.len()
        && a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The depth frame header in memory is the documented wire layout (a driver in another
    /// language writes it from that table): each field little-endian at its offset, 48 bytes.
    #[test]
    fn the_depth_frame_header_is_its_documented_layout(
        ids in prop::array::uniform2(any::<u64>()),
        words in prop::array::uniform3(any::<u32>()),
        floats in prop::array::uniform5(any::<f32>()),
    ) {
        use gpmp_adapter::io::frame_ipc::DepthFrameHeader;
        let h = DepthFrameHeader {
            frame_id: ids[0],
            stamp_ns: ids[1],
            layout_version: words[0],
            width: words[1],
            height: words[2],
            depth_scale: floats[0],
            fx: floats[1],
            fy: floats[2],
            cx: floats[3],
            cy: floats[4],
        };
        let mut wire = [0u8; 48];
        wire[0..8].copy_from_slice(&h.frame_id.to_le_bytes());
        wire[8..16].copy_from_slice(&h.stamp_ns.to_le_bytes());
        for (k, w) in words.iter().enumerate() {
            wire[16 + 4 * k..20 + 4 * k].copy_from_slice(&w.to_le_bytes());
        }
        for (k, f) in floats.iter().enumerate() {
            wire[28 + 4 * k..32 + 4 * k].copy_from_slice(&f.to_le_bytes());
        }
        prop_assert_eq!(std::mem::size_of::<DepthFrameHeader>(), 48);
        // SAFETY: the header is `repr(C)` of integers and floats whose sizes sum to its 48
        // bytes (asserted): no padding, every byte initialised.
        let bytes: &[u8] = unsafe {
            std::slice::from_raw_parts((&h as *const DepthFrameHeader).cast::<u8>(), 48)
        };
        prop_assert_eq!(bytes, &wire[..]);
    }

    #[test]
    fn an_organized_pcd_cloud_reads_back_point_for_point_in_every_encoding(c in cloud()) {
        use pcd_rs::DataKind;
        for kind in [DataKind::Ascii, DataKind::Binary, DataKind::BinaryCompressed] {
            let back = pcd::parse(&pcd_bytes(&c, kind)).unwrap();
            prop_assert_eq!((back.width, back.height), (c.0, c.1), "{:?}", kind);
            prop_assert!(same_bits(&back.points, &c.2), "{:?}", kind);
            prop_assert_eq!(&back.labels, &c.3, "{:?}", kind);
        }
    }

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

/// `robot.toml` written back by serde reads again to the same file and the same checked setup
/// (every section, the defaults it leaves out included).
#[test]
fn robot_toml_written_back_reads_to_the_same_setup() {
    use gpmp_adapter::formats::config::{RobotConfig, Setup};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapter/robot.toml");
    let dir = path.parent().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let file: RobotConfig = toml::from_str(&text).unwrap();
    let written = toml::to_string(&file).unwrap();
    let again: RobotConfig = toml::from_str(&written).unwrap();
    assert_eq!(format!("{again:?}"), format!("{file:?}"));
    let (a, b) = (
        Setup::check(file, dir).unwrap(),
        Setup::check(again, dir).unwrap(),
    );
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    // The comparison sees a value: one changed in what was written changes the setup.
    let wider = written.replacen("separation = 0.05", "separation = 0.06", 1);
    assert_ne!(wider, written, "{written}");
    let c = Setup::check(toml::from_str(&wider).unwrap(), dir).unwrap();
    assert_ne!(format!("{c:?}"), format!("{a:?}"));
}
