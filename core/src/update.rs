//! The pieces of the state update after an action (3.6, Algorithm 3) that decide what became
//! of each known primitive: whether it lies on the moved pixels (`is_visible(g, ΔP)`), whether
//! a newly fitted primitive is the same one relocated (φ within e_φ), and whether one that was
//! not found again may merely be hidden now (`is_occluded`).

use crate::camera::Camera;
use crate::object::ObjectSet;
use crate::perception::change::MOVED;
use crate::perception::cloud::DepthFrame;
use crate::primitive::{Primitive, Shape};

/// Objects as bits (object `k` is bit `k`).
pub type ObjectMask = u32;

/// How much of what a primitive covers in the image must have moved for it to count as moved.
pub const MOVED_FRACTION: f32 = 0.2;

/// The objects whose primitives cover moved pixels: for each, the pixels where one of its
/// primitives is the first thing its ray meets among the known objects; an object moved when
/// at least `min_fraction` of them are in `moved` (and it covers any). `moved` is the bitmap
/// of [`crate::perception::change::moved_pixels`] for `camera`; a shorter bitmap marks every
/// object moved (nothing can be ruled out).
pub fn moved_objects(
    camera: &Camera,
    objects: &ObjectSet,
    moved: &[u8],
    min_fraction: f32,
) -> ObjectMask {
    let all: ObjectMask = if objects.len() >= 32 {
        u32::MAX
    } else {
        (1u32 << objects.len()) - 1
    };
    let w = camera.intrinsics.width as usize;
    if moved.len() < camera.pixels() {
        return all;
    }
    let mut out = 0;
    for (k, o) in objects.iter().enumerate().take(32) {
        let rect = camera.rect_of(&o.aabb()).intersect(&camera.full_rect());
        let (mut covered, mut hit) = (0u32, 0u32);
        for v in rect.v0..rect.v1 {
            for u in rect.u0..rect.u1 {
                let ray = camera.ray(u, v);
                let Some(t) = o
                    .primitives()
                    .filter_map(|p| p.ray_entry(&ray))
                    .reduce(f32::min)
                else {
                    continue;
                };
                // Only where nothing known is in front of it.
                let blocked = objects.iter().enumerate().any(|(j, other)| {
                    j != k
                        && other
                            .primitives()
                            .any(|p| p.ray_entry(&ray).is_some_and(|s| s < t))
                });
                if blocked {
                    continue;
                }
                covered += 1;
                hit += u32::from(moved[v as usize * w + u as usize] == MOVED);
            }
        }
        if covered > 0 && hit as f32 >= min_fraction * covered as f32 {
            out |= 1 << k;
        }
    }
    out
}

/// The parameters of a shape put in a form that does not depend on how the fit chose its
/// axes: a box's two horizontal sides smaller first.
fn canonical_phi(s: &Shape) -> [f32; 4] {
    let mut phi = s.phi();
    if let Shape::Box { size } = s {
        phi[1] = size[0].min(size[1]);
        phi[2] = size[0].max(size[1]);
    }
    phi
}

/// The largest difference of the dimensions of two primitives of one type (m); `None` for two
/// types.
pub fn phi_distance(a: &Primitive, b: &Primitive) -> Option<f32> {
    let (pa, pb) = (canonical_phi(&a.shape), canonical_phi(&b.shape));
    (pa[0] == pb[0]).then(|| (1..4).map(|i| (pa[i] - pb[i]).abs()).fold(0.0, f32::max))
}

/// Pairs each moved primitive with the unused new one nearest in φ, if that is within `e_phi`;
/// `out[i]` is the index in `new` matched to `moved[i]`. The closest pairs are taken first, so
/// two similar objects do not steal each other's match.
pub fn match_relocated(
    moved: &[Primitive],
    new: &[Primitive],
    e_phi: f32,
    out: &mut [Option<usize>],
) {
    for o in out.iter_mut() {
        *o = None;
    }
    let mut used: u64 = 0;
    // At most 64 × 64 pairs are considered; repeated passes take the best remaining pair.
    for _ in 0..moved.len().min(out.len()).min(64) {
        let mut best: Option<(usize, usize, f32)> = None;
        for (i, m) in moved.iter().enumerate().take(out.len().min(64)) {
            if out[i].is_some() {
                continue;
            }
            for (j, n) in new.iter().enumerate().take(64) {
                if used & (1 << j) != 0 {
                    continue;
                }
                if let Some(d) = phi_distance(m, n) {
                    if d <= e_phi && best.is_none_or(|b| d < b.2) {
                        best = Some((i, j, d));
                    }
                }
            }
        }
        let Some((i, j, _)) = best else { break };
        out[i] = Some(j);
        used |= 1 << j;
    }
}

/// Whether `p`, not found again, may be hidden in `frame`: over the pixels it would cover, the
/// share where the frame shows something in front of it (nearer than its surface by more than
/// `tolerance`) or no return at all is at least `fraction`. Where the frame sees through the
/// place it held, it is gone (taken off the table, or it fell), and the answer is no. A
/// primitive out of view may be hidden.
pub fn may_be_hidden(p: &Primitive, frame: &DepthFrame<'_>, tolerance: f32, fraction: f32) -> bool {
    let cam = &frame.camera;
    if frame.validate().is_err() {
        return true;
    }
    let w = cam.intrinsics.width as usize;
    let rect = cam.rect_of(&p.aabb()).intersect(&cam.full_rect());
    let (mut covered, mut hidden) = (0u32, 0u32);
    for v in rect.v0..rect.v1 {
        for u in rect.u0..rect.u1 {
            let ray = cam.ray(u, v);
            let Some(t) = p.ray_entry(&ray) else { continue };
            covered += 1;
            // Depth along the optical axis of the primitive's surface on this ray.
            let z_surface = t * ray.dir.dot(&(cam.pose.rotation * crate::math::Vec3::z()));
            let z = frame.z(v as usize * w + u as usize);
            hidden += u32::from(z <= 0.0 || z < z_surface - tolerance);
        }
    }
    covered == 0 || hidden as f32 >= fraction * covered as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::math::{Point3, Pose, Vec3};
    use crate::object::Object;

    fn camera() -> Camera {
        Camera::new(
            Intrinsics::from_fov(64, 48, 1.0),
            Camera::look_at(
                Point3::new(0.0, -1.0, 0.8),
                Point3::new(0.0, 0.0, 0.05),
                Vec3::z(),
            )
            .unwrap(),
        )
        .unwrap()
    }

    fn can(x: f32, y: f32) -> Primitive {
        Primitive::new(
            Shape::Cylinder {
                radius: 0.04,
                height: 0.12,
            },
            Pose::translation(x, y, 0.0),
        )
    }

    /// The depth a camera would measure of `prims` over an empty floor at z = 0 (mm).
    fn render(cam: &Camera, prims: &[Primitive], out: &mut [u16]) {
        let floor = Primitive::new(
            Shape::Box {
                size: [4.0, 4.0, 0.01],
            },
            Pose::translation(0.0, 0.0, -0.005),
        );
        let axis = cam.pose.rotation * Vec3::z();
        for v in 0..cam.intrinsics.height {
            for u in 0..cam.intrinsics.width {
                let ray = cam.ray(u, v);
                let t = prims
                    .iter()
                    .chain(core::iter::once(&floor))
                    .filter_map(|p| p.ray_entry(&ray))
                    .reduce(f32::min);
                out[v as usize * cam.intrinsics.width as usize + u as usize] =
                    t.map_or(0, |t| (t * ray.dir.dot(&axis) * 1000.0) as u16);
            }
        }
    }

    #[test]
    fn an_object_on_moved_pixels_is_moved_and_the_others_stay() {
        let cam = camera();
        let mut objects = ObjectSet::new();
        objects.push(Object::single(can(-0.2, 0.0))).unwrap();
        objects.push(Object::single(can(0.2, 0.0))).unwrap();
        let (mut before, mut after) = ([0u16; 64 * 48], [0u16; 64 * 48]);
        render(&cam, &[can(-0.2, 0.0), can(0.2, 0.0)], &mut before);
        // The left can goes elsewhere.
        render(&cam, &[can(-0.2, 0.3), can(0.2, 0.0)], &mut after);
        fn frame(d: &[u16], camera: Camera) -> DepthFrame<'_> {
            DepthFrame {
                depth: d,
                camera,
                scale: 0.001,
            }
        }
        let f = |d| frame(d, cam);
        let (b, a) = (&before[..], &after[..]);
        let mut moved = [0u8; 64 * 48];
        let mut tmp = [0u8; 64 * 48];
        crate::perception::change::moved_pixels(
            &f(b),
            &f(a),
            &crate::perception::change::ChangeConfig::default(),
            &mut moved,
            &mut tmp,
        )
        .unwrap();
        assert_eq!(moved_objects(&cam, &objects, &moved, MOVED_FRACTION), 0b01);
        // Nothing moved: nothing did.
        let still = [0u8; 64 * 48];
        assert_eq!(moved_objects(&cam, &objects, &still, MOVED_FRACTION), 0);
        // A bitmap of the wrong size rules nothing out.
        assert_eq!(
            moved_objects(&cam, &objects, &moved[..10], MOVED_FRACTION),
            0b11
        );
        // Gone from the table: not hidden (the floor is seen where it stood). Behind a box that
        // now stands in front of it: may be hidden.
        assert!(!may_be_hidden(&can(-0.2, 0.0), &f(a), 0.01, 0.5));
        let wall = Primitive::new(
            Shape::Box {
                size: [0.3, 0.05, 0.3],
            },
            Pose::translation(-0.2, -0.2, 0.15),
        );
        let mut hidden = [0u16; 64 * 48];
        render(&cam, &[wall, can(0.2, 0.0)], &mut hidden);
        assert!(may_be_hidden(&can(-0.2, 0.0), &f(&hidden), 0.01, 0.5));
    }

    #[test]
    fn relocated_primitives_match_by_their_dimensions() {
        let a = can(0.0, 0.0);
        let b = Primitive::new(
            Shape::Box {
                size: [0.06, 0.09, 0.16],
            },
            Pose::identity(),
        );
        // The same box fitted with its sides the other way round, elsewhere.
        let b2 = Primitive::new(
            Shape::Box {
                size: [0.092, 0.058, 0.161],
            },
            Pose::translation(0.3, 0.1, 0.08),
        );
        let a2 = Primitive::new(
            Shape::Cylinder {
                radius: 0.041,
                height: 0.118,
            },
            Pose::translation(0.1, 0.2, 0.0),
        );
        let ball = Primitive::new(Shape::Sphere { radius: 0.04 }, Pose::identity());
        assert_eq!(phi_distance(&a, &ball), None);
        assert!((phi_distance(&b, &b2).unwrap() - 0.002).abs() < 1e-6);
        let mut out = [None; 2];
        match_relocated(&[a, b], &[b2, ball, a2], 0.005, &mut out);
        assert_eq!(out, [Some(2), Some(0)]);
        // Beyond e_φ: no match.
        match_relocated(&[a, b], &[b2, ball, a2], 0.001, &mut out);
        assert_eq!(out, [None, None]);
    }
}
