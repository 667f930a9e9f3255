//! Rays and exact ray–primitive entry distances.

use crate::geometry::math::{Aabb, Point3, Vec3};
use crate::geometry::primitive::{Primitive, Shape};

/// A half-line `origin + t·dir`, `t ≥ 0`, with `dir` of unit length (so `t` is in metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: Point3,
    /// Unit direction.
    pub dir: Vec3,
}

impl Ray {
    /// A ray from `origin` along `dir` (normalised here).
    pub fn new(origin: Point3, dir: Vec3) -> Self {
        Self {
            origin,
            dir: dir.normalize(),
        }
    }

    /// The point at distance `t`.
    pub fn at(&self, t: f32) -> Point3 {
        self.origin + self.dir * t
    }
}

/// The interval `[t0, t1]` of `origin + t·dir` inside the box `[lo, hi]` (local axes), if any.
fn slab(o: &Point3, d: &Vec3, lo: &Point3, hi: &Point3) -> Option<(f32, f32)> {
    let mut t0 = f32::NEG_INFINITY;
    let mut t1 = f32::INFINITY;
    for i in 0..3 {
        if d[i] == 0.0 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
        } else {
            let inv = 1.0 / d[i];
            let (a, b) = ((lo[i] - o[i]) * inv, (hi[i] - o[i]) * inv);
            let (a, b) = if a <= b { (a, b) } else { (b, a) };
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// The interval of the ray (all `t`, not just `t ≥ 0`) inside an axis-aligned box.
pub fn ray_aabb(ray: &Ray, b: &Aabb) -> Option<(f32, f32)> {
    slab(&ray.origin, &ray.dir, &b.min, &b.max)
}

/// The interval of the local ray `o + t·d` inside the solid shape, over all `t`.
fn shape_interval(shape: &Shape, o: &Point3, d: &Vec3) -> Option<(f32, f32)> {
    match *shape {
        Shape::Sphere { radius } => {
            let b = o.coords.dot(d);
            let c = o.coords.norm_squared() - radius * radius;
            let disc = b * b - c;
            if disc < 0.0 {
                return None;
            }
            let s = libm::sqrtf(disc);
            Some((-b - s, -b + s))
        }
        Shape::Box { .. } => {
            let bb = shape.local_aabb();
            slab(o, d, &bb.min, &bb.max)
        }
        Shape::Cylinder { radius, height } => {
            // The solid is the slab 0 ≤ z ≤ h intersected with the infinite cylinder x²+y² ≤ r².
            let (mut t0, mut t1) = if d.z == 0.0 {
                if o.z < 0.0 || o.z > height {
                    return None;
                }
                (f32::NEG_INFINITY, f32::INFINITY)
            } else {
                let (a, b) = (-o.z / d.z, (height - o.z) / d.z);
                if a <= b {
                    (a, b)
                } else {
                    (b, a)
                }
            };
            let a = d.x * d.x + d.y * d.y;
            let b = o.x * d.x + o.y * d.y;
            let c = o.x * o.x + o.y * o.y - radius * radius;
            if a <= f32::EPSILON * f32::EPSILON {
                if c > 0.0 {
                    return None;
                }
            } else {
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                let s = libm::sqrtf(disc);
                t0 = t0.max((-b - s) / a);
                t1 = t1.min((-b + s) / a);
            }
            if t0 > t1 {
                None
            } else {
                Some((t0, t1))
            }
        }
    }
}

impl Primitive {
    /// The interval of distances along `ray` (negative ones too: the whole line) over which
    /// it is inside the solid primitive, `None` when the line misses it.
    pub fn ray_interval(&self, ray: &Ray) -> Option<(f32, f32)> {
        let o = self.pose.inverse_transform_point(&ray.origin);
        let d = self.pose.rotation.inverse_transform_vector(&ray.dir);
        shape_interval(&self.shape, &o, &d)
    }

    /// Distance along `ray` at which it enters the solid primitive: `0` when the ray starts
    /// inside, `None` when it misses.
    pub fn ray_entry(&self, ray: &Ray) -> Option<f32> {
        let o = self.pose.inverse_transform_point(&ray.origin);
        let d = self.pose.rotation.inverse_transform_vector(&ray.dir);
        let (t0, t1) = shape_interval(&self.shape, &o, &d)?;
        if t1 < 0.0 {
            None
        } else {
            Some(t0.max(0.0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Pose;
    use nalgebra::{Translation3, UnitQuaternion};

    fn entry(shape: Shape, pose: Pose, o: Point3, d: Vec3) -> Option<f32> {
        Primitive::new(shape, pose).ray_entry(&Ray::new(o, d))
    }

    #[test]
    fn analytic_entries() {
        let id = Pose::identity();
        let o = Point3::new(-1.0, 0.0, 0.05);
        let x = Vec3::x();
        assert!(
            (entry(
                Shape::Sphere { radius: 0.1 },
                id,
                Point3::new(-1.0, 0.0, 0.0),
                x
            )
            .unwrap()
                - 0.9)
                .abs()
                < 1e-6
        );
        assert!(
            (entry(
                Shape::Box {
                    size: [0.2, 0.2, 0.2]
                },
                id,
                o,
                x
            )
            .unwrap()
                - 0.9)
                .abs()
                < 1e-6
        );
        assert!(
            (entry(
                Shape::Cylinder {
                    radius: 0.1,
                    height: 0.1
                },
                id,
                o,
                x
            )
            .unwrap()
                - 0.9)
                .abs()
                < 1e-6
        );
        // From above onto the cylinder's top cap.
        let top = entry(
            Shape::Cylinder {
                radius: 0.1,
                height: 0.1,
            },
            id,
            Point3::new(0.05, 0.0, 1.0),
            -Vec3::z(),
        );
        assert!((top.unwrap() - 0.9).abs() < 1e-6);
        // Misses: above the cylinder, beside the sphere, pointing away.
        assert_eq!(
            entry(
                Shape::Cylinder {
                    radius: 0.1,
                    height: 0.1
                },
                id,
                Point3::new(-1.0, 0.0, 0.2),
                x
            ),
            None
        );
        assert_eq!(
            entry(
                Shape::Sphere { radius: 0.1 },
                id,
                Point3::new(-1.0, 0.2, 0.0),
                x
            ),
            None
        );
        assert_eq!(
            entry(
                Shape::Sphere { radius: 0.1 },
                id,
                Point3::new(-1.0, 0.0, 0.0),
                -x
            ),
            None
        );
        // From inside: zero.
        assert_eq!(
            entry(
                Shape::Box {
                    size: [0.2, 0.2, 0.2]
                },
                id,
                Point3::origin(),
                x
            ),
            Some(0.0)
        );
    }

    #[test]
    fn entry_point_is_on_the_surface_for_random_rays() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut u = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
        for _ in 0..2000 {
            let pose = Pose::from_parts(
                Translation3::new(u() * 0.1, u() * 0.1, u() * 0.1),
                UnitQuaternion::from_euler_angles(u() * 3.0, u() * 3.0, u() * 3.0),
            );
            let shape = match (u() * 1.5 + 1.5) as i32 {
                0 => Shape::Sphere { radius: 0.1 },
                1 => Shape::Cylinder {
                    radius: 0.08,
                    height: 0.2,
                },
                _ => Shape::Box {
                    size: [0.1, 0.15, 0.2],
                },
            };
            let p = Primitive::new(shape, pose);
            let ray = Ray::new(Point3::new(u(), u(), u()) * 2.0, Vec3::new(u(), u(), u()));
            if let Some(t) = p.ray_entry(&ray) {
                if t > 0.0 {
                    // Just past the entry the ray is inside; just before it is outside.
                    assert!(p
                        .shape
                        .offset(1e-4)
                        .contains_local(&p.pose.inverse_transform_point(&ray.at(t + 1e-5))));
                    assert!(!p
                        .shape
                        .offset(-1e-4)
                        .contains_local(&p.pose.inverse_transform_point(&ray.at(t - 1e-5))));
                }
            } else {
                // A miss: no sampled point of the ray is inside.
                for k in 0..400 {
                    let q = ray.at(k as f32 * 0.01);
                    assert!(!p
                        .shape
                        .offset(-1e-4)
                        .contains_local(&p.pose.inverse_transform_point(&q)));
                }
            }
        }
    }
}
