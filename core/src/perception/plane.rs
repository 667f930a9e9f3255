//! filter_cloud (3.3): a RANSAC plane fit of the table, then only points above it and within
//! range are kept.

use crate::geometry::math::{Point3, Vec3};
use crate::sampling::uniform_below;

/// A plane `n·x + d = 0` with unit normal `n` pointing up, away from the table.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Plane {
    /// Unit normal.
    pub n: Vec3,
    /// Offset.
    pub d: f32,
}

impl Plane {
    /// Signed distance of `p` (positive above).
    pub fn height(&self, p: &Point3) -> f32 {
        self.n.dot(&p.coords) + self.d
    }
}

/// Parameters of the table fit and the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TableConfig {
    /// Inlier distance of the plane fit (m).
    pub tolerance: f32,
    /// The table's normal must be within this angle of world up (rad).
    pub max_tilt: f32,
    /// Points lower than this above the table are the table (m).
    pub clearance: f32,
    /// Points farther than this from the camera are dropped (m).
    pub z_max: f32,
    /// Hypotheses to try (bounded).
    pub iterations: u32,
    /// Least fraction of the frame's valid points the table must hold.
    pub min_support: f32,
}

impl Default for TableConfig {
    fn default() -> Self {
        Self {
            tolerance: 0.008,
            max_tilt: 0.35,
            clearance: 0.012,
            z_max: 2.5,
            iterations: 200,
            min_support: 0.05,
        }
    }
}

/// What a pixel is after filtering.
pub const DROPPED: u8 = 0;
/// A point above the table, a candidate for primitives.
pub const CANDIDATE: u8 = 1;
/// A point of the table (a value the segmentation's own marks never take).
pub const TABLE: u8 = 100;

fn random_valid(points: &[Point3], rng: &mut impl rand_core::RngCore) -> Option<usize> {
    for _ in 0..64 {
        let i = uniform_below(rng, points.len());
        if points[i].x.is_finite() {
            return Some(i);
        }
    }
    None
}

/// RANSAC for the table: planes through three random points, within `max_tilt` of world up,
/// scored on every 16th point; the best refined by least squares on its inliers. `None` when
/// no near-horizontal plane holds `min_support` of the points (a camera looking away).
pub fn fit_table(
    points: &[Point3],
    cfg: &TableConfig,
    rng: &mut impl rand_core::RngCore,
) -> Option<Plane> {
    let cos_tilt = libm::cosf(cfg.max_tilt);
    fit_plane(points, cfg, rng, |n, _| {
        let n = if n.z < 0.0 { -n } else { n };
        (n.z >= cos_tilt).then_some(n)
    })
}

/// The supporting plane of a frame that comes without a pose: RANSAC as [`fit_table`] over
/// planes of any orientation, the one holding the most points (at least `min_support` of
/// them), its normal turned towards `eye` (the camera's centre, in the points' frame).
/// `cfg.max_tilt` is not used. `None` when no plane holds enough points.
pub fn fit_support(
    points: &[Point3],
    eye: &Point3,
    cfg: &TableConfig,
    rng: &mut impl rand_core::RngCore,
) -> Option<Plane> {
    fit_plane(points, cfg, rng, |n, a| {
        Some(if n.dot(&(eye - a)) < 0.0 { -n } else { n })
    })
}

/// RANSAC over planes through three random points, each hypothesis's normal (through its
/// first point) turned or refused by `orient`, scored on every 16th point; the best refined
/// by least squares on its inliers, if it holds `min_support` of the points.
fn fit_plane(
    points: &[Point3],
    cfg: &TableConfig,
    rng: &mut impl rand_core::RngCore,
    orient: impl Fn(Vec3, &Point3) -> Option<Vec3>,
) -> Option<Plane> {
    const STRIDE: usize = 16;
    let valid = points
        .iter()
        .step_by(STRIDE)
        .filter(|p| p.x.is_finite())
        .count();
    if valid < 3 {
        return None;
    }
    let mut best: Option<(Plane, usize)> = None;
    // As many hypotheses as Eq. 3.10 asks for the best support so far (at least 10).
    let mut needed = cfg.iterations as usize;
    let mut it = 0;
    // `iterations` bounds it, below 10 too.
    while it < needed.max(10).min(cfg.iterations as usize) {
        it += 1;
        let (Some(a), Some(b), Some(c)) = (
            random_valid(points, rng),
            random_valid(points, rng),
            random_valid(points, rng),
        ) else {
            return None;
        };
        let Some(n) = (points[b] - points[a])
            .cross(&(points[c] - points[a]))
            .try_normalize(1e-9)
        else {
            continue;
        };
        let Some(n) = orient(n, &points[a]) else {
            continue;
        };
        let pl = Plane {
            n,
            d: -n.dot(&points[a].coords),
        };
        let score = points
            .iter()
            .step_by(STRIDE)
            .filter(|p| p.x.is_finite() && pl.height(p).abs() < cfg.tolerance)
            .count();
        if best.as_ref().is_none_or(|b| score > b.1) {
            best = Some((pl, score));
            let w3 = libm::powf(score as f32 / valid as f32, 3.0).min(0.999_999);
            if w3 > 0.0 {
                needed = (libm::ceilf(libm::logf(0.01) / libm::logf(1.0 - w3)) as usize).max(1);
            }
        }
    }
    let (pl, score) = best?;
    if (score as f32) < cfg.min_support * valid as f32 {
        return None;
    }
    refine(points, &pl, cfg.tolerance)
}

/// Least-squares plane through the inliers of `pl` (smallest eigenvector of their scatter),
/// its normal on the side of `pl`'s. The sums are taken in blocks of [`SUM_BLOCK`] points,
/// each block's added to the total (single precision keeps its digits so), and the scatter
/// about the mean of the first pass.
fn refine(points: &[Point3], pl: &Plane, tol: f32) -> Option<Plane> {
    let inliers = || {
        points
            .iter()
            .step_by(4)
            .filter(move |p| p.x.is_finite() && pl.height(p).abs() < tol)
    };
    let (mut n, mut total, mut block) = (0u32, Vec3::zeros(), Vec3::zeros());
    for p in inliers() {
        block += p.coords;
        n += 1;
        if n % SUM_BLOCK == 0 {
            total += block;
            block = Vec3::zeros();
        }
    }
    if n < 3 {
        return Some(*pl);
    }
    let mean = (total + block) / n as f32;
    let (mut cov, mut part) = (
        nalgebra::Matrix3::<f32>::zeros(),
        nalgebra::Matrix3::zeros(),
    );
    for (k, p) in inliers().enumerate() {
        let d = p.coords - mean;
        part += d * d.transpose();
        if (k as u32 + 1) % SUM_BLOCK == 0 {
            cov += part;
            part = nalgebra::Matrix3::zeros();
        }
    }
    cov += part;
    // Scaled to a mean square, so that the eigen solver works on numbers near 1 m².
    let eig = nalgebra::SymmetricEigen::new(cov / n as f32);
    let (mut imin, mut vmin) = (0, f32::INFINITY);
    for i in 0..3 {
        if eig.eigenvalues[i] < vmin {
            vmin = eig.eigenvalues[i];
            imin = i;
        }
    }
    let e = eig.eigenvectors.column(imin);
    let mut nn = Vec3::new(e[0], e[1], e[2]).try_normalize(1e-9)?;
    if nn.dot(&pl.n) < 0.0 {
        nn = -nn;
    }
    Some(Plane {
        n: nn,
        d: -nn.dot(&mean),
    })
}

/// Points summed into one partial sum before it is added to the total, in [`refine`].
const SUM_BLOCK: u32 = 256;

/// Labels each pixel [`CANDIDATE`], [`TABLE`] or [`DROPPED`] (no return, below the table, or
/// beyond `z_max` from `eye`). Returns the number of candidates.
pub fn filter_cloud(
    points: &[Point3],
    eye: &Point3,
    table: &Plane,
    cfg: &TableConfig,
    mask: &mut [u8],
) -> usize {
    let mut n = 0;
    for (p, m) in points.iter().zip(mask.iter_mut()) {
        *m = DROPPED;
        if !p.x.is_finite() || (p - eye).norm() > cfg.z_max {
            continue;
        }
        let h = table.height(p);
        if h > cfg.clearance {
            *m = CANDIDATE;
            n += 1;
        } else if h > -cfg.tolerance {
            *m = TABLE;
        }
    }
    n
}
