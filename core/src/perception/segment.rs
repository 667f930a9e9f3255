//! Algorithm 2: fit every primitive type to what is left of the cloud, keep the type with
//! the most inliers, accept it above `min_primitive_size`, remove its inliers, repeat.

use super::cloud::{backproject, estimate_normals, DepthFrame, NormalBuffers, NormalConfig};
use super::component::{largest_component, INLIER};
use super::plane::{
    drop_lone_low, filter_cloud, fit_table, lift_enclosed_table, lift_feet, Plane, TableConfig,
    CANDIDATE, TABLE,
};
use super::sac::ransac::{ransac, RansacParams, SampleSet, ACTIVE, TOP_HYPOTHESES};
use super::sac::{
    support_height, BoxModel, Context, CylinderModel, Kind, LyingCylinderModel, Model, Points,
    RevolvedModel, SampleConsensusModel, SphereModel, KINDS,
};
use super::seen_through::{seen_through, seen_through_within};
use super::{need, PerceptionError};
use crate::belief::sensor::SensorModel;
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::{Primitive, Shape};

/// A cylinder's side inliers must spread over at least this arc (rad; 50°).
const MIN_ARC: f32 = 0.8727;

/// A solid of revolution's inliers must spread over at least this arc about its axis (rad;
/// 120°): a round object shows its near wall and, when open, its far wall's inside.
const MIN_REVOLVED_ARC: f32 = 2.0944;

/// In choosing the type, a point facing up counts this many times less than one on a side.
const TOP_WEIGHT: u32 = 4;

/// How far past a fit's front surface a pixel must have seen to contradict it (m: a voxel).
const SEEN_THROUGH_MARGIN: f32 = 0.02;

/// The fit is checked shrunk by this much on every side (m), so that one a little too large and
/// the rays grazing its silhouette contradict nothing.
const SEEN_THROUGH_SHRINK: f32 = 0.01;

/// Pixels looked at per fit in that check, at most (a subsample beyond).
const SEEN_THROUGH_RAYS: u32 = 1500;

/// Fewer contradicting pixels than this never refuse a fit (a silhouette's stray rays).
const MIN_SEEN_THROUGH: u32 = 8;

/// Mask value of the points a refused fit explains, while they are taken out.
const SET_ASIDE: u8 = 0xFE;

/// How far below another fit's top a fit's own lowest points may lie (m) for it to rest on it.
const RESTING_GAP: f32 = 0.02;

/// Most primitives one frame yields.
pub const MAX_FITS: usize = 32;

/// Bounds of one object a new hypothesis of it may stand for; with fewer, it is bounded
/// too: the best of several bounds of one object fits better than the first (with one, the
/// perception report's types came out 0.4 points lower, over seeds 1–3).
const VARIANTS: usize = 2;

/// Bounded hypotheses kept from one pass of the loop to the next, at most: two passes' worth
/// (each type's best, cylinders upright and lying apart).
const KEPT_BOUNDS: usize = 8 * TOP_HYPOTHESES;

/// Parameters of segmentation. [`SegmentConfig::default`] is gpmp's, with those of the
/// improvements chapter 6 of the thesis proposes that measured better (see the perception
/// report); [`SegmentConfig::plain`] is Algorithm 2 as the thesis ran it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SegmentConfig {
    /// Normal estimation (edge-preserving or fixed window).
    pub normals: NormalConfig,
    /// Table fit and filter.
    pub table: TableConfig,
    /// Upright cylinders; spheres and boxes resting on the table.
    pub constrained: bool,
    /// Inlier distances from the sensor's depth- and angle-dependent error.
    pub sensor_inliers: bool,
    /// Draw a hypothesis's second point near its first in the image.
    pub local_sampling: bool,
    /// Inlier distance without the sensor model (m).
    pub fixed_tolerance: f32,
    /// Largest angle between a point's normal and the model's (rad).
    pub normal_angle: f32,
    /// Confidence p of Eq. 3.10.
    pub confidence: f32,
    /// Bound on RANSAC iterations per type.
    pub max_iterations: u32,
    /// Points a hypothesis is scored on.
    pub subset: usize,
    /// minimum_primitive_size (points).
    pub min_primitive_size: usize,
    /// Neighbours in one component differ in depth by at most this fraction.
    pub depth_jump: f32,
    /// Radius of local sampling (px).
    pub local_radius: u16,
    /// Largest share of the pixels meeting a fit that may have seen past its front surface
    /// ([`super::seen_through`]); a fit above it is refused. 1 or more: no such check.
    pub max_seen_through: f32,
    /// Keep each bounded hypothesis from one pass of the loop to the next for as long as none
    /// of the points it was bounded on is taken out or set back, and let a new hypothesis of
    /// the same object ([`Model::same_as`], [`Model::describes`]) stand for the object's kept
    /// bounds instead of being bounded itself once the object has two, as Schnabel, Wahl &
    /// Klein ("Efficient RANSAC for point-cloud shape detection", Computer Graphics Forum
    /// 26(2), 2007) keep their candidates. Off: every hypothesis is bounded afresh, as
    /// Algorithm 2 is written.
    pub keep_bounds: bool,
    /// After the loop, fit what it left unexplained as upright solids of revolution (a bowl,
    /// a vase: [`RevolvedModel`]), each as the upright cylinder that holds it, where one
    /// explains `min_primitive_size` points over a wide arc about its axis and the frame does
    /// not see through it. Constrained only.
    pub revolved_hulls: bool,
    /// The sensor.
    pub sensor: SensorModel,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self {
            // Measured (perception report): the edge-preserving window scored worse than a fixed
            // 5 × 5 one on the simulated sensor, whose edges drop out rather than blur.
            normals: NormalConfig::plain(),
            table: TableConfig::default(),
            constrained: true,
            sensor_inliers: true,
            local_sampling: true,
            fixed_tolerance: 0.006,
            normal_angle: 25f32.to_radians(),
            confidence: 0.99,
            max_iterations: 200,
            subset: 800,
            min_primitive_size: 150,
            depth_jump: 0.02,
            local_radius: 20,
            max_seen_through: 0.02,
            keep_bounds: true,
            revolved_hulls: true,
            sensor: SensorModel::default(),
        }
    }
}

impl SegmentConfig {
    /// Algorithm 2 without the improvements: fixed-window normals, fixed inlier distance,
    /// uniform sampling, unconstrained models.
    pub fn plain() -> Self {
        Self {
            normals: NormalConfig::plain(),
            constrained: false,
            sensor_inliers: false,
            local_sampling: false,
            max_seen_through: 1.0,
            keep_bounds: false,
            revolved_hulls: false,
            ..Self::default()
        }
    }
}

/// One primitive found in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    /// Its type.
    pub kind: Kind,
    /// Shape and world pose (origins as in 3.3).
    pub primitive: Primitive,
    /// Inliers in its connected component.
    pub inliers: u32,
}

/// Per-pixel work buffers, each of at least width × height elements (`integral`:
/// 4 (w+1)(h+1)). Afterwards `segment_of[i]` is the index of the fit pixel `i` went to, or
/// [`NO_SEGMENT`].
pub struct Work<'a> {
    /// World points.
    pub points: &'a mut [Point3],
    /// Normals.
    pub normals: &'a mut [Vec3],
    /// Integral images for the normals.
    pub integral: &'a mut [i64],
    /// Distance to depth edges.
    pub edge_dist: &'a mut [u16],
    /// Filter labels, then inlier marks.
    pub mask: &'a mut [u8],
    /// Points still to explain.
    pub active: &'a mut [u32],
    /// Component output.
    pub queue: &'a mut [u32],
    /// Fit index per pixel.
    pub segment_of: &'a mut [u8],
    /// Each point's inlier tolerance.
    pub tolerance: &'a mut [f32],
}

impl Work<'_> {
    /// The same buffers, borrowed again for one more segmentation.
    pub fn reborrow(&mut self) -> Work<'_> {
        Work {
            points: self.points,
            normals: self.normals,
            integral: self.integral,
            edge_dist: self.edge_dist,
            mask: self.mask,
            active: self.active,
            queue: self.queue,
            segment_of: self.segment_of,
            tolerance: self.tolerance,
        }
    }
}

/// `segment_of` value of a pixel no fit took.
pub const NO_SEGMENT: u8 = u8::MAX;

/// What segmentation found besides the primitives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentReport {
    /// The table, if one was found (none: nothing else is fitted).
    pub table: Option<Plane>,
    /// Points above the table.
    pub candidates: usize,
    /// Of them, with a normal.
    pub with_normals: usize,
    /// Left unexplained at the end.
    pub left: usize,
}

/// Runs Algorithm 2 on a frame. Returns an empty list (and no table) for a frame that shows
/// no table; an error only for malformed input.
///
/// ```
/// use gpmp_core::perception::cloud::DepthFrame;
/// use gpmp_core::perception::sac::Kind;
/// use gpmp_core::perception::segment::{segment, SegmentConfig, Work, MAX_FITS, NO_SEGMENT};
/// use gpmp_core::scenes::tabletop::{camera_for, depth_intrinsics, grid_for, Size};
/// use gpmp_core::{Camera, Point3, Pose, Primitive, Shape, Vec3};
/// use rand_chacha::{rand_core::SeedableRng, ChaCha8Rng};
///
/// // A 640 × 480 frame of a ball of 5 cm radius on the study's table, rendered exactly.
/// let grid = grid_for(Size::Large);
/// let camera = Camera { intrinsics: depth_intrinsics(), pose: camera_for(&grid).pose };
/// let ball = Primitive::new(Shape::Sphere { radius: 0.05 }, Pose::translation(0.5, 0.25, 0.05));
/// let (w, h) = (640, 480);
/// let mut depth = vec![0u16; w * h];
/// for v in 0..h {
///     for u in 0..w {
///         let ray = camera.ray(u as u16, v as u16);
///         let table = Some(-ray.origin.z / ray.dir.z).filter(|&t| {
///             let p = ray.at(t);
///             t > 0.0 && (0.0..=1.0).contains(&p.x) && (0.0..=0.5).contains(&p.y)
///         });
///         let t = match (ball.ray_entry(&ray), table) {
///             (Some(a), Some(b)) => Some(a.min(b)),
///             (a, b) => a.or(b),
///         };
///         if let Some(t) = t {
///             let z = camera.pose.inverse_transform_point(&ray.at(t)).z;
///             depth[v * w + u] = (z * 1000.0).round() as u16;
///         }
///     }
/// }
/// let frame = DepthFrame { depth: &depth, camera, scale: 0.001, free_to: &[] };
/// let n = w * h;
/// let (mut points, mut normals) = (vec![Point3::origin(); n], vec![Vec3::zeros(); n]);
/// let mut integral = vec![0i64; 4 * (w + 1) * (h + 1)];
/// let (mut edge_dist, mut mask, mut segment_of) = (vec![0; n], vec![0; n], vec![NO_SEGMENT; n]);
/// let (mut active, mut queue, mut tolerance) = (vec![0; n], vec![0; n], vec![0.0; n]);
/// let work = Work {
///     points: &mut points,
///     normals: &mut normals,
///     integral: &mut integral,
///     edge_dist: &mut edge_dist,
///     mask: &mut mask,
///     active: &mut active,
///     queue: &mut queue,
///     segment_of: &mut segment_of,
///     tolerance: &mut tolerance,
/// };
/// let mut fits = heapless::Vec::<_, MAX_FITS>::new();
/// let mut rng = ChaCha8Rng::seed_from_u64(1);
/// let report = segment(&frame, &SegmentConfig::default(), work, &mut rng, &mut fits).unwrap();
/// assert!(report.table.is_some());
/// assert_eq!(fits.len(), 1);
/// assert_eq!(fits[0].kind, Kind::Sphere);
/// let Shape::Sphere { radius } = fits[0].primitive.shape else { unreachable!() };
/// assert!((radius - 0.05).abs() < 0.005, "radius {radius}");
/// let centre = fits[0].primitive.pose.translation.vector;
/// assert!((centre - ball.pose.translation.vector).norm() < 0.01, "centre {centre}");
/// ```
pub fn segment(
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    w: Work<'_>,
    rng: &mut impl rand_core::RngCore,
    fits: &mut heapless::Vec<Fit, MAX_FITS>,
) -> Result<SegmentReport, PerceptionError> {
    segment_region(frame, cfg, w, rng, fits, None)
}

/// [`segment`] on the pixels `region` marks (non-zero: [`crate::perception::change::MOVED`]
/// or another mark) only (Algorithm 3's lines 11–24 on ΔP); the table is still fitted to the
/// whole frame. A region shorter than the frame is an error.
pub fn segment_region(
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    w: Work<'_>,
    rng: &mut impl rand_core::RngCore,
    fits: &mut heapless::Vec<Fit, MAX_FITS>,
    region: Option<&[u8]>,
) -> Result<SegmentReport, PerceptionError> {
    segment_in(frame, cfg, w, rng, fits, region, None)
}

/// [`segment_region`] on a table already fitted to this frame (the report of an earlier
/// segmentation of it): the same, without fitting the table again.
pub fn segment_region_on(
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    w: Work<'_>,
    rng: &mut impl rand_core::RngCore,
    fits: &mut heapless::Vec<Fit, MAX_FITS>,
    region: &[u8],
    table: &Plane,
) -> Result<SegmentReport, PerceptionError> {
    segment_in(frame, cfg, w, rng, fits, Some(region), Some(*table))
}

fn segment_in(
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    w: Work<'_>,
    rng: &mut impl rand_core::RngCore,
    fits: &mut heapless::Vec<Fit, MAX_FITS>,
    region: Option<&[u8]>,
    table: Option<Plane>,
) -> Result<SegmentReport, PerceptionError> {
    // Long by design: Algorithm 2's loop as the thesis writes it (RANSAC per type, best model,
    // component, refinement, removal of its points) over the shared per-pixel buffers.
    fits.clear();
    frame.validate()?;
    if let Some(r) = region {
        need(r, frame.camera.pixels(), "region")?;
    }
    let in_region = |i: usize| region.is_none_or(|r| r[i] != 0);
    let k = frame.camera.intrinsics;
    let (width, n) = (k.width as usize, frame.camera.pixels());
    need(w.mask, n, "mask")?;
    need(w.active, n, "active")?;
    need(w.queue, n, "queue")?;
    need(w.segment_of, n, "segment_of")?;
    need(w.tolerance, n, "tolerance")?;
    backproject(frame, w.points)?;
    w.segment_of[..n].fill(NO_SEGMENT);
    let mut report = SegmentReport {
        table: None,
        candidates: 0,
        with_normals: 0,
        left: 0,
    };
    let Some(table) = table.or_else(|| fit_table(&w.points[..n], &cfg.table, rng)) else {
        return Ok(report);
    };
    report.table = Some(table);
    let eye = frame.camera.position();
    report.candidates = filter_cloud(
        &w.points[..n],
        &eye,
        &table,
        &cfg.table,
        &cfg.sensor,
        w.mask,
    );
    drop_lone_low(width, &mut w.mask[..n]);
    lift_feet(&w.points[..n], &table, width, &cfg.table, &mut w.mask[..n]);
    lift_enclosed_table(
        &mut w.mask[..n],
        frame.depth,
        width,
        cfg.depth_jump,
        &cfg.table,
        w.queue,
    );
    // Normals only where they are needed: the points above the table, in the region.
    if region.is_some() {
        for (i, m) in w.mask[..n].iter_mut().enumerate() {
            if *m == CANDIDATE && !in_region(i) {
                *m = 0;
            }
        }
    }
    let nb = NormalBuffers {
        integral: w.integral,
        edge_dist: w.edge_dist,
    };
    estimate_normals(
        frame,
        w.points,
        &cfg.normals,
        nb,
        w.normals,
        Some((&w.mask[..n], CANDIDATE)),
    )?;
    // Active: candidates with a normal.
    let mut na = 0;
    for i in 0..n {
        if w.mask[i] == CANDIDATE && w.normals[i].x.is_finite() && in_region(i) {
            w.active[na] = i as u32;
            w.mask[i] = ACTIVE;
            na += 1;
        } else if w.mask[i] != TABLE {
            w.mask[i] = 0;
        }
    }
    report.with_normals = na;
    let ctx = Context {
        table,
        eye,
        constrained: cfg.constrained,
        sensor_inliers: cfg.sensor_inliers,
        sensor: cfg.sensor,
        fixed_tolerance: cfg.fixed_tolerance,
        cos_normal: libm::cosf(cfg.normal_angle),
        min_size: 0.015,
        max_size: 0.15,
    };
    let params = RansacParams {
        confidence: cfg.confidence,
        max_iterations: cfg.max_iterations,
        subset: cfg.subset,
        local_sampling: cfg.local_sampling,
        local_radius: cfg.local_radius,
    };
    for &i in &w.active[..na] {
        let i = i as usize;
        w.tolerance[i] = ctx.tolerance(&w.points[i], &w.normals[i]);
    }
    let (points, normals, tols) = (&*w.points, &*w.normals, &*w.tolerance);
    // Each fit's model and the height of its own lowest points.
    let mut models = heapless::Vec::<(Model, Option<f32>), MAX_FITS>::new();
    // Points set aside with a refused fit, kept in `active` after the first `na`.
    let mut aside = 0;
    // Hypotheses bounded in earlier passes whose points are still as they were.
    let mut bounded = heapless::Vec::<Bounded, KEPT_BOUNDS>::new();
    while na >= cfg.min_primitive_size && fits.len() < MAX_FITS {
        let mut best: Option<(Model, u32, u32)> = None;
        // The best hypothesis the frame's free space contradicted.
        let mut refused: Option<(Model, u32)> = None;
        // Which of the kept bounds are this pass's candidates.
        let mut in_pass = [false; KEPT_BOUNDS];
        for kind in KINDS {
            let set = SampleSet {
                points,
                normals,
                tols,
                active: &w.active[..na],
                mask: w.mask,
                width,
            };
            for hyp in hypotheses(kind, &ctx, &params, &set, rng) {
                // A hypothesis of an object bounded before, whose points are as they were,
                // stands for those bounds; it is bounded itself only while the object has
                // fewer than VARIANTS of them.
                let mut known = 0;
                for (b, candidate) in bounded.iter().zip(in_pass.iter_mut()) {
                    if b.stands_for(&hyp) {
                        *candidate = true;
                        known += 1;
                    }
                }
                if known >= VARIANTS {
                    continue;
                }
                let b = bound(
                    &hyp,
                    &ctx,
                    cfg,
                    frame,
                    points,
                    normals,
                    tols,
                    &w.active[..na],
                    w.mask,
                    width,
                    w.queue,
                );
                if cfg.keep_bounds && keep_bound(&mut bounded, &mut in_pass, b) {
                    continue;
                }
                consider(b.outcome, cfg, &mut best, &mut refused);
            }
        }
        for (b, _) in bounded.iter().zip(&in_pass).filter(|(_, &c)| c) {
            consider(b.outcome, cfg, &mut best, &mut refused);
        }
        // The best fit, or else the best hypothesis the frame contradicts: its points stay
        // unexplained (their cells unseen), and the search goes on among the others.
        let (model, count) = match best.filter(|b| b.1 as usize >= cfg.min_primitive_size) {
            Some((model, count, _)) => (model, Some(count)),
            None => match refused.take() {
                Some((model, _)) => (model, None),
                None => break,
            },
        };
        // Take out what the model explains: the points in or on it (edges included, whatever
        // their normals), as far as they connect to its inliers.
        let id = fits.len() as u8;
        let mut taken = 0;
        let len = explained(
            &model,
            frame,
            cfg,
            points,
            tols,
            &w.active[..na],
            w.mask,
            width,
            w.queue,
        );
        // What changes now: a kept bound whose points are among these is bounded again.
        forget_bounds_on(
            &mut bounded,
            Change::Taken,
            &ctx,
            &w.queue[..len],
            points,
            normals,
            tols,
        );
        for &q in &w.queue[..len] {
            match count {
                Some(_) => w.segment_of[q as usize] = id,
                // `connected` leaves what it took marked ACTIVE.
                None => w.mask[q as usize] = SET_ASIDE,
            }
            taken += 1;
        }
        if let Some(count) = count {
            let own = Points {
                idx: &w.queue[..len],
                points,
                normals,
                tol: tols,
            };
            keep_fit(&ctx, model, count, own, &mut models, fits);
        }
        let (mut kept, mut new_aside) = (0, 0);
        for a in 0..na {
            let i = w.active[a] as usize;
            if w.segment_of[i] == NO_SEGMENT && w.mask[i] != SET_ASIDE {
                w.active[kept] = i as u32;
                kept += 1;
            } else {
                if w.mask[i] == SET_ASIDE {
                    w.queue[new_aside] = i as u32;
                    new_aside += 1;
                }
                w.mask[i] = 0;
            }
        }
        // The points set aside follow the active ones.
        w.active.copy_within(na..na + aside, kept);
        w.active[kept + aside..kept + aside + new_aside].copy_from_slice(&w.queue[..new_aside]);
        aside += new_aside;
        if taken == 0 || kept == na {
            break;
        }
        na = kept;
        if count.is_some() {
            // A fit took its points: what was set aside gets another look, since what
            // contradicted it may have been those points (a box taken for the union of two).
            forget_bounds_on(
                &mut bounded,
                Change::SetBack,
                &ctx,
                &w.active[na..na + aside],
                points,
                normals,
                tols,
            );
            for &i in &w.active[na..na + aside] {
                w.mask[i as usize] = ACTIVE;
            }
            na += aside;
            aside = 0;
        }
    }
    if cfg.revolved_hulls && ctx.constrained {
        // What the three models left, set-aside points included: upright solids of
        // revolution, each as the cylinder that holds it.
        for &i in &w.active[na..na + aside] {
            w.mask[i as usize] = ACTIVE;
        }
        na += aside;
        aside = 0;
        na = take_held(&models, points, &mut w.active[..na], w.mask, w.segment_of);
        while na >= cfg.min_primitive_size && fits.len() < MAX_FITS {
            // Scattered leftovers (edges, slivers, noise) hold no object: sample only while
            // some connected set of them is large enough to be one.
            let largest = connected(
                |_| true,
                frame,
                cfg,
                &w.active[..na],
                w.mask,
                width,
                w.queue,
            );
            if largest < cfg.min_primitive_size {
                break;
            }
            let set = SampleSet {
                points,
                normals,
                tols,
                active: &w.active[..na],
                mask: w.mask,
                width,
            };
            let mut best: Option<(RevolvedModel, u32)> = None;
            for hyp in ransac::<RevolvedModel>(&ctx, &params, &set, rng) {
                let hull = bound_revolved(
                    &hyp,
                    &ctx,
                    cfg,
                    frame,
                    points,
                    normals,
                    tols,
                    &w.active[..na],
                    w.mask,
                    width,
                    w.queue,
                );
                if let Some((m, count)) = hull {
                    if best.is_none_or(|b| count > b.1) {
                        best = Some((m, count));
                    }
                }
            }
            let Some((hull, count)) = best.filter(|b| b.1 as usize >= cfg.min_primitive_size)
            else {
                break;
            };
            let model = hull.into_model();
            let len = explained(
                &model,
                frame,
                cfg,
                points,
                tols,
                &w.active[..na],
                w.mask,
                width,
                w.queue,
            );
            let id = fits.len() as u8;
            for &q in &w.queue[..len] {
                w.segment_of[q as usize] = id;
            }
            let own = Points {
                idx: &w.queue[..len],
                points,
                normals,
                tol: tols,
            };
            keep_fit(&ctx, model, count, own, &mut models, fits);
            let kept = take_held(&models, points, &mut w.active[..na], w.mask, w.segment_of);
            if kept == na {
                break;
            }
            na = kept;
        }
    }
    report.left = na + aside;
    rest_on_one_another(&ctx, &mut models);
    for (fit, (model, _)) in fits.iter_mut().zip(&models) {
        fit.primitive = model.to_primitive();
    }
    Ok(report)
}

/// The fits that rest on another fit: the column under their middle meets that one just below
/// its top, and none of their own points lies lower than that top (within [`RESTING_GAP`]).
/// Each is made to stand on the highest such top: raised, when it was taken down to the
/// table through the object below (hidden inside that object, where the seen-through check
/// cannot find it; but objects do not pass through one another), or lowered, when it was
/// raised to its own lowest points and the object below shows where its bottom is. `models`
/// holds each fit with the height of its own lowest points ([`support_height`]).
fn rest_on_one_another(ctx: &Context, models: &mut [(Model, Option<f32>)]) {
    let up = ctx.table.n;
    for a in 0..models.len() {
        let (model, Some(low)) = models[a] else {
            continue;
        };
        let centre = Point3::from(model.to_primitive().pose.translation.vector);
        let mut support: Option<f32> = None;
        for (b, (other, _)) in models.iter().enumerate() {
            let top = other.top(ctx);
            if b == a || low < top - RESTING_GAP || support.is_some_and(|s| s >= top) {
                continue;
            }
            let below = centre + up * (top - RESTING_GAP * 0.5 - ctx.table.height(&centre));
            if other.to_primitive().contains(&below) {
                support = Some(top);
            }
        }
        if let Some(resting) = support.and_then(|top| model.standing_at(ctx, top)) {
            models[a].0 = resting;
        }
    }
}

/// The hypotheses RANSAC keeps for primitive type `kind`.
fn hypotheses(
    kind: Kind,
    ctx: &Context,
    params: &RansacParams,
    set: &SampleSet<'_>,
    rng: &mut impl rand_core::RngCore,
) -> heapless::Vec<Model, { 2 * TOP_HYPOTHESES }> {
    fn of<M: SampleConsensusModel>(
        ctx: &Context,
        params: &RansacParams,
        set: &SampleSet<'_>,
        rng: &mut impl rand_core::RngCore,
    ) -> heapless::Vec<Model, { 2 * TOP_HYPOTHESES }> {
        ransac::<M>(ctx, params, set, rng)
            .into_iter()
            .map(M::into_model)
            .collect()
    }
    match kind {
        Kind::Sphere => of::<SphereModel>(ctx, params, set, rng),
        Kind::Cylinder if ctx.constrained => {
            // Upright and lying each keep their own best: one's hypotheses never crowd out
            // the other's.
            let mut all = of::<CylinderModel>(ctx, params, set, rng);
            for h in of::<LyingCylinderModel>(ctx, params, set, rng) {
                // Capacity: two lists of TOP_HYPOTHESES.
                let _ = all.push(h);
            }
            all
        }
        Kind::Cylinder => of::<CylinderModel>(ctx, params, set, rng),
        Kind::Box => of::<BoxModel>(ctx, params, set, rng),
    }
}

/// The largest connected set of active points that satisfy `member`, written to the front of
/// `queue`; returns its size. The mask is left as it was (every active point `ACTIVE`).
fn connected(
    member: impl Fn(usize) -> bool,
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    active: &[u32],
    mask: &mut [u8],
    width: usize,
    queue: &mut [u32],
) -> usize {
    // Only the members are marked (and set back): the others stay ACTIVE, which no fill takes.
    for &i in active {
        let i = i as usize;
        if member(i) {
            mask[i] = INLIER;
        }
    }
    let len = largest_component(mask, frame.depth, width, active, cfg.depth_jump, queue);
    for &i in active {
        let m = &mut mask[i as usize];
        if *m != ACTIVE {
            *m = ACTIVE;
        }
    }
    len
}

/// The largest connected set of the active points model `m` explains ([`Model::explainer`]:
/// in or on it, edges included, whatever their normals), written to the front of `queue`;
/// returns its size.
// Per-pixel buffers passed apart, as in `bound`.
#[allow(clippy::too_many_arguments)]
fn explained(
    m: &Model,
    frame: &DepthFrame<'_>,
    cfg: &SegmentConfig,
    points: &[Point3],
    tols: &[f32],
    active: &[u32],
    mask: &mut [u8],
    width: usize,
    queue: &mut [u32],
) -> usize {
    let explains = m.explainer();
    connected(
        |i| explains(&points[i], tols[i]),
        frame,
        cfg,
        active,
        mask,
        width,
        queue,
    )
}

/// Keeps `model` as the next fit, with its `count` inliers, and beside it the height of the
/// lowest of `own`, the points it took ([`support_height`]). Callers run only while `fits` has
/// room (`models` holds as many).
fn keep_fit(
    ctx: &Context,
    model: Model,
    count: u32,
    own: Points<'_>,
    models: &mut heapless::Vec<(Model, Option<f32>), MAX_FITS>,
    fits: &mut heapless::Vec<Fit, MAX_FITS>,
) {
    let _ = models.push((model, support_height(ctx, own)));
    let _ = fits.push(Fit {
        kind: model.kind(),
        primitive: model.to_primitive(),
        inliers: count,
    });
}

/// Weighs a bound as this pass's candidate: the best fit so far, or the best the frame
/// contradicts (large enough).
fn consider(
    outcome: Option<Bound>,
    cfg: &SegmentConfig,
    best: &mut Option<(Model, u32, u32)>,
    refused: &mut Option<(Model, u32)>,
) {
    let Some(Bound {
        model,
        count,
        score,
        seen_through,
    }) = outcome
    else {
        return;
    };
    if seen_through {
        if count as usize >= cfg.min_primitive_size && refused.as_ref().is_none_or(|r| score > r.1)
        {
            *refused = Some((model, score));
        }
    } else if best.as_ref().is_none_or(|b| score > b.2) {
        *best = Some((model, count, score));
    }
}

/// Keeps bound `b` as a candidate of this pass (`in_pass`), in place of the oldest kept bound
/// that is not one; `false` when all are (then it is not kept).
fn keep_bound(
    bounded: &mut heapless::Vec<Bounded, KEPT_BOUNDS>,
    in_pass: &mut [bool; KEPT_BOUNDS],
    b: Bounded,
) -> bool {
    if bounded.is_full() {
        let Some(old) = in_pass.iter().position(|&c| !c) else {
            return false;
        };
        bounded.remove(old);
        in_pass.copy_within(old + 1.., old);
    }
    let at = bounded.len();
    // Room made above.
    let _ = bounded.push(b);
    in_pass[at] = true;
    true
}

/// A hypothesis bounded ([`bound`]).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Bound {
    /// The model refined and bounded on the hypothesis's component.
    model: Model,
    /// The points of its component that are its inliers.
    count: u32,
    /// Those, a point facing up counting [`TOP_WEIGHT`] times less.
    score: u32,
    /// Whether the frame's free space contradicts it ([`seen_through`]).
    seen_through: bool,
}

/// What [`bound`] made of a hypothesis, and what it depends on: the largest connected set of
/// the active points that are inliers of the hypothesis, and those of the points the models in
/// `used` explain. Taking points out of other sets leaves these the largest, and setting points
/// back can join them to any: while neither touches them, bounding the hypothesis again gives
/// the same.
#[derive(Clone, Copy, Debug)]
struct Bounded {
    /// The hypothesis.
    hyp: Model,
    /// The pixels its inliers' connected set spans.
    span: Span,
    /// The bounded fit, if the hypothesis makes one.
    outcome: Option<Bound>,
    /// The bounded models whose explained points were looked at, and the pixels those span.
    used: [Option<(Model, Span)>; 2],
}

/// How a set of points changes: taken out of the active ones, or set back among them.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Change {
    /// Taken out.
    Taken,
    /// Set back.
    SetBack,
}

impl Bounded {
    /// Whether hypothesis `hyp` stands for this bound: the same as its hypothesis, or of the
    /// object its fit is ([`Model::describes`]).
    fn stands_for(&self, hyp: &Model) -> bool {
        self.hyp.same_as(hyp) || self.outcome.is_some_and(|o| hyp.describes(&o.model))
    }

    /// Whether a change of point `p` at pixel `q` may change the bound.
    fn depends_on(
        &self,
        change: Change,
        ctx: &Context,
        q: usize,
        p: &Point3,
        n: &Vec3,
        tol: f32,
    ) -> bool {
        let near = |span: &Span| change == Change::SetBack || span.holds(q);
        (near(&self.span) && self.hyp.is_inlier(ctx, p, n, tol))
            || self
                .used
                .iter()
                .flatten()
                .any(|(m, span)| near(span) && m.explains(p, tol))
    }
}

/// The rectangle of pixels a set of points spans, in rows and columns of the image.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Span {
    /// Image width (px).
    width: usize,
    /// First and last column.
    u: (usize, usize),
    /// First and last row.
    v: (usize, usize),
}

impl Span {
    /// The span of `pixels` (indices into an image `width` wide); empty for none.
    fn of(pixels: &[u32], width: usize) -> Span {
        let mut s = Span {
            width,
            u: (usize::MAX, 0),
            v: (usize::MAX, 0),
        };
        for &q in pixels {
            let (u, v) = (q as usize % width, q as usize / width);
            s.u = (s.u.0.min(u), s.u.1.max(u));
            s.v = (s.v.0.min(v), s.v.1.max(v));
        }
        s
    }

    /// Whether pixel `q` lies in it.
    fn holds(&self, q: usize) -> bool {
        let (u, v) = (q % self.width, q / self.width);
        (self.u.0..=self.u.1).contains(&u) && (self.v.0..=self.v.1).contains(&v)
    }
}

/// Drops the bounds of `bounded` that depend on any of the points `changed`.
// Per-pixel buffers passed apart, as in `bound`.
#[allow(clippy::too_many_arguments)]
fn forget_bounds_on(
    bounded: &mut heapless::Vec<Bounded, KEPT_BOUNDS>,
    change: Change,
    ctx: &Context,
    changed: &[u32],
    points: &[Point3],
    normals: &[Vec3],
    tols: &[f32],
) {
    bounded.retain(|b| {
        !changed.iter().any(|&q| {
            let q = q as usize;
            b.depends_on(change, ctx, q, &points[q], &normals[q], tols[q])
        })
    });
}

/// Line 7 and the bounds: the hypothesis's largest connected component, the model refined and
/// bounded on it ([`Bound`]), and what that depends on.
// Per-pixel buffers passed apart, so that the borrows of the hot loop stay disjoint.
#[allow(clippy::too_many_arguments)]
fn bound(
    h: &Model,
    ctx: &Context,
    cfg: &SegmentConfig,
    frame: &DepthFrame<'_>,
    points: &[Point3],
    normals: &[Vec3],
    tols: &[f32],
    active: &[u32],
    mask: &mut [u8],
    width: usize,
    queue: &mut [u32],
) -> Bounded {
    let len = connected(
        |i| h.is_inlier(ctx, &points[i], &normals[i], tols[i]),
        frame,
        cfg,
        active,
        mask,
        width,
        queue,
    );
    let mut out = Bounded {
        hyp: *h,
        span: Span::of(&queue[..len], width),
        outcome: None,
        used: [None; 2],
    };
    // The rough component may be only the sides (a cylinder's cap joins once bounded): the size
    // test is on the bounded fit's points, in the caller.
    if len < cfg.min_primitive_size / 4 {
        return out;
    }
    let component = Points {
        idx: &queue[..len],
        points,
        normals,
        tol: tols,
    };
    let Some(mut m) = h.refine(ctx, component).filter(|m| m.plausible(ctx)) else {
        return out;
    };
    let seen = |m: &Model, mask: &[u8]| {
        cfg.max_seen_through < 1.0 && {
            let fit = m.to_primitive();
            let inner = fit.offset(-SEEN_THROUGH_SHRINK);
            let s = seen_through(
                &inner,
                frame,
                |i| mask[i] == TABLE,
                SEEN_THROUGH_MARGIN,
                SEEN_THROUGH_RAYS,
            );
            s.through >= MIN_SEEN_THROUGH && s.fraction() > cfg.max_seen_through
        }
    };
    let explained_by = |m: &Model, mask: &mut [u8], queue: &mut [u32]| {
        explained(m, frame, cfg, points, tols, active, mask, width, queue)
    };
    let mut contradicted = seen(&m, mask);
    // `queue[..len]` holds what `m` explains, once taken.
    let mut explained_len = None;
    if contradicted {
        // Seen through below: an object resting on another, standing where the points it
        // explains end (edges included, whatever their normals).
        let len = explained_by(&m, mask, queue);
        out.used[0] = Some((m, Span::of(&queue[..len], width)));
        explained_len = Some(len);
        let explained = Points {
            idx: &queue[..len],
            points,
            normals,
            tol: tols,
        };
        if let Some(raised) = m
            .on_own_points(ctx, explained)
            .filter(|r| r.plausible(ctx) && !seen(r, mask))
        {
            m = raised;
            contradicted = false;
            explained_len = None;
        }
    }
    // The score: the largest connected set of the bounded model's inliers, counting only the
    // points that do not face up. Flat tops — a box's, a cylinder's cap — fit a box, a cylinder
    // and sometimes a sphere alike; the sides tell the types apart. (The tops still join the
    // sides into one component, and are taken out with the fit.)
    let up = ctx.table.n;
    let (mut sides, mut tops) = (0u32, 0u32);
    // Connected through everything the model explains (edges between faces included), counted
    // by the points it fits with their normals too.
    let len = explained_len.unwrap_or_else(|| explained_by(&m, mask, queue));
    out.used[1] = Some((m, Span::of(&queue[..len], width)));
    for &q in &queue[..len] {
        let i = q as usize;
        if m.is_inlier(ctx, &points[i], &normals[i], tols[i]) {
            if normals[i].dot(&up) < ctx.cos_normal {
                sides += 1;
            } else {
                tops += 1;
            }
        }
    }
    if let (true, Model::Cylinder(c)) = (cfg.constrained, &m) {
        let pts = Points {
            idx: &queue[..len],
            points,
            normals,
            tol: tols,
        };
        if c.side_arc(ctx, pts) < MIN_ARC {
            return out;
        }
    }
    out.outcome = Some(Bound {
        model: m,
        count: sides + tops,
        score: sides + tops / TOP_WEIGHT,
        seen_through: contradicted,
    });
    out
}

/// Gives each of the `active` points that lies inside a fit of `models` (or that a fit has
/// already taken) to that fit, and moves the rest to the front; returns how many are left. A
/// point inside a fit it did not connect to — a container's inside, past the depth edge at its
/// rim — is that fit's own, not another object.
fn take_held(
    models: &[(Model, Option<f32>)],
    points: &[Point3],
    active: &mut [u32],
    mask: &mut [u8],
    segment_of: &mut [u8],
) -> usize {
    let mut kept = 0;
    for a in 0..active.len() {
        let i = active[a] as usize;
        if segment_of[i] == NO_SEGMENT {
            if let Some(k) = models
                .iter()
                .position(|(m, _)| m.surface_gap(&points[i]) <= 0.0)
            {
                segment_of[i] = k as u8;
            }
        }
        if segment_of[i] == NO_SEGMENT {
            active[kept] = i as u32;
            kept += 1;
        } else {
            mask[i] = 0;
        }
    }
    kept
}

/// A solid-of-revolution hypothesis bounded: the hull refined on its largest connected set of
/// inliers, and its inliers among what that hull explains (connected); `None` unless they
/// spread over [`MIN_REVOLVED_ARC`], make up half of what it explains, and the frame sees
/// through no more of the hull than `max_seen_through` (the object's returns anywhere inside
/// it are its own).
// Per-pixel buffers passed apart, as in `bound`.
#[allow(clippy::too_many_arguments)]
fn bound_revolved(
    h: &RevolvedModel,
    ctx: &Context,
    cfg: &SegmentConfig,
    frame: &DepthFrame<'_>,
    points: &[Point3],
    normals: &[Vec3],
    tols: &[f32],
    active: &[u32],
    mask: &mut [u8],
    width: usize,
    queue: &mut [u32],
) -> Option<(RevolvedModel, u32)> {
    let len = connected(
        |i| h.is_inlier(ctx, &points[i], &normals[i], tols[i]),
        frame,
        cfg,
        active,
        mask,
        width,
        queue,
    );
    if len < cfg.min_primitive_size / 2 {
        return None;
    }
    let component = Points {
        idx: &queue[..len],
        points,
        normals,
        tol: tols,
    };
    let m = h.refine(ctx, component).filter(|m| m.plausible(ctx))?;
    let len = explained(
        &m.into_model(),
        frame,
        cfg,
        points,
        tols,
        active,
        mask,
        width,
        queue,
    );
    let own = Points {
        idx: &queue[..len],
        points,
        normals,
        tol: tols,
    };
    let count = own
        .iter_tol()
        .filter(|(p, n, tol)| m.is_inlier(ctx, p, n, *tol))
        .count() as u32;
    if 2 * count < len as u32 || m.arc(ctx, own) < MIN_REVOLVED_ARC {
        return None;
    }
    if cfg.max_seen_through < 1.0 {
        let inner = m.to_primitive().offset(-SEEN_THROUGH_SHRINK);
        let s = seen_through_within(
            &inner,
            frame,
            |i| mask[i] == TABLE,
            SEEN_THROUGH_MARGIN,
            SEEN_THROUGH_RAYS,
            None,
        );
        if s.through >= MIN_SEEN_THROUGH && s.fraction() > cfg.max_seen_through {
            return None;
        }
    }
    Some((m, count))
}

/// The least dimension of a shape (m): a box's smallest side, a cylinder's diameter or
/// height, a sphere's diameter.
pub fn thickness(s: &Shape) -> f32 {
    match *s {
        Shape::Sphere { radius } => 2.0 * radius,
        Shape::Cylinder { radius, height } => (2.0 * radius).min(height),
        Shape::Box { size } => size[0].min(size[1]).min(size[2]),
    }
}

/// A fit thinner than this (m) — less than a cell — is a sliver of a side seen edge-on, not
/// an object: the first view and the update take no such fit for an object, and its returns
/// stay unexplained (their cells unseen, [`super::unexplained`]).
pub const MIN_THICKNESS: f32 = 0.02;

/// The fits of `fits` that are objects: none thinner than [`MIN_THICKNESS`].
///
/// ```
/// use gpmp_core::geometry::math::Pose;
/// use gpmp_core::geometry::primitive::{Primitive, Shape};
/// use gpmp_core::perception::sac::Kind;
/// use gpmp_core::perception::segment::{objects_of, Fit};
///
/// let fit = |size| Fit {
///     kind: Kind::Box,
///     primitive: Primitive::new(Shape::Box { size }, Pose::identity()),
///     inliers: 500,
/// };
/// // A box 1.4 cm thick (the side of a can seen edge-on) is left out.
/// let fits = [fit([0.06, 0.16, 0.21]), fit([0.014, 0.06, 0.14])];
/// let objects = objects_of(&fits);
/// assert_eq!(objects.len(), 1);
/// assert_eq!(objects[0], fits[0]);
/// ```
pub fn objects_of(fits: &[Fit]) -> heapless::Vec<Fit, MAX_FITS> {
    fits.iter()
        .filter(|f| thickness(&f.primitive.shape) >= MIN_THICKNESS)
        .take(MAX_FITS)
        .copied()
        .collect()
}
