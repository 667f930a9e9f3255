//! Real Kinect frames of real tables (the mOSD learn set, organized PCD with per-pixel object
//! labels, in `../shared/data/mosd-learn`): read, given their camera from the points alone,
//! segmented and turned into a belief. A few frames, one per category of the set; `gpmp-hil
//! osd-report` measures all 45.

use gpmp_adapter::cmd::segment::{load, support_pose, FrameSource};
use gpmp_adapter::formats::pcd;
use gpmp_core::geometry::math::Point3;
use gpmp_hil::studies::osd_report::{object_of_label, score_frame};
use std::path::PathBuf;

fn frame(n: u32) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/mosd-learn")
        .join(format!("learn{n}.pcd"));
    assert!(
        p.exists(),
        "{}: the mOSD learn set is not there",
        p.display()
    );
    p
}

/// One frame of each category: boxes, stacked boxes, occluded objects, cylindric objects.
const FRAMES: [u32; 4] = [0, 20, 30, 40];

/// The set's points reproduce exactly with fx = fy = 525, cx = 319.5, cy = 239.5 (its
/// `SOURCE.md`); the world of the supporting plane puts the table's labelled points at z = 0
/// and the camera above it.
#[test]
fn the_clouds_give_back_the_kinects_intrinsics_and_the_table_at_z_zero() {
    for n in FRAMES {
        let c = pcd::read(&frame(n)).unwrap();
        assert_eq!((c.width, c.height), (640, 480));
        let k = c.intrinsics().unwrap();
        for (got, want) in [(k.fx, 525.0), (k.fy, 525.0), (k.cx, 319.5), (k.cy, 239.5)] {
            assert!((got - want).abs() < 0.01, "learn{n}: {k:?}");
        }
        let pose = support_pose(&c.depth_mm(), k, 1).unwrap();
        assert!(pose.translation.vector.z > 0.3, "learn{n}: {pose:?}");
        let labels = c.labels.as_ref().unwrap();
        let mut z: Vec<f32> = (0..c.points.len())
            .filter(|&i| c.has_return(i) && (1..10).contains(&labels[i]))
            .map(|i| {
                let [x, y, zz] = c.points[i];
                (pose * Point3::new(x, y, zz)).z.abs()
            })
            .collect();
        z.sort_by(f32::total_cmp);
        let (median, p95) = (z[z.len() / 2], z[z.len() * 95 / 100]);
        assert!(
            median < 0.003 && p95 < 0.01,
            "learn{n}: table |z| median {median}, p95 {p95}"
        );
        // Every labelled object stands on it.
        let below = (0..c.points.len())
            .filter(|&i| c.has_return(i) && object_of_label(labels[i]).is_some())
            .filter(|&i| {
                let [x, y, zz] = c.points[i];
                (pose * Point3::new(x, y, zz)).z < -0.01
            })
            .count();
        assert_eq!(below, 0, "learn{n}: object points under the table");
    }
}

/// The cloud as `gpmp segment --cloud F --camera-pose auto` loads it: the depth image is the
/// points' z in millimetres, the camera the recovered one at the plane's pose.
#[test]
fn a_cloud_loads_as_a_depth_frame_with_its_camera() {
    let path = frame(0);
    let c = pcd::read(&path).unwrap();
    let (depth, cam) = load(
        &FrameSource::Cloud {
            cloud: &path,
            camera_info: None,
        },
        "auto",
        1,
    )
    .unwrap();
    assert_eq!(depth, c.depth_mm());
    let i = (0..depth.len()).find(|&i| depth[i] != 0).unwrap();
    let [x, y, z] = c.points[i];
    let seen = cam.point_at(i % 640, i / 640, depth[i] as f32 / 1000.0);
    let there = cam.pose * Point3::new(x, y, z);
    assert!((seen - there).norm() < 0.001, "{seen} vs {there}");
}

/// Upright boxes on a real table: each labelled box found, its pixels mostly its fit's, and
/// no labelled point in a cell the belief calls free (a return's cell belongs to the fit that
/// explains it, or is unknown), not even those of an object's foot within the table's
/// clearance.
#[test]
fn boxes_on_a_real_table_are_found_and_their_points_are_never_free_space() {
    for n in [0, 13] {
        let f = score_frame(n, &pcd::read(&frame(n)).unwrap(), 1).unwrap();
        assert!(!f.scores.is_empty(), "learn{n}");
        for s in &f.scores {
            assert!(s.found, "learn{n}: {s:?}");
            assert!(
                s.hits as f64 >= 0.85 * s.pixels as f64
                    && s.hits as f64 >= 0.85 * s.rendered as f64,
                "learn{n}: {s:?}"
            );
        }
        assert_eq!(f.unsafe_points, 0, "learn{n}");
    }
    // On every category's frame, and inside bowls no fit explains (learn37: their floors lie
    // within the table's noise of it), no labelled point is free space.
    for n in FRAMES.into_iter().chain([37]) {
        let f = score_frame(n, &pcd::read(&frame(n)).unwrap(), 1).unwrap();
        assert_eq!(f.unsafe_points, 0, "learn{n}");
    }
}

/// Upright cans and mugs on a real table (learn40, learn44): every labelled object whose points
/// lie on a vertical circle (least squares, computed here from the labels) is fitted as an
/// upright cylinder with its radius within 1 cm and its axis within 2 cm of that circle's.
#[test]
fn upright_cylinders_on_a_real_table_match_the_circle_of_their_points() {
    use gpmp_hil::studies::osd_report::circle_fit;
    // The circle fit itself: points of a half circle give its centre and radius back.
    let half: Vec<[f64; 2]> = (0..50)
        .map(|i| {
            let a = std::f64::consts::PI * i as f64 / 49.0;
            [0.3 + 0.04 * a.cos(), -0.1 + 0.04 * a.sin()]
        })
        .collect();
    let (c, r) = circle_fit(&half).unwrap();
    assert!((c[0] - 0.3).abs() < 1e-9 && (c[1] + 0.1).abs() < 1e-9 && (r - 0.04).abs() < 1e-9);
    let mut seen = 0;
    for n in [40, 44] {
        let f = score_frame(n, &pcd::read(&frame(n)).unwrap(), 1).unwrap();
        for c in &f.cylinders {
            let (dr, dc) = c
                .fitted
                .unwrap_or_else(|| panic!("learn{n}: {c:?} not fitted"));
            assert!(dr <= 0.01 && dc <= 0.02, "learn{n}: {c:?}");
            seen += 1;
        }
    }
    assert!(seen >= 3, "{seen} upright cylinders");
}

/// Bowls on a real table (learn36: three, none of them a cylinder, a sphere or a box): each
/// found as the upright cylinder that holds it, one object per bowl, and none of their points
/// free space.
#[test]
fn bowls_on_a_real_table_are_found_as_the_cylinders_that_hold_them() {
    let f = score_frame(36, &pcd::read(&frame(36)).unwrap(), 1).unwrap();
    assert_eq!(f.scores.len(), 3, "{:?}", f.scores);
    for s in &f.scores {
        assert!(s.found, "{s:?}");
        assert!(s.hits as f64 >= 0.8 * s.pixels as f64, "{s:?}");
    }
    assert_eq!(f.objects, 3, "{} objects", f.objects);
    assert_eq!(f.unsafe_points, 0);
    // Four round containers (learn39): the inside of each, past the depth edge at its
    // rim, is its own fit's, not an object of its own.
    let f = score_frame(39, &pcd::read(&frame(39)).unwrap(), 1).unwrap();
    assert!(f.scores.iter().all(|s| s.found), "{:?}", f.scores);
    assert_eq!(f.objects, f.scores.len(), "{} objects", f.objects);
}
