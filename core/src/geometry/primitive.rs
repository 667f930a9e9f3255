//! Geometric primitives (3.1, 3.3): a parameter vector φ and a pose x_g ∈ SE(3).
//!
//! Origins follow 3.3: a sphere at its centre; a cylinder at the centre of its bottom face with
//! its z axis along the cylinder's axis; a box at its centroid.

use crate::geometry::math::{Aabb, Point3, Pose, Vec3};

/// The shape part of a primitive: its type and dimensions (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Shape {
    /// A ball of the given radius, centred on the origin.
    Sphere {
        /// Radius (m).
        radius: f32,
    },
    /// A solid cylinder from z = 0 to z = `height` of the given radius.
    Cylinder {
        /// Radius (m).
        radius: f32,
        /// Height along local z (m).
        height: f32,
    },
    /// A cuboid of edge lengths `size` (local x, y, z), centred on the origin.
    Box {
        /// Full edge lengths (m).
        size: [f32; 3],
    },
}

/// Why a shape or its φ vector was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeError {
    /// A dimension is zero, negative or not finite; the index is its place in φ.
    BadDimension(usize),
    /// The first element of φ names no primitive type.
    UnknownType,
}

impl core::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ShapeError::BadDimension(i) => {
                write!(f, "dimension φ[{i}] must be a finite positive length")
            }
            ShapeError::UnknownType => write!(
                f,
                "φ[0] names no primitive type (0 sphere, 1 cylinder, 2 box)"
            ),
        }
    }
}

impl core::error::Error for ShapeError {}

/// Length of the parameter vector φ: the type code, then up to three dimensions.
pub const PHI_LEN: usize = 4;

impl Shape {
    /// The parameter vector φ of 3.1: `[type, dims…]` with type 0 sphere, 1 cylinder, 2 box;
    /// unused trailing entries are 0.
    pub fn phi(&self) -> [f32; PHI_LEN] {
        match *self {
            Shape::Sphere { radius } => [0.0, radius, 0.0, 0.0],
            Shape::Cylinder { radius, height } => [1.0, radius, height, 0.0],
            Shape::Box { size } => [2.0, size[0], size[1], size[2]],
        }
    }

    /// The shape a φ vector describes, checked.
    pub fn from_phi(phi: &[f32; PHI_LEN]) -> Result<Shape, ShapeError> {
        let t = phi[0];
        let s = if t == 0.0 {
            Shape::Sphere { radius: phi[1] }
        } else if t == 1.0 {
            Shape::Cylinder {
                radius: phi[1],
                height: phi[2],
            }
        } else if t == 2.0 {
            Shape::Box {
                size: [phi[1], phi[2], phi[3]],
            }
        } else {
            return Err(ShapeError::UnknownType);
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks every dimension is a finite positive length.
    pub fn validate(&self) -> Result<(), ShapeError> {
        let phi = self.phi();
        let n = match self {
            Shape::Sphere { .. } => 1,
            Shape::Cylinder { .. } => 2,
            Shape::Box { .. } => 3,
        };
        for (i, &d) in phi.iter().enumerate().skip(1).take(n) {
            if !(d.is_finite() && d > 0.0) {
                return Err(ShapeError::BadDimension(i));
            }
        }
        Ok(())
    }

    /// The shape's box in its own frame.
    pub fn local_aabb(&self) -> Aabb {
        match *self {
            Shape::Sphere { radius: r } => Aabb::new(Point3::new(-r, -r, -r), Point3::new(r, r, r)),
            Shape::Cylinder {
                radius: r,
                height: h,
            } => Aabb::new(Point3::new(-r, -r, 0.0), Point3::new(r, r, h)),
            Shape::Box { size } => {
                let h = Vec3::new(size[0], size[1], size[2]) * 0.5;
                Aabb::new(Point3::from(-h), Point3::from(h))
            }
        }
    }

    /// The centre of the local bounding box and the radius of a ball around it holding the shape.
    pub fn local_bounding_ball(&self) -> (Point3, f32) {
        match *self {
            Shape::Sphere { radius } => (Point3::origin(), radius),
            Shape::Cylinder { radius, height } => (
                Point3::new(0.0, 0.0, height * 0.5),
                libm::sqrtf(radius * radius + 0.25 * height * height),
            ),
            Shape::Box { size } => (
                Point3::origin(),
                0.5 * libm::sqrtf(size[0] * size[0] + size[1] * size[1] + size[2] * size[2]),
            ),
        }
    }

    /// The farthest point of the shape in direction `d` (local frame): its support mapping.
    pub fn support_local(&self, d: &Vec3) -> Point3 {
        match *self {
            Shape::Sphere { radius } => {
                let n = d.norm();
                if n > 0.0 {
                    Point3::from(d * (radius / n))
                } else {
                    Point3::new(radius, 0.0, 0.0)
                }
            }
            Shape::Cylinder { radius, height } => {
                let r = libm::sqrtf(d.x * d.x + d.y * d.y);
                let (x, y) = if r > 0.0 {
                    (d.x * radius / r, d.y * radius / r)
                } else {
                    (0.0, 0.0)
                };
                Point3::new(x, y, if d.z > 0.0 { height } else { 0.0 })
            }
            Shape::Box { size } => Point3::new(
                if d.x >= 0.0 {
                    size[0] * 0.5
                } else {
                    -size[0] * 0.5
                },
                if d.y >= 0.0 {
                    size[1] * 0.5
                } else {
                    -size[1] * 0.5
                },
                if d.z >= 0.0 {
                    size[2] * 0.5
                } else {
                    -size[2] * 0.5
                },
            ),
        }
    }

    /// Whether `p` (local frame) lies inside or on the shape.
    pub fn contains_local(&self, p: &Point3) -> bool {
        match *self {
            Shape::Sphere { radius } => p.coords.norm_squared() <= radius * radius,
            Shape::Cylinder { radius, height } => {
                p.z >= 0.0 && p.z <= height && p.x * p.x + p.y * p.y <= radius * radius
            }
            Shape::Box { size } => {
                libm::fabsf(p.x) <= size[0] * 0.5
                    && libm::fabsf(p.y) <= size[1] * 0.5
                    && libm::fabsf(p.z) <= size[2] * 0.5
            }
        }
    }

    /// The solid's volume (m³).
    pub fn volume(&self) -> f32 {
        match *self {
            Shape::Sphere { radius: r } => 4.0 / 3.0 * core::f32::consts::PI * r * r * r,
            Shape::Cylinder {
                radius: r,
                height: h,
            } => core::f32::consts::PI * r * r * h,
            Shape::Box { size } => size[0] * size[1] * size[2],
        }
    }

    /// The same shape grown (`by` > 0) or shrunk (`by` < 0) by `by` on every side; dimensions
    /// never drop below zero.
    pub fn offset(&self, by: f32) -> Shape {
        match *self {
            Shape::Sphere { radius } => Shape::Sphere {
                radius: (radius + by).max(0.0),
            },
            Shape::Cylinder { radius, height } => Shape::Cylinder {
                radius: (radius + by).max(0.0),
                height: (height + 2.0 * by).max(0.0),
            },
            Shape::Box { size } => Shape::Box {
                size: [
                    (size[0] + 2.0 * by).max(0.0),
                    (size[1] + 2.0 * by).max(0.0),
                    (size[2] + 2.0 * by).max(0.0),
                ],
            },
        }
    }
}

/// A primitive placed in the world: shape plus `world_from_primitive` pose.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Primitive {
    /// Type and dimensions.
    pub shape: Shape,
    /// Pose of the primitive's origin in the world.
    pub pose: Pose,
}

impl Primitive {
    /// A primitive with the given shape and pose.
    pub fn new(shape: Shape, pose: Pose) -> Self {
        Self { shape, pose }
    }

    /// The same solid grown (`by` > 0) or shrunk (`by` < 0) by `by` on every side, about the
    /// same centre: [`Shape::offset`], with a cylinder's origin (its bottom face's centre)
    /// moved along its axis by `-by` so that its bottom moves as its top does.
    ///
    /// ```
    /// use gpmp_core::{Point3, Pose, Primitive, Shape};
    ///
    /// let can = Primitive::new(Shape::Cylinder { radius: 0.04, height: 0.2 }, Pose::identity());
    /// let inner = can.offset(-0.01);
    /// assert!(!inner.contains(&Point3::new(0.0, 0.0, 0.005)));
    /// assert!(inner.contains(&Point3::new(0.0, 0.0, 0.015)));
    /// assert!(!inner.contains(&Point3::new(0.0, 0.0, 0.195)));
    /// ```
    pub fn offset(&self, by: f32) -> Primitive {
        let shape = self.shape.offset(by);
        let pose = match (self.shape, shape) {
            (Shape::Cylinder { height, .. }, Shape::Cylinder { height: h, .. }) => {
                self.pose * Pose::translation(0.0, 0.0, 0.5 * (height - h))
            }
            _ => self.pose,
        };
        Primitive { shape, pose }
    }

    /// The world-frame bounding box (exact for spheres, tight on the box's corners otherwise).
    pub fn aabb(&self) -> Aabb {
        match self.shape {
            Shape::Sphere { radius: r } => {
                let c = self.pose.translation.vector;
                Aabb::new(
                    Point3::from(c - Vec3::repeat(r)),
                    Point3::from(c + Vec3::repeat(r)),
                )
            }
            Shape::Cylinder { radius, height } => {
                // Exact: the two end discs' extents along every world axis.
                let axis = self.pose.rotation * Vec3::z();
                let b = self.pose.translation.vector;
                let t = b + axis * height;
                let mut min = Point3::origin();
                let mut max = Point3::origin();
                for i in 0..3 {
                    let e = radius * libm::sqrtf((1.0 - axis[i] * axis[i]).max(0.0));
                    min[i] = b[i].min(t[i]) - e;
                    max[i] = b[i].max(t[i]) + e;
                }
                Aabb::new(min, max)
            }
            Shape::Box { .. } => Aabb::from_points(
                self.shape
                    .local_aabb()
                    .corners()
                    .iter()
                    .map(|c| self.pose * c),
            ),
        }
    }

    /// A ball holding the primitive: centre and radius.
    pub fn bounding_ball(&self) -> (Point3, f32) {
        let (c, r) = self.shape.local_bounding_ball();
        (self.pose * c, r)
    }

    /// Support mapping in the world frame.
    pub fn support(&self, d: &Vec3) -> Point3 {
        let local = self.pose.rotation.inverse_transform_vector(d);
        self.pose * self.shape.support_local(&local)
    }

    /// Whether the world point `p` lies inside or on the primitive.
    pub fn contains(&self, p: &Point3) -> bool {
        self.shape
            .contains_local(&self.pose.inverse_transform_point(p))
    }

    /// The outward unit normal of the surface nearest to the world point `p` (at a hit point:
    /// the surface normal there).
    pub fn surface_normal(&self, p: &Point3) -> Vec3 {
        let l = self.pose.inverse_transform_point(p);
        let n = match self.shape {
            Shape::Sphere { .. } => l.coords.try_normalize(1e-12).unwrap_or_else(Vec3::z),
            Shape::Cylinder { radius, height } => {
                let rho = libm::sqrtf(l.x * l.x + l.y * l.y);
                let (side, bottom, top) = ((rho - radius).abs(), l.z.abs(), (l.z - height).abs());
                if bottom < side && bottom <= top {
                    -Vec3::z()
                } else if top < side {
                    Vec3::z()
                } else if rho > 0.0 {
                    Vec3::new(l.x / rho, l.y / rho, 0.0)
                } else {
                    Vec3::x()
                }
            }
            Shape::Box { size } => {
                let mut best = (f32::INFINITY, Vec3::x());
                for a in 0..3 {
                    let h = size[a] * 0.5;
                    for sgn in [-1.0f32, 1.0] {
                        let d = (l[a] - sgn * h).abs();
                        if d < best.0 {
                            let mut n = Vec3::zeros();
                            n[a] = sgn;
                            best = (d, n);
                        }
                    }
                }
                best.1
            }
        };
        self.pose.rotation * n
    }

    /// The primitive moved by a world translation.
    pub fn translated(&self, d: &Vec3) -> Primitive {
        let mut p = *self;
        p.pose.translation.vector += d;
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn phi_round_trips_and_rejects_bad_dimensions() {
        for s in [
            Shape::Sphere { radius: 0.1 },
            Shape::Cylinder {
                radius: 0.05,
                height: 0.2,
            },
            Shape::Box {
                size: [0.1, 0.2, 0.3],
            },
        ] {
            assert_eq!(Shape::from_phi(&s.phi()), Ok(s));
        }
        assert_eq!(
            Shape::from_phi(&[1.0, 0.05, -0.2, 0.0]),
            Err(ShapeError::BadDimension(2))
        );
        assert_eq!(
            Shape::from_phi(&[0.0, f32::NAN, 0.0, 0.0]),
            Err(ShapeError::BadDimension(1))
        );
        assert_eq!(
            Shape::from_phi(&[7.0, 1.0, 1.0, 1.0]),
            Err(ShapeError::UnknownType)
        );
    }

    #[test]
    fn cylinder_aabb_is_exact_for_a_tilted_axis() {
        let pose = Pose::from_parts(
            Translation3::new(0.3, 0.2, 0.1),
            UnitQuaternion::from_euler_angles(0.7, 0.3, 1.1),
        );
        let p = Primitive::new(
            Shape::Cylinder {
                radius: 0.05,
                height: 0.2,
            },
            pose,
        );
        let bb = p.aabb();
        // Every support point lies inside, and the support along each axis reaches the faces.
        for i in 0..3 {
            let mut d = Vec3::zeros();
            d[i] = 1.0;
            assert!((p.support(&d)[i] - bb.max[i]).abs() < 1e-5);
            assert!((p.support(&-d)[i] - bb.min[i]).abs() < 1e-5);
        }
    }
}
