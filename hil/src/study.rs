//! The simulation study of 4.2: task spaces, the object set, the camera, random scenes.

use anyhow::{bail, Result};
use gpmp_core::camera::{Camera, Intrinsics};
use gpmp_core::distance::gjk_distance;
use gpmp_core::grid::GridSpec;
use gpmp_core::math::{Point3, Pose, Vec3};
use gpmp_core::primitive::{Primitive, Shape};
use nalgebra::{Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scene::{Scene, SceneObject};

/// The two task spaces of 4.2.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, clap::ValueEnum)]
pub enum Size {
    /// 1 × 0.5 × 0.5 m.
    Large,
    /// 0.5 × 0.5 × 0.5 m.
    Small,
}

impl Size {
    /// Task-space extent (m).
    pub fn extent(self) -> Vec3 {
        match self {
            Size::Large => Vec3::new(1.0, 0.5, 0.5),
            Size::Small => Vec3::new(0.5, 0.5, 0.5),
        }
    }
    /// Name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Size::Large => "large",
            Size::Small => "small",
        }
    }
}

/// Voxel edge of the study (2 cm).
pub const VOXEL: f32 = 0.02;

/// The study's objects, YCB-like groceries of one primitive each; a scene of N objects holds
/// the first N, so scenes with the same N hold the same objects.
pub fn catalogue() -> [(&'static str, Shape); 6] {
    [
        ("cracker box", Shape::Box { size: [0.16, 0.06, 0.21] }),
        ("coffee can", Shape::Cylinder { radius: 0.051, height: 0.14 }),
        ("sugar box", Shape::Box { size: [0.09, 0.038, 0.175] }),
        ("softball", Shape::Sphere { radius: 0.048 }),
        ("soup can", Shape::Cylinder { radius: 0.033, height: 0.101 }),
        ("wood block", Shape::Box { size: [0.085, 0.085, 0.2] }),
    ]
}

/// The Kinect / Xtion-class depth camera (640 × 480, fx = fy = 570.3 px: 58.6° × 45.6°),
/// decimated 4× for the belief's rays (160 × 120 rays, 0.4° apart: a 2 cm cell 1.6 m away is
/// crossed by at least two).
pub fn intrinsics() -> Intrinsics {
    Intrinsics { width: 640, height: 480, fx: 570.3, fy: 570.3, cx: 319.5, cy: 239.5 }.decimated(4)
}

/// The study's camera for a task space (the thesis gives none): in front of the table's long
/// side, centred on it, 0.9 m in front of the task space's front edge and 0.8 m above the
/// table, looking at the point 0.15 m above the table's centre (about 30° down). From there
/// every cell of the empty task space is crossed by a ray (`check_coverage`), with margin:
/// aiming 0.05 m higher or lower still covers it, while six objects hide 700–1000 voxels
/// behind them.
pub fn camera_for(grid: &GridSpec) -> Camera {
    let bb = grid.aabb();
    let cx = 0.5 * (bb.min.x + bb.max.x);
    let cy = 0.5 * (bb.min.y + bb.max.y);
    let eye = Point3::new(cx, bb.min.y - 0.9, bb.min.z + 0.8);
    let target = Point3::new(cx, cy, bb.min.z + 0.15);
    let pose = Camera::look_at(eye, target, Vec3::z()).unwrap_or_else(Pose::identity);
    Camera { intrinsics: intrinsics(), pose }
}

/// The grid over a task space with its lower corner at the world origin (table top z = 0).
pub fn grid_for(size: Size) -> GridSpec {
    GridSpec::covering(Point3::origin(), size.extent(), VOXEL).unwrap_or_else(|_| unreachable!("the study's grids are valid"))
}

/// Least gap between objects of a generated scene (m).
const MIN_GAP: f32 = 0.005;

/// Random scene `index` with the first `n` catalogue objects resting on the table at random
/// positions and yaws, none overlapping: the scene is a function of (size, n, index, seed).
pub fn random_scene(size: Size, n: usize, index: usize, seed: u64) -> Result<Scene> {
    let cat = catalogue();
    if n == 0 || n > cat.len() {
        bail!("objects: the study has 1 to {} objects (got {n})", cat.len());
    }
    let grid = grid_for(size);
    let camera = camera_for(&grid);
    let bounds = grid.aabb();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (size as u64) << 40 ^ (n as u64) << 32 ^ index as u64);
    'attempt: for _ in 0..200 {
        let mut placed: Vec<SceneObject> = Vec::new();
        for (name, shape) in cat.iter().take(n) {
            let mut ok = None;
            for _ in 0..500 {
                let yaw = match shape {
                    Shape::Box { .. } => rng.random_range(0.0..std::f32::consts::PI),
                    _ => 0.0,
                };
                let z = match *shape {
                    Shape::Sphere { radius } => radius,
                    Shape::Cylinder { .. } => 0.0,
                    Shape::Box { size } => size[2] * 0.5,
                };
                let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
                let probe = Primitive::new(*shape, Pose::from_parts(Translation3::new(0.0, 0.0, z), rot));
                let bb = probe.aabb();
                let (lx, hx) = (bounds.min.x - bb.min.x, bounds.max.x - bb.max.x);
                let (ly, hy) = (bounds.min.y - bb.min.y, bounds.max.y - bb.max.y);
                if lx >= hx || ly >= hy {
                    break;
                }
                let p = Primitive::new(*shape, Pose::from_parts(Translation3::new(rng.random_range(lx..hx), rng.random_range(ly..hy), z), rot));
                if placed.iter().all(|o| gjk_distance(&o.primitive, &p) >= MIN_GAP) {
                    ok = Some(p);
                    break;
                }
            }
            match ok {
                Some(p) => placed.push(SceneObject { name: name.to_string(), primitive: p }),
                None => continue 'attempt,
            }
        }
        return Ok(Scene { grid, camera, objects: placed });
    }
    bail!("could not place {n} objects in the {} task space", size.name())
}
