//! The belief from one measured frame, as OctoMap builds it from a scan: a cell is free only
//! where a measured ray crossed it whole before its return; a fitted primitive gives its cells
//! its id; every other cell stays occluded — so an object no primitive fits, or a fit that came
//! out too small, is never taken for free space. Returns on the table end at the grid's bottom
//! face (the supporting surface), so the cells just above the table are freed too.
//!
//! [`belief_from_depth`] decides cell by cell: a cell is free when some pixel whose ray meets
//! it has its return at or beyond the ray's exit from the cell. Only the pixels the cell
//! projects onto can; those whose return lies nearer than the whole cell are skipped with one
//! comparison, and the first pixel that frees the cell ends its search. No cell holding a
//! return is free however many rays crossed it: the fit that explains the return holds it, and
//! where none does it is unknown again ([`super::unexplained`]). The per-ray traversal
//! it replaces is [`belief_from_depth_reference`]; tests assert they agree.

use super::cloud::DepthFrame;
use super::plane::TABLE;
use super::segment::Fit;
use super::unexplained::{
    no_free_cell_at_returns, Explainer, ReturnOf, SURFACE_TOLERANCE, UNKNOWN_DEPTH,
};
use super::PerceptionError;
use crate::belief::grid::{GridError, GridSpec};
use crate::belief::{primitive_label, Belief};
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::object::Object;
use crate::geometry::ray::Ray;

/// Why a belief could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BeliefError {
    /// The frame.
    Frame(PerceptionError),
    /// The grid.
    Grid(GridError),
}

impl core::fmt::Display for BeliefError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BeliefError::Frame(e) => write!(f, "{e}"),
            BeliefError::Grid(e) => write!(f, "grid: {e}"),
        }
    }
}

impl core::error::Error for BeliefError {}

/// Where the return of pixel `i` ends its free space, as a distance along the pixel's ray
/// scaled so the ray's camera-frame z grows by one per unit: the measured depth, or for a table
/// point the depth at which the ray meets the grid's bottom face. `None`: no return.
fn end_depth(
    frame: &DepthFrame<'_>,
    mask: &[u8],
    i: usize,
    dir_z_world: f32,
    eye_z: f32,
    bottom: f32,
) -> Option<f32> {
    let z = frame.z(i);
    if z <= 0.0 {
        let free = frame.free_z(i);
        return (free > 0.0).then_some(free);
    }
    if mask.get(i) == Some(&TABLE) && dir_z_world < 0.0 {
        return Some((bottom - eye_z) / dir_z_world);
    }
    Some(z)
}

/// Builds x̃ from a frame, the filter's labels (`mask`, with [`TABLE`] for table points; may
/// be empty) and the fitted primitives (ids in fit order).
pub fn belief_from_depth<const N: usize>(
    frame: &DepthFrame<'_>,
    mask: &[u8],
    grid: GridSpec,
    fits: &[Fit],
) -> Result<Belief<N>, BeliefError> {
    frame.validate().map_err(BeliefError::Frame)?;
    let mut b = Belief::<N>::unseen(grid).map_err(BeliefError::Grid)?;
    let cam = frame.camera;
    let k = cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let eye = cam.position();
    let rot = cam.pose.rotation;
    // The unnormalised ray of pixel (u, v) is u·a + v·b + c: camera z = 1 per unit length.
    let a = rot * Vec3::new(1.0 / k.fx, 0.0, 0.0);
    let bv = rot * Vec3::new(0.0, 1.0 / k.fy, 0.0);
    let c = rot * Vec3::new(-k.cx / k.fx, -k.cy / k.fy, 1.0);
    let bottom = grid.origin().z;
    let [nx, ny, nz] = grid.dims();
    for kk in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let cb = grid.cell_box(i, j, kk);
                // The cell in the camera frame: its depth range and image footprint.
                let mut zmin = f32::INFINITY;
                let (mut u0, mut u1, mut v0, mut v1) = (
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                );
                let mut behind = false;
                for corner in cb.corners() {
                    let q = cam.pose.inverse_transform_point(&corner);
                    if q.z <= 1e-6 {
                        behind = true;
                        break;
                    }
                    zmin = zmin.min(q.z);
                    let (pu, pv) = (k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy);
                    u0 = u0.min(pu);
                    u1 = u1.max(pu);
                    v0 = v0.min(pv);
                    v1 = v1.max(pv);
                }
                if behind {
                    continue;
                }
                let lo_u = libm::ceilf(u0).max(0.0) as usize;
                let hi_u = (libm::floorf(u1) + 1.0).clamp(0.0, w as f32) as usize;
                let lo_v = libm::ceilf(v0).max(0.0) as usize;
                let hi_v = (libm::floorf(v1) + 1.0).clamp(0.0, h as f32) as usize;
                if lo_u >= hi_u || lo_v >= hi_v {
                    continue;
                }
                let crosses = |u: usize, v: usize| -> bool {
                    let idx = u + w * v;
                    let d = a * u as f32 + bv * v as f32 + c;
                    let Some(end) = end_depth(frame, mask, idx, d.z, eye.z, bottom) else {
                        return false;
                    };
                    if end < zmin {
                        return false;
                    }
                    match crate::geometry::ray::ray_aabb(
                        &Ray {
                            origin: eye,
                            dir: d,
                        },
                        &cb,
                    ) {
                        Some((t0, t1)) => t0 >= 0.0 && t1 >= t0 && t1 <= end,
                        None => false,
                    }
                };
                // The pixel at the middle of the footprint first: it frees most cells.
                let (mu, mv) = ((lo_u + hi_u) / 2, (lo_v + hi_v) / 2);
                let mut is_free = crosses(mu, mv);
                let mut v = lo_v;
                while !is_free && v < hi_v {
                    let mut u = lo_u;
                    while !is_free && u < hi_u {
                        is_free = crosses(u, v);
                        u += 1;
                    }
                    v += 1;
                }
                if is_free {
                    b.mark_seen(grid.index(i, j, kk));
                }
            }
        }
    }
    stamp_fits(frame, mask, fits, &mut b);
    Ok(b)
}

/// The straightforward belief: every pixel's ray traced through the grid, freeing the cells it
/// crosses whole before its return (OctoMap's `insertPointCloud` for one scan, without its
/// occupancy of the end cells: those come from the fitted primitives).
pub fn belief_from_depth_reference<const N: usize>(
    frame: &DepthFrame<'_>,
    points: &[Point3],
    mask: &[u8],
    grid: GridSpec,
    fits: &[Fit],
) -> Result<Belief<N>, BeliefError> {
    frame.validate().map_err(BeliefError::Frame)?;
    let n = frame.camera.pixels();
    if points.len() < n {
        return Err(BeliefError::Frame(PerceptionError::BufferTooSmall {
            buffer: "points",
            need: n,
        }));
    }
    let mut b = Belief::<N>::unseen(grid).map_err(BeliefError::Grid)?;
    let eye = frame.camera.position();
    let bottom = grid.origin().z;
    let w = frame.camera.intrinsics.width as usize;
    let axis = frame.camera.pose.rotation * Vec3::z();
    for (i, p) in points.iter().take(n).enumerate() {
        if !p.x.is_finite() {
            // No return, but maybe free space seen up to the arm.
            let free = frame.free_z(i);
            if free > 0.0 {
                let ray = frame.camera.ray((i % w) as u16, (i / w) as u16);
                b.reveal_along(&ray, free / ray.dir.dot(&axis));
            }
            continue;
        }
        let d = p - eye;
        let range = d.norm();
        if range <= 0.0 {
            continue;
        }
        let ray = Ray {
            origin: eye,
            dir: d / range,
        };
        let t = if mask.get(i) == Some(&TABLE) && ray.dir.z < 0.0 {
            (bottom - eye.z) / ray.dir.z
        } else {
            range
        };
        b.reveal_along(&ray, t);
    }
    stamp_fits(frame, mask, fits, &mut b);
    Ok(b)
}

/// The end of both builders: each fit's cells given its id, then no cell holding a return
/// free, however low (a foot, a flat object): given to the fit that explains the return, else
/// unknown again — but for the table's returns (within its noise band,
/// [`super::plane::table_band`], which end at the grid's bottom face), which only a fit that
/// explains them takes (the foot of a fit).
fn stamp_fits<const N: usize>(
    frame: &DepthFrame<'_>,
    mask: &[u8],
    fits: &[Fit],
    b: &mut Belief<N>,
) {
    for (id, f) in fits.iter().enumerate() {
        b.stamp(id, &Object::single(f.primitive));
    }
    let known = Explainer::labelled(
        fits.iter()
            .enumerate()
            .map(|(id, f)| (f.primitive, primitive_label(id, 0))),
        SURFACE_TOLERANCE,
    );
    let of = |i: usize| {
        if mask.get(i) == Some(&TABLE) {
            ReturnOf::Table
        } else {
            ReturnOf::Other
        }
    };
    no_free_cell_at_returns(frame, b, &known, of, f32::NEG_INFINITY, UNKNOWN_DEPTH);
}
