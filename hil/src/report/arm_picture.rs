//! Pictures of the arm's side of planning: the grasp candidates of each primitive (Fig. 3.5)
//! and one planned pick-and-place drawn over the belief.

use std::path::Path;

use anyhow::{Context, Result};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::motion::collision::{capsules, Capsule, MAX_CAPSULES};
use gpmp_core::motion::grasp::{candidates, GraspParams};
use gpmp_core::motion::pickplace::{ArmSetup, PickPlacePlan};
use gpmp_core::motion::rrt::Q;
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut};

const APPROACH: Rgb<u8> = Rgb([30, 80, 220]);
const JAWS: Rgb<u8> = Rgb([220, 40, 40]);
const PATH: Rgb<u8> = Rgb([240, 140, 0]);
const ARM: Rgb<u8> = Rgb([60, 60, 60]);

fn project(cam: &Camera, p: &Point3) -> Option<(f32, f32)> {
    cam.project(p)
}

/// A line `width` pixels wide between two world points, where both are in front of the camera.
fn line(img: &mut RgbImage, cam: &Camera, a: &Point3, b: &Point3, width: i32, c: Rgb<u8>) {
    let (Some(pa), Some(pb)) = (project(cam, a), project(cam, b)) else {
        return;
    };
    if width <= 1 {
        draw_line_segment_mut(img, pa, pb, c);
        return;
    }
    let steps = ((pb.0 - pa.0).hypot(pb.1 - pa.1) / 2.0)
        .ceil()
        .clamp(1.0, 4000.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        let (x, y) = (pa.0 + (pb.0 - pa.0) * t, pa.1 + (pb.1 - pa.1) * t);
        draw_filled_circle_mut(img, (x as i32, y as i32), width / 2, c);
    }
}

/// A primitive ray-cast from `cam`, shaded by how squarely each ray meets it.
fn render_primitive(p: &Primitive, cam: &Camera) -> RgbImage {
    let (w, h) = (cam.intrinsics.width as u32, cam.intrinsics.height as u32);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let eps = 1e-3;
    for v in 0..h {
        for u in 0..w {
            let ray = cam.ray(u as u16, v as u16);
            let Some(t) = p.ray_entry(&ray) else { continue };
            // Depth differences to the neighbouring rays give the surface's slope.
            let slope = [(1u16, 0u16), (0, 1)]
                .iter()
                .filter_map(|&(du, dv)| {
                    let r2 = cam.ray((u as u16).saturating_add(du), (v as u16).saturating_add(dv));
                    p.ray_entry(&r2).map(|t2| (t2 - t).abs())
                })
                .fold(0.0f32, f32::max);
            let f = (1.0 / (1.0 + slope / (t * eps * 2.0))).clamp(0.35, 1.0);
            let g = (205.0 * f) as u8;
            img.put_pixel(u, v, Rgb([g, g, (g as f32 * 0.9) as u8]));
        }
    }
    img
}

/// The grasp candidates of a sphere, a box and a cylinder with `params` (3.5.1, Fig. 3.5):
/// each candidate's approach (blue, from 6 cm out to the grasp point) and its jaws (red, across
/// the width they close on). Three 400 × 400 panels side by side.
pub fn grasp_candidates_image(params: &GraspParams) -> RgbImage {
    let shapes = [
        Shape::Sphere { radius: 0.045 },
        Shape::Box {
            size: [0.06, 0.09, 0.16],
        },
        Shape::Cylinder {
            radius: 0.035,
            height: 0.12,
        },
    ];
    let mut out = RgbImage::from_pixel(1200, 400, Rgb([255, 255, 255]));
    for (i, shape) in shapes.into_iter().enumerate() {
        let z = match shape {
            Shape::Sphere { radius } => radius,
            Shape::Box { size } => size[2] * 0.5,
            Shape::Cylinder { .. } => 0.0,
        };
        let prim = Primitive::new(shape, Pose::translation(0.0, 0.0, z));
        let cam = Camera {
            intrinsics: Intrinsics::from_fov(400, 400, 40f32.to_radians()),
            pose: Camera::look_at(
                Point3::new(0.42, -0.36, 0.38),
                Point3::new(0.0, 0.0, 0.07),
                Vec3::z(),
            )
            .unwrap_or_else(Pose::identity),
        };
        let mut img = render_primitive(&prim, &cam);
        for g in candidates(&prim, params).iter() {
            let o = Point3::from(g.pose.translation.vector);
            let approach = g.pose.rotation * Vec3::z();
            let jaw = g.pose.rotation * Vec3::y();
            line(&mut img, &cam, &(o - approach * 0.06), &o, 1, APPROACH);
            let half = jaw * (0.5 * g.width);
            line(&mut img, &cam, &(o - half), &(o + half), 1, JAWS);
        }
        image::imageops::overlay(&mut out, &img, 400 * i as i64, 0);
    }
    out
}

/// A planned pick-and-place over the belief, seen from the front left and above so that the
/// arm behind the table shows: the tool's path (orange) through every trajectory waypoint,
/// and the arm (grey capsules' axes) at the start, at the grasp and at the release.
pub fn pick_place_image<const N: usize>(
    belief: &Belief<N>,
    arm: &ArmSetup,
    plan: &PickPlacePlan,
) -> RgbImage {
    let bb = belief.grid().aabb();
    let c = nalgebra::center(&bb.min, &bb.max);
    let ext = bb.max - bb.min;
    let eye = Point3::new(
        bb.min.x - 0.9 * ext.x.max(0.5),
        bb.min.y - 1.4 * ext.y.max(0.5),
        bb.min.z + 1.3,
    );
    let cam = Camera {
        intrinsics: Intrinsics::from_fov(800, 600, 50f32.to_radians()),
        pose: Camera::look_at(eye, Point3::new(c.x, bb.max.y, bb.min.z + 0.25), Vec3::z())
            .unwrap_or_else(Pose::identity),
    };
    let mut img = crate::report::belief_picture::render_view(belief, &cam);
    let dof = arm.chain.dof();
    let shape = arm.shape.opened(plan.opening);
    let tool = |q: &Q| Point3::from(arm.chain.fk(&q[..dof]).translation.vector);
    for w in plan.waypoints.windows(2) {
        for s in 0..20 {
            let lerp = |t: f32| -> Q {
                let mut q = w[0];
                for i in 0..dof {
                    q[i] = w[0][i] + (w[1][i] - w[0][i]) * t;
                }
                q
            };
            let (a, b) = (lerp(s as f32 / 20.0), lerp((s + 1) as f32 / 20.0));
            line(&mut img, &cam, &tool(&a), &tool(&b), 3, PATH);
        }
    }
    let poses = [0, plan.close_at, plan.open_at];
    for &i in &poses {
        let Some(q) = plan.waypoints.get(i) else {
            continue;
        };
        let mut caps = [Capsule {
            a: Point3::origin(),
            b: Point3::origin(),
            radius: 0.0,
        }; MAX_CAPSULES];
        let n = capsules(&arm.chain, &shape, &q[..dof], &mut caps);
        for c in &caps[..n] {
            line(&mut img, &cam, &c.a, &c.b, 4, ARM);
        }
    }
    img
}

/// Writes an image as a PNG.
pub fn save(img: &RgbImage, path: &Path) -> Result<()> {
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}
