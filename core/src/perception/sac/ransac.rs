//! The estimator, as PCL's `RandomSampleConsensus` (Fischler & Bolles 1981): hypotheses of one
//! [`SampleConsensusModel`] from minimal samples, scored on a spread subset of the points, for
//! as many iterations as Eq. 3.10 asks for the best inlier ratio so far (bounded); the best
//! distinct hypotheses are kept for Algorithm 2 to bound.

use super::{Context, SampleConsensusModel};
use crate::geometry::math::{Point3, Vec3};
use crate::sampling::uniform_below;

/// Mask value of a point still to be explained (not
/// [`INLIER`](crate::perception::component::INLIER): a connected set is found among the active
/// points by marking only its members).
pub const ACTIVE: u8 = 5;

/// Hypotheses per type that RANSAC hands on to be bounded and scored in full.
pub const TOP_HYPOTHESES: usize = 3;

/// RANSAC tries at least this many hypotheses per type, whatever Eq. 3.10 says: the inlier
/// ratio it is fed is an estimate.
const MIN_ITERATIONS: usize = 20;

/// How the estimator samples and when it stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RansacParams {
    /// Probability p of Eq. 3.10 that some sample is all inliers.
    pub confidence: f32,
    /// Iterations at most.
    pub max_iterations: u32,
    /// Points a hypothesis is scored on (a spread subset of the active ones).
    pub subset: usize,
    /// Take a hypothesis's second point within `local_radius` pixels of its first.
    pub local_sampling: bool,
    /// Radius of local sampling (px).
    pub local_radius: u16,
}

/// The oriented points a model is estimated from: every frame buffer indexed by pixel, and
/// which pixels are still to explain.
#[derive(Clone, Copy)]
pub struct SampleSet<'a> {
    /// World points.
    pub points: &'a [Point3],
    /// Normals.
    pub normals: &'a [Vec3],
    /// Each point's inlier tolerance.
    pub tols: &'a [f32],
    /// The pixels still to explain.
    pub active: &'a [u32],
    /// [`ACTIVE`] at each of them.
    pub mask: &'a [u8],
    /// Image width (px), for local sampling.
    pub width: usize,
}

/// RANSAC for model `M` (Algorithm 2, line 6): the best distinct hypotheses, best first, with
/// every runner-up within half of the best's support.
pub fn ransac<M: SampleConsensusModel>(
    ctx: &Context,
    params: &RansacParams,
    set: &SampleSet<'_>,
    rng: &mut impl rand_core::RngCore,
) -> heapless::Vec<M, TOP_HYPOTHESES> {
    let SampleSet {
        points,
        normals,
        tols,
        active,
        ..
    } = *set;
    let ns = M::sample_size(ctx.constrained);
    let step = (active.len() / params.subset.max(1)).max(1);
    let scored = active.len().div_ceil(step);
    let mut best: Option<(M, usize)> = None;
    let mut top: heapless::Vec<(M, usize), TOP_HYPOTHESES> = heapless::Vec::new();
    let mut needed = params.max_iterations as usize;
    let mut it = 0;
    while it
        < needed
            .max(MIN_ITERATIONS)
            .min(params.max_iterations as usize)
    {
        it += 1;
        let first = active[uniform_below(rng, active.len())] as usize;
        let mut sample = [(points[first], normals[first]); 2];
        if ns == 2 {
            let Some(second) = second_sample(params, set, first, rng) else {
                continue;
            };
            sample[1] = (points[second], normals[second]);
        }
        let Some(h) = M::hypothesize(ctx, &sample[..ns]) else {
            continue;
        };
        let score = active
            .iter()
            .step_by(step)
            .filter(|&&i| {
                h.is_inlier(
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
                params.max_iterations as usize
            } else {
                // Eq. 3.10: k = log(1 − p) / log(1 − wⁿ).
                let kk = libm::logf(1.0 - params.confidence) / libm::logf(1.0 - wn);
                if kk.is_finite() {
                    (libm::ceilf(kk) as usize).max(1)
                } else {
                    params.max_iterations as usize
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

/// Keeps the best distinct hypotheses, best first: one the same as a kept one
/// ([`SampleConsensusModel::same_as`]) replaces it if it scores better.
fn keep_top<M: SampleConsensusModel>(
    top: &mut heapless::Vec<(M, usize), TOP_HYPOTHESES>,
    h: M,
    score: usize,
) {
    if let Some(pos) = top.iter().position(|t| t.0.same_as(&h)) {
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

/// A second sample point: any active one, or with local sampling an active one within the
/// radius of `first` (16 tries).
fn second_sample(
    params: &RansacParams,
    set: &SampleSet<'_>,
    first: usize,
    rng: &mut impl rand_core::RngCore,
) -> Option<usize> {
    let (active, mask, width) = (set.active, set.mask, set.width);
    if !params.local_sampling {
        return Some(active[uniform_below(rng, active.len())] as usize);
    }
    let r = params.local_radius as usize;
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
