//! A fit against the frame's free space: of the pixels whose rays meet a fitted primitive, how
//! many saw past its front surface. The camera cannot see into a solid, so a ray whose return
//! (or known free stretch) lies beyond where it would enter the primitive contradicts the fit:
//! the fit claims space the frame saw empty. Two objects side by side taken for one box leave
//! such rays where the box covers what lies between or above them.
//!
//! One kind of return past the front surface does not contradict: one on the object's own
//! inside, within [`WALL`] of the fit's surface and not the table's — the inner wall and floor
//! of an open container (a mug, a bowl, a tin without its lid), whose solid fit holds the
//! inside as well. A hull that holds a curved object ([`seen_through_within`] with no wall)
//! is contradicted only by a ray that saw past all of it.
//!
//! Nothing here panics: pixels come from the camera's own rectangle of the primitive, and the
//! frame is [`DepthFrame::validate`]d by the caller.

use super::cloud::DepthFrame;
use crate::geometry::primitive::Primitive;

/// How deep inside a fit's surface a return may lie and still be the object's own inside (m): a
/// container's wall and floor.
pub const WALL: f32 = 0.02;

/// How much of a primitive the frame contradicts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeenThrough {
    /// Pixels looked at whose ray meets the primitive and which say how far they saw.
    pub covered: u32,
    /// Of those, the ones that saw past the primitive's front surface by more than the margin.
    pub through: u32,
}

impl SeenThrough {
    /// The share of covered pixels that saw through (0 when none is covered).
    pub fn fraction(&self) -> f32 {
        if self.covered == 0 {
            0.0
        } else {
            self.through as f32 / self.covered as f32
        }
    }
}

/// Looks at the pixels whose rays may meet `p` — every one when its rectangle holds at most
/// `max_rays`, else a regular subsample of about that many — and counts those that saw more
/// than `margin` (m) past where their ray enters `p`, save a return on the object's own inside:
/// not the table's (`is_table` of the pixel index) and between [`WALL`] inside `p`'s surface and
/// `margin` outside it. To leave alone a fit a few millimetres too large and the rays that
/// graze its silhouette, pass it shrunk ([`Primitive::offset`]).
///
/// ```
/// use gpmp_core::belief::camera::{Camera, Intrinsics};
/// use gpmp_core::geometry::math::{Point3, Pose, Vec3};
/// use gpmp_core::geometry::primitive::{Primitive, Shape};
/// use gpmp_core::perception::cloud::DepthFrame;
/// use gpmp_core::perception::seen_through::seen_through;
///
/// // A camera 1 m above the table looking down at it, and a frame of the bare table.
/// let eye = Point3::new(0.0, 0.0, 1.0);
/// let pose = Camera::look_at(eye, Point3::origin(), Vec3::y()).unwrap();
/// let camera = Camera::new(Intrinsics::from_fov(64, 48, 1.0), pose).unwrap();
/// let depth = vec![1000u16; 64 * 48];
/// let frame = DepthFrame { depth: &depth, camera, scale: 0.001, free_to: &[] };
/// // A ball said to stand on the table: every ray that meets it saw the table behind it.
/// let ball = Primitive::new(
///     Shape::Sphere { radius: 0.05 },
///     Pose::translation(0.0, 0.0, 0.05),
/// );
/// let s = seen_through(&ball, &frame, |_| true, 0.01, 4000);
/// assert!(s.covered > 0);
/// assert_eq!(s.through, s.covered);
/// ```
pub fn seen_through(
    p: &Primitive,
    frame: &DepthFrame<'_>,
    is_table: impl Fn(usize) -> bool,
    margin: f32,
    max_rays: u32,
) -> SeenThrough {
    seen_through_within(p, frame, is_table, margin, max_rays, Some(WALL))
}

/// [`seen_through`] with the object's own inside `wall` deep (m); or, for `None`, a hull that
/// holds a curved object (a bowl in the upright cylinder that holds it): every return inside
/// it is the object's or the table's under its rounded foot, and only a ray that saw past the
/// whole hull contradicts it.
pub fn seen_through_within(
    p: &Primitive,
    frame: &DepthFrame<'_>,
    is_table: impl Fn(usize) -> bool,
    margin: f32,
    max_rays: u32,
    wall: Option<f32>,
) -> SeenThrough {
    let (hollow, outer) = (wall.map(|w| p.offset(-w)), p.offset(margin));
    let cam = &frame.camera;
    let rect = cam.rect_of(&p.aabb()).intersect(&cam.full_rect());
    let mut out = SeenThrough::default();
    if rect.is_empty() {
        return out;
    }
    let area = (rect.u1 - rect.u0) as u32 * (rect.v1 - rect.v0) as u32;
    let mut step = 1u16;
    while (area / (step as u32 * step as u32)) > max_rays.max(1) {
        step += 1;
    }
    let eye = cam.position();
    let width = cam.intrinsics.width as usize;
    for v in (rect.v0..rect.v1).step_by(step as usize) {
        for u in (rect.u0..rect.u1).step_by(step as usize) {
            let ray = cam.ray(u, v);
            let Some((t0, t1)) = p.ray_interval(&ray) else {
                continue;
            };
            if t1 < 0.0 {
                continue;
            }
            let i = v as usize * width + u as usize;
            let ret = frame.z(i);
            let z = if ret > 0.0 { ret } else { frame.free_z(i) };
            if !(z > 0.0) {
                // No return and nothing known free: the pixel says nothing.
                continue;
            }
            let at = cam.point_at(u as usize, v as usize, z);
            out.covered += 1;
            let own_inside = ret > 0.0
                && outer.contains(&at)
                && match &hollow {
                    Some(h) => !is_table(i) && !h.contains(&at),
                    None => true,
                };
            if (at - eye).norm() > t0.max(0.0) + margin && !own_inside {
                out.through += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::{Camera, Intrinsics};
    use crate::geometry::math::{Point3, Pose, Vec3};
    use crate::geometry::primitive::Shape;

    /// A frame of `truth` on the table z = 0, rendered exactly (depth along the optical axis).
    fn render(camera: &Camera, truth: &Primitive) -> [u16; 64 * 48] {
        let mut depth = [0u16; 64 * 48];
        let axis = camera.pose.rotation * Vec3::z();
        for v in 0..48u16 {
            for u in 0..64u16 {
                let ray = camera.ray(u, v);
                let table = if ray.dir.z < 0.0 {
                    -ray.origin.z / ray.dir.z
                } else {
                    f32::INFINITY
                };
                let t = truth.ray_entry(&ray).map_or(table, |t| t.min(table));
                if t.is_finite() {
                    depth[v as usize * 64 + u as usize] = (t * ray.dir.dot(&axis) * 1000.0) as u16;
                }
            }
        }
        depth
    }

    #[test]
    fn a_right_fit_is_not_seen_through_and_one_too_long_is() {
        let eye = Point3::new(0.0, -0.6, 0.7);
        let pose = Camera::look_at(eye, Point3::origin(), Vec3::z()).unwrap();
        let camera = Camera::new(Intrinsics::from_fov(64, 48, 1.0), pose).unwrap();
        let truth = Primitive::new(
            Shape::Box {
                size: [0.08, 0.06, 0.2],
            },
            Pose::translation(0.0, 0.0, 0.1),
        );
        let depth = render(&camera, &truth);
        let frame = DepthFrame {
            depth: &depth,
            camera,
            scale: 0.001,
            free_to: &[],
        };
        let shrunk = |p: &Primitive| p.offset(-0.01);
        let right = seen_through(&shrunk(&truth), &frame, |_| false, 0.02, 4000);
        assert!(right.covered > 20, "{right:?}");
        assert_eq!(right.through, 0, "{right:?}");
        // Twice as long sideways: the frame saw the table beside the true box.
        let long = Primitive::new(
            Shape::Box {
                size: [0.16, 0.06, 0.2],
            },
            Pose::translation(0.04, 0.0, 0.1),
        );
        let wrong = seen_through(&shrunk(&long), &frame, |_| true, 0.02, 4000);
        assert!(wrong.through * 5 > wrong.covered, "{wrong:?}");
        // A subsample looks at fewer pixels and finds the same share.
        let few = seen_through(&shrunk(&long), &frame, |_| true, 0.02, 50);
        assert!(few.covered < wrong.covered && few.through > 0, "{few:?}");
    }

    /// An open tin (no lid, 3 mm walls and floor): the rays that see its inside do not
    /// contradict its solid fit; the same returns taken for the table's would.
    #[test]
    fn an_open_containers_inside_does_not_contradict_its_solid_fit() {
        let eye = Point3::new(0.0, -0.4, 0.6);
        let pose = Camera::look_at(eye, Point3::new(0.0, 0.0, 0.04), Vec3::z()).unwrap();
        let camera = Camera::new(Intrinsics::from_fov(64, 48, 0.5), pose).unwrap();
        let (r, h, wall) = (0.05, 0.08, 0.003);
        let tin = Primitive::new(
            Shape::Cylinder {
                radius: r,
                height: h,
            },
            Pose::identity(),
        );
        let hollow = Primitive::new(
            Shape::Cylinder {
                radius: r - wall,
                height: h - wall,
            },
            Pose::translation(0.0, 0.0, wall),
        );
        let axis = camera.pose.rotation * Vec3::z();
        let mut depth = [0u16; 64 * 48];
        let mut table = [false; 64 * 48];
        let mut inside = 0;
        for v in 0..48u16 {
            for u in 0..64u16 {
                let ray = camera.ray(u, v);
                let i = v as usize * 64 + u as usize;
                let t = match tin.ray_interval(&ray) {
                    Some((t0, _)) => match hollow.ray_interval(&ray) {
                        // Through the opening: the inner wall or floor.
                        Some((h0, h1)) if ray.at(h0).z > h - 1e-4 => {
                            inside += 1;
                            h1
                        }
                        _ => t0,
                    },
                    None => {
                        table[i] = true;
                        -ray.origin.z / ray.dir.z
                    }
                };
                depth[i] = (t * ray.dir.dot(&axis) * 1000.0) as u16;
            }
        }
        assert!(inside > 50, "{inside} pixels see inside");
        let frame = DepthFrame {
            depth: &depth,
            camera,
            scale: 0.001,
            free_to: &[],
        };
        let fit = tin.offset(-0.01);
        let right = seen_through(&fit, &frame, |i| table[i], 0.02, 4000);
        assert!(right.covered > 100, "{right:?}");
        assert!(right.fraction() <= 0.02, "{right:?}");
        let as_table = seen_through(&fit, &frame, |_| true, 0.02, 4000);
        assert!(as_table.fraction() > 0.2, "{as_table:?}");
    }
}
