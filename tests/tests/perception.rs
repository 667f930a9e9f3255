//! Perception across crates: hil's simulated camera, core's segmentation and belief, the
//! adapter's tools.

use gpmp_adapter::cmd::segment::Buffers;
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::belief::Cell;
use gpmp_core::capacity::CELLS;
use gpmp_core::geometry::math::{Point3, Vec3};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::{belief_from_depth, belief_from_depth_reference};
use gpmp_core::perception::segment::SegmentConfig;
use gpmp_core::perception::PerceptionError;
use gpmp_hil::studies::perception_report::{kind_of, match_fits};
use gpmp_hil::world::render::{full_camera, render, Frame};
use gpmp_hil::world::tabletop::{random_scene, Size};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A noisy frame of `truth` in `scene`, from the study's camera.
fn noisy_frame(
    scene: &gpmp_hil::world::scene::Scene,
    truth: &gpmp_core::geometry::object::ObjectSet,
    rng: &mut ChaCha8Rng,
) -> Frame {
    render(
        scene,
        truth,
        &full_camera(scene),
        Some(rng),
        &SensorModel::default(),
    )
}

/// `frame`'s depth in metres, with no self-filtered pixels.
fn depth_of(frame: &Frame) -> DepthFrame<'_> {
    DepthFrame {
        depth: &frame.depth,
        camera: frame.camera,
        scale: 0.001,
        free_to: &[],
    }
}

/// On ideal frames every visible object comes out with its type, within a centimetre.
#[test]
fn noise_free_frames_give_every_visible_object_its_type() {
    let mut bufs = Buffers::new(640, 480);
    let mut seen = 0;
    for (size, n, index) in [
        (Size::Large, 6, 0),
        (Size::Large, 4, 1),
        (Size::Small, 5, 2),
    ] {
        let scene = random_scene(size, n, index, 1).unwrap();
        let truth = scene.object_set();
        let frame = render(
            &scene,
            &truth,
            &full_camera(&scene),
            None,
            &SensorModel::default(),
        );
        let df = DepthFrame {
            depth: &frame.depth,
            camera: frame.camera,
            scale: 0.001,
            free_to: &[],
        };
        let (fits, rep) = bufs
            .segment(
                &df,
                &SegmentConfig::default(),
                &mut ChaCha8Rng::seed_from_u64(3),
            )
            .unwrap();
        assert!(rep.table.is_some());
        for m in match_fits(&frame, &truth, &fits, &bufs.segment_of) {
            if m.visible < 1000 {
                continue;
            }
            let want = kind_of(&scene.objects[m.object].primitive.shape);
            assert_eq!(
                m.kind,
                Some(want),
                "{:?} N={n} scene {index}: {}",
                size,
                scene.objects[m.object].name
            );
            assert!(
                m.centre_error.unwrap() < 0.01,
                "centre off by {:?}",
                m.centre_error
            );
            seen += 1;
        }
    }
    assert!(seen >= 10);
}

/// Keeping bounds from one pass of Algorithm 2 to the next finds what bounding every
/// hypothesis afresh finds: on noisy frames of random scenes, the visible objects either
/// fits with the right type, within a centimetre, are as many within one per frame.
#[test]
fn kept_bounds_find_what_bounding_every_hypothesis_afresh_finds() {
    let mut bufs = Buffers::new(640, 480);
    let afresh = SegmentConfig {
        keep_bounds: false,
        ..SegmentConfig::default()
    };
    let (mut visible, mut right) = (0, [0, 0]);
    for index in 0..8 {
        let size = if index % 2 == 0 {
            Size::Large
        } else {
            Size::Small
        };
        let scene = random_scene(size, 4 + index % 3, index, 2).unwrap();
        let truth = scene.object_set();
        let frame = noisy_frame(&scene, &truth, &mut ChaCha8Rng::seed_from_u64(index as u64));
        let mut per_frame = [0, 0];
        for (k, cfg) in [SegmentConfig::default(), afresh].iter().enumerate() {
            let (fits, _) = bufs
                .segment(&depth_of(&frame), cfg, &mut ChaCha8Rng::seed_from_u64(5))
                .unwrap();
            for m in match_fits(&frame, &truth, &fits, &bufs.segment_of) {
                if m.visible < 1000 {
                    continue;
                }
                visible += usize::from(k == 0);
                let want = kind_of(&scene.objects[m.object].primitive.shape);
                if m.kind == Some(want) && m.centre_error.is_some_and(|e| e < 0.01) {
                    per_frame[k] += 1;
                }
            }
        }
        assert!(
            per_frame[0] + 1 >= per_frame[1],
            "{size:?} scene {index}: kept {} afresh {}",
            per_frame[0],
            per_frame[1]
        );
        right[0] += per_frame[0];
        right[1] += per_frame[1];
    }
    assert!(visible >= 20, "{visible}");
    assert!(10 * right[0] >= 9 * visible, "kept {right:?} of {visible}");
}

/// The cell-by-cell belief equals the ray-by-ray one on noisy frames of random scenes.
#[test]
fn fast_belief_from_depth_equals_the_ray_by_ray_one() {
    let mut bufs = Buffers::new(640, 480);
    for index in 0..4 {
        let scene = random_scene(
            if index % 2 == 0 {
                Size::Large
            } else {
                Size::Small
            },
            4 + index % 3,
            index,
            9,
        )
        .unwrap();
        let truth = scene.object_set();
        let mut rng = ChaCha8Rng::seed_from_u64(index as u64);
        let frame = noisy_frame(&scene, &truth, &mut rng);
        let df = depth_of(&frame);
        let (fits, _) = bufs
            .segment(&df, &SegmentConfig::default(), &mut rng)
            .unwrap();
        let fast = belief_from_depth::<CELLS>(&df, &bufs.mask, scene.grid, &fits).unwrap();
        let slow =
            belief_from_depth_reference::<CELLS>(&df, bufs.points(), &bufs.mask, scene.grid, &fits)
                .unwrap();
        let differ = (0..scene.grid.cells())
            .filter(|&c| fast.cell(c) != slow.cell(c))
            .count();
        // Only a ray that grazes a cell face can be judged differently by the two roundings.
        assert!(
            differ * 2000 <= scene.grid.cells(),
            "scene {index}: {differ} of {} cells differ",
            scene.grid.cells()
        );
        assert!(fast.occluded_count() > 0 && fast.occluded_count() < scene.grid.cells() as u32);
        // An object that no primitive fits is never free space: its cells stay occluded.
        for (o, obj) in truth.iter().enumerate() {
            let p = obj.primitive(0);
            let bb = scene.grid.cell_range(&p.aabb());
            for k in bb[2].0..bb[2].1 {
                for j in bb[1].0..bb[1].1 {
                    for i in bb[0].0..bb[0].1 {
                        let c = scene.grid.center(i, j, k);
                        if p.shape
                            .offset(-0.015)
                            .contains_local(&p.pose.inverse_transform_point(&c))
                        {
                            assert_ne!(
                                fast.cell(scene.grid.index(i, j, k)),
                                Cell::Free,
                                "object {o} cell taken for free space"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// A return is a surface: no cell holding one that is not the table's is free, however low,
/// whatever rays crossed it beside it — a fit that explains the return holds the cell, else it
/// is unseen — with the frame's fits and with no fit at all (every return unexplained). Both
/// builders, noisy frames.
#[test]
fn no_return_lies_in_a_free_cell() {
    use gpmp_core::perception::plane::TABLE;
    use gpmp_core::perception::unexplained::{Explainer, SURFACE_TOLERANCE};
    let mut low = 0;
    let mut bufs = Buffers::new(640, 480);
    let (mut checked, mut explained) = (0, 0);
    for index in 0..3 {
        let scene = random_scene(Size::Large, 6, index, 1).unwrap();
        let truth = scene.object_set();
        let mut rng = ChaCha8Rng::seed_from_u64(20 + index as u64);
        let frame = noisy_frame(&scene, &truth, &mut rng);
        let df = depth_of(&frame);
        let (fits, _) = bufs
            .segment(&df, &SegmentConfig::default(), &mut rng)
            .unwrap();
        let grid = scene.grid;
        for fits in [&fits[..], &[]] {
            let known = Explainer::new(fits.iter().map(|f| f.primitive), SURFACE_TOLERANCE);
            let fast = belief_from_depth::<CELLS>(&df, &bufs.mask, grid, fits).unwrap();
            let slow =
                belief_from_depth_reference::<CELLS>(&df, bufs.points(), &bufs.mask, grid, fits)
                    .unwrap();
            for b in [&fast, &slow] {
                let w = df.camera.intrinsics.width as usize;
                for i in 0..df.camera.pixels() {
                    let z = df.z(i);
                    if z <= 0.0 || bufs.mask[i] == TABLE {
                        continue;
                    }
                    let p = df.camera.point_at(i % w, i / w, z);
                    low += usize::from(p.z <= grid.origin().z + SURFACE_TOLERANCE);
                    let Some(c) = grid.cell_of(&p) else { continue };
                    let by_fit = known.explains(&p);
                    assert_ne!(
                        b.cell(c),
                        Cell::Free,
                        "scene {index}: pixel {i}'s return at {p:?} (explained: {by_fit})"
                    );
                    checked += 1;
                    explained += usize::from(by_fit);
                }
            }
        }
    }
    assert!(
        checked > 10_000 && explained > 5_000 && low > 100,
        "{checked} {explained} {low}"
    );
}

#[test]
fn bad_frames_get_errors_or_empty_results() {
    let scene = random_scene(Size::Large, 4, 0, 1).unwrap();
    let cam = full_camera(&scene);
    let mut bufs = Buffers::new(640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cfg = SegmentConfig::default();
    // Wrong size.
    let short = vec![1000u16; 100];
    let e = bufs
        .segment(
            &DepthFrame {
                depth: &short,
                camera: cam,
                scale: 0.001,
                free_to: &[],
            },
            &cfg,
            &mut rng,
        )
        .unwrap_err();
    assert_eq!(
        e,
        PerceptionError::WrongSize {
            expected: 640 * 480,
            got: 100
        }
    );
    // All zero: no table, nothing fitted.
    let zero = vec![0u16; 640 * 480];
    let (fits, rep) = bufs
        .segment(
            &DepthFrame {
                depth: &zero,
                camera: cam,
                scale: 0.001,
                free_to: &[],
            },
            &cfg,
            &mut rng,
        )
        .unwrap();
    assert!(fits.is_empty() && rep.table.is_none());
    // NaN intrinsics, nonsense scale.
    let mut k: Intrinsics = cam.intrinsics;
    k.fx = f32::NAN;
    let bad = Camera {
        intrinsics: k,
        pose: cam.pose,
    };
    assert!(matches!(
        bufs.segment(
            &DepthFrame {
                depth: &zero,
                camera: bad,
                scale: 0.001,
                free_to: &[],
            },
            &cfg,
            &mut rng
        ),
        Err(PerceptionError::Camera(_))
    ));
    assert_eq!(
        bufs.segment(
            &DepthFrame {
                depth: &zero,
                camera: cam,
                scale: -1.0,
                free_to: &[],
            },
            &cfg,
            &mut rng
        )
        .unwrap_err(),
        PerceptionError::BadScale
    );
    // A camera that looks away from the table (at the ceiling): a frame, but no table in it.
    let up = Camera {
        intrinsics: cam.intrinsics,
        pose: Camera::look_at(
            Point3::new(0.5, -0.9, 0.8),
            Point3::new(0.5, -0.9, 3.0),
            Vec3::y(),
        )
        .unwrap(),
    };
    let truth = scene.object_set();
    let frame = render(&scene, &truth, &up, Some(&mut rng), &SensorModel::default());
    let (fits, rep) = bufs
        .segment(
            &DepthFrame {
                depth: &frame.depth,
                camera: up,
                scale: 0.001,
                free_to: &[],
            },
            &cfg,
            &mut rng,
        )
        .unwrap();
    assert!(fits.is_empty() && rep.table.is_none());
    // A frame of random garbage ends, with whatever it finds, in bounded time.
    let noise: Vec<u16> = (0..640 * 480)
        .map(|i| ((i as u64 * 2654435761) % 4000) as u16)
        .collect();
    let _ = bufs
        .segment(
            &DepthFrame {
                depth: &noise,
                camera: cam,
                scale: 0.001,
                free_to: &[],
            },
            &cfg,
            &mut rng,
        )
        .unwrap();
}

/// `gpmp segment` and `gpmp belief` chain with `gpmp-hil render`, and refuse bad input files
/// with a message, not a panic.
#[test]
fn the_tools_chain_and_refuse_bad_files() {
    let dir = std::env::temp_dir().join(format!("gpmp-tools-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scene = random_scene(Size::Small, 4, 0, 1).unwrap();
    let truth = scene.object_set();
    let cam = full_camera(&scene);
    let frame = render(
        &scene,
        &truth,
        &cam,
        Some(&mut ChaCha8Rng::seed_from_u64(2)),
        &SensorModel::default(),
    );
    std::fs::create_dir_all(&dir).unwrap();
    gpmp_adapter::formats::depth_png::write(&dir.join("depth.png"), 640, 480, &frame.depth)
        .unwrap();
    std::fs::write(
        dir.join("camera_info.yaml"),
        gpmp_adapter::formats::camera_info::to_yaml(&cam.intrinsics, "t"),
    )
    .unwrap();
    let pose = gpmp_adapter::formats::pose::format(&cam.pose);
    let (depth, cam2) = gpmp_adapter::cmd::segment::load_frame(
        &dir.join("depth.png"),
        &dir.join("camera_info.yaml"),
        &pose,
    )
    .unwrap();
    assert_eq!(depth, frame.depth);
    assert!((cam2.position() - cam.position()).norm() < 1e-5);
    // A 320 × 240 camera_info for a 640 × 480 image.
    let mut small = cam.intrinsics;
    small.width = 320;
    small.height = 240;
    std::fs::write(
        dir.join("small.yaml"),
        gpmp_adapter::formats::camera_info::to_yaml(&small, "t"),
    )
    .unwrap();
    let e = gpmp_adapter::cmd::segment::load_frame(
        &dir.join("depth.png"),
        &dir.join("small.yaml"),
        &pose,
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("640 × 480"));
    assert!(gpmp_adapter::formats::pose::parse("1,2,3").is_err());
    assert!(gpmp_adapter::formats::pose::parse("0,0,0,0,0,0,2").is_err());
    assert!(gpmp_adapter::cmd::segment::parse_grid("0,0,0,1,0.5,0.5,0").is_err());
    assert!(gpmp_adapter::cmd::segment::parse_grid("0,0,0,10,10,10,0.01").is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Segmentation restricted to a region (Algorithm 3 on ΔP): the whole frame gives what plain
/// segmentation gives, no region gives nothing, and one object's pixels give that object alone.
#[test]
fn segmentation_keeps_to_its_region() {
    use gpmp_core::perception::change::MOVED;
    let mut bufs = Buffers::new(640, 480);
    let scene = random_scene(Size::Large, 6, 0, 1).unwrap();
    let truth = scene.object_set();
    let frame = render(
        &scene,
        &truth,
        &full_camera(&scene),
        None,
        &SensorModel::default(),
    );
    let df = DepthFrame {
        depth: &frame.depth,
        camera: frame.camera,
        scale: 0.001,
        free_to: &[],
    };
    let cfg = SegmentConfig::default();
    let rng = || ChaCha8Rng::seed_from_u64(3);
    let (plain, _) = bufs.segment(&df, &cfg, &mut rng()).unwrap();
    let all = vec![MOVED; frame.depth.len()];
    let (whole, _) = bufs
        .segment_region(&df, &cfg, &mut rng(), Some(&all))
        .unwrap();
    assert_eq!(plain, whole);
    let none = vec![0u8; frame.depth.len()];
    let (empty, rep) = bufs
        .segment_region(&df, &cfg, &mut rng(), Some(&none))
        .unwrap();
    assert!(empty.is_empty() && rep.table.is_some());
    // The most visible object's pixels alone.
    let visible = |o: u8| frame.truth.iter().filter(|&&t| t == o).count();
    let o = (0..truth.len() as u8).max_by_key(|&o| visible(o)).unwrap();
    let only: Vec<u8> = frame.truth.iter().map(|&t| u8::from(t == o)).collect();
    let (one, _) = bufs
        .segment_region(&df, &cfg, &mut rng(), Some(&only))
        .unwrap();
    assert_eq!(one.len(), 1, "{one:?}");
    assert_eq!(
        kind_of(&one[0].primitive.shape),
        kind_of(&scene.objects[o as usize].primitive.shape)
    );
    let c = one[0].primitive.pose.translation.vector;
    let t = scene.objects[o as usize].primitive.pose.translation.vector;
    assert!((c - t).norm() < 0.01, "{c:?} vs {t:?}");
    // A region of the wrong size is an error.
    assert!(bufs
        .segment_region(&df, &cfg, &mut rng(), Some(&only[..10]))
        .is_err());
}

/// A box resting on a wider box comes out standing on that box's top, not reaching down to
/// the table through it: centred on it (taken down to the table it would hide inside the box
/// below, where no ray contradicts it), overhanging it towards the camera and overhanging it
/// on two sides at once.
#[test]
fn a_box_resting_on_another_is_fitted_standing_on_it() {
    use gpmp_core::geometry::math::Pose;
    use gpmp_core::geometry::primitive::{Primitive, Shape};
    use gpmp_hil::world::scene::SceneObject;
    let base = random_scene(Size::Large, 1, 0, 1).unwrap();
    let at = base.objects[0].primitive.pose.translation.vector;
    let mut bufs = Buffers::new(640, 480);
    let (lower_height, upper_height) = (0.06, 0.10);
    for (dx, dy) in [(0.0, 0.0), (0.0, -0.09), (0.05, 0.05)] {
        let boxed = |size: [f32; 3], x: f32, y: f32, z: f32| SceneObject {
            name: String::from("box"),
            primitive: Primitive::new(Shape::Box { size }, Pose::translation(x, y, z)),
        };
        let mut scene = base.clone();
        scene.objects = vec![
            boxed([0.16, 0.20, lower_height], at.x, at.y, lower_height / 2.0),
            boxed(
                [0.08, 0.10, upper_height],
                at.x + dx,
                at.y + dy,
                lower_height + upper_height / 2.0,
            ),
        ];
        let truth = scene.object_set();
        for draw in [None, Some(7u64)] {
            let mut rng = draw.map(ChaCha8Rng::seed_from_u64);
            let frame = render(
                &scene,
                &truth,
                &full_camera(&scene),
                rng.as_mut().map(|r| r as &mut dyn rand::RngCore),
                &SensorModel::default(),
            );
            let (fits, _) = bufs
                .segment(
                    &depth_of(&frame),
                    &SegmentConfig::default(),
                    &mut ChaCha8Rng::seed_from_u64(3),
                )
                .unwrap();
            let upper = scene.objects[1].primitive.pose.translation.vector;
            let fit = fits
                .iter()
                .min_by(|a, b| {
                    let d = |f: &&gpmp_core::perception::segment::Fit| {
                        (f.primitive.pose.translation.vector.xy() - upper.xy()).norm()
                            + (f.primitive.aabb().max.z - (lower_height + upper_height)).abs()
                    };
                    d(a).total_cmp(&d(b))
                })
                .expect("a fit");
            let aabb = fit.primitive.aabb();
            let case = format!("offset ({dx}, {dy}), noise {draw:?}: {fit:?} among {fits:?}");
            assert!(
                (aabb.max.z - (lower_height + upper_height)).abs() < 0.01,
                "top at {}; {case}",
                aabb.max.z
            );
            assert!(
                (aabb.min.z - lower_height).abs() < 0.015,
                "bottom at {}; {case}",
                aabb.min.z
            );
        }
    }
}

/// A can lying on the table, turned about the vertical by 0°, 45° and 90°, comes out as one
/// cylinder lying level, its radius within 5 mm and its length within 1.5 cm, on an ideal
/// frame and a noisy one.
#[test]
fn a_can_lying_on_its_side_is_fitted_as_a_lying_cylinder() {
    use gpmp_core::geometry::math::Pose;
    use gpmp_core::geometry::primitive::{Primitive, Shape};
    use gpmp_core::perception::sac::Kind;
    use gpmp_hil::world::scene::SceneObject;
    use nalgebra::{Translation3, UnitQuaternion};
    let base = random_scene(Size::Large, 1, 0, 1).unwrap();
    let at = base.objects[0].primitive.pose.translation.vector;
    let (radius, length) = (0.033f32, 0.12f32);
    let mut bufs = Buffers::new(640, 480);
    for yaw in [0.0f32, 45.0, 90.0] {
        // The cylinder's axis (its local z) turned onto the table, then about the vertical.
        let rot = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw.to_radians())
            * UnitQuaternion::from_axis_angle(&Vec3::y_axis(), core::f32::consts::FRAC_PI_2);
        let axis = rot * Vec3::z();
        let base_centre = Vec3::new(at.x, at.y, radius) - axis * (0.5 * length);
        let mut scene = base.clone();
        scene.objects = vec![SceneObject {
            name: String::from("can"),
            primitive: Primitive::new(
                Shape::Cylinder {
                    radius,
                    height: length,
                },
                Pose::from_parts(Translation3::from(base_centre), rot),
            ),
        }];
        let truth = scene.object_set();
        for draw in [None, Some(5u64)] {
            let mut rng = draw.map(ChaCha8Rng::seed_from_u64);
            let frame = render(
                &scene,
                &truth,
                &full_camera(&scene),
                rng.as_mut().map(|r| r as &mut dyn rand::RngCore),
                &SensorModel::default(),
            );
            let (fits, _) = bufs
                .segment(
                    &depth_of(&frame),
                    &SegmentConfig::default(),
                    &mut ChaCha8Rng::seed_from_u64(3),
                )
                .unwrap();
            let case = format!("yaw {yaw}°, noise {draw:?}: {fits:?}");
            assert_eq!(fits.len(), 1, "{case}");
            let fit = &fits[0];
            let Shape::Cylinder {
                radius: r,
                height: h,
            } = fit.primitive.shape
            else {
                panic!("not a cylinder: {case}");
            };
            assert_eq!(fit.kind, Kind::Cylinder);
            let fitted_axis = fit.primitive.pose.rotation * Vec3::z();
            assert!(fitted_axis.z.abs() < 0.1, "axis {fitted_axis}; {case}");
            assert!(
                fitted_axis.dot(&axis).abs() > 0.98,
                "axis {fitted_axis}; {case}"
            );
            assert!((r - radius).abs() < 0.005, "radius {r}; {case}");
            assert!((h - length).abs() < 0.015, "length {h}; {case}");
        }
    }
}
