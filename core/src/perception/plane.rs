//! filter_cloud (3.3): a RANSAC plane fit of the table, then each point labelled the table's
//! (within the sensor's noise of the plane), low (above that, below the clearance: not fitted,
//! but no free space), a candidate for the primitives, or dropped; and the rules that tell the
//! table's noise, objects' feet and table walled in by objects from the table itself.

use super::component::flood_with;
use crate::belief::sensor::SensorModel;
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
    /// Points lower than this above the table are not fitted (m): the table's and the feet of
    /// what stands on it.
    pub clearance: f32,
    /// A point is the table's when it lies within this many of the sensor's axial standard
    /// deviations of the plane (measured along the plane's normal, plus half a depth step and
    /// [`TableConfig::flatness`]); above that and below the clearance it is [`LOW`].
    pub noise_sigmas: f32,
    /// What the table may depart from its plane (m): warp, the plane's own error.
    pub flatness: f32,
    /// A patch of table returns walled in by what stands on the table and smaller than this
    /// share of the largest patch is not the table ([`lift_enclosed_table`]).
    pub enclosed_share: f32,
    /// A table return this close (m) to a [`LOW`] or [`CANDIDATE`] one beside it in the image
    /// is the foot of what stands there ([`lift_feet`]).
    pub foot_reach: f32,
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
            noise_sigmas: 4.0,
            flatness: 0.002,
            enclosed_share: 0.1,
            foot_reach: 0.01,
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
/// A point above the table's noise but below the clearance: not fitted, but not the table
/// either (the foot of an object, a flat object).
pub const LOW: u8 = 101;
/// A table pixel while [`lift_enclosed_table`] fills its patch.
const PATCH: u8 = 102;
/// A table pixel whose patch [`lift_enclosed_table`] has measured and keeps.
const MEASURED: u8 = 103;
/// A table pixel of a patch walled in by returns above the table: in [`lift_enclosed_table`]
/// until its size is compared, in the reference once lifted, until the end.
const WALLED: u8 = 105;
/// A table pixel [`lift_feet`] found at a foot, until every foot is found.
const FOOT: u8 = 104;

/// How far beside a return above the table, in the image (px), [`lift_feet`] looks.
const FOOT_WINDOW: usize = 2;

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
/// by least squares on its inliers, and again on the inliers of each refined plane until it
/// settles, if it holds `min_support` of the points.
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
    // The inliers of a hypothesis a little tilted are a strip of the plane, which fixes its
    // tilt across the strip poorly: inliers are taken again about each refined plane, until
    // it stops moving (PCL's optimisation after selecting the inliers, repeated).
    let mut pl = refine(points, &pl, cfg.tolerance)?;
    for _ in 0..REFINE_ROUNDS {
        let next = refine(points, &pl, cfg.tolerance)?;
        let settled = next.n.dot(&pl.n) > 1.0 - 1e-8 && (next.d - pl.d).abs() < 1e-5;
        pl = next;
        if settled {
            break;
        }
    }
    Some(pl)
}

/// Most rounds of inliers taken again about the refined plane, after the first.
const REFINE_ROUNDS: usize = 4;

/// Least-squares plane through the inliers of `pl` (smallest eigenvector of their scatter),
/// its normal on the side of `pl`'s. One pass over the points: their sums and scatter are
/// taken about the first inlier (close to all of them, so that single precision keeps the
/// digits the scatter about the mean needs), in blocks of [`SUM_BLOCK`] points, each block's
/// added to the total, and moved to the mean at the end.
fn refine(points: &[Point3], pl: &Plane, tol: f32) -> Option<Plane> {
    let mut inliers = points
        .iter()
        .step_by(4)
        .filter(move |p| p.x.is_finite() && pl.height(p).abs() < tol);
    let Some(first) = inliers.next() else {
        return Some(*pl);
    };
    let shift = first.coords;
    let (mut n, mut total, mut block) = (1u32, Vec3::zeros(), Vec3::zeros());
    let (mut cov, mut part) = (
        nalgebra::Matrix3::<f32>::zeros(),
        nalgebra::Matrix3::zeros(),
    );
    for p in inliers {
        let d = p.coords - shift;
        block += d;
        part += d * d.transpose();
        n += 1;
        if n % SUM_BLOCK == 0 {
            total += block;
            cov += part;
            block = Vec3::zeros();
            part = nalgebra::Matrix3::zeros();
        }
    }
    if n < 3 {
        return Some(*pl);
    }
    let offset = (total + block) / n as f32;
    let mean = shift + offset;
    // Σ (p − mean)(p − mean)ᵀ = Σ d dᵀ − n · offset offsetᵀ, with d = p − shift; divided by
    // n, a mean square, so that the eigen solver works on numbers near 1 m².
    let scatter = (cov + part) / n as f32 - offset * offset.transpose();
    let eig = nalgebra::SymmetricEigen::new(scatter);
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

/// Labels each pixel [`CANDIDATE`] (higher than the clearance above the table), [`LOW`],
/// [`TABLE`] (within the sensor's noise of the plane, [`table_band`]) or [`DROPPED`] (no return,
/// below the table, or beyond `z_max` from `eye`). Returns the number of candidates.
pub fn filter_cloud(
    points: &[Point3],
    eye: &Point3,
    table: &Plane,
    cfg: &TableConfig,
    sensor: &SensorModel,
    mask: &mut [u8],
) -> usize {
    let mut n = 0;
    for (p, m) in points.iter().zip(mask.iter_mut()) {
        *m = DROPPED;
        let ray = p - eye;
        let range = ray.norm();
        if !p.x.is_finite() || range > cfg.z_max {
            continue;
        }
        let h = table.height(p);
        if h > cfg.clearance {
            *m = CANDIDATE;
            n += 1;
        } else if h > -cfg.tolerance {
            // The band is the flatness and more: below it no band need be worked out.
            let in_band = || {
                let cos = if range > 0.0 {
                    (ray.dot(&table.n) / range).abs()
                } else {
                    1.0
                };
                h <= table_band(cfg, sensor, range, cos)
            };
            *m = if h <= cfg.flatness || in_band() {
                TABLE
            } else {
                LOW
            };
        }
    }
    n
}

/// Table returns enclosed by what stands on the table are not the table: the floor inside a
/// bowl, a patch walled in by objects. Every 4-connected patch of [`TABLE`] pixels (neighbours
/// within `jump` times the nearer depth of each other) smaller than `cfg.enclosed_share` of
/// the largest, whose edge touches more returns above the table ([`CANDIDATE`], [`LOW`]) than
/// anything else (no return, a depth jump, another patch), becomes [`LOW`]. `queue` must hold
/// every pixel. Returns how many pixels it lifted.
///
/// Each patch is filled once to measure it; only those walled in are filled again, to compare
/// them with the largest. [`lift_enclosed_table_reference`] fills every patch twice.
pub fn lift_enclosed_table(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    jump: f32,
    cfg: &TableConfig,
    queue: &mut [u32],
) -> usize {
    let n = mask.len().min(depth.len()).min(queue.len());
    let mut largest = 0;
    for i in 0..n {
        if mask[i] == TABLE {
            let (size, walled) = measure_patch(mask, depth, width, i, jump, PATCH, queue);
            largest = largest.max(size);
            let mark = if walled { WALLED } else { MEASURED };
            for &j in &queue[..size] {
                mask[j as usize] = mark;
            }
        }
    }
    let small = cfg.enclosed_share * largest as f32;
    let mut lifted = 0;
    for i in 0..n {
        if mask[i] == WALLED {
            let size = flood_with(
                mask,
                depth,
                width,
                i as u32,
                WALLED,
                PATCH,
                jump,
                queue,
                |_| {},
            );
            let lift = (size as f32) < small;
            for &j in &queue[..size] {
                mask[j as usize] = if lift { LOW } else { MEASURED };
            }
            lifted += if lift { size } else { 0 };
        }
    }
    for m in &mut mask[..n] {
        if *m == MEASURED {
            *m = TABLE;
        }
    }
    lifted
}

/// The patch of [`TABLE`] pixels at pixel `i`, filled and marked `to` (its pixels in
/// `queue[..size]`), and whether its edge touches more returns above the table than anything
/// else.
fn measure_patch(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    i: usize,
    jump: f32,
    to: u8,
    queue: &mut [u32],
) -> (usize, bool) {
    let (mut walls, mut open) = (0u32, 0u32);
    let size = flood_with(mask, depth, width, i as u32, TABLE, to, jump, queue, |m| {
        if m == CANDIDATE || m == LOW {
            walls += 1;
        } else {
            open += 1;
        }
    });
    (size, walls > open)
}

/// [`lift_enclosed_table`] as it reads: every patch filled to find the largest, then every
/// patch filled again, measured and lifted or not. The reference the faster one is tested
/// against.
pub fn lift_enclosed_table_reference(
    mask: &mut [u8],
    depth: &[u16],
    width: usize,
    jump: f32,
    cfg: &TableConfig,
    queue: &mut [u32],
) -> usize {
    let n = mask.len().min(depth.len()).min(queue.len());
    let mut largest = 0;
    for i in 0..n {
        if mask[i] == TABLE {
            let size = flood_with(
                mask,
                depth,
                width,
                i as u32,
                TABLE,
                PATCH,
                jump,
                queue,
                |_| {},
            );
            largest = largest.max(size);
        }
    }
    // Back to TABLE, so that each patch is measured with the marks it was found with.
    for m in &mut mask[..n] {
        if *m == PATCH {
            *m = TABLE;
        }
    }
    let small = cfg.enclosed_share * largest as f32;
    let mut lifted = 0;
    for i in 0..n {
        if mask[i] != TABLE {
            continue;
        }
        let (size, walled) = measure_patch(mask, depth, width, i, jump, PATCH, queue);
        let lift = (size as f32) < small && walled;
        // Lifted patches become LOW only at the end: to the patches measured after them they
        // are another patch, as they are to the faster one.
        for &j in &queue[..size] {
            mask[j as usize] = if lift { WALLED } else { MEASURED };
        }
        lifted += if lift { size } else { 0 };
    }
    for m in &mut mask[..n] {
        match *m {
            MEASURED => *m = TABLE,
            WALLED => *m = LOW,
            _ => {}
        }
    }
    lifted
}

/// A [`LOW`] pixel none of whose eight neighbours is [`LOW`] or [`CANDIDATE`] is the table's
/// noise (one return past the band), not something on it: it becomes [`TABLE`] again. Returns
/// how many.
pub fn drop_lone_low(width: usize, mask: &mut [u8]) -> usize {
    let n = mask.len();
    let height = n / width.max(1);
    let mut dropped = 0;
    for i in 0..n {
        if mask[i] != LOW {
            continue;
        }
        let (u, v) = (i % width, i / width);
        let mut alone = true;
        for vv in v.saturating_sub(1)..(v + 2).min(height) {
            for uu in u.saturating_sub(1)..(u + 2).min(width) {
                let j = vv * width + uu;
                if j != i && (mask[j] == LOW || mask[j] == CANDIDATE) {
                    alone = false;
                }
            }
        }
        // A lone pixel dropped here was no neighbour of a later one (it would not be alone).
        if alone {
            mask[i] = TABLE;
            dropped += 1;
        }
    }
    dropped
}

/// The feet of what stands on the table are not the table: every [`TABLE`] pixel within
/// [`FOOT_WINDOW`] pixels in the image and `cfg.foot_reach` in space of a [`LOW`] or
/// [`CANDIDATE`] one becomes [`LOW`] (from the returns above the table only, not from those it
/// lifts). Returns how many it lifted.
pub fn lift_feet(
    points: &[Point3],
    table: &Plane,
    width: usize,
    cfg: &TableConfig,
    mask: &mut [u8],
) -> usize {
    let n = points.len().min(mask.len());
    let height = n / width.max(1);
    let reach2 = cfg.foot_reach * cfg.foot_reach;
    let mut lifted = 0;
    for i in 0..n {
        let (m, p) = (mask[i], points[i]);
        if !(m == LOW || m == CANDIDATE) || table.height(&p) > cfg.clearance + cfg.foot_reach {
            continue;
        }
        let (u, v) = (i % width, i / width);
        for vv in v.saturating_sub(FOOT_WINDOW)..(v + FOOT_WINDOW + 1).min(height) {
            for uu in u.saturating_sub(FOOT_WINDOW)..(u + FOOT_WINDOW + 1).min(width) {
                let j = vv * width + uu;
                if mask[j] == TABLE && (points[j] - p).norm_squared() <= reach2 {
                    mask[j] = FOOT;
                    lifted += 1;
                }
            }
        }
    }
    for m in mask[..n].iter_mut().filter(|m| **m == FOOT) {
        *m = LOW;
    }
    lifted
}

/// How far above the plane a return of the table may lie (m), seen from `range` (m) under an
/// incidence whose cosine is `cos`: the sensor's axial error ([`TableConfig::noise_sigmas`] σ
/// plus half a depth step) moves a point along its ray, so its height by that times `cos`;
/// plus the table's flatness.
pub fn table_band(cfg: &TableConfig, sensor: &SensorModel, range: f32, cos: f32) -> f32 {
    let cos = cos.clamp(0.0, 1.0);
    let theta = libm::acosf(cos);
    sensor.tolerance(range, theta, cfg.noise_sigmas) * cos + cfg.flatness
}

#[cfg(test)]
mod tests {
    use super::*;

    const UP: Plane = Plane {
        n: Vec3::new(0.0, 0.0, 1.0),
        d: 0.0,
    };

    #[test]
    fn the_band_grows_with_range_and_shrinks_as_the_view_grazes() {
        let (cfg, sensor) = (TableConfig::default(), SensorModel::default());
        let near = table_band(&cfg, &sensor, 0.8, 0.7);
        let far = table_band(&cfg, &sensor, 1.6, 0.7);
        assert!(far > near && near > cfg.flatness, "{near} {far}");
        assert!(table_band(&cfg, &sensor, 1.0, 0.3) < table_band(&cfg, &sensor, 1.0, 0.9));
        assert!((table_band(&cfg, &sensor, 1.0, 0.0) - cfg.flatness).abs() < 1e-6);
        // Head on at 1 m: four σ of Nguyen et al.'s model and half a depth step.
        let head_on = 4.0 * sensor.axial_sigma(1.0, 0.0) + 0.5 * sensor.depth_step(1.0);
        assert!((table_band(&cfg, &sensor, 1.0, 1.0) - head_on - cfg.flatness).abs() < 1e-5);
    }

    #[test]
    fn the_filter_tells_the_table_from_what_is_low_on_it() {
        let (cfg, sensor) = (TableConfig::default(), SensorModel::default());
        let eye = Point3::new(0.0, 0.0, 0.6);
        let at = Point3::new(0.9, 0.0, 0.0);
        let cos = (at - eye).normalize().z.abs();
        let band = table_band(&cfg, &sensor, (at - eye).norm(), cos);
        assert!(band < cfg.clearance - 0.002, "{band}");
        let heights = [
            0.0,
            band - 5e-4,
            band + 5e-4,
            cfg.clearance + 1e-3,
            -2.0 * cfg.tolerance,
        ];
        let mut points = [Point3::new(f32::NAN, 0.0, 0.0); 6];
        for (p, h) in points.iter_mut().zip(heights) {
            *p = Point3::new(at.x, at.y, h);
        }
        let mut mask = [0xAA; 6];
        let n = filter_cloud(&points, &eye, &UP, &cfg, &sensor, &mut mask);
        assert_eq!(n, 1);
        assert_eq!(mask, [TABLE, TABLE, LOW, CANDIDATE, DROPPED, DROPPED]);
    }

    /// A 20 × 20 image of table at one depth, rows and columns 4..8 walled in by `wall` marks.
    fn walled(wall: u8) -> ([u8; 400], [u16; 400]) {
        let w = 20;
        let mut mask = [TABLE; 400];
        for v in 3..9 {
            for u in 3..9 {
                if !(4..8).contains(&u) || !(4..8).contains(&v) {
                    mask[v * w + u] = wall;
                }
            }
        }
        (mask, [1000; 400])
    }

    #[test]
    fn table_walled_in_by_objects_is_not_the_table_but_beside_no_returns_it_is() {
        let cfg = TableConfig::default();
        let mut queue = [0; 400];
        let inner = |i: usize| (4..8).contains(&(i % 20)) && (4..8).contains(&(i / 20));
        for wall in [CANDIDATE, LOW] {
            let (mut mask, depth) = walled(wall);
            let lifted = lift_enclosed_table(&mut mask, &depth, 20, 0.02, &cfg, &mut queue);
            assert_eq!(lifted, 16);
            for (i, &m) in mask.iter().enumerate() {
                if inner(i) {
                    assert_eq!(m, LOW, "{i}");
                } else if m != wall {
                    assert_eq!(m, TABLE, "{i}");
                }
            }
        }
        // Walled in by pixels without a return (a shadow, a dropout): still the table.
        let (mut mask, depth) = walled(DROPPED);
        assert_eq!(
            lift_enclosed_table(&mut mask, &depth, 20, 0.02, &cfg, &mut queue),
            0
        );
        assert!(mask.iter().all(|&m| m == TABLE || m == DROPPED));
        // Not small beside the largest patch (the 364 pixels round the wall): still the table.
        let (mut mask, depth) = walled(CANDIDATE);
        let cfg = TableConfig {
            enclosed_share: 16.0 / 364.0,
            ..cfg
        };
        assert_eq!(
            lift_enclosed_table(&mut mask, &depth, 20, 0.02, &cfg, &mut queue),
            0
        );
    }

    /// [`refine`] as it reads: the mean in a first pass over the inliers, the scatter about it
    /// in a second.
    fn refine_reference(points: &[Point3], pl: &Plane, tol: f32) -> Option<Plane> {
        let inliers = || {
            points
                .iter()
                .step_by(4)
                .filter(move |p| p.x.is_finite() && pl.height(p).abs() < tol)
        };
        let n = inliers().count();
        if n < 3 {
            return Some(*pl);
        }
        let mean = inliers().fold(Vec3::zeros(), |a, p| a + p.coords) / n as f32;
        let cov = inliers().fold(nalgebra::Matrix3::<f32>::zeros(), |a, p| {
            let d = p.coords - mean;
            a + d * d.transpose()
        }) / n as f32;
        let eig = nalgebra::SymmetricEigen::new(cov);
        let imin = (0..3)
            .min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
            .unwrap_or(0);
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

    proptest::proptest! {
        #[test]
        fn one_pass_refinement_finds_the_plane_the_reference_finds(
            tilt in -0.1f32..0.1,
            height in -1.0f32..1.0,
            seed in 0u64..1000,
        ) {
            use rand_chacha::rand_core::{RngCore, SeedableRng};
            // A table 1 m × 0.6 m far from the origin, 2 mm of noise, a few returns above it.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
            let truth = Plane { n: Vec3::new(tilt, 0.0, 1.0).normalize(), d: -height };
            let points: [Point3; 4000] = core::array::from_fn(|k| {
                let (x, y) = (2.0 + u(), -1.5 + 0.6 * u());
                let lift = if k % 50 == 0 { 0.05 } else { 0.004 * (u() - 0.5) };
                let z = (height - truth.n.x * x) / truth.n.z + lift;
                Point3::new(x, y, z)
            });
            let guess = Plane { n: Vec3::z(), d: -(height - tilt * 2.5) };
            let (Some(a), Some(b)) = (
                refine(&points, &guess, 0.2),
                refine_reference(&points, &guess, 0.2),
            ) else {
                return Err(proptest::test_runner::TestCaseError::fail("no plane"));
            };
            proptest::prop_assert!(a.n.dot(&b.n) > 1.0 - 1e-7, "{:?} {:?}", a, b);
            proptest::prop_assert!((a.d - b.d).abs() < 1e-4, "{:?} {:?}", a, b);
        }

        #[test]
        fn walled_patches_lift_as_the_reference_lifts_them(
            cells in proptest::collection::vec(0u8..10, 400),
            share in 0.0f32..0.5,
        ) {
            // A 20 × 20 image, mostly table, with returns above it, low returns and no
            // returns scattered over it, and depth steps at two columns that split patches.
            let mut mask = [0u8; 400];
            let mut depth = [0u16; 400];
            for (i, &m) in cells.iter().enumerate() {
                mask[i] = match m {
                    0..=5 => TABLE,
                    6 | 7 => CANDIDATE,
                    8 => LOW,
                    _ => DROPPED,
                };
                depth[i] = 1000 + 40 * (i % 20 / 7) as u16;
            }
            let cfg = TableConfig { enclosed_share: share, ..TableConfig::default() };
            let mut reference = mask;
            let (mut queue, mut reference_queue) = ([0u32; 400], [0u32; 400]);
            let lifted = lift_enclosed_table(&mut mask, &depth, 20, 0.02, &cfg, &mut queue);
            let expected = lift_enclosed_table_reference(
                &mut reference,
                &depth,
                20,
                0.02,
                &cfg,
                &mut reference_queue,
            );
            proptest::prop_assert_eq!(lifted, expected);
            proptest::prop_assert_eq!(mask, reference);
        }
    }

    #[test]
    fn a_lone_low_return_is_the_tables_noise() {
        let mut mask = [TABLE; 25];
        mask[12] = LOW;
        assert_eq!(drop_lone_low(5, &mut mask), 1);
        assert!(mask.iter().all(|&m| m == TABLE));
        // Beside another low return, or diagonally beside something higher: kept.
        for other in [LOW, CANDIDATE] {
            let mut mask = [TABLE; 25];
            mask[12] = LOW;
            mask[18] = other;
            assert_eq!(drop_lone_low(5, &mut mask), 0);
            assert_eq!((mask[12], mask[18]), (LOW, other));
        }
    }

    #[test]
    fn a_foot_is_lifted_from_the_returns_above_the_table_only() {
        let cfg = TableConfig::default();
        // One row, 2 mm apart: a return 8 mm up at pixel 0, the table after it.
        let w = 8;
        let mut points = [Point3::origin(); 8];
        for (u, p) in points.iter_mut().enumerate() {
            p.x = 0.002 * u as f32;
        }
        points[0].z = 0.008;
        let mut mask = [TABLE; 8];
        mask[0] = LOW;
        let lifted = lift_feet(&points, &UP, w, &cfg, &mut mask);
        // Pixels 1 and 2 are within the window and 1 cm; 3 is outside the window, though within
        // reach of pixel 2, which does not lift further.
        assert_eq!(lifted, 2);
        assert_eq!(mask, [LOW, LOW, LOW, TABLE, TABLE, TABLE, TABLE, TABLE]);
        // Out of reach in space, beside it in the image: the table.
        let mut mask = [TABLE; 8];
        mask[0] = LOW;
        points[0].z = 0.03;
        assert_eq!(lift_feet(&points, &UP, w, &cfg, &mut mask), 0);
    }
}
