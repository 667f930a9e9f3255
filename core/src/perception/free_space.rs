//! The belief from one measured frame, as OctoMap builds it from a scan: a cell is free only
//! where a measured ray crossed it whole before its return; a fitted primitive gives its cells
//! its id; every other cell stays occluded — so an object no primitive fits, or a fit that came
//! out too small, is never taken for free space. Returns on the table end at the grid's bottom
//! face (the supporting surface), so the cells just above the table are freed too.

use super::cloud::DepthFrame;
use super::plane::{Plane, TABLE};
use super::segment::Fit;
use super::PerceptionError;
use crate::belief::Belief;
use crate::grid::GridError;
use crate::grid::GridSpec;
use crate::math::Point3;
use crate::object::Object;
use crate::ray::Ray;

/// Why a belief could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BeliefError {
    /// The frame.
    Frame(PerceptionError),
    /// The grid.
    Grid(GridError),
}

/// Builds x̃ from a frame's points (from [`super::cloud::backproject`]), the filter's labels
/// (`mask`, with [`TABLE`] for table points; may be empty) and the fitted primitives (ids in
/// fit order).
pub fn belief_from_depth<const N: usize>(
    frame: &DepthFrame<'_>,
    points: &[Point3],
    mask: &[u8],
    _table: Option<&Plane>,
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
    for (i, p) in points.iter().take(n).enumerate() {
        if !p.x.is_finite() {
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
    for (id, f) in fits.iter().enumerate() {
        b.stamp(id, &Object::single(f.primitive));
    }
    Ok(b)
}
