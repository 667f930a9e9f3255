//! Perception scored on real frames with per-pixel object labels (organized PCD clouds of the
//! Object Segmentation Database, Richtsfeld et al.; the modified mOSD set, Alexandrov): each
//! frame goes the way a frame without a camera_info or a pose would — intrinsics recovered
//! from the organized points, the world from the supporting plane — through Algorithm 2 and
//! into a belief, and is scored against its labels.
//!
//! Per labelled object: **found** when one gpmp object explains at least half of its labelled
//! pixels; its pixel **precision** and **recall**: the pixels where that object's primitives,
//! rendered back into the image, are the first surface a pixel's ray meets, against the
//! labelled ones. **Unsafe points**: labelled object points that fall in a cell the belief
//! calls free (the planner would take them for empty space).

use anyhow::{anyhow, Context, Result};
use gpmp_adapter::cmd::segment::{support_pose, Buffers};
use gpmp_adapter::formats::pcd::OrganizedCloud;
use gpmp_core::belief::camera::Camera;
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::{Belief, FREE};
use gpmp_core::capacity::CELLS;
use gpmp_core::geometry::math::{Point3, Vec3};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::{objects_of, Fit, SegmentConfig};
use gpmp_core::perception::unexplained::SURFACE_TOLERANCE;
use rand::SeedableRng;

/// The mOSD label of pixel `i` is `10·object + part`: 0 no return, 1–9 the table, 20 and up
/// the objects (object 2, 3, …).
pub fn object_of_label(label: u32) -> Option<u32> {
    (label >= 20).then_some(label / 10)
}

/// The learn set's categories, by frame number (the set's own split, `SOURCE.md`).
pub fn category(frame: u32) -> &'static str {
    match frame {
        0..=16 => "boxes",
        17..=24 => "stacked boxes",
        25..=32 => "occluded",
        _ => "cylindric",
    }
}

/// One labelled object's score.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectScore {
    /// The label's object number.
    pub label: u32,
    /// Its labelled pixels with a return.
    pub pixels: usize,
    /// Pixels of the best-matching gpmp object (rendered) that carry this label.
    pub hits: usize,
    /// All pixels the best-matching gpmp object renders to (0 when none matches).
    pub rendered: usize,
    /// One gpmp object explains at least half of its labelled pixels.
    pub found: bool,
}

/// An upright cylinder of the labels (a can, a tin, a mug's body: its labelled points above
/// the table lie on a vertical circle) against gpmp's fit of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UprightCylinder {
    /// The label's object number.
    pub label: u32,
    /// Radius of the least-squares circle through its labelled points (world x, y; m).
    pub radius: f64,
    /// That circle's centre (world x, y; m).
    pub centre: [f64; 2],
    /// The primitive that took most of its pixels, when that is an upright cylinder: its
    /// radius's error and its axis's distance from the circle's centre (m).
    pub fitted: Option<(f64, f64)>,
}

/// Points above the table (m) that an upright cylinder's circle is fitted to.
const CIRCLE_ABOVE: f32 = 0.015;

/// The least-squares circle (Kåsa's algebraic fit: x² + y² + D x + E y + F = 0) through
/// `xy`: its centre and radius, `None` for fewer than 3 points or collinear ones.
pub fn circle_fit(xy: &[[f64; 2]]) -> Option<([f64; 2], f64)> {
    if xy.len() < 3 {
        return None;
    }
    let (mut a, mut b) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
    for &[x, y] in xy {
        let row = [x, y, 1.0];
        let rhs = -(x * x + y * y);
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += row[i] * row[j];
            }
            b[i] += row[i] * rhs;
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let sol = m.lu().solve(&nalgebra::Vector3::new(b[0], b[1], b[2]))?;
    let (cx, cy) = (-sol[0] / 2.0, -sol[1] / 2.0);
    let r2 = cx * cx + cy * cy - sol[2];
    (r2 > 0.0).then(|| ([cx, cy], r2.sqrt()))
}

/// The labelled objects whose points above the table lie on a vertical circle — after one
/// round of dropping points more than 1 cm off it (a mug's handle), at least 200 points and
/// 80 % of them remain, within 4 mm RMS, and they stand at least a radius high — each with
/// the primitive of `fits` that took most of its pixels (`segment_of`), if an upright
/// cylinder.
pub fn upright_cylinders(
    world: &[Point3],
    labels: &[u32],
    depth: &[u16],
    fits: &[gpmp_core::perception::segment::Fit],
    segment_of: &[u8],
) -> Vec<UprightCylinder> {
    let mut ids: Vec<u32> = labels.iter().filter_map(|&l| object_of_label(l)).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut out = Vec::new();
    for id in ids {
        let mine: Vec<usize> = (0..world.len())
            .filter(|&i| depth[i] != 0 && object_of_label(labels[i]) == Some(id))
            .collect();
        let above: Vec<&Point3> = mine
            .iter()
            .map(|&i| &world[i])
            .filter(|p| p.z > CIRCLE_ABOVE)
            .collect();
        let xy = |ps: &[&Point3]| -> Vec<[f64; 2]> {
            ps.iter().map(|p| [p.x as f64, p.y as f64]).collect()
        };
        let Some((c, r)) = circle_fit(&xy(&above)) else {
            continue;
        };
        let off = |p: &Point3| (((p.x as f64 - c[0]).hypot(p.y as f64 - c[1])) - r).abs();
        let kept: Vec<&Point3> = above.iter().copied().filter(|p| off(p) <= 0.01).collect();
        let Some((c, r)) = circle_fit(&xy(&kept)) else {
            continue;
        };
        let off = |p: &Point3| ((p.x as f64 - c[0]).hypot(p.y as f64 - c[1])) - r;
        let rms = (kept.iter().map(|p| off(p).powi(2)).sum::<f64>() / kept.len() as f64).sqrt();
        let high = kept.iter().map(|p| p.z as f64).fold(0.0, f64::max);
        if kept.len() < 200 || kept.len() * 5 < above.len() * 4 || rms > 0.004 || high < r {
            continue;
        }
        let mut votes = vec![0usize; fits.len()];
        for &i in &mine {
            if let Some(v) = votes.get_mut(segment_of[i] as usize) {
                *v += 1;
            }
        }
        let fitted = (0..fits.len())
            .max_by_key(|&f| votes[f])
            .filter(|&f| votes[f] > 0)
            .and_then(|f| {
                let p = fits[f].primitive;
                let axis = p.pose.rotation * gpmp_core::Vec3::z();
                match p.shape {
                    gpmp_core::Shape::Cylinder { radius, .. } if axis.z > 0.95 => {
                        let t = p.pose.translation.vector;
                        Some((
                            (radius as f64 - r).abs(),
                            (t.x as f64 - c[0]).hypot(t.y as f64 - c[1]),
                        ))
                    }
                    _ => None,
                }
            });
        out.push(UprightCylinder {
            label: id,
            radius: r,
            centre: c,
            fitted,
        });
    }
    out
}

/// One frame's score.
#[derive(Clone, Debug)]
pub struct FrameScore {
    /// The frame's number in the set.
    pub frame: u32,
    /// The intrinsics recovered (fx, fy, cx, cy).
    pub intrinsics: [f32; 4],
    /// The median |z| of the table's labelled points in the recovered world (m).
    pub table_z_median: f32,
    /// The belief's voxel (m).
    pub voxel: f32,
    /// The primitives fitted.
    pub primitives: usize,
    /// The gpmp objects (primitives grouped).
    pub objects: usize,
    /// Per labelled object.
    pub scores: Vec<ObjectScore>,
    /// The labelled upright cylinders against their fits.
    pub cylinders: Vec<UprightCylinder>,
    /// Labelled object points in cells the belief calls free.
    pub unsafe_points: usize,
    /// Of those, the ones more than [`SURFACE_TOLERANCE`] above the table (the others are the
    /// feet of objects, which the table's filter takes for the table).
    pub unsafe_above: usize,
    /// Labelled object points inside the belief's grid.
    pub points_in_grid: usize,
    /// Segmentation time (ms).
    pub segment_ms: f64,
    /// The overlay picture's pixels (fits over the image).
    pub overlay: image::RgbImage,
}

/// The grid of the belief: over the table's points (those within 1 cm of z = 0 in the
/// recovered world, found without the labels), 0.4 m high, at the finest voxel of 1, 1.5, 2,
/// 3 or 4 cm whose cells the belief holds.
pub fn table_grid(points: &[Point3]) -> Result<GridSpec> {
    let (mut lo, mut hi) = (Vec3::repeat(f32::INFINITY), Vec3::repeat(f32::NEG_INFINITY));
    for p in points
        .iter()
        .filter(|p| p.x.is_finite() && p.z.abs() < 0.01)
    {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    if !(lo.x < hi.x && lo.y < hi.y) {
        return Err(anyhow!("no table points to lay the grid over"));
    }
    let size = Vec3::new(hi.x - lo.x, hi.y - lo.y, 0.4);
    for voxel in [0.01, 0.015, 0.02, 0.03, 0.04] {
        let g = GridSpec::covering(Point3::new(lo.x, lo.y, 0.0), size, voxel)?;
        if g.cells() <= CELLS {
            return Ok(g);
        }
    }
    Err(anyhow!(
        "the table ({:.2} × {:.2} m) needs more cells than a belief holds at 4 cm",
        size.x,
        size.y
    ))
}

/// The gpmp object (index into `objects`) whose primitives a pixel's ray meets first, per
/// pixel (`u32::MAX` for none).
pub fn render_objects(cam: &Camera, objects: &[Fit]) -> Vec<u32> {
    let k = cam.intrinsics;
    let mut out = vec![u32::MAX; cam.pixels()];
    let rects: Vec<_> = objects
        .iter()
        .map(|f| cam.rect_of(&f.primitive.aabb()))
        .collect();
    for v in 0..k.height {
        for u in 0..k.width {
            let ray = cam.ray(u, v);
            let mut best = f32::INFINITY;
            for (o, f) in objects.iter().enumerate() {
                if !rects[o].contains(u, v) {
                    continue;
                }
                if let Some(t) = f.primitive.ray_entry(&ray) {
                    if t > 0.0 && t < best {
                        best = t;
                        out[v as usize * k.width as usize + u as usize] = o as u32;
                    }
                }
            }
        }
    }
    out
}

/// Scores one labelled cloud.
pub fn score_frame(frame: u32, cloud: &OrganizedCloud, seed: u64) -> Result<FrameScore> {
    let labels = cloud
        .labels
        .as_ref()
        .ok_or_else(|| anyhow!("the cloud has no label field"))?;
    let k = cloud.intrinsics()?;
    let depth = cloud.depth_mm();
    let pose = support_pose(&depth, k, seed)?;
    let cam = Camera::new(k, pose).context("camera")?;
    let world: Vec<Point3> = (0..cloud.points.len())
        .map(|i| {
            if depth[i] == 0 {
                return Point3::new(f32::NAN, f32::NAN, f32::NAN);
            }
            let [x, y, z] = cloud.points[i];
            pose * Point3::new(x, y, z)
        })
        .collect();
    let mut table: Vec<f32> = (0..world.len())
        .filter(|&i| depth[i] != 0 && (1..10).contains(&labels[i]))
        .map(|i| world[i].z.abs())
        .collect();
    table.sort_by(f32::total_cmp);
    let table_z_median = table.get(table.len() / 2).copied().unwrap_or(f32::NAN);

    let df = DepthFrame {
        depth: &depth,
        camera: cam,
        scale: 0.001,
        free_to: &[],
    };
    let mut bufs = Buffers::new(k.width as usize, k.height as usize);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let t0 = std::time::Instant::now();
    let (fits, _) = bufs.segment(&df, &SegmentConfig::default(), &mut rng)?;
    let segment_ms = t0.elapsed().as_secs_f64() * 1e3;
    let objects = objects_of(&fits);
    let grid = table_grid(&world)?;
    let belief: Box<Belief<CELLS>> =
        Box::new(belief_from_depth::<CELLS>(&df, &bufs.mask, grid, &objects)?);
    let overlay = gpmp_adapter::cmd::segment::overlay(
        k.width as u32,
        k.height as u32,
        &depth,
        &bufs.segment_of,
        &fits,
    );

    // Rendered objects against the labels.
    let rendered = render_objects(&cam, &objects);
    let mut ids: Vec<u32> = labels.iter().filter_map(|&l| object_of_label(l)).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut scores = Vec::new();
    for &id in &ids {
        let mine = |i: usize| depth[i] != 0 && object_of_label(labels[i]) == Some(id);
        let pixels = (0..depth.len()).filter(|&i| mine(i)).count();
        let mut overlap = vec![0usize; objects.len()];
        for i in (0..depth.len()).filter(|&i| mine(i)) {
            if let Some(c) = overlap.get_mut(rendered[i] as usize) {
                *c += 1;
            }
        }
        let best = (0..objects.len()).max_by_key(|&o| overlap[o]);
        let (hits, all) = best.map_or((0, 0), |o| {
            (
                overlap[o],
                rendered.iter().filter(|&&r| r == o as u32).count(),
            )
        });
        scores.push(ObjectScore {
            label: id,
            pixels,
            hits,
            rendered: all,
            found: pixels > 0 && 2 * hits >= pixels,
        });
    }

    // Labelled object points the belief calls free.
    let (mut unsafe_points, mut unsafe_above, mut points_in_grid) = (0, 0, 0);
    for i in 0..world.len() {
        if depth[i] == 0 || object_of_label(labels[i]).is_none() {
            continue;
        }
        if let Some(c) = grid.cell_of(&world[i]) {
            points_in_grid += 1;
            let free = belief.label(c) == FREE;
            unsafe_points += usize::from(free);
            unsafe_above += usize::from(free && world[i].z > SURFACE_TOLERANCE);
        }
    }
    let cylinders = upright_cylinders(&world, labels, &depth, &fits, &bufs.segment_of);
    Ok(FrameScore {
        frame,
        intrinsics: [k.fx, k.fy, k.cx, k.cy],
        table_z_median,
        voxel: grid.voxel(),
        primitives: fits.len(),
        objects: objects.len(),
        scores,
        cylinders,
        unsafe_points,
        unsafe_above,
        points_in_grid,
        segment_ms,
        overlay,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_name_objects_from_twenty_on() {
        assert_eq!(object_of_label(0), None);
        assert_eq!(object_of_label(9), None);
        assert_eq!(object_of_label(20), Some(2));
        assert_eq!(object_of_label(37), Some(3));
        assert_eq!(category(16), "boxes");
        assert_eq!(category(17), "stacked boxes");
        assert_eq!(category(32), "occluded");
        assert_eq!(category(44), "cylindric");
    }
}
