//! Action selection (3.4, Algorithm 1 line 4): every (object, placement) pick-and-place, its
//! predicted x̃′, the task's reward, and the greedy argmax; and the uniform-random agent of 4.2.
//!
//! The fast path predicts the revealed volume R_v of an action without copying x̃ or re-tracing
//! the scene. It relies on x̃ being *closed*: every camera ray has already freed the cells it
//! crosses before its first hit, as [`Belief::init`] and [`Belief::observe`] leave it. Then:
//! - only rays whose first hit is the moved object k can see new cells in x̃′;
//! - such a ray, with k gone, runs on to its next hit t₂ (k excluded) unless the placed object
//!   stops it earlier at t_p; it frees the occluded cells it crosses whole before min(t₂, t_p).
//!
//! Per object the planner counts, per occluded cell, how many of k's rays reach it; the union
//! is R_v for every placement that blocks none of them. For a placement whose image overlaps
//! k's, the blocked rays' tails are subtracted from the counts; a cell whose count drops to
//! zero is lost. [`crate::plan::reference`] computes the same by copying x̃ and re-tracing every ray;
//! tests assert both give the same rewards.

use crate::belief::camera::{Camera, PixelRect};
use crate::belief::{first_hit, object_rects, Belief, OCCLUDED};
use crate::geometry::math::Vec3;
use crate::geometry::object::{
    object_distance_capped, resting_on, Object, ObjectId, ObjectSet, MAX_OBJECTS,
};
use crate::plan::placement::{
    convolve, dilate, free_columns_on, guard_own_columns, is_safe, ColumnMap, Footprint,
    PlacementError, MAX_COLUMNS,
};
use crate::plan::support::Supports;
use crate::sampling::uniform_below;
use crate::task::{DistanceTable, Prediction, Task};

/// Parameters of action generation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PlannerConfig {
    /// Dilation of obstacles before placement, in cells (3.5.2), for the placement error.
    pub margin_cells: u8,
    /// Over which of the cells it holds now an object may be put down. `None`: all of them
    /// (3.5.2 takes it out of the grid first), right for exact shapes. `Some(r)`: only its
    /// columns with no occluded column within `r` columns ([`guard_own_columns`]), for
    /// perceived fits, which may be larger than their object and hold part of one hidden
    /// behind it.
    pub own_cells_clearance: Option<u8>,
    /// The surfaces objects may be put down on; none given: the grid's floor.
    #[cfg_attr(feature = "serde", serde(default))]
    pub supports: Supports,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            margin_cells: 1,
            own_cells_clearance: None,
            supports: Supports::floor_only(),
        }
    }
}

/// One pick-and-place a(O, x′): the object and the translation to its new pose (orientation
/// kept, 3.5.2; set down on the surface chosen, so the height changes only between surfaces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Action {
    /// Object to pick.
    pub object: ObjectId,
    /// The supporting surface it is put down on (index in [`PlannerConfig::supports`]).
    pub support: u8,
    /// Column of the footprint's corner at the placement.
    pub column: (u16, u16),
    /// World translation from the current pose to the placement.
    pub translation: Vec3,
}

impl Action {
    /// The moved object at its placement.
    pub fn target(&self, objects: &ObjectSet) -> Object {
        objects.get(self.object).translated(&self.translation)
    }
}

/// An action with its predicted reward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scored {
    /// The action.
    pub action: Action,
    /// R(x̃, a, x̃′).
    pub reward: f32,
    /// R_v: occluded cells of x̃ seen in x̃′.
    pub revealed: u32,
}

/// Why actions could not be generated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanError {
    /// Placement failed (grid or object too large for its fixed storage).
    Placement(PlacementError),
    /// The camera has more pixels than the scratch's ray storage.
    TooManyRays {
        /// Pixels of the camera.
        pixels: usize,
        /// Rays the scratch holds.
        capacity: usize,
    },
}

impl From<PlacementError> for PlanError {
    fn from(e: PlacementError) -> Self {
        PlanError::Placement(e)
    }
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PlanError::Placement(e) => write!(f, "placement: {e}"),
            PlanError::TooManyRays { pixels, capacity } => {
                write!(f, "the camera has {pixels} pixels but the planner's scratch holds {capacity} rays")
            }
        }
    }
}

impl core::error::Error for PlanError {}

/// Default number of occluded-cell entries (cell and exit distance) the scratch keeps for the
/// moved object's rays; rays past it are re-traced instead, with the same result.
pub const REVEAL_ENTRIES: usize = 16_384;
const NO_RAY: u16 = u16::MAX;
/// Flag in `ray_start` of a ray whose entries did not fit; the low bits hold its pixel.
const RETRACE: u32 = 1 << 31;

/// The planner's working memory for a grid of up to `N` cells (`N` ≤ 65 535) and a camera of up
/// to `R` pixels (`R` < 65 535). It holds no state between calls but a count of the rays it
/// had no room for ([`Scratch::rays_retraced`]); allocate it once (it is large) and reuse it.
pub struct Scratch<const N: usize, const R: usize, const E: usize = REVEAL_ENTRIES> {
    /// Per occluded cell: how many of the moved object's rays reveal it.
    counts: [u16; N],
    /// Per pixel: index of its ray among the moved object's, or `NO_RAY`.
    pixel_ray: [u16; R],
    /// Per ray: first entry in `entry_*`, or `RETRACE | pixel` when they did not fit.
    ray_start: [u32; R],
    /// Per ray: number of entries.
    ray_len: [u16; R],
    /// The occluded cells each ray reveals, in the order it crosses them, and its exit distance.
    entry_cell: [u16; E],
    entry_t: [f32; E],
    /// Rays a placement blocks: ray index and the distance at which the placed object stops it.
    blocked_ray: [u16; R],
    blocked_t: [f32; R],
    free: ColumnMap,
    dilated: ColumnMap,
    conv: [u16; MAX_COLUMNS],
    table: DistanceTable,
    moved: [f32; MAX_OBJECTS],
    retraced: u64,
}

impl<const N: usize, const R: usize, const E: usize> Scratch<N, R, E> {
    const FITS: () = assert!(
        N <= u16::MAX as usize + 1 && R < u16::MAX as usize,
        "Scratch indexes cells and rays with u16"
    );

    /// Zeroed scratch; `const`, so that it can be placed in a `static`.
    pub const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let _ = Self::FITS;
        Self {
            counts: [0; N],
            pixel_ray: [NO_RAY; R],
            ray_start: [0; R],
            ray_len: [0; R],
            entry_cell: [0; E],
            entry_t: [0.0; E],
            blocked_ray: [0; R],
            blocked_t: [0.0; R],
            free: ColumnMap::empty(),
            dilated: ColumnMap::empty(),
            conv: [0; MAX_COLUMNS],
            table: DistanceTable::new(),
            moved: [0.0; MAX_OBJECTS],
            retraced: 0,
        }
    }

    /// Rays, over every call so far, whose occluded cells did not fit the `E` kept entries
    /// and are walked through the grid again wherever a placement blocks them.
    pub fn rays_retraced(&self) -> u64 {
        self.retraced
    }
}

impl<const N: usize, const R: usize, const E: usize> Default for Scratch<N, R, E> {
    fn default() -> Self {
        Self::new()
    }
}

/// The safe placements of object `k` on surface `support`: fills the scratch's convolution
/// and returns the number of safe positions and the vertical move onto the surface. `fp`
/// holds the object's footprint, made on first need and kept for its other surfaces. A
/// fixture, an object another rests on ([`resting_on`]: the one on top is moved first), or an
/// object taller than the room above the surface, has none.
fn placements_of<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    k: ObjectId,
    support: usize,
    fp: &mut Option<Footprint>,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
) -> Result<Option<(usize, f32)>, PlanError> {
    let g = belief.grid();
    if g.columns() > MAX_COLUMNS {
        return Err(PlacementError::TooManyColumns.into());
    }
    let obj = objects.get(k);
    if obj.is_fixed() || resting_on(objects, k).is_some() {
        return Ok(None);
    }
    let surface = cfg.supports.get(g, support);
    let Some(layers) = surface.layers_for(g, obj) else {
        return Ok(None);
    };
    free_columns_on(belief, Some(k), &surface, layers, &mut s.free);
    if let Some(r) = cfg.own_cells_clearance {
        guard_own_columns(belief, k, r as usize, &mut s.free);
    }
    dilate(&s.free, cfg.margin_cells as usize, &mut s.dilated);
    let fp = match fp {
        Some(f) => f,
        None => fp.insert(Footprint::of(obj, g)?),
    };
    let n = convolve(&s.dilated, fp, &mut s.conv);
    Ok(Some((n, surface.lift(g, obj))))
}

/// Calls `f(i, j)` for each safe position of the last [`placements_of`], x fastest.
fn for_each_safe<const N: usize, const R: usize, const E: usize>(
    s: &Scratch<N, R, E>,
    fp: &Footprint,
    mut f: impl FnMut(usize, usize),
) {
    let (nx, ny) = (s.dilated.nx(), s.dilated.ny());
    for j in 0..ny {
        for i in 0..nx {
            if is_safe(&s.conv, &s.dilated, fp, i, j) {
                f(i, j);
            }
        }
    }
}

/// Scores every action on x̃ (closed: see the module notes), calling `visit` for each in a
/// fixed order (object id, then placement row by row). Returns the number of actions.
pub fn evaluate_actions<T: Task, const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    task: &T,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
    mut visit: impl FnMut(&Scored),
) -> Result<usize, PlanError> {
    let pixels = camera.pixels();
    if pixels > R {
        return Err(PlanError::TooManyRays {
            pixels,
            capacity: R,
        });
    }
    let g = *belief.grid();
    let rects = object_rects(camera, objects);
    let horizon = task.distance_horizon();
    if horizon > 0.0 {
        s.table.fill(objects, horizon);
    }
    let mut total = 0;
    for k in 0..objects.len() {
        let mut footprint = None;
        // Cells k's rays would reveal with k gone, and how many rays reach each: the same on
        // every surface, made once, when k has a place at all.
        let mut reveal = None;
        for support in 0..cfg.supports.count() {
            let Some((n_safe, lift)) =
                placements_of(belief, objects, k, support, &mut footprint, cfg, s)?
            else {
                continue;
            };
            let Some(fp) = footprint.as_ref().filter(|_| n_safe > 0) else {
                continue;
            };
            let rk = rects[k];
            let base = *reveal
                .get_or_insert_with(|| reveal_set(belief, objects, camera, &rects, k, &rk, s));
            let obj = objects.get(k);
            let (nx, ny) = (s.dilated.nx(), s.dilated.ny());
            for j in 0..ny {
                for i in 0..nx {
                    if !is_safe(&s.conv, &s.dilated, fp, i, j) {
                        continue;
                    }
                    let d = fp.translation_to(&g, i, j) + Vec3::new(0.0, 0.0, lift);
                    let moved_to = obj.translated(&d);
                    let overlap = if base > 0 {
                        camera.rect_of(&moved_to.aabb()).intersect(&rk)
                    } else {
                        PixelRect::default()
                    };
                    let lost = if overlap.is_empty() {
                        0
                    } else {
                        lost_cells(belief, objects, camera, &rects, k, &moved_to, &overlap, s)
                    };
                    if horizon > 0.0 {
                        for jj in 0..objects.len() {
                            s.moved[jj] = if jj == k {
                                f32::INFINITY
                            } else if k < jj {
                                object_distance_capped(&moved_to, objects.get(jj), horizon)
                            } else {
                                object_distance_capped(objects.get(jj), &moved_to, horizon)
                            };
                        }
                    }
                    let revealed = base - lost;
                    let pred = Prediction {
                        belief,
                        objects,
                        moved: k,
                        moved_to: &moved_to,
                        revealed,
                        moved_distances: (horizon > 0.0).then_some(&s.moved),
                        table: (horizon > 0.0).then_some(&s.table),
                        horizon,
                    };
                    let reward = task.reward(&pred);
                    visit(&Scored {
                        action: Action {
                            object: k,
                            support: support as u8,
                            column: (i as u16, j as u16),
                            translation: d,
                        },
                        reward,
                        revealed,
                    });
                    total += 1;
                }
            }
        }
    }
    Ok(total)
}

/// Every action of x̃ with its predicted reward, in [`evaluate_actions`]'s order, appended to
/// `out` (a `Vec` where there is an allocator; where there is none, [`evaluate_actions`] with a
/// visitor of the caller's). Returns the number of actions.
pub fn scored_actions<
    T: Task,
    C: Extend<Scored>,
    const N: usize,
    const R: usize,
    const E: usize,
>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    task: &T,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
    out: &mut C,
) -> Result<usize, PlanError> {
    evaluate_actions(belief, objects, camera, task, cfg, s, |a| {
        out.extend(core::iter::once(*a))
    })
}

/// Fills the scratch with the rays whose first hit is object `k` and the occluded cells each
/// would free with `k` gone (up to its next hit t₂), counting rays per cell. Returns the
/// number of distinct cells: R_v of any placement that blocks none of these rays.
fn reveal_set<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    rects: &[PixelRect; MAX_OBJECTS],
    k: ObjectId,
    rk: &PixelRect,
    s: &mut Scratch<N, R, E>,
) -> u32 {
    let g = belief.grid();
    let [nx, ny, nz] = g.dims();
    let max_steps = nx + ny + nz + 3;
    let width = camera.intrinsics.width as usize;
    s.counts[..g.cells()].fill(0);
    let mut base = 0u32;
    let mut nrays = 0usize;
    let mut nent = 0usize;
    for v in rk.v0..rk.v1 {
        for u in rk.u0..rk.u1 {
            let p = u as usize + width * v as usize;
            s.pixel_ray[p] = NO_RAY;
            let ray = camera.ray(u, v);
            if first_hit(objects, rects, u, v, &ray, None).0 != Some(k) {
                continue;
            }
            let t2 = first_hit(objects, rects, u, v, &ray, Some(k)).1;
            let r = nrays;
            nrays += 1;
            s.pixel_ray[p] = r as u16;
            let keep = nent + max_steps <= E;
            s.ray_start[r] = if keep {
                nent as u32
            } else {
                s.retraced += 1;
                RETRACE | p as u32
            };
            let start = nent;
            let (counts, cells, ts) = (&mut s.counts, &mut s.entry_cell, &mut s.entry_t);
            g.traverse(&ray, |c, t_exit| {
                if t_exit > t2 {
                    return false;
                }
                if belief.label(c) == OCCLUDED {
                    if counts[c] == 0 {
                        base += 1;
                    }
                    counts[c] += 1;
                    if keep {
                        cells[nent] = c as u16;
                        ts[nent] = t_exit;
                        nent += 1;
                    }
                }
                true
            });
            s.ray_len[r] = (nent - start) as u16;
        }
    }
    base
}

/// The cells of the current reveal set that no ray reaches once `moved_to` stands in the way:
/// for each ray it stops at t_p before t₂, the cells past t_p lose that ray; a cell left with
/// none is lost. Leaves the counts as it found them.
// Per-pixel buffers passed apart, so that the borrows of the hot loop stay disjoint.
#[allow(clippy::too_many_arguments)]
fn lost_cells<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    rects: &[PixelRect; MAX_OBJECTS],
    k: ObjectId,
    moved_to: &Object,
    overlap: &PixelRect,
    s: &mut Scratch<N, R, E>,
) -> u32 {
    let width = camera.intrinsics.width as usize;
    let mut nb = 0;
    for v in overlap.v0..overlap.v1 {
        for u in overlap.u0..overlap.u1 {
            let r = s.pixel_ray[u as usize + width * v as usize];
            if r == NO_RAY {
                continue;
            }
            let r = r as usize;
            let ray = camera.ray(u, v);
            let tp = moved_to
                .primitives()
                .filter_map(|q| q.ray_entry(&ray))
                .fold(f32::INFINITY, f32::min);
            if tp == f32::INFINITY {
                continue;
            }
            if s.ray_start[r] & RETRACE == 0 {
                // Entries are in crossing order: nothing is lost unless the last is past t_p.
                let len = s.ray_len[r] as usize;
                if len == 0 || s.entry_t[s.ray_start[r] as usize + len - 1] <= tp {
                    continue;
                }
            }
            s.blocked_ray[nb] = r as u16;
            s.blocked_t[nb] = tp;
            nb += 1;
        }
    }
    let mut lost = 0;
    for undo in [false, true] {
        for b in 0..nb {
            let (r, tp) = (s.blocked_ray[b] as usize, s.blocked_t[b]);
            if s.ray_start[r] & RETRACE != 0 {
                lost += retrace_tail(belief, objects, camera, rects, k, s, r, tp, undo);
                continue;
            }
            let start = s.ray_start[r] as usize;
            for e in (start..start + s.ray_len[r] as usize).rev() {
                if s.entry_t[e] <= tp {
                    break;
                }
                lost += release(&mut s.counts, s.entry_cell[e] as usize, undo);
            }
        }
    }
    lost
}

/// Takes one blocked ray off cell `c` (gives it back with `undo`); 1 when that leaves the cell
/// seen by no ray.
fn release(counts: &mut [u16], c: usize, undo: bool) -> u32 {
    if undo {
        counts[c] += 1;
        0
    } else {
        counts[c] -= 1;
        (counts[c] == 0) as u32
    }
}

/// [`lost_cells`] for a ray whose entries did not fit: walk it again through the grid.
// Per-pixel buffers passed apart, so that the borrows of the hot loop stay disjoint.
#[allow(clippy::too_many_arguments)]
fn retrace_tail<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    rects: &[PixelRect; MAX_OBJECTS],
    k: ObjectId,
    s: &mut Scratch<N, R, E>,
    r: usize,
    tp: f32,
    undo: bool,
) -> u32 {
    let width = camera.intrinsics.width as usize;
    let p = (s.ray_start[r] & !RETRACE) as usize;
    let (u, v) = ((p % width) as u16, (p / width) as u16);
    let ray = camera.ray(u, v);
    let t2 = first_hit(objects, rects, u, v, &ray, Some(k)).1;
    let counts = &mut s.counts;
    let mut lost = 0;
    belief.grid().traverse(&ray, |c, t_exit| {
        if t_exit > t2 {
            return false;
        }
        if t_exit > tp && belief.label(c) == OCCLUDED {
            lost += release(counts, c, undo);
        }
        true
    });
    lost
}

/// How [`select_greedy`] chooses among actions of equal greatest reward.
pub enum TieBreak<'r, G: rand_core::RngCore> {
    /// The first in enumeration order (object id, then placement row by row): deterministic
    /// whatever the seed, but a plateau — every action worth the same, as when nothing is left
    /// to reveal that one move could show — then repeats the same action forever.
    First,
    /// Uniformly among the equals, from the caller's generator (reservoir sampling), so a run
    /// replays from its seed and a plateau is left by a random walk over its best actions.
    Random(&'r mut G),
}

/// GPMP's choice: an action of greatest reward, or `None` when no object can be placed
/// anywhere. Also returns how many actions shared that reward.
///
/// ```
/// use gpmp_core::capacity::{CELLS, RAYS};
/// use gpmp_core::plan::select::{select_greedy, PlannerConfig, Scratch, TieBreak};
/// use gpmp_core::scenes::tabletop::{camera_for, grid_for, Size};
/// use gpmp_core::task::singulation::Singulation;
/// use gpmp_core::{Belief, Object, ObjectSet, Pose, Primitive, Shape};
/// use rand_chacha::ChaCha8Rng;
///
/// // Two boxes 2 cm apart, closer than the singulation distance e_s = 5 cm.
/// let grid = grid_for(Size::Large);
/// let camera = camera_for(&grid);
/// let mut objects = ObjectSet::new();
/// for x in [0.45, 0.57] {
///     let b = Shape::Box { size: [0.1, 0.1, 0.15] };
///     objects.push(Object::single(Primitive::new(b, Pose::translation(x, 0.25, 0.075)))).unwrap();
/// }
/// let (belief, _) = Belief::<CELLS>::init(grid, &camera, &objects).unwrap();
/// let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
/// let task = Singulation::default();
/// let (best, _ties) = select_greedy(
///     &belief,
///     &objects,
///     &camera,
///     &task,
///     &PlannerConfig::default(),
///     &mut scratch,
///     TieBreak::<ChaCha8Rng>::First,
/// )
/// .unwrap()
/// .expect("a box can be put somewhere");
/// assert!(best.action.object < 2);
/// assert!(best.reward > 0.0, "separating them is rewarded");
/// ```
pub fn select_greedy<
    T: Task,
    G: rand_core::RngCore,
    const N: usize,
    const R: usize,
    const E: usize,
>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    task: &T,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
    mut tie: TieBreak<'_, G>,
) -> Result<Option<(Scored, usize)>, PlanError> {
    let mut best: Option<Scored> = None;
    let mut equals = 0usize;
    evaluate_actions(belief, objects, camera, task, cfg, s, |a| match &best {
        Some(b) if a.reward < b.reward => {}
        Some(b) if a.reward == b.reward => {
            equals += 1;
            if let TieBreak::Random(rng) = &mut tie {
                if uniform_below(*rng, equals) == 0 {
                    best = Some(*a);
                }
            }
        }
        _ => {
            best = Some(*a);
            equals = 1;
        }
    })?;
    Ok(best.map(|b| (b, equals)))
}

/// Number of actions available for each object (its safe placements on every surface);
/// returns the total.
pub fn count_actions<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
    per_object: &mut [usize; MAX_OBJECTS],
) -> Result<usize, PlanError> {
    let mut total = 0;
    for k in 0..objects.len() {
        per_object[k] = 0;
        let mut fp = None;
        for sup in 0..cfg.supports.count() {
            if let Some((n, _)) = placements_of(belief, objects, k, sup, &mut fp, cfg, s)? {
                per_object[k] += n;
            }
        }
        total += per_object[k];
    }
    Ok(total)
}

/// The random agent of 4.2: one action drawn uniformly from all of them.
pub fn select_random<const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
    rng: &mut impl rand_core::RngCore,
) -> Result<Option<Action>, PlanError> {
    let mut per = [0usize; MAX_OBJECTS];
    let total = count_actions(belief, objects, cfg, s, &mut per)?;
    if total == 0 {
        return Ok(None);
    }
    let mut pick = uniform_below(rng, total);
    for k in 0..objects.len() {
        if pick >= per[k] {
            pick -= per[k];
            continue;
        }
        let mut footprint = None;
        for sup in 0..cfg.supports.count() {
            let Some((n, lift)) = placements_of(belief, objects, k, sup, &mut footprint, cfg, s)?
            else {
                continue;
            };
            let Some(fp) = footprint.as_ref() else {
                continue;
            };
            if pick >= n {
                pick -= n;
                continue;
            }
            let mut chosen = None;
            let mut idx = 0;
            for_each_safe(s, fp, |i, j| {
                if idx == pick {
                    chosen = Some((i, j));
                }
                idx += 1;
            });
            return Ok(chosen.map(|(i, j)| Action {
                object: k,
                support: sup as u8,
                column: (i as u16, j as u16),
                translation: fp.translation_to(belief.grid(), i, j) + Vec3::new(0.0, 0.0, lift),
            }));
        }
        return Ok(None);
    }
    Ok(None)
}
