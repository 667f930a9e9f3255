//! Small random scenes for core's integration tests.
#![allow(dead_code)]

use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use nalgebra::{Translation3, UnitQuaternion};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const CELLS: usize = 4096;
pub const RAYS: usize = 64 * 48;

pub struct Rng(pub ChaCha8Rng);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(ChaCha8Rng::seed_from_u64(seed))
    }
    pub fn unit(&mut self) -> f32 {
        self.0.next_u32() as f32 / u32::MAX as f32
    }
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.unit()
    }
}

/// A 0.4 × 0.3 × 0.24 m task space of 2 cm cells, seen by a 64 × 48 camera from the front.
pub fn small_world() -> (GridSpec, Camera) {
    let grid = GridSpec::covering(Point3::origin(), Vec3::new(0.4, 0.3, 0.24), 0.02).unwrap();
    let pose = Camera::look_at(
        Point3::new(0.2, -0.55, 0.5),
        Point3::new(0.2, 0.15, 0.06),
        Vec3::z(),
    )
    .unwrap();
    let cam = Camera::new(Intrinsics::from_fov(64, 48, 60f32.to_radians()), pose).unwrap();
    (grid, cam)
}

pub fn random_objects(rng: &mut Rng, n: usize, grid: &GridSpec) -> ObjectSet {
    let bounds = grid.aabb();
    let mut set = ObjectSet::new();
    let mut prims: Vec<Primitive> = Vec::new();
    while prims.len() < n {
        let shape = match (rng.unit() * 3.0) as u32 {
            0 => Shape::Sphere {
                radius: rng.range(0.02, 0.045),
            },
            1 => Shape::Cylinder {
                radius: rng.range(0.015, 0.04),
                height: rng.range(0.04, 0.15),
            },
            _ => Shape::Box {
                size: [
                    rng.range(0.03, 0.09),
                    rng.range(0.02, 0.07),
                    rng.range(0.04, 0.15),
                ],
            },
        };
        let z = match shape {
            Shape::Sphere { radius } => radius,
            Shape::Cylinder { .. } => 0.0,
            Shape::Box { size } => size[2] * 0.5,
        };
        let yaw = if matches!(shape, Shape::Box { .. }) {
            rng.range(0.0, std::f32::consts::PI)
        } else {
            0.0
        };
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        let x = rng.range(bounds.min.x + 0.05, bounds.max.x - 0.05);
        let y = rng.range(bounds.min.y + 0.05, bounds.max.y - 0.05);
        let p = Primitive::new(shape, Pose::from_parts(Translation3::new(x, y, z), rot));
        let bb = p.aabb();
        if bb.min.x < bounds.min.x
            || bb.max.x > bounds.max.x
            || bb.min.y < bounds.min.y
            || bb.max.y > bounds.max.y
        {
            continue;
        }
        if prims.iter().all(|q| gjk_distance(q, &p) > 0.005) {
            prims.push(p);
            set.push(Object::single(p)).unwrap();
        }
    }
    set
}
