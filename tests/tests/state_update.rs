//! Algorithm 3 across crates: hil's simulated camera before and after a change of the world,
//! core's update, the adapter's buffers.

use gpmp_adapter::cmd::segment::Buffers;
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::belief::{label_object, Belief};
use gpmp_core::capacity::CELLS;
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::Vec3;
use gpmp_core::geometry::math::{Point3, Pose};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::motion::collision::Capsule;
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::SegmentConfig;
use gpmp_core::perception::self_filter::clear_robot_pixels;
use gpmp_core::perception::update::{Acted, Observation, UpdateConfig};
use gpmp_hil::world::render::{full_camera, render, Frame};
use gpmp_hil::world::scene::Scene;
use gpmp_hil::world::tabletop::{random_scene, Size};
use nalgebra::{Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn shoot(scene: &Scene, truth: &ObjectSet) -> Frame {
    render(
        scene,
        truth,
        &full_camera(scene),
        None,
        &SensorModel::default(),
    )
}

fn depth_frame(f: &Frame) -> DepthFrame<'_> {
    DepthFrame {
        depth: &f.depth,
        camera: f.camera,
        scale: 0.001,
        free_to: &[],
    }
}

/// The first view as the perception pipeline builds it: the fits as objects, the belief from
/// the frame.
fn first_view(scene: &Scene, frame: &Frame, bufs: &mut Buffers) -> (ObjectSet, Belief<CELLS>) {
    let df = depth_frame(frame);
    let (fits, _) = bufs
        .segment(
            &df,
            &SegmentConfig::default(),
            &mut ChaCha8Rng::seed_from_u64(3),
        )
        .unwrap();
    let belief = belief_from_depth::<CELLS>(&df, &bufs.mask, scene.grid, &fits).unwrap();
    let mut known = ObjectSet::new();
    for f in &fits {
        known.push(Object::single(f.primitive)).unwrap();
    }
    (known, belief)
}

/// Large N = 6 study scene `index`: the scene, its true objects, a noise-free frame of them,
/// the buffers, and the known objects and belief of that first view.
fn start(index: usize) -> (Scene, ObjectSet, Frame, Buffers, ObjectSet, Belief<CELLS>) {
    let scene = random_scene(Size::Large, 6, index, 1).unwrap();
    let truth = scene.object_set();
    let frame = shoot(&scene, &truth);
    let mut bufs = Buffers::new(640, 480);
    let (known, belief) = first_view(&scene, &frame, &mut bufs);
    (scene, truth, frame, bufs, known, belief)
}

/// Algorithm 3 from `before` to `after` with the default settings.
fn update(
    bufs: &mut Buffers,
    before: &Frame,
    after: &Frame,
    known: &mut ObjectSet,
    belief: &mut Belief<CELLS>,
) -> gpmp_core::perception::update::UpdateReport {
    bufs.update_state(
        &Observation {
            before: depth_frame(before),
            after: depth_frame(after),
            acted: None,
        },
        known,
        belief,
        &UpdateConfig::default(),
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .unwrap()
}

/// Every object label of the belief names an object of the set.
fn labels_name_known_objects(belief: &Belief<CELLS>, known: &ObjectSet) {
    for idx in 0..belief.grid().cells() {
        if let Some(o) = label_object(belief.label(idx)) {
            assert!(o < known.len(), "cell {idx} names object {o}");
        }
    }
}

/// The known object nearest a true one.
fn nearest(known: &ObjectSet, p: &Vec3) -> usize {
    (0..known.len())
        .min_by(|&a, &b| {
            let d = |i: usize| (known.get(i).pose.translation.vector - p).norm();
            d(a).total_cmp(&d(b))
        })
        .unwrap()
}

/// The most visible true object and a place for it that touches nothing and stays on the
/// table.
fn mover(scene: &Scene, truth: &ObjectSet, frame: &Frame) -> (usize, Vec3) {
    let visible = |o: u8| frame.truth.iter().filter(|&&t| t == o).count();
    let k = (0..truth.len() as u8).max_by_key(|&o| visible(o)).unwrap() as usize;
    (k, place_for(scene, truth, k))
}

/// A move of true object `k` to a place that touches nothing and stays on the table.
fn place_for(scene: &Scene, truth: &ObjectSet, k: usize) -> Vec3 {
    let bb = scene.grid.aabb();
    for dx in [-0.3f32, 0.3, -0.2, 0.2, -0.4, 0.4] {
        for dy in [0.0f32, 0.1, -0.1, 0.2, -0.2] {
            let d = Vec3::new(dx, dy, 0.0);
            let mut moved = truth.get(k).clone();
            moved.pose.translation.vector += d;
            let b = moved.aabb();
            let inside = b.min.x >= bb.min.x
                && b.max.x <= bb.max.x
                && b.min.y >= bb.min.y
                && b.max.y <= bb.max.y;
            let clear = (0..truth.len()).filter(|&j| j != k).all(|j| {
                truth
                    .get(j)
                    .primitives()
                    .all(|q| moved.primitives().all(|p| gjk_distance(&p, &q) > 0.03))
            });
            if inside && clear {
                return d;
            }
        }
    }
    panic!("no free place for object {k}");
}

#[test]
fn a_moved_object_is_found_again_with_its_track_and_the_rest_stay() {
    let (scene, truth, before, mut bufs, mut known, mut belief) = start(0);
    let (k, d) = mover(&scene, &truth, &before);
    let old_centre = truth.get(k).pose.translation.vector;
    let mut after_truth = truth.clone();
    after_truth.get_mut(k).pose.translation.vector += d;
    let after = shoot(&scene, &after_truth);
    let id = nearest(&known, &old_centre);
    let track = known.track(id);
    let untouched: Vec<_> = (0..known.len())
        .filter(|&i| i != id)
        .map(|i| (known.track(i), known.get(i).clone()))
        .collect();
    let report = update(&mut bufs, &before, &after, &mut known, &mut belief);
    assert!(report.moved_pixels > 500, "{report:?}");
    assert!(report.relocated.contains(&track), "{report:?}");
    assert!(report.vanished.is_empty(), "{report:?}");
    // Found where it went, under the same id and track.
    assert_eq!(known.find_track(track), Some(id));
    let now = known.get(id).pose.translation.vector;
    assert!(
        (now - (old_centre + d)).norm() < 0.02,
        "{now:?} vs {:?}",
        old_centre + d
    );
    // The others did not move.
    for (t, o) in &untouched {
        if report.relocated.contains(t) {
            continue;
        }
        let i = known.find_track(*t).expect("still known");
        assert_eq!(known.get(i), o, "track {t}");
    }
    // Its cells are at the new place, none at the old.
    let g = *belief.grid();
    let mut new_box = known.get(id).aabb();
    new_box.min -= Vec3::repeat(g.voxel());
    new_box.max += Vec3::repeat(g.voxel());
    let mut cells = 0;
    for idx in 0..g.cells() {
        if label_object(belief.label(idx)) == Some(id) {
            cells += 1;
            let [i, j, kk] = g.coords(idx);
            let c = g.center(i, j, kk);
            assert!(
                (0..3).all(|a| c[a] >= new_box.min[a] && c[a] <= new_box.max[a]),
                "cell {c:?} of the relocated object outside its new box"
            );
        }
    }
    assert!(cells > 10);
}

#[test]
fn the_same_frame_again_changes_nothing() {
    let (_, _, frame, mut bufs, mut known, mut belief) = start(1);
    let (known0, belief0) = (known.clone(), belief.clone());
    let report = update(&mut bufs, &frame, &frame, &mut known, &mut belief);
    assert_eq!(report.moved_pixels, 0);
    assert_eq!(known, known0);
    assert_eq!(belief, belief0);
}

#[test]
fn an_object_that_fell_off_the_table_is_forgotten() {
    let (scene, truth, before, mut bufs, mut known, mut belief) = start(0);
    let (k, _) = mover(&scene, &truth, &before);
    let centre = truth.get(k).pose.translation.vector;
    let mut rest = ObjectSet::new();
    for (j, o) in truth.iter().enumerate() {
        if j != k {
            rest.push(o.clone()).unwrap();
        }
    }
    let after = shoot(&scene, &rest);
    let id = nearest(&known, &centre);
    let track = known.track(id);
    let n = known.len();
    let report = update(&mut bufs, &before, &after, &mut known, &mut belief);
    assert!(report.vanished.contains(&track), "{report:?}");
    assert_eq!(known.find_track(track), None);
    assert_eq!(known.len(), n - 1 + report.added.len());
    // Nothing known is left where it stood.
    for o in known.iter() {
        assert!((o.pose.translation.vector - centre).norm() > 0.03);
    }
    // The belief's labels name only objects that exist.
    labels_name_known_objects(&belief, &known);
}

/// Two objects of different types swap places. The belief that results is consistent: no two
/// known objects overlap, each true object is known once near its place, labels name only
/// known objects; the first (best seen) keeps its track and type at its new place, and the
/// other does too if it was fitted with its type again (in this scene its cylinder is fitted
/// as a box at the new place, seen at an angle — a new object then, the old one forgotten).
#[test]
fn two_objects_that_swapped_places_leave_a_consistent_belief() {
    let (scene, truth, before, mut bufs, mut known, mut belief) = start(0);
    // Two well-visible objects of different types.
    let visible = |o: usize| before.truth.iter().filter(|&&t| t as usize == o).count();
    let kind = |o: &Object| o.primitive(0).shape.phi()[0];
    let mut order: Vec<usize> = (0..truth.len()).collect();
    order.sort_by_key(|&o| std::cmp::Reverse(visible(o)));
    let a = order[0];
    let b = *order[1..]
        .iter()
        .find(|&&o| kind(truth.get(o)) != kind(truth.get(a)))
        .unwrap();
    let (pa, pb) = (
        truth.get(a).pose.translation.vector,
        truth.get(b).pose.translation.vector,
    );
    // Swap their places on the table (each keeps its own height above it).
    let mut swapped = truth.clone();
    swapped.get_mut(a).pose.translation.vector = Vec3::new(pb.x, pb.y, pa.z);
    swapped.get_mut(b).pose.translation.vector = Vec3::new(pa.x, pa.y, pb.z);
    let overlap = |s: &ObjectSet| {
        s.iter().enumerate().any(|(i, o)| {
            s.iter().enumerate().any(|(j, q)| {
                i < j
                    && o.primitives()
                        .any(|p| q.primitives().any(|r| gjk_distance(&p, &r) <= 0.0))
            })
        })
    };
    assert!(
        !overlap(&swapped),
        "the swap makes objects overlap; pick another scene"
    );
    let after = shoot(&scene, &swapped);
    let (ia, ib) = (nearest(&known, &pa), nearest(&known, &pb));
    let (ta, tb) = (known.track(ia), known.track(ib));
    let (ka, kb) = (kind(known.get(ia)), kind(known.get(ib)));
    let report = update(&mut bufs, &before, &after, &mut known, &mut belief);
    let xy = |v: Vec3| Vec3::new(v.x, v.y, 0.0);
    assert!(report.relocated.contains(&ta), "{report:?}");
    let ja = known.find_track(ta).unwrap();
    assert_eq!(kind(known.get(ja)), ka);
    assert!((xy(known.get(ja).pose.translation.vector) - xy(pb)).norm() < 0.02);
    if let Some(jb) = known.find_track(tb) {
        assert_eq!(kind(known.get(jb)), kb);
        assert!((xy(known.get(jb).pose.translation.vector) - xy(pa)).norm() < 0.02);
    }
    assert!(!overlap(&known), "two known objects overlap: {report:?}");
    for t in swapped.iter() {
        let c = xy(t.pose.translation.vector);
        let near = known
            .iter()
            .filter(|o| (xy(o.pose.translation.vector) - c).norm() < 0.02)
            .count();
        assert!(near <= 1, "{near} known objects at {c:?}");
    }
    labels_name_known_objects(&belief, &known);
}

/// Tracing only the moved pixels' rays (the fast path) against tracing every ray (the
/// reference): the same objects, and the fast belief never frees a cell the reference does
/// not free. Where they differ (at most 1 % of the cells), the fast belief keeps a cell
/// occluded that the reference frees, or a cell one keeps occluded is a known object's in the
/// other.
#[test]
fn tracing_the_moved_pixels_only_is_conservative_and_close_to_tracing_all() {
    for index in [0, 2] {
        let scene = random_scene(Size::Large, 6, index, 1).unwrap();
        let truth = scene.object_set();
        let model = SensorModel::default();
        let cam = full_camera(&scene);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let before = render(&scene, &truth, &cam, Some(&mut rng), &model);
        let mut bufs = Buffers::new(640, 480);
        let (known0, belief0) = first_view(&scene, &before, &mut bufs);
        let (k, d) = mover(&scene, &truth, &before);
        let mut moved = truth.clone();
        moved.get_mut(k).pose.translation.vector += d;
        let after = render(&scene, &moved, &cam, Some(&mut rng), &model);
        let run = |trace_all: bool, bufs: &mut Buffers| {
            let (mut known, mut belief) = (known0.clone(), belief0.clone());
            let cfg = UpdateConfig {
                trace_all,
                ..UpdateConfig::default()
            };
            bufs.update_state(
                &Observation {
                    before: depth_frame(&before),
                    after: depth_frame(&after),
                    acted: None,
                },
                &mut known,
                &mut belief,
                &cfg,
                &mut ChaCha8Rng::seed_from_u64(4),
            )
            .unwrap();
            (known, belief)
        };
        let (kf, bf) = run(false, &mut bufs);
        let (kr, br) = run(true, &mut bufs);
        assert_eq!(kf, kr);
        let mut differ = 0;
        for idx in 0..bf.grid().cells() {
            if bf.label(idx) != br.label(idx) {
                differ += 1;
                assert_ne!(bf.label(idx), gpmp_core::belief::FREE, "cell {idx}");
            }
        }
        assert!(differ * 100 <= bf.grid().cells(), "{differ} cells differ");
    }
}

/// Algorithm 3 from `before` to `after` with what the robot did.
fn update_after(
    bufs: &mut Buffers,
    before: &Frame,
    after: &Frame,
    known: &mut ObjectSet,
    belief: &mut Belief<CELLS>,
    acted: &Acted,
) -> gpmp_core::perception::update::UpdateReport {
    bufs.update_state(
        &Observation {
            before: depth_frame(before),
            after: depth_frame(after),
            acted: Some(acted),
        },
        known,
        belief,
        &UpdateConfig::default(),
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .unwrap()
}

/// A capsule as primitives the renderer draws: its body and its two end balls.
fn capsule_solids(c: &Capsule) -> [Object; 3] {
    let axis = c.b - c.a;
    // z onto the axis (a half turn about x when the axis points straight down).
    let turn = UnitQuaternion::rotation_between(&Vec3::z(), &axis)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f32::consts::PI));
    let body = Primitive::new(
        Shape::Cylinder {
            radius: c.radius,
            height: axis.norm(),
        },
        Pose::from_parts(Translation3::from(c.a.coords), turn),
    );
    let ball = |p: Point3| {
        Object::single(Primitive::new(
            Shape::Sphere { radius: c.radius },
            Pose::translation(p.x, p.y, p.z),
        ))
    };
    [Object::single(body), ball(c.a), ball(c.b)]
}

/// The true objects and the arm's links as solids (for the renderer).
fn with_arm(truth: &ObjectSet, links: &[Capsule]) -> ObjectSet {
    let mut all = truth.clone();
    for l in links {
        for o in capsule_solids(l) {
            all.push(o).unwrap();
        }
    }
    all
}

/// A frame taken with the arm still over the table: the self-filter takes the arm's pixels
/// out, and the update then changes nothing — no object added or lost, not one cell
/// relabelled; the next frame, the arm gone, finds every object where it was. Without the
/// filter the same frame changes the belief (the arm is taken for the scene).
#[test]
fn a_frame_with_the_arm_in_view_changes_nothing_once_the_arm_is_filtered_out() {
    let (scene, truth, before, mut bufs, known0, belief0) = start(0);
    // A forearm and the gripper reaching down to 10 cm over the middle of the table.
    let b = scene.grid.aabb();
    let c = Point3::new(
        0.5 * (b.min.x + b.max.x),
        0.5 * (b.min.y + b.max.y),
        b.min.z,
    );
    let wrist = c + Vec3::new(0.0, 0.0, 0.3);
    let links = [
        Capsule {
            a: c + Vec3::new(0.35, 0.2, 0.7),
            b: wrist,
            radius: 0.045,
        },
        Capsule {
            a: wrist,
            b: c + Vec3::new(0.0, 0.0, 0.1),
            radius: 0.05,
        },
    ];
    let with_arm = with_arm(&truth, &links);
    let mut after = shoot(&scene, &with_arm);
    {
        let (mut k, mut bl) = (known0.clone(), belief0.clone());
        update(&mut bufs, &before, &after, &mut k, &mut bl);
        assert!(
            bl != belief0 || k != known0,
            "the arm left no trace without the filter: this scene tests nothing"
        );
    }
    let cleared = clear_robot_pixels(
        &after.camera,
        &mut after.depth,
        0.001,
        &links,
        0.01,
        &mut [],
    )
    .unwrap();
    assert!(cleared > 1000, "{cleared} pixels of the arm");
    let (mut known, mut belief) = (known0.clone(), belief0.clone());
    let report = update(&mut bufs, &before, &after, &mut known, &mut belief);
    assert!(report.added.is_empty(), "{report:?}");
    assert!(report.vanished.is_empty(), "{report:?}");
    assert_eq!(known, known0);
    assert_eq!(belief, belief0);
    // The arm gone again.
    let clean = shoot(&scene, &truth);
    let report = update(&mut bufs, &after, &clean, &mut known, &mut belief);
    assert!(report.vanished.is_empty(), "{report:?}");
    for (i, o) in known0.iter().enumerate() {
        let j = known.find_track(known0.track(i)).expect("still known");
        let moved = (known.get(j).pose.translation.vector - o.pose.translation.vector).norm();
        assert!(moved < 0.02, "track {} moved {moved} m", known0.track(i));
    }
    labels_name_known_objects(&belief, &known);
}

/// The gripper closed on nothing: the object was not where the belief had it. It is forgotten
/// and the pixels where it was are segmented again; here the object is in fact there (the
/// grasp missed it), so it is found again, as a new object.
#[test]
fn a_gripper_that_closed_on_nothing_forgets_the_object_and_looks_again() {
    let (scene, truth, frame, mut bufs, mut known, mut belief) = start(0);
    let (k, d) = mover(&scene, &truth, &frame);
    let centre = truth.get(k).pose.translation.vector;
    let id = nearest(&known, &centre);
    let track = known.track(id);
    let acted = Acted {
        object: id,
        placed: known.get(id).translated(&d),
        held: false,
        closed_on: None,
    };
    let report = update_after(&mut bufs, &frame, &frame, &mut known, &mut belief, &acted);
    assert!(report.vanished.contains(&track), "{report:?}");
    assert_eq!(known.find_track(track), None);
    assert_eq!(report.added.len(), 1, "{report:?}");
    let again = known.find_track(report.added[0]).unwrap();
    assert!((known.get(again).pose.translation.vector - centre).norm() < 0.02);
    labels_name_known_objects(&belief, &known);
}

/// A drill-like object — a box body with a cylinder against its side, rigidly joined — is
/// seen as two primitives. Once the robot has moved it by the box, the two have moved
/// together and are one object of two parts (3.1, Eq. 3.1), under the box's track; moved
/// again, it moves whole and nothing new is added.
#[test]
fn primitives_that_move_together_become_one_object() {
    let scene = random_scene(Size::Large, 1, 0, 1).unwrap();
    let b = scene.grid.aabb();
    let (cx, cy, z0) = (
        0.5 * (b.min.x + b.max.x),
        0.5 * (b.min.y + b.max.y),
        b.min.z,
    );
    let body = Primitive::new(
        Shape::Box {
            size: [0.08, 0.08, 0.16],
        },
        Pose::translation(cx, cy, z0 + 0.08),
    );
    let handle = Primitive::new(
        Shape::Cylinder {
            radius: 0.03,
            height: 0.12,
        },
        Pose::translation(cx + 0.07, cy, z0),
    );
    let mut drill = Object::single(body);
    drill.push_part(handle).unwrap();
    let mut truth = ObjectSet::new();
    truth.push(drill).unwrap();
    let before = shoot(&scene, &truth);
    let mut bufs = Buffers::new(640, 480);
    let (mut known, mut belief) = first_view(&scene, &before, &mut bufs);
    assert_eq!(
        known.len(),
        2,
        "the first view should see two primitives: {known:?}"
    );
    let is_box = |o: &Object| matches!(o.primitive(0).shape, Shape::Box { .. });
    let body_id = (0..2)
        .find(|&i| is_box(known.get(i)))
        .expect("a box fitted");
    let (body_track, handle_track) = (known.track(body_id), known.track(1 - body_id));
    let mut act = |d: Vec3,
                   known: &mut ObjectSet,
                   belief: &mut Belief<CELLS>,
                   truth: &mut ObjectSet,
                   from: &Frame| {
        let id = known.find_track(body_track).unwrap();
        let acted = Acted {
            object: id,
            placed: known.get(id).translated(&d),
            held: true,
            closed_on: None,
        };
        *truth.get_mut(0) = truth.get(0).translated(&d);
        let after = shoot(&scene, truth);
        let report = update_after(&mut bufs, from, &after, known, belief, &acted);
        (report, after)
    };
    let (report, after) = act(
        Vec3::new(-0.2, 0.1, 0.0),
        &mut known,
        &mut belief,
        &mut truth,
        &before,
    );
    assert_eq!(report.joined.as_slice(), &[handle_track], "{report:?}");
    assert_eq!(known.len(), 1, "{report:?} {known:?}");
    let near_truth = |known: &ObjectSet, truth: &ObjectSet| {
        let o = known.get(0);
        assert_eq!(o.part_count(), 2);
        for p in o.primitives() {
            let d = truth
                .get(0)
                .primitives()
                .map(|q| gjk_distance(&p, &q))
                .fold(f32::INFINITY, f32::min);
            assert!(d <= 0.0, "a part {p:?} is off the drill");
        }
    };
    near_truth(&known, &truth);
    assert_eq!(known.track(0), body_track);
    labels_name_known_objects(&belief, &known);
    let (report, _) = act(
        Vec3::new(0.3, -0.1, 0.0),
        &mut known,
        &mut belief,
        &mut truth,
        &after,
    );
    assert!(
        report.added.is_empty() && report.joined.is_empty(),
        "{report:?}"
    );
    assert_eq!(known.len(), 1);
    near_truth(&known, &truth);
    labels_name_known_objects(&belief, &known);
}

/// The arm in view, self-filtered with `free_to`: the rays of its pixels still free the cells
/// before the arm, and nothing behind it. On noise-free frames of a scene with and without the
/// arm: every cell the filtered frame frees is free without the arm too (the arm hides, never
/// reveals); it frees more than the filter that only clears the pixels (the rays before the
/// arm count); and the fast belief agrees with the ray-by-ray one on it.
#[test]
fn a_self_filtered_arm_frees_the_space_before_it_and_nothing_behind_it() {
    use gpmp_core::belief::Cell;
    use gpmp_core::perception::free_space::belief_from_depth_reference;
    let scene = random_scene(Size::Large, 4, 1, 1).unwrap();
    let truth = scene.object_set();
    let b = scene.grid.aabb();
    let c = Point3::new(0.5 * (b.min.x + b.max.x), b.max.y, b.min.z);
    // An upper arm rising behind the task space and a forearm reaching over its back half.
    let elbow = c + Vec3::new(0.1, 0.1, 0.55);
    let links = [
        Capsule {
            a: c + Vec3::new(0.0, 0.15, 0.0),
            b: elbow,
            radius: 0.06,
        },
        Capsule {
            a: elbow,
            b: c + Vec3::new(-0.1, -0.2, 0.3),
            radius: 0.05,
        },
    ];
    let with_arm = with_arm(&truth, &links);
    let mut bufs = Buffers::new(640, 480);
    let (_, clear_view) = first_view(&scene, &shoot(&scene, &truth), &mut bufs);
    let mut seen = shoot(&scene, &with_arm);
    let mut free = vec![0u16; seen.depth.len()];
    let cleared = clear_robot_pixels(
        &seen.camera,
        &mut seen.depth,
        0.001,
        &links,
        0.01,
        &mut free,
    )
    .unwrap();
    assert!(cleared > 2000, "{cleared} pixels of the arm");
    let beliefs = |free_to: &[u16], bufs: &mut Buffers| {
        let df = DepthFrame {
            free_to,
            ..depth_frame(&seen)
        };
        let (fits, _) = bufs
            .segment(
                &df,
                &SegmentConfig::default(),
                &mut ChaCha8Rng::seed_from_u64(3),
            )
            .unwrap();
        let fast = belief_from_depth::<CELLS>(&df, &bufs.mask, scene.grid, &fits).unwrap();
        let slow =
            belief_from_depth_reference::<CELLS>(&df, bufs.points(), &bufs.mask, scene.grid, &fits)
                .unwrap();
        (fast, slow)
    };
    let (with_free, reference) = beliefs(&free, &mut bufs);
    let (cleared_only, _) = beliefs(&[], &mut bufs);
    let cells = scene.grid.cells();
    let is_free = |bl: &Belief<CELLS>, c: usize| bl.cell(c) == Cell::Free;
    let count = |f: &dyn Fn(usize) -> bool| (0..cells).filter(|&c| f(c)).count();
    let revealed = count(&|c| is_free(&with_free, c) && !is_free(&clear_view, c));
    let gained = count(&|c| is_free(&with_free, c) && !is_free(&cleared_only, c));
    let lost = count(&|c| is_free(&cleared_only, c) && !is_free(&with_free, c));
    let hidden = count(&|c| is_free(&clear_view, c) && !is_free(&with_free, c));
    let differ = count(&|c| with_free.cell(c) != reference.cell(c));
    println!("free to the arm: {gained} more cells free; {hidden} hidden behind it");
    // Segmentation may label a few table pixels differently; a grazing ray may round apart.
    assert!(
        revealed * 1000 <= cells,
        "{revealed} cells freed that the arm hides"
    );
    assert!(gained > 500, "only {gained} cells freed before the arm");
    assert_eq!(lost, 0);
    assert!(
        hidden > 100,
        "{hidden} cells behind the arm: the arm hides nothing here"
    );
    assert!(
        differ * 2000 <= cells,
        "{differ} cells differ from the reference"
    );
}

/// True object `k` moved by `by` and known object `id` put down `d` from where it is known:
/// the frame after, Algorithm 3 on it, and where the object's track is now known (with the
/// true objects after).
#[allow(clippy::too_many_arguments)]
fn put_down(
    scene: &Scene,
    truth: &ObjectSet,
    before: &Frame,
    bufs: &mut Buffers,
    known: &mut ObjectSet,
    belief: &mut Belief<CELLS>,
    (k, by): (usize, Vec3),
    (id, d): (usize, Vec3),
) -> (
    gpmp_core::perception::update::UpdateReport,
    usize,
    ObjectSet,
) {
    let mut after_truth = truth.clone();
    after_truth.get_mut(k).pose.translation.vector += by;
    let after = shoot(scene, &after_truth);
    let acted = Acted {
        object: id,
        placed: known.get(id).translated(&d),
        held: true,
        closed_on: None,
    };
    let track = known.track(id);
    let report = update_after(bufs, before, &after, known, belief, &acted);
    let at = known.find_track(track).expect("still known");
    (report, at, after_truth)
}

/// An object put down 1.5 cm beside where it was planned to go (the placement's error and its
/// slip in the gripper) is known where it stands, within 6 mm, on each of three scenes.
#[test]
fn an_object_put_down_off_its_planned_place_is_known_where_it_stands() {
    for index in 0..3 {
        let (scene, truth, before, mut bufs, mut known, mut belief) = start(index);
        let (k, d) = mover(&scene, &truth, &before);
        let centre = truth.get(k).pose.translation.vector;
        let id = nearest(&known, &centre);
        let slip = Vec3::new(0.012, -0.009, 0.0);
        let (report, at, _) = put_down(
            &scene,
            &truth,
            &before,
            &mut bufs,
            &mut known,
            &mut belief,
            (k, d + slip),
            (id, d),
        );
        let now = known.get(at).pose.translation.vector;
        let want = centre + d + slip;
        assert!(
            (now - want).xy().norm() < 0.006,
            "scene {index}: known at {now:?}, stands at {want:?} ({report:?})"
        );
        labels_name_known_objects(&belief, &known);
    }
}

/// An object whose first fit was of the wrong type (a can's front taken for a thin box) takes
/// the type it is seen to have where the robot put it down: its shape as known explains the
/// new frame worse than that fit.
#[test]
fn an_object_fitted_as_the_wrong_shape_takes_its_own_where_it_is_put_down() {
    use gpmp_core::perception::update::phi_distance;
    for index in 0..3 {
        let (scene, truth, before, mut bufs, mut known, mut belief) = start(index);
        let (k, d) = mover(&scene, &truth, &before);
        let centre = truth.get(k).pose.translation.vector;
        let id = nearest(&known, &centre);
        // The wrong type, about where the object stands: a sphere for a box, a thin box the
        // object's height for a cylinder or a sphere.
        let fit = known.get(id).primitive(0);
        let bb = fit.aabb();
        let h = bb.max.z - bb.min.z;
        let wrong = match fit.shape {
            Shape::Box { size } => Primitive::new(
                Shape::Sphere {
                    radius: 0.5 * size[0].min(size[1]).min(size[2]),
                },
                fit.pose,
            ),
            _ => Primitive::new(
                Shape::Box {
                    size: [0.03, 0.5 * (bb.max.x - bb.min.x), h],
                },
                Pose::translation(centre.x, centre.y, bb.min.z + 0.5 * h),
            ),
        };
        belief.clear(id, known.get(id));
        *known.get_mut(id) = Object::single(wrong);
        belief.stamp(id, known.get(id));
        let (report, at, after_truth) = put_down(
            &scene,
            &truth,
            &before,
            &mut bufs,
            &mut known,
            &mut belief,
            (k, d),
            (id, d),
        );
        let now = known.get(at).primitive(0);
        let true_shape = after_truth.get(k).primitive(0);
        assert!(
            phi_distance(&now, &true_shape).is_some_and(|e| e < 0.02),
            "scene {index}: known as {:?}, is {:?} ({report:?})",
            now.shape,
            true_shape.shape
        );
        labels_name_known_objects(&belief, &known);
    }
}

/// An object that another hid in part on the first view, and that was fitted short of its
/// size, is fitted again once the robot has moved that one away: on study scenes large N = 6
/// index 2 (the wood block before the cracker box) and large N = 5 index 2 (the cracker box
/// before the coffee can). Where the first view fits the hidden object whole, the test first
/// shrinks its known fit across to 60 % about its centre, as a view of part of it fits it.
#[test]
fn an_object_seen_whole_once_what_hid_it_moved_away_is_fitted_again() {
    use gpmp_core::perception::update::phi_distance;
    for (n, index, hider, hidden) in [(6, 2, 5, 0), (5, 2, 0, 1)] {
        let scene = random_scene(Size::Large, n, index, 1).unwrap();
        let truth = scene.object_set();
        let before = shoot(&scene, &truth);
        let mut bufs = Buffers::new(640, 480);
        let (mut known, mut belief) = first_view(&scene, &before, &mut bufs);
        let true_shape = truth.get(hidden).primitive(0);
        let at_first = nearest(&known, &true_shape.pose.translation.vector);
        let off = |p: &Primitive| phi_distance(p, &true_shape).unwrap_or(f32::INFINITY);
        let first = known.get(at_first).primitive(0);
        if off(&first) <= 0.015 {
            let short = match first.shape {
                Shape::Box { size } => Shape::Box {
                    size: [0.6 * size[0], 0.6 * size[1], size[2]],
                },
                Shape::Cylinder { radius, height } => Shape::Cylinder {
                    radius: 0.6 * radius,
                    height,
                },
                Shape::Sphere { radius } => Shape::Sphere {
                    radius: 0.6 * radius,
                },
            };
            belief.clear(at_first, known.get(at_first));
            *known.get_mut(at_first) = Object::single(Primitive::new(short, first.pose));
            belief.stamp(at_first, known.get(at_first));
        }
        assert!(
            off(&known.get(at_first).primitive(0)) > 0.015,
            "N = {n} scene {index}: the fit to refit is right already"
        );
        let d = place_for(&scene, &truth, hider);
        let id = nearest(&known, &truth.get(hider).pose.translation.vector);
        let track = known.track(at_first);
        let (report, _, _) = put_down(
            &scene,
            &truth,
            &before,
            &mut bufs,
            &mut known,
            &mut belief,
            (hider, d),
            (id, d),
        );
        let now = known
            .get(known.find_track(track).expect("still known"))
            .primitive(0);
        let centre = (now.pose.translation.vector - true_shape.pose.translation.vector).norm();
        assert!(
            report.refitted.contains(&track) && off(&now) < 0.015 && centre < 0.015,
            "N = {n} scene {index}: known as {:?} {centre} m off, is {:?} ({report:?})",
            now.shape,
            true_shape.shape
        );
        labels_name_known_objects(&belief, &known);
    }
}
