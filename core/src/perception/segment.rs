//! Algorithm 2: fit every primitive type to what is left of the cloud, keep the type with
//! the most inliers, accept it above `min_primitive_size`, remove its inliers, repeat.

use super::cloud::{backproject, estimate_normals, DepthFrame, NormalBuffers, NormalConfig};
use super::component::{largest_component, INLIER};
use super::models::{
    explains, hypothesize, is_inlier, plausible, refine, sample_size, side_arc, to_primitive,
    Context, Kind, Model, Points, KINDS,
};
use super::plane::{filter_cloud, fit_table, Plane, TableConfig, CANDIDATE, TABLE};
use super::{need, PerceptionError};
use crate::belief::sensor::SensorModel;
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::Primitive;
use crate::plan::select::uniform_below;

/// A cylinder's side inliers must spread over at least this arc (rad; 50°).
const MIN_ARC: f32 = 0.8727;

/// In choosing the type, a point facing up counts this many times less than one on a side.
const TOP_WEIGHT: u32 = 4;

/// Hypotheses per type that RANSAC hands on to be bounded and scored in full.
const TOP_HYPOTHESES: usize = 3;

/// RANSAC tries at least this many hypotheses per type, whatever Eq. 3.10 says: the inlier
/// ratio it is fed is an estimate.
const MIN_ITERATIONS: usize = 20;

/// Most primitives one frame yields.
pub const MAX_FITS: usize = 32;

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
    pub integral: &'a mut [f64],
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

const ACTIVE: u8 = 1;

/// Runs Algorithm 2 on a frame. Returns an empty list (and no table) for a frame that shows
/// no table; an error only for malformed input.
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
    let Some(table) = fit_table(&w.points[..n], &cfg.table, rng) else {
        return Ok(report);
    };
    report.table = Some(table);
    let eye = frame.camera.position();
    report.candidates = filter_cloud(&w.points[..n], &eye, &table, &cfg.table, w.mask);
    // Normals only where they are needed: the points above the table.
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
    for &i in &w.active[..na] {
        let i = i as usize;
        w.tolerance[i] = ctx.tolerance(&w.points[i], &w.normals[i]);
    }
    let (points, normals, tols) = (&*w.points, &*w.normals, &*w.tolerance);
    while na >= cfg.min_primitive_size && fits.len() < MAX_FITS {
        let mut best: Option<(Model, u32, u32)> = None;
        for kind in KINDS {
            for hyp in ransac(
                kind,
                &ctx,
                cfg,
                points,
                normals,
                tols,
                &w.active[..na],
                w.mask,
                width,
                rng,
            ) {
                let Some((model, count, score)) = bound(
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
                ) else {
                    continue;
                };
                if best.as_ref().is_none_or(|b| score > b.2) {
                    best = Some((model, count, score));
                }
            }
        }
        let Some((model, count, _)) = best.filter(|b| b.1 as usize >= cfg.min_primitive_size)
        else {
            break;
        };
        // Take out what the fit explains: the points in or on it (edges included, whatever
        // their normals), as far as they connect to its inliers.
        let id = fits.len() as u8;
        let mut taken = 0;
        let len = connected(
            |i| explains(&model, &points[i], tols[i]),
            frame,
            cfg,
            &w.active[..na],
            w.mask,
            width,
            w.queue,
        );
        for &q in &w.queue[..len] {
            w.segment_of[q as usize] = id;
            taken += 1;
        }
        // The loop runs only while fits.len() < MAX_FITS.
        let _ = fits.push(Fit {
            kind: model.kind,
            primitive: to_primitive(&model),
            inliers: count,
        });
        let mut kept = 0;
        for a in 0..na {
            let i = w.active[a] as usize;
            if w.segment_of[i] == NO_SEGMENT {
                w.active[kept] = i as u32;
                kept += 1;
            } else {
                w.mask[i] = 0;
            }
        }
        if taken == 0 || kept == na {
            break;
        }
        na = kept;
    }
    report.left = na;
    Ok(report)
}

/// RANSAC for one type (Algorithm 2, line 6): hypotheses from minimal samples, scored on a
/// spread subset of the active points, for as many iterations as Eq. 3.10 asks for the best
/// inlier ratio so far (bounded by `max_iterations`).
#[allow(clippy::too_many_arguments)]
fn ransac(
    kind: Kind,
    ctx: &Context,
    cfg: &SegmentConfig,
    points: &[Point3],
    normals: &[Vec3],
    tols: &[f32],
    active: &[u32],
    mask: &[u8],
    width: usize,
    rng: &mut impl rand_core::RngCore,
) -> heapless::Vec<Model, TOP_HYPOTHESES> {
    let ns = sample_size(kind, ctx.constrained);
    let step = (active.len() / cfg.subset.max(1)).max(1);
    let scored = active.len().div_ceil(step);
    let mut best: Option<(Model, usize)> = None;
    let mut top: heapless::Vec<(Model, usize), TOP_HYPOTHESES> = heapless::Vec::new();
    let mut needed = cfg.max_iterations as usize;
    let mut it = 0;
    while it < needed.max(MIN_ITERATIONS).min(cfg.max_iterations as usize) {
        it += 1;
        let first = active[uniform_below(rng, active.len())] as usize;
        let mut sample = [(points[first], normals[first]); 2];
        if ns == 2 {
            let Some(second) = second_sample(cfg, active, mask, width, first, rng) else {
                continue;
            };
            sample[1] = (points[second], normals[second]);
        }
        let Some(h) = hypothesize(kind, ctx, &sample[..ns]) else {
            continue;
        };
        let score = active
            .iter()
            .step_by(step)
            .filter(|&&i| {
                is_inlier(
                    &h,
                    ctx,
                    &points[i as usize],
                    &normals[i as usize],
                    tols[i as usize],
                )
            })
            .count();
        keep_top(&mut top, h, score);
        if best.as_ref().is_none_or(|b| score > b.1) {
            best = Some((h, score));
            let w = score as f32 / scored as f32;
            let wn = libm::powf(w, ns as f32);
            needed = if wn >= 1.0 {
                1
            } else if wn <= 0.0 {
                cfg.max_iterations as usize
            } else {
                // Eq. 3.10: k = log(1 − p) / log(1 − wⁿ).
                let kk = libm::logf(1.0 - cfg.confidence) / libm::logf(1.0 - wn);
                if kk.is_finite() {
                    (libm::ceilf(kk) as usize).max(1)
                } else {
                    cfg.max_iterations as usize
                }
            };
        }
    }
    // Runners-up worth bounding: within half of the best's support.
    let best_score = top.first().map(|t| t.1).unwrap_or(0);
    top.iter()
        .filter(|t| 2 * t.1 >= best_score)
        .map(|t| t.0)
        .collect()
}

/// Keeps the best distinct hypotheses, best first: one within 2 cm (and, for round ones, 1 cm
/// of radius) of a kept one replaces it if it scores better.
fn keep_top(top: &mut heapless::Vec<(Model, usize), TOP_HYPOTHESES>, h: Model, score: usize) {
    let same =
        |a: &Model| (a.origin - h.origin).norm() < 0.02 && (a.radius - h.radius).abs() < 0.01;
    if let Some(pos) = top.iter().position(|t| same(&t.0)) {
        if score > top[pos].1 {
            top[pos] = (h, score);
        }
    } else if top.len() < TOP_HYPOTHESES {
        // Guarded by top.len() < TOP_HYPOTHESES.
        let _ = top.push((h, score));
    } else if let Some(last) = top.last_mut() {
        if score > last.1 {
            *last = (h, score);
        }
    }
    top.sort_unstable_by_key(|t| core::cmp::Reverse(t.1));
}

fn second_sample(
    cfg: &SegmentConfig,
    active: &[u32],
    mask: &[u8],
    width: usize,
    first: usize,
    rng: &mut impl rand_core::RngCore,
) -> Option<usize> {
    if !cfg.local_sampling {
        return Some(active[uniform_below(rng, active.len())] as usize);
    }
    let r = cfg.local_radius as usize;
    let (u, v) = (first % width, first / width);
    let height = mask.len() / width;
    for _ in 0..16 {
        let du = uniform_below(rng, 2 * r + 1);
        let dv = uniform_below(rng, 2 * r + 1);
        let (x, y) = ((u + du).wrapping_sub(r), (v + dv).wrapping_sub(r));
        if x < width && y < height && (x, y) != (u, v) && mask[x + width * y] == ACTIVE {
            return Some(x + width * y);
        }
    }
    None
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
    for &i in active {
        let i = i as usize;
        mask[i] = if member(i) { INLIER } else { ACTIVE + 10 };
    }
    let len = largest_component(mask, frame.depth, width, active, cfg.depth_jump, queue);
    for &i in active {
        mask[i as usize] = ACTIVE;
    }
    len
}

/// Line 7 and the bounds: the hypothesis's largest connected component, the model refined and
/// bounded on it, and the number of its points that are inliers of the bounded model.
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
) -> Option<(Model, u32, u32)> {
    let len = connected(
        |i| is_inlier(h, ctx, &points[i], &normals[i], tols[i]),
        frame,
        cfg,
        active,
        mask,
        width,
        queue,
    );
    // The rough component may be only the sides (a cylinder's cap joins once bounded): the size
    // test is on the bounded fit's points, in the caller.
    if len < cfg.min_primitive_size / 4 {
        return None;
    }
    let m = refine(
        h,
        ctx,
        Points {
            idx: &queue[..len],
            points,
            normals,
            tol: tols,
        },
    )?;
    if !plausible(&m, ctx) {
        return None;
    }
    // The score: the largest connected set of the bounded model's inliers, counting only the
    // points that do not face up. Flat tops — a box's, a cylinder's cap — fit a box, a cylinder
    // and sometimes a sphere alike; the sides tell the types apart. (The tops still join the
    // sides into one component, and are taken out with the fit.)
    let up = ctx.table.n;
    let (mut sides, mut tops) = (0u32, 0u32);
    // Connected through everything the model explains (edges between faces included), counted
    // by the points it fits with their normals too.
    let len = connected(
        |i| explains(&m, &points[i], tols[i]),
        frame,
        cfg,
        active,
        mask,
        width,
        queue,
    );
    for &q in &queue[..len] {
        let i = q as usize;
        if is_inlier(&m, ctx, &points[i], &normals[i], tols[i]) {
            if normals[i].dot(&up) < ctx.cos_normal {
                sides += 1;
            } else {
                tops += 1;
            }
        }
    }
    if cfg.constrained
        && m.kind == Kind::Cylinder
        && side_arc(
            &m,
            ctx,
            Points {
                idx: &queue[..len],
                points,
                normals,
                tol: tols,
            },
        ) < MIN_ARC
    {
        return None;
    }
    Some((m, sides + tops, sides + tops / TOP_WEIGHT))
}
