//! Exact surface-to-surface distance between convex primitives, by GJK
//! (Gilbert, Johnson & Keerthi 1988) with the closest-point-on-simplex tests of Ericson,
//! *Real-Time Collision Detection*, 5.1. Needed by the effective distance of Eq. 3.15.
//!
//! The returned value is the length of a point of the Minkowski difference, so it never
//! under-estimates the true distance, and it stops within a relative tolerance of it. Shapes
//! that touch or overlap are at distance 0.

use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::Primitive;

/// A convex set given by its support mapping.
pub trait SupportMap {
    /// The farthest point of the set in direction `d`.
    fn support(&self, d: &Vec3) -> Point3;
    /// Any point inside the set (used to seed the search).
    fn inner_point(&self) -> Point3;
}

impl SupportMap for Primitive {
    fn support(&self, d: &Vec3) -> Point3 {
        Primitive::support(self, d)
    }
    fn inner_point(&self) -> Point3 {
        self.bounding_ball().0
    }
}

/// Iteration bound: GJK converges in a handful of steps on boxes and in tens on curved shapes.
const MAX_ITERATIONS: usize = 64;
/// Relative tolerance on the squared distance.
const REL_TOL: f32 = 1e-6;
/// Below this (m) two shapes count as touching.
const TOUCH: f32 = 1e-6;

/// The distance between two convex sets (0 when they touch or overlap).
pub fn gjk_distance<A: SupportMap, B: SupportMap>(a: &A, b: &B) -> f32 {
    let mut simplex = [Vec3::zeros(); 4];
    let mut v = a.inner_point() - b.inner_point();
    if v.norm_squared() < TOUCH * TOUCH {
        v = Vec3::x();
    }
    let w = a.support(&-v) - b.support(&v);
    simplex[0] = w;
    let mut n = 1;
    v = w;
    for _ in 0..MAX_ITERATIONS {
        let vv = v.norm_squared();
        if vv <= TOUCH * TOUCH {
            return 0.0;
        }
        let w = a.support(&-v) - b.support(&v);
        // Converged: the new support point brings the lower bound within tolerance.
        if vv - v.dot(&w) <= REL_TOL * vv {
            return libm::sqrtf(vv);
        }
        if simplex[..n]
            .iter()
            .any(|s| (s - w).norm_squared() <= f32::EPSILON * vv)
        {
            return libm::sqrtf(vv);
        }
        simplex[n] = w;
        n += 1;
        let (closest, m) = closest_on_simplex(&mut simplex, n);
        if m == 4 {
            return 0.0;
        }
        if closest.norm_squared() >= vv {
            // No progress: rounding has the last word; v is still a point of the difference.
            return libm::sqrtf(vv);
        }
        v = closest;
        n = m;
    }
    v.norm()
}

/// Replaces `s[..n]` by the smallest sub-simplex whose hull holds the point closest to the
/// origin, and returns that point and the new count (4: the origin is inside the tetrahedron).
fn closest_on_simplex(s: &mut [Vec3; 4], n: usize) -> (Vec3, usize) {
    match n {
        1 => (s[0], 1),
        2 => {
            let (p, keep, k) = closest_on_segment(s[0], s[1]);
            write(s, &keep[..k]);
            (p, k)
        }
        3 => {
            let (p, keep, k) = closest_on_triangle(s[0], s[1], s[2]);
            write(s, &keep[..k]);
            (p, k)
        }
        _ => closest_on_tetrahedron(s),
    }
}

fn write(s: &mut [Vec3; 4], keep: &[Vec3]) {
    for (i, k) in keep.iter().enumerate() {
        s[i] = *k;
    }
}

fn closest_on_segment(a: Vec3, b: Vec3) -> (Vec3, [Vec3; 3], usize) {
    let ab = b - a;
    let denom = ab.norm_squared();
    let t = if denom > 0.0 {
        (-a.dot(&ab) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    if t <= 0.0 {
        (a, [a, a, a], 1)
    } else if t >= 1.0 {
        (b, [b, b, b], 1)
    } else {
        (a + ab * t, [a, b, b], 2)
    }
}

/// Ericson 5.1.5, ClosestPtPointTriangle with p at the origin.
fn closest_on_triangle(a: Vec3, b: Vec3, c: Vec3) -> (Vec3, [Vec3; 3], usize) {
    let ab = b - a;
    let ac = c - a;
    let ap = -a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [a, a, a], 1);
    }
    let bp = -b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [b, b, b], 1);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, [a, b, b], 2);
    }
    let cp = -c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [c, c, c], 1);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, [a, c, c], 2);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, [b, c, c], 2);
    }
    let denom = va + vb + vc;
    if denom.abs() <= f32::MIN_POSITIVE {
        // Degenerate (collinear) triangle: fall back to its longest edge.
        let (p, keep, k) = closest_on_segment(a, b);
        let (q, keep2, k2) = closest_on_segment(a, c);
        return if p.norm_squared() <= q.norm_squared() {
            (p, keep, k)
        } else {
            (q, keep2, k2)
        };
    }
    let v = vb / denom;
    let w = vc / denom;
    (a + ab * v + ac * w, [a, b, c], 3)
}

/// Whether the origin lies inside the tetrahedron, decided on signed volumes: each face's
/// sub-tetrahedron with the origin must have the orientation of the whole, and the whole must
/// not be flat. A volume within the rounding of its `f32` determinant counts as zero, so the
/// origin on a face, or within rounding of it, is inside: the answer that errs on the side of
/// contact (outside, the nearest face would be taken for the distance).
fn origin_inside(t: &[Vec3; 4]) -> bool {
    let vol = |a: &Vec3, b: &Vec3, c: &Vec3, d: &Vec3| (b - a).dot(&(c - a).cross(&(d - a)));
    let scale = t.iter().map(|p| p.abs().sum()).fold(0.0, f32::max);
    // Each edge is at most 2·scale long; the determinant's rounding is a few ε of the product
    // of its three edges' lengths.
    let rounding = 64.0 * f32::EPSILON * scale * scale * scale;
    let whole = vol(&t[0], &t[1], &t[2], &t[3]);
    if !(whole.abs() > rounding) {
        return false;
    }
    let o = Vec3::zeros();
    let parts = [
        vol(&o, &t[1], &t[2], &t[3]),
        vol(&t[0], &o, &t[2], &t[3]),
        vol(&t[0], &t[1], &o, &t[3]),
        vol(&t[0], &t[1], &t[2], &o),
    ];
    parts.iter().all(|x| x * whole.signum() >= -rounding)
}

fn closest_on_tetrahedron(s: &mut [Vec3; 4]) -> (Vec3, usize) {
    if origin_inside(s) {
        return (Vec3::zeros(), 4);
    }
    // Outside (or flat): the nearest of the four faces.
    let [a, b, c, d] = *s;
    let faces = [(a, b, c), (a, c, d), (a, d, b), (b, d, c)];
    let mut best: Option<(Vec3, [Vec3; 3], usize)> = None;
    for (p, q, r) in faces {
        let cand = closest_on_triangle(p, q, r);
        if best
            .as_ref()
            .is_none_or(|b| cand.0.norm_squared() < b.0.norm_squared())
        {
            best = Some(cand);
        }
    }
    match best {
        None => (Vec3::zeros(), 4),
        Some((p, keep, k)) => {
            write(s, &keep[..k]);
            (p, k)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Pose;
    use crate::geometry::primitive::Shape;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    fn at(shape: Shape, x: f32, y: f32, z: f32, yaw: f32) -> Primitive {
        Primitive::new(
            shape,
            Pose::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
        )
    }

    #[test]
    fn closed_form_pairs() {
        let s = Shape::Sphere { radius: 0.1 };
        let b = Shape::Box {
            size: [0.2, 0.2, 0.2],
        };
        let c = Shape::Cylinder {
            radius: 0.1,
            height: 0.2,
        };
        let cases = [
            (at(s, 0.0, 0.0, 0.0, 0.0), at(s, 0.5, 0.0, 0.0, 0.0), 0.3),
            (at(b, 0.0, 0.0, 0.0, 0.0), at(b, 0.5, 0.0, 0.0, 0.0), 0.3),
            (
                at(b, 0.0, 0.0, 0.0, 0.0),
                at(b, 0.5, 0.5, 0.0, 0.0),
                0.3 * core::f32::consts::SQRT_2,
            ),
            (
                at(s, 0.0, 0.0, 0.0, 0.0),
                at(b, 0.5, 0.5, 0.0, 0.0),
                0.4 * core::f32::consts::SQRT_2 - 0.1,
            ),
            (at(c, 0.0, 0.0, 0.0, 0.0), at(c, 0.3, 0.4, 0.0, 0.0), 0.3),
            // Upright cylinder beside a box rotated 45°: the box's edge at 0.1·√2 from its centre.
            (
                at(c, 0.0, 0.0, -0.1, 0.0),
                at(b, 0.5, 0.0, 0.0, core::f32::consts::FRAC_PI_4),
                0.4 - 0.1 * core::f32::consts::SQRT_2,
            ),
            // One above the other.
            (at(c, 0.0, 0.0, 0.0, 0.0), at(s, 0.0, 0.0, 0.5, 0.0), 0.2),
            // Overlapping.
            (at(b, 0.0, 0.0, 0.0, 0.0), at(s, 0.15, 0.0, 0.0, 0.0), 0.0),
        ];
        for (i, (p, q, want)) in cases.iter().enumerate() {
            let got = gjk_distance(p, q);
            assert!(
                (got - want).abs() < 2e-4,
                "case {i}: got {got}, want {want}"
            );
            let back = gjk_distance(q, p);
            assert!(
                (back - want).abs() < 2e-4,
                "case {i} reversed: got {back}, want {want}"
            );
        }
    }

    /// Upright prisms separate exactly: d² = d_xy² + d_z², the xy part by dense sampling of the
    /// two outlines. Random cylinders and yawed boxes are checked against that.
    #[test]
    fn agrees_with_brute_force_on_random_upright_pairs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        for _ in 0..150 {
            let mk = |u: &mut dyn FnMut() -> f32| -> Primitive {
                if u() < 0.5 {
                    at(
                        Shape::Cylinder {
                            radius: 0.02 + 0.08 * u(),
                            height: 0.05 + 0.2 * u(),
                        },
                        u() * 0.6,
                        u() * 0.6,
                        0.0,
                        0.0,
                    )
                } else {
                    let size = [0.03 + 0.15 * u(), 0.03 + 0.15 * u(), 0.05 + 0.2 * u()];
                    at(
                        Shape::Box { size },
                        u() * 0.6,
                        u() * 0.6,
                        size[2] * 0.5,
                        u() * 6.0,
                    )
                }
            };
            let p = mk(&mut u);
            let q = mk(&mut u);
            let brute = brute_force(&p, &q);
            let got = gjk_distance(&p, &q);
            assert!(
                got >= brute - 2e-3 && got <= brute + 2e-3 || (brute == 0.0 && got < 2e-3),
                "gjk {got} vs brute {brute}"
            );
        }
    }

    fn outline(p: &Primitive, k: usize, n: usize) -> (f32, f32) {
        let t = k as f32 / n as f32 * core::f32::consts::TAU;
        let d = Vec3::new(libm::cosf(t), libm::sinf(t), 0.0);
        match p.shape {
            Shape::Cylinder { radius, .. } => {
                let c = p.pose.translation.vector;
                (c.x + radius * d.x, c.y + radius * d.y)
            }
            Shape::Box { size } => {
                // Walk the rectangle's perimeter uniformly.
                let per = 2.0 * (size[0] + size[1]);
                let s = k as f32 / n as f32 * per;
                let (hx, hy) = (size[0] * 0.5, size[1] * 0.5);
                // Distance walked along the second, third and fourth side.
                let s1 = s - size[0];
                let s2 = s1 - size[1];
                let s3 = s2 - size[0];
                let local = if s < size[0] {
                    Point3::new(-hx + s, -hy, 0.0)
                } else if s1 < size[1] {
                    Point3::new(hx, -hy + s1, 0.0)
                } else if s2 < size[0] {
                    Point3::new(hx - s2, hy, 0.0)
                } else {
                    Point3::new(-hx, hy - s3, 0.0)
                };
                let w = p.pose * local;
                (w.x, w.y)
            }
            Shape::Sphere { .. } => unreachable!("prisms only"),
        }
    }

    fn z_range(p: &Primitive) -> (f32, f32) {
        let bb = p.aabb();
        (bb.min.z, bb.max.z)
    }

    fn inside_xy(p: &Primitive, x: f32, y: f32) -> bool {
        let (z0, z1) = z_range(p);
        p.contains(&Point3::new(x, y, 0.5 * (z0 + z1)))
    }

    fn brute_force(p: &Primitive, q: &Primitive) -> f32 {
        let n = 720;
        let mut dxy = f32::INFINITY;
        for i in 0..n {
            let a = outline(p, i, n);
            if inside_xy(q, a.0, a.1) {
                dxy = 0.0;
            }
            for j in 0..n {
                let b = outline(q, j, n);
                if i == 0 && inside_xy(p, b.0, b.1) {
                    dxy = 0.0;
                }
                let d = libm::hypotf(a.0 - b.0, a.1 - b.1);
                dxy = dxy.min(d);
            }
        }
        let (a0, a1) = z_range(p);
        let (b0, b1) = z_range(q);
        let dz = (b0 - a1).max(a0 - b1).max(0.0);
        libm::sqrtf(dxy * dxy + dz * dz)
    }
}

#[cfg(test)]
mod rounded_shapes {
    use super::*;
    use crate::geometry::math::Pose;
    use crate::geometry::primitive::{Primitive, Shape};
    use crate::motion::collision::Capsule;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    /// A capsule is its axis grown by its radius: GJK on the rounded shape must agree with GJK
    /// on the bare segment less the radius. (The first case once came out 0: a flat
    /// tetrahedron was taken for one holding the origin.)
    #[test]
    fn capsule_distance_is_axis_distance_less_radius() {
        let check = |cap: &Capsule, p: &Primitive| {
            let axis = Capsule {
                radius: 0.0,
                ..*cap
            };
            let want = (gjk_distance(&axis, p) - cap.radius).max(0.0);
            let got = gjk_distance(cap, p);
            assert!((got - want).abs() < 2e-4, "{cap:?} {p:?}: {got} vs {want}");
        };
        check(
            &Capsule {
                a: Point3::new(0.5, 0.75, 0.1625),
                b: Point3::new(0.6209727, 0.37525916, 0.32237443),
                radius: 0.06,
            },
            &Primitive::new(
                Shape::Cylinder {
                    radius: 0.033,
                    height: 0.101,
                },
                Pose::translation(0.69985056, 0.31284213, 0.0),
            ),
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut u = move || (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
        for i in 0..3000 {
            let shape = match i % 3 {
                0 => Shape::Sphere {
                    radius: 0.02 + 0.05 * u(),
                },
                1 => Shape::Cylinder {
                    radius: 0.02 + 0.05 * u(),
                    height: 0.05 + 0.2 * u(),
                },
                _ => Shape::Box {
                    size: [0.02 + 0.2 * u(), 0.02 + 0.2 * u(), 0.02 + 0.2 * u()],
                },
            };
            let pose = Pose::from_parts(
                nalgebra::Translation3::new(u(), u(), u() * 0.3),
                nalgebra::UnitQuaternion::from_euler_angles(u() * 3.0, u() * 3.0, u() * 3.0),
            );
            let a = Point3::new(u(), u(), u() * 0.6);
            let b = Point3::new(u(), u(), u() * 0.6);
            let cap = Capsule {
                a,
                b,
                radius: 0.01 + 0.07 * u(),
            };
            check(&cap, &Primitive::new(shape, pose));
        }
    }
}
