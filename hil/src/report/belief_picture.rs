//! Pictures of the belief like Figs. 3.6 and 4.3: the voxel grid rendered from an oblique
//! viewpoint beside the sensor's (so what the sensor cannot see shows) and from above; objects
//! in their colours, occluded cells black, the table green, free space clear.

use std::path::Path;

use anyhow::{Context, Result};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::{label_object, Belief, FREE, OCCLUDED};
use gpmp_core::geometry::math::{Point3, Vec3};
use image::{Rgb, RgbImage};

/// Distinct object colours.
pub const PALETTE: [[u8; 3]; 8] = [
    [200, 40, 40],
    [40, 90, 210],
    [230, 160, 20],
    [150, 50, 180],
    [20, 160, 160],
    [120, 80, 40],
    [220, 90, 170],
    [90, 90, 90],
];
const OCCLUDED_RGB: [u8; 3] = [25, 25, 25];
const TABLE_RGB: [u8; 3] = [90, 170, 90];
const BACKGROUND: [u8; 3] = [255, 255, 255];

fn shade(c: [u8; 3], f: f32) -> Rgb<u8> {
    Rgb([
        (c[0] as f32 * f) as u8,
        (c[1] as f32 * f) as u8,
        (c[2] as f32 * f) as u8,
    ])
}

fn label_rgb(label: u8) -> [u8; 3] {
    match label {
        OCCLUDED => OCCLUDED_RGB,
        l => label_object(l)
            .map(|o| PALETTE[o % PALETTE.len()])
            .unwrap_or(BACKGROUND),
    }
}

/// Casts one view through the voxel grid: the first cell that is not free gives the colour,
/// shaded by which face the ray entered; rays that leave through the bottom show the table.
pub fn render_view<const N: usize>(belief: &Belief<N>, cam: &Camera) -> RgbImage {
    let g = belief.grid();
    let bb = g.aabb();
    let (w, h) = (cam.intrinsics.width as u32, cam.intrinsics.height as u32);
    let mut img = RgbImage::from_pixel(w, h, Rgb(BACKGROUND));
    for v in 0..h {
        for u in 0..w {
            let ray = cam.ray(u as u16, v as u16);
            let mut colour = None;
            let mut t_prev =
                gpmp_core::geometry::ray::ray_aabb(&ray, &bb).map(|(t0, _)| t0.max(0.0));
            let mut last_exit = None;
            g.traverse(&ray, |c, t_exit| {
                let l = belief.label(c);
                if l != FREE {
                    // Which face the ray came in through: the coordinate on a cell boundary.
                    let p = ray.at(t_prev.unwrap_or(0.0));
                    let rel = (p - g.origin()) / g.voxel();
                    let near = |a: usize| (rel[a] - rel[a].round()).abs();
                    let f = if near(2) <= near(0).min(near(1)) {
                        1.0
                    } else if near(0) <= near(1) {
                        0.8
                    } else {
                        0.62
                    };
                    colour = Some(shade(label_rgb(l), f));
                    return false;
                }
                t_prev = Some(t_exit);
                last_exit = Some(t_exit);
                true
            });
            let pix = colour.or_else(|| {
                last_exit.and_then(|t| {
                    let p = ray.at(t);
                    ((p.z - bb.min.z).abs() < g.voxel() * 0.01).then(|| {
                        let checker = ((((p.x - bb.min.x) / 0.1).floor()
                            + ((p.y - bb.min.y) / 0.1).floor())
                            as i64)
                            % 2
                            == 0;
                        shade(TABLE_RGB, if checker { 1.0 } else { 0.9 })
                    })
                })
            });
            if let Some(p) = pix {
                img.put_pixel(u, v, p);
            }
        }
    }
    img
}

/// The oblique viewpoint of the pictures: from behind and to the right, above — looking at
/// what the sensor cannot see.
pub fn oblique_camera(bb: &gpmp_core::geometry::math::Aabb, k: Intrinsics) -> Camera {
    let c = nalgebra::center(&bb.min, &bb.max);
    let diag = (bb.max - bb.min).norm();
    let eye = Point3::new(
        c.x + 0.35 * diag,
        bb.max.y + 0.55 * diag,
        bb.max.z + 0.45 * diag,
    );
    Camera {
        intrinsics: k,
        pose: Camera::look_at(eye, Point3::new(c.x, c.y, bb.min.z), Vec3::z())
            .unwrap_or_else(gpmp_core::geometry::math::Pose::identity),
    }
}

/// The belief drawn from two viewpoints side by side (oblique from the back-right, and from
/// straight above), 960 × 360 pixels.
pub fn belief_image<const N: usize>(belief: &Belief<N>) -> RgbImage {
    let bb = belief.grid().aabb();
    let c = nalgebra::center(&bb.min, &bb.max);
    let diag = (bb.max - bb.min).norm();
    let k = Intrinsics::from_fov(480, 360, 50f32.to_radians());
    let oblique = oblique_camera(&bb, k);
    // Top: straight down (image up = world +y).
    let top_eye = Point3::new(c.x, c.y, bb.min.z + 1.15 * diag);
    let top_pose = Camera::look_at(top_eye, Point3::new(c.x, c.y, bb.min.z), Vec3::y())
        .unwrap_or_else(gpmp_core::geometry::math::Pose::identity);
    let top = Camera {
        intrinsics: k,
        pose: top_pose,
    };
    let a = render_view(belief, &oblique);
    let b = render_view(belief, &top);
    let mut out = RgbImage::from_pixel(960, 360, Rgb(BACKGROUND));
    image::imageops::overlay(&mut out, &a, 0, 0);
    image::imageops::overlay(&mut out, &b, 480, 0);
    out
}

/// Writes [`belief_image`] as a PNG.
pub fn write_belief_png<const N: usize>(belief: &Belief<N>, path: &Path) -> Result<()> {
    belief_image(belief)
        .save(path)
        .with_context(|| format!("writing {}", path.display()))
}
