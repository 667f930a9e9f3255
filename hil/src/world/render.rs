//! The simulated depth camera: renders the world into a 640 × 480 u16 depth image in
//! millimetres (0 = no return), with the structured-light error model of
//! [`gpmp_core::belief::sensor`] (Nguyen et al. 2012 for axial and lateral noise, Khoshelham &
//! Elberink 2012 for disparity quantisation), no return at grazing incidence, beyond the range
//! limits, and — as structured-light sensors do — at many depth edges.

use gpmp_core::belief::camera::Camera;
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::geometry::math::{Point3, Vec3};
use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::geometry::primitive::Primitive;
use gpmp_core::geometry::ray::Ray;
use rand::Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

use crate::world::scene::Scene;

/// Label of a pixel that sees the table in [`Frame::truth`].
pub const TABLE: u8 = 254;
/// Label of a pixel that sees nothing (or the floor).
pub const NOTHING: u8 = 255;

/// One rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The camera it was taken with (640 × 480).
    pub camera: Camera,
    /// Depth along the optical axis, mm, row-major; 0 = no return.
    pub depth: Vec<u16>,
    /// What each pixel's noise-free ray strikes: an object index, [`TABLE`] or [`NOTHING`].
    pub truth: Vec<u8>,
}

/// The full-resolution camera of the study: the same pose as the belief's rays, 640 × 480.
pub fn full_camera(scene: &Scene) -> Camera {
    Camera {
        intrinsics: gpmp_core::scenes::tabletop::depth_intrinsics(),
        pose: scene.camera.pose,
    }
}

/// Half-width of the table beyond the task space on every side (m); below it, the floor.
const TABLE_MARGIN: f32 = 0.25;
const FLOOR_DROP: f32 = 0.75;
/// The room's wall behind the table, this far behind the task space's back edge (m): rays
/// over the table return from it, as they do in a room.
const WALL_BEHIND: f32 = 1.5;
/// A neighbour this much nearer or farther (m) makes a pixel a depth edge.
const EDGE_JUMP: f32 = 0.03;
/// Chance a depth-edge pixel returns nothing.
const EDGE_DROPOUT: f64 = 0.6;

struct Hit {
    t: f32,
    normal: Vec3,
    label: u8,
}

/// Every primitive of the objects with the pixels its rays can meet (its box's projection,
/// grown by `SLACK` pixels for the lateral noise's offsets): a pixel tests only the primitives
/// whose rectangle holds it.
struct Visible {
    prims: Vec<(u8, Primitive, [f32; 4])>,
}

/// Pixels a noisy ray may stray from its pixel and still be tested against the rectangles.
const SLACK: f32 = 3.0;

impl Visible {
    fn new(objects: &ObjectSet, camera: &Camera) -> Self {
        let mut prims = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            for p in o.primitives() {
                let r = camera.rect_of(&p.aabb());
                prims.push((
                    i as u8,
                    p,
                    [
                        r.u0 as f32 - SLACK,
                        r.u1 as f32 + SLACK,
                        r.v0 as f32 - SLACK,
                        r.v1 as f32 + SLACK,
                    ],
                ));
            }
        }
        Self { prims }
    }
}

fn cast(vis: &Visible, scene: &Scene, ray: &Ray, (u, v): (f32, f32)) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    for &(i, p, r) in &vis.prims {
        if u < r[0] || u >= r[1] || v < r[2] || v >= r[3] {
            continue;
        }
        {
            if let Some(t) = p.ray_entry(ray) {
                if t > 0.0 && best.as_ref().is_none_or(|b| t < b.t) {
                    best = Some(Hit {
                        t,
                        normal: p.surface_normal(&ray.at(t)),
                        label: i,
                    });
                }
            }
        }
    }
    // The table top, a rectangle around the task space, and the floor below it.
    let bb = scene.grid.aabb();
    for (z, label, bounded) in [
        (bb.min.z, TABLE, true),
        (bb.min.z - FLOOR_DROP, NOTHING, false),
    ] {
        if ray.dir.z.abs() > 1e-9 {
            let t = (z - ray.origin.z) / ray.dir.z;
            let p = ray.at(t);
            let inside = !bounded
                || (p.x >= bb.min.x - TABLE_MARGIN
                    && p.x <= bb.max.x + TABLE_MARGIN
                    && p.y >= bb.min.y - TABLE_MARGIN
                    && p.y <= bb.max.y + TABLE_MARGIN);
            if t > 0.0 && inside && best.as_ref().is_none_or(|b| t < b.t) {
                best = Some(Hit {
                    t,
                    normal: Vec3::z(),
                    label,
                });
            }
        }
    }
    // The wall behind the table (+y).
    if ray.dir.y > 1e-9 {
        let t = (bb.max.y + WALL_BEHIND - ray.origin.y) / ray.dir.y;
        if t > 0.0 && best.as_ref().is_none_or(|b| t < b.t) {
            best = Some(Hit {
                t,
                normal: -Vec3::y(),
                label: NOTHING,
            });
        }
    }
    best
}

fn ray_at(camera: &Camera, u: f32, v: f32) -> Ray {
    let k = &camera.intrinsics;
    let d = Vec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    Ray::new(camera.position(), camera.pose.rotation * d)
}

/// Renders `objects` (the world's true objects) as `camera` sees them; `noise` adds the
/// sensor's errors from the given generator, `None` gives the ideal depth (still rounded to
/// millimetres and without returns outside the sensor's range).
pub fn render(
    scene: &Scene,
    objects: &ObjectSet,
    camera: &Camera,
    noise: Option<&mut dyn rand::RngCore>,
    model: &SensorModel,
) -> Frame {
    let k = camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let axis = camera.pose.rotation * Vec3::z();
    let eye = camera.position();
    let mut clean = vec![0f32; w * h];
    let mut theta = vec![0f32; w * h];
    let mut truth = vec![NOTHING; w * h];
    let vis = Visible::new(objects, camera);
    for v in 0..h {
        for u in 0..w {
            let ray = ray_at(camera, u as f32, v as f32);
            if let Some(hit) = cast(&vis, scene, &ray, (u as f32, v as f32)) {
                let i = u + w * v;
                let p: Point3 = ray.at(hit.t);
                clean[i] = (p - eye).dot(&axis);
                theta[i] = (-ray.dir.dot(&hit.normal)).clamp(-1.0, 1.0).acos();
                truth[i] = hit.label;
            }
        }
    }
    let mut depth = vec![0u16; w * h];
    let mut rng = noise;
    for v in 0..h {
        for u in 0..w {
            let i = u + w * v;
            let z0 = clean[i];
            if z0 <= 0.0 || theta[i] > model.max_incidence {
                continue;
            }
            let z = match rng.as_deref_mut() {
                None => z0,
                Some(r) => {
                    // Depth edges: structured light loses many of them.
                    let edge = [
                        (u.wrapping_sub(1), v),
                        (u + 1, v),
                        (u, v.wrapping_sub(1)),
                        (u, v + 1),
                    ]
                    .iter()
                    .any(|&(x, y)| x < w && y < h && (clean[x + w * y] - z0).abs() > EDGE_JUMP);
                    if edge && r.random_bool(EDGE_DROPOUT) {
                        continue;
                    }
                    // Lateral noise: the pattern is read slightly off the pixel.
                    let sl = model.lateral_sigma_px(theta[i]);
                    let du: f32 = StandardNormal.sample(r);
                    let dv: f32 = StandardNormal.sample(r);
                    let (uu, vv) = (u as f32 + du * sl, v as f32 + dv * sl);
                    let ray = ray_at(camera, uu, vv);
                    let Some(hit) = cast(&vis, scene, &ray, (uu, vv)) else {
                        continue;
                    };
                    let zl = (ray.at(hit.t) - eye).dot(&axis);
                    let th = (-ray.dir.dot(&hit.normal)).clamp(-1.0, 1.0).acos();
                    if th > model.max_incidence {
                        continue;
                    }
                    let n = Normal::new(0.0f32, model.axial_sigma(zl, th))
                        .map(|d| d.sample(r))
                        .unwrap_or(0.0);
                    model.quantise(zl + n)
                }
            };
            if z < model.min_range || z > model.max_range {
                continue;
            }
            depth[i] = (z * 1000.0).round().clamp(1.0, u16::MAX as f32) as u16;
        }
    }
    Frame {
        camera: *camera,
        depth,
        truth,
    }
}
