//! The state update after an action (3.6, Algorithm 3): the moved pixels between the last
//! frame and this one, which known objects lie on them (`is_visible(g, ΔP)`), segmentation of
//! the moved pixels alone, which new fit is a moved object relocated (φ within e_φ), whether
//! one not found again may merely be hidden (`is_occluded`) or is gone, which object that did
//! not move now shows more of itself than it was fitted to (fitted again), and the new belief —
//! relocated objects moved, new ones added, gone ones forgotten, then the frame's rays traced
//! (which turn occluded cells free) and its returns that nothing known explains marked as
//! surfaces ([`crate::perception::unexplained`]).

use crate::belief::camera::Camera;
use crate::belief::{primitive_label, Belief};
use crate::geometry::distance::gjk_distance;
use crate::geometry::object::{Object, ObjectId, ObjectSet, Track, MAX_OBJECTS};
use crate::geometry::primitive::{Primitive, Shape};
use crate::perception::change::{moved_pixels, ChangeConfig, MOVED};
use crate::perception::cloud::DepthFrame;
use crate::perception::segment::{
    segment_region, segment_region_on, thickness, Fit, SegmentConfig, Work, MAX_FITS, MIN_THICKNESS,
};
use crate::perception::unexplained::{
    no_free_cell_at_returns, Explainer, ReturnOf, SURFACE_TOLERANCE, UNKNOWN_DEPTH,
};
use crate::perception::PerceptionError;

/// A pixel whose return no known object explains, beside [`MOVED`] in the update's bitmap.
pub const UNEXPLAINED: u8 = 2;

/// Objects as bits (object `k` is bit `k`).
pub type ObjectMask = u32;

/// How much of what a primitive covers in the image must have moved for it to count as moved.
pub const MOVED_FRACTION: f32 = 0.2;

/// How much of what an unmatched moved object covers must still show its surface for it to
/// count as still there.
pub const STILL_THERE_FRACTION: f32 = 0.3;

/// The objects whose primitives cover moved pixels: for each, the pixels where one of its
/// primitives is the first thing its ray meets among the known objects; an object moved when
/// at least `min_fraction` of them are in `moved` (and it covers any). `moved` is the bitmap
/// of [`crate::perception::change::moved_pixels`] for `camera`; a shorter bitmap marks every
/// object moved (nothing can be ruled out).
pub fn moved_objects(
    camera: &Camera,
    objects: &ObjectSet,
    moved: &[u8],
    min_fraction: f32,
) -> ObjectMask {
    let all: ObjectMask = if objects.len() >= 32 {
        u32::MAX
    } else {
        (1u32 << objects.len()) - 1
    };
    let w = camera.intrinsics.width as usize;
    if moved.len() < camera.pixels() {
        return all;
    }
    // A ray can meet an object only inside its rectangle: the others are not tried there.
    let rects = crate::belief::object_rects(camera, objects);
    let back = crate::belief::camera::Backprojection::of(camera);
    let mut out = 0;
    for (k, o) in objects.iter().enumerate().take(32) {
        let rect = rects[k].intersect(&camera.full_rect());
        let (mut covered, mut hit) = (0u32, 0u32);
        for v in rect.v0..rect.v1 {
            for u in rect.u0..rect.u1 {
                let ray = back.ray(u, v);
                let Some(t) = o
                    .primitives()
                    .filter_map(|p| p.ray_entry(&ray))
                    .reduce(f32::min)
                else {
                    continue;
                };
                // Only where nothing known is in front of it.
                let blocked = objects.iter().enumerate().any(|(j, other)| {
                    j != k
                        && rects[j].contains(u, v)
                        && other
                            .primitives()
                            .any(|p| p.ray_entry(&ray).is_some_and(|s| s < t))
                });
                if blocked {
                    continue;
                }
                covered += 1;
                hit += u32::from(moved[v as usize * w + u as usize] & MOVED != 0);
            }
        }
        if covered > 0 && hit as f32 >= min_fraction * covered as f32 {
            out |= 1 << k;
        }
    }
    out
}

/// The parameters of a shape put in a form that does not depend on how the fit chose its
/// axes: a box's two horizontal sides smaller first.
fn canonical_phi(s: &Shape) -> [f32; 4] {
    let mut phi = s.phi();
    if let Shape::Box { size } = s {
        phi[1] = size[0].min(size[1]);
        phi[2] = size[0].max(size[1]);
    }
    phi
}

/// The largest difference of the dimensions of two primitives of one type (m); `None` for two
/// types.
pub fn phi_distance(a: &Primitive, b: &Primitive) -> Option<f32> {
    let (pa, pb) = (canonical_phi(&a.shape), canonical_phi(&b.shape));
    (pa[0] == pb[0]).then(|| (1..4).map(|i| (pa[i] - pb[i]).abs()).fold(0.0, f32::max))
}

/// Pairs each moved primitive with the unused new one nearest in φ, if that is within `e_phi`;
/// `out[i]` is the index in `new` matched to `moved[i]`. New primitives whose bit is set in
/// `taken` are not offered. The closest pairs are taken first, so two similar objects do not
/// steal each other's match.
pub fn match_relocated(
    moved: &[Primitive],
    new: &[Primitive],
    e_phi: f32,
    taken: u64,
    out: &mut [Option<usize>],
) {
    for o in out.iter_mut() {
        *o = None;
    }
    let mut used: u64 = taken;
    // At most 64 × 64 pairs are considered; repeated passes take the best remaining pair.
    for _ in 0..moved.len().min(out.len()).min(64) {
        let mut best: Option<(usize, usize, f32)> = None;
        for (i, m) in moved.iter().enumerate().take(out.len().min(64)) {
            if out[i].is_some() {
                continue;
            }
            for (j, n) in new.iter().enumerate().take(64) {
                if used & (1 << j) != 0 {
                    continue;
                }
                if let Some(d) = phi_distance(m, n) {
                    if d <= e_phi && best.is_none_or(|b| d < b.2) {
                        best = Some((i, j, d));
                    }
                }
            }
        }
        let Some((i, j, _)) = best else { break };
        out[i] = Some(j);
        used |= 1 << j;
    }
}

/// What a frame shows over the pixels a primitive would cover.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Presence {
    /// Pixels its surface would cover.
    pub covered: u32,
    /// Of them, where the frame shows something nearer than its surface by more than the
    /// tolerance, or no return.
    pub in_front: u32,
    /// Where the frame shows a surface at its own depth, within the tolerance.
    pub at_surface: u32,
}

impl Presence {
    /// `x` as a share of the pixels covered (0 when none are).
    pub fn share(&self, x: u32) -> f32 {
        x as f32 / self.covered.max(1) as f32
    }

    /// Whether the frame still shows its surface where it was: on at least
    /// [`STILL_THERE_FRACTION`] of what it covers.
    pub fn shows_surface(&self) -> bool {
        self.covered > 0 && self.share(self.at_surface) >= STILL_THERE_FRACTION
    }

    /// Whether it may be hidden: out of view, or something in front of it (or no return) on
    /// at least `fraction` of what it covers.
    pub fn may_be_hidden(&self, fraction: f32) -> bool {
        self.covered == 0 || self.share(self.in_front) >= fraction
    }

    /// [`Presence::of`] summed over an object's primitives.
    pub fn of_object(o: &Object, frame: &DepthFrame<'_>, tolerance: f32) -> Self {
        let mut out = Presence::default();
        for p in o.primitives() {
            let s = Presence::of(&p, frame, tolerance);
            out.covered += s.covered;
            out.in_front += s.in_front;
            out.at_surface += s.at_surface;
        }
        out
    }

    /// Looks at `p` in `frame` (an unusable frame rules nothing out: all in front).
    pub fn of(p: &Primitive, frame: &DepthFrame<'_>, tolerance: f32) -> Self {
        let mut out = Presence::default();
        let cam = &frame.camera;
        if frame.validate().is_err() {
            out.covered = 1;
            out.in_front = 1;
            return out;
        }
        let w = cam.intrinsics.width as usize;
        let axis = cam.pose.rotation * crate::geometry::math::Vec3::z();
        let rect = cam.rect_of(&p.aabb()).intersect(&cam.full_rect());
        let back = crate::belief::camera::Backprojection::of(cam);
        for v in rect.v0..rect.v1 {
            for u in rect.u0..rect.u1 {
                let ray = back.ray(u, v);
                let Some(t) = p.ray_entry(&ray) else { continue };
                out.covered += 1;
                // Depth along the optical axis of the primitive's surface on this ray.
                let z_surface = t * ray.dir.dot(&axis);
                let z = frame.z(v as usize * w + u as usize);
                if z <= 0.0 || z < z_surface - tolerance {
                    out.in_front += 1;
                } else if z <= z_surface + tolerance {
                    out.at_surface += 1;
                }
            }
        }
        out
    }
}

/// Whether `p`, not found again, may be hidden in `frame`: over the pixels it would cover, the
/// share where the frame shows something in front of it (nearer than its surface by more than
/// `tolerance`) or no return at all is at least `fraction`. Where the frame sees through the
/// place it held, it is gone (taken off the table, or it fell), and the answer is no. A
/// primitive out of view may be hidden.
pub fn may_be_hidden(p: &Primitive, frame: &DepthFrame<'_>, tolerance: f32, fraction: f32) -> bool {
    Presence::of(p, frame, tolerance).may_be_hidden(fraction)
}

/// What the robot did between the two frames. The thesis's standing assumption (3.1) is that
/// only the robot changes the scene, so the object it moved has moved whatever the pixels say
/// (one hidden behind another changes no pixel where it stood), and where it was put down is
/// the first place to look for it.
#[derive(Clone, Debug, PartialEq)]
pub struct Acted {
    /// The object picked.
    pub object: ObjectId,
    /// Where it was put down (the planned pose).
    pub placed: Object,
    /// Whether the gripper closed on something. A gripper that closed on nothing says no
    /// object was where the belief had one: it is forgotten and the pixels where it was are
    /// segmented again.
    pub held: bool,
    /// What the jaws closed on, where the gripper measures it.
    pub closed_on: Option<JawsClosed>,
}

/// The jaws closed on an object: along their closing axis, it is at least as wide as the
/// gripper found it, and a fit narrower than that is of part of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JawsClosed {
    /// The jaws' closing axis in the world (unit; the grasp only translates from pick to
    /// place, so the same at both).
    pub axis: crate::geometry::math::Vec3,
    /// The width between the jaws where they closed (m).
    pub width: f32,
}

/// How much narrower than the jaws found it a fit of a put-down object may be along their axis
/// (m): the fit's error and the jaws' squeeze.
pub const JAW_WIDTH_TOLERANCE: f32 = 0.01;

/// Settings of [`update_state`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateConfig {
    /// Which pixels moved (e_pc, the closing).
    pub change: ChangeConfig,
    /// Segmentation of the moved pixels.
    pub segment: SegmentConfig,
    /// e_φ: how far the dimensions of a relocated primitive may differ from its old fit (m).
    pub e_phi: f32,
    /// The share of an object's pixels that must have moved for it to count as moved.
    pub moved_fraction: f32,
    /// How far from its planned place a put-down object may be found (m): the placement error
    /// plus the error of its fit (the robot moves the true object by the planned translation).
    pub place_tolerance: f32,
    /// How far above the table, and from every known object, a return must lie to say that
    /// something unknown holds its cell (m).
    pub surface_tolerance: f32,
    /// Two objects whose centres moved by displacements this close (m), and that touched this
    /// closely before, moved together: they are one object.
    pub together_tolerance: f32,
    /// Behind a return no known object explains, in a free cell, the free cells this far
    /// along its ray (m) are unknown again.
    pub unknown_depth: f32,
    /// A new fit thinner than this (m) is not taken for an object.
    pub min_thickness: f32,
    /// `may_be_hidden`'s depth tolerance (m) and share of pixels.
    pub hidden_tolerance: f32,
    /// See `hidden_tolerance`.
    pub hidden_fraction: f32,
    /// Trace every pixel's ray, not only the moved pixels' (the reference behaviour: it can
    /// free a few more cells where noise put a return a little deeper than before).
    pub trace_all: bool,
}

impl Default for UpdateConfig {
    fn default() -> Self {
        Self {
            change: ChangeConfig::default(),
            segment: SegmentConfig::default(),
            e_phi: 0.015,
            moved_fraction: MOVED_FRACTION,
            place_tolerance: 0.05,
            surface_tolerance: SURFACE_TOLERANCE,
            min_thickness: MIN_THICKNESS,
            unknown_depth: UNKNOWN_DEPTH,
            together_tolerance: 0.02,
            hidden_tolerance: 0.01,
            hidden_fraction: 0.5,
            trace_all: false,
        }
    }
}

/// Tracks of objects.
pub type Tracks = heapless::Vec<Track, MAX_OBJECTS>;

/// What an update did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateReport {
    /// Pixels that moved (after the closing).
    pub moved_pixels: usize,
    /// Pixels whose return no known object explained before the update (segmented too).
    pub unexplained_pixels: usize,
    /// Primitives fitted to the moved pixels.
    pub fits: usize,
    /// Of them, dropped as second fits of objects the set holds: the newly seen side of one that
    /// did not move, or another fit of one relocated or added (they overlap it).
    pub sides_of_still_objects: usize,
    /// Objects found again elsewhere.
    pub relocated: Tracks,
    /// Objects on moved pixels that were not fitted again but whose surface the frame still
    /// shows where it was (their surroundings changed, not they): kept.
    pub still_there: Tracks,
    /// New fits thinner than [`UpdateConfig::min_thickness`], not taken for objects.
    pub slivers: usize,
    /// Objects that moved, were not found again and may be hidden: kept where they were.
    pub hidden: Tracks,
    /// Objects that moved, were not found again and cannot be hidden: gone from the set.
    pub vanished: Tracks,
    /// Objects seen for the first time.
    pub added: Tracks,
    /// Objects seen to move together with another and joined to it as its parts (3.1).
    pub joined: Tracks,
    /// Objects that did not move, more of which the frame shows than when they were fitted,
    /// fitted again: the new fit explains the frame strictly better.
    pub refitted: Tracks,
}

/// What one update looks at: the frame the belief was last updated with, the frame after the
/// action (both from the same camera), and what the robot did between them, if known.
#[derive(Clone, Copy)]
pub struct Observation<'a> {
    /// The frame before the action.
    pub before: DepthFrame<'a>,
    /// The frame after it.
    pub after: DepthFrame<'a>,
    /// What the robot did between them.
    pub acted: Option<&'a Acted>,
}

/// The working memory of one update: two bitmaps of one element per pixel, and
/// segmentation's buffers.
pub struct UpdateWork<'a> {
    /// The moved (and then unexplained) pixels.
    pub moved: &'a mut [u8],
    /// A second bitmap for the morphology.
    pub tmp: &'a mut [u8],
    /// Segmentation's buffers.
    pub segment: Work<'a>,
}

/// Algorithm 3: updates `objects` and `belief` from what the camera saw before and after an
/// action. Objects keep their tracks; a relocated object keeps its id; a gone one leaves the
/// set (the ones after it move down an index). A frame identical to the last, with nothing
/// done, changes nothing.
pub fn update_state<const N: usize>(
    obs: &Observation<'_>,
    objects: &mut ObjectSet,
    belief: &mut Belief<N>,
    cfg: &UpdateConfig,
    work: UpdateWork<'_>,
    rng: &mut impl rand_core::RngCore,
) -> Result<UpdateReport, PerceptionError> {
    // Long by design: Algorithm 3's steps in the thesis's order (moved pixels, G_moved, G_new,
    // matching, composition, new objects, the belief), which share the per-call fixed-size
    // lists of pairs, fits and tracks; each step is commented where it starts.
    let (prev, cur, acted) = (&obs.before, &obs.after, obs.acted);
    let UpdateWork {
        moved,
        tmp,
        segment: mut work,
    } = work;
    let mut report = UpdateReport {
        moved_pixels: moved_pixels(prev, cur, &cfg.change, moved, tmp)?,
        ..UpdateReport::default()
    };
    let acted =
        acted.filter(|a| a.object < objects.len() && objects.get(a.object).part_count() > 0);
    if report.moved_pixels == 0 && acted.is_none() {
        return Ok(report);
    }
    let cam = cur.camera;
    let n = cam.pixels();
    let mut mask = moved_objects(&cam, objects, &moved[..n], cfg.moved_fraction);
    // The object acted on moved; one the gripper found empty was never there.
    let held = acted.filter(|a| a.held);
    let empty = acted.filter(|a| !a.held).map(|a| a.object);
    if let Some(a) = acted {
        mask |= 1 << a.object;
    }
    if let Some(k) = empty {
        mark_pixels(&cam, &objects.get(k).aabb(), moved);
    }
    // What no known object explains is segmented too: an object first seen where nothing
    // moved (a fit of it dropped before), or a side of one whose fit is short of it.
    report.unexplained_pixels =
        mark_unexplained(cur, belief, objects, cfg.surface_tolerance, moved, tmp);
    let mut fits: heapless::Vec<Fit, MAX_FITS> = heapless::Vec::new();
    let table = segment_region(
        cur,
        &cfg.segment,
        work.reborrow(),
        rng,
        &mut fits,
        Some(&moved[..n]),
    )?
    .table;
    report.fits = fits.len();
    // A fit overlapping an object that did not move is that object's newly seen side (which
    // may have it fitted again, below).
    let still = |k: usize| mask & (1 << k) == 0;
    let mut new: heapless::Vec<Primitive, MAX_FITS> = heapless::Vec::new();
    for f in &fits {
        let overlapped = |o: &Object| {
            o.primitives()
                .any(|p| gjk_distance(&p, &f.primitive) <= 0.0)
        };
        if !objects
            .iter()
            .enumerate()
            .any(|(k, o)| still(k) && overlapped(o))
        {
            // `new` has the capacity of `fits`, which it is a subset of.
            let _ = new.push(f.primitive);
            continue;
        }
        report.sides_of_still_objects += 1;
    }
    // A still object of one primitive beside which moved returns show that nothing known
    // explains (the part of it that something hid) is fitted again: its returns, those, and
    // the fits that overlap or touch it alone are segmented together, and a fit of them that
    // overlaps it alone, explains most of what its known shape explained and explains the
    // frame strictly better replaces it (a can first seen as a sliver, a box seen thinner or
    // shorter than it is). Each entry: the object and the fits near it, as bits.
    let mut to_refit: heapless::Vec<(ObjectId, u64), MAX_OBJECTS> = heapless::Vec::new();
    let known_now = Explainer::new(
        objects.iter().flat_map(Object::primitives),
        cfg.surface_tolerance,
    );
    for (k, o) in objects.iter().enumerate() {
        if still(k)
            && o.part_count() == 1
            && unexplained_near(cur, o, &known_now, &moved[..n]) >= REFIT_MIN_RETURNS
        {
            let near = |f: &Fit| only_near(objects, &f.primitive, cfg.surface_tolerance) == Some(k);
            let bits = fits
                .iter()
                .enumerate()
                .filter(|(_, f)| near(f))
                .fold(0u64, |b, (j, _)| b | 1 << j);
            // One entry per known object at most (MAX_OBJECTS).
            let _ = to_refit.push((k, bits));
        }
    }
    let mut refits: heapless::Vec<(ObjectId, Primitive), MAX_OBJECTS> = heapless::Vec::new();
    for &(k, bits) in &to_refit {
        let old = objects.get(k);
        tmp[..n].fill(0);
        mark_returns_of(cur, old, REFIT_REACH, tmp);
        for (_, f) in fits
            .iter()
            .enumerate()
            .filter(|(j, _)| bits & (1 << j) != 0)
        {
            mark_returns_of(
                cur,
                &Object::single(f.primitive),
                cfg.surface_tolerance,
                tmp,
            );
        }
        let mut again: heapless::Vec<Fit, MAX_FITS> = heapless::Vec::new();
        if let Some(table) = &table {
            segment_region_on(
                cur,
                &cfg.segment,
                work.reborrow(),
                rng,
                &mut again,
                &tmp[..n],
                table,
            )?;
        }
        let score = |p: &Primitive| agreement(&Object::single(*p), cur, cfg.hidden_tolerance);
        let best = again
            .iter()
            .chain(
                fits.iter()
                    .enumerate()
                    .filter(|(j, _)| bits & (1 << j) != 0)
                    .map(|(_, f)| f),
            )
            .map(|f| f.primitive)
            .filter(|p| thickness(&p.shape) >= cfg.min_thickness)
            .filter(|p| only_near(objects, p, 0.0) == Some(k))
            .filter(|p| explains_most_of(cur, old, p, cfg.surface_tolerance))
            .map(|p| (score(&p), p))
            .max_by_key(|&(s, _)| s);
        if let Some((s, p)) = best {
            if s > agreement(old, cur, cfg.hidden_tolerance) {
                // One entry per known object at most (MAX_OBJECTS).
                let _ = refits.push((k, p));
            }
        }
    }
    // The object put down, first: a fit where it was put is it — or, if its shape as known,
    // put where it was put, explains the frame better than any such fit (a fit of a partly
    // seen side is smaller than the object), it is there as known. A fit of another type than
    // the known shape must explain the frame strictly better: seen from its new place, an
    // object first fitted as the wrong shape (a can's front as a thin box) gets its own.
    let mut pairs: heapless::Vec<(ObjectId, usize), MAX_OBJECTS> = heapless::Vec::new();
    let mut used: u64 = 0;
    let mut known_shape_at_place = false;
    // Where it was put is known to the placement's error: the known shape is slid there to
    // where it explains the frame best before any fit is weighed against it.
    let placed = held.map(|a| registered(&a.placed, cur, cfg.hidden_tolerance));
    if let (Some(a), Some(placed)) = (held, &placed) {
        let old = objects.get(a.object);
        let fit = |o: &Object| agreement(o, cur, cfg.hidden_tolerance);
        let candidates = fits_at_place(old, &a.placed, &new, cfg, a.closed_on.as_ref());
        let known = fit(placed);
        let same_type = |j: usize| phi_distance(&old.primitive(0), &new[j]).is_some();
        let best = (0..new.len().min(64))
            .filter(|j| candidates & (1 << j) != 0)
            .map(|j| (j, fit(&moved_with(old, &new[j]))))
            .max_by_key(|&(j, score)| (score, same_type(j)));
        // Else a fit there of its own dimensions (within e_φ) is it, where the fit stands: a
        // fit places it finer than the registration's 5 mm steps.
        let own = (0..new.len().min(64))
            .filter(|j| candidates & (1 << j) != 0)
            .filter_map(|j| phi_distance(&old.primitive(0), &new[j]).map(|e| (j, e)))
            .filter(|&(_, e)| e <= cfg.e_phi)
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(j, _)| j);
        match (best, own) {
            (Some((j, score)), _) if score > known || (score == known && same_type(j)) => {
                // One pair per known object at most (MAX_OBJECTS), here and below.
                let _ = pairs.push((a.object, j));
                used |= 1 << j;
            }
            (_, Some(j)) => {
                let _ = pairs.push((a.object, j));
                used |= 1 << j;
            }
            (Some(_), None) => known_shape_at_place = true,
            (None, None) => {}
        }
    }
    // The other moved objects, by their first primitive, against the remaining fits. The
    // object put down is looked for where it was put only: a fit elsewhere of about its
    // dimensions is something else, or a part of it seen from its new place.
    let mut moved_ids: heapless::Vec<ObjectId, MAX_OBJECTS> = heapless::Vec::new();
    let mut moved_prims: heapless::Vec<Primitive, MAX_OBJECTS> = heapless::Vec::new();
    for (k, o) in objects.iter().enumerate() {
        let paired = pairs.iter().any(|&(p, _)| p == k);
        let put_down = held.is_some_and(|a| a.object == k);
        if !still(k) && o.part_count() > 0 && !paired && !put_down && Some(k) != empty {
            // One entry per known object at most (MAX_OBJECTS), here and in the next line.
            let _ = moved_ids.push(k);
            let _ = moved_prims.push(o.primitive(0));
        }
    }
    let mut matched = [None; MAX_OBJECTS];
    match_relocated(&moved_prims, &new, cfg.e_phi, used, &mut matched);
    for (i, &k) in moved_ids.iter().enumerate() {
        if let Some(j) = matched[i] {
            // One pair per known object at most (MAX_OBJECTS).
            let _ = pairs.push((k, j));
        }
    }
    let mut gone: heapless::Vec<ObjectId, MAX_OBJECTS> = heapless::Vec::new();
    // Clear every moved object's old cells first (freed: nothing else can be where it was;
    // where a fit larger than its object covered something hidden, that now shows, and the
    // moved pixels' rays below find it), then stamp the new places, so that one object moving
    // into another's old place keeps its cells.
    let mut relocated: heapless::Vec<(ObjectId, Object), MAX_OBJECTS> = heapless::Vec::new();
    let mut fit_used = [false; MAX_FITS];
    // Matched first, so that a place another object now fills is known before the unmatched
    // ones are judged.
    for &(k, j) in &pairs {
        fit_used[j] = true;
        let old = objects.get(k).clone();
        let moved_to = moved_with(&old, &new[j]);
        belief.clear(k, &old);
        // One entry per pair, per known object at most (MAX_OBJECTS), here and in the next line.
        let _ = relocated.push((k, moved_to));
        let _ = report.relocated.push(objects.track(k));
    }
    // The object put down and not fitted there: where it was put if the frame shows it there
    // or cannot see there.
    if let (Some(a), Some(placed)) = (
        held.filter(|a| !pairs.iter().any(|&(k, _)| k == a.object)),
        &placed,
    ) {
        let at = Presence::of_object(placed, cur, cfg.hidden_tolerance);
        if known_shape_at_place || at.shows_surface() || at.may_be_hidden(cfg.hidden_fraction) {
            belief.clear(a.object, objects.get(a.object));
            // The held object is not among the pairs: still one entry per known object at most.
            let _ = relocated.push((a.object, placed.clone()));
            let _ = report.relocated.push(objects.track(a.object));
        } else {
            // The object the robot carried away is not where it was; not found where it was
            // put nor hidden there, it is lost (fell, or slipped far): forgotten. Each known
            // object is pushed to `gone` once at most (MAX_OBJECTS), here and below.
            let _ = gone.push(a.object);
        }
    }
    for (i, &k) in moved_ids.iter().enumerate() {
        if matched[i].is_some() || relocated.iter().any(|&(r, _)| r == k) {
            continue;
        }
        let old = objects.get(k).clone();
        // Its place taken by a relocated object or a new primitive of another type: whatever
        // is seen there is that. An unused new fit of its own type over it is itself, partly
        // seen again (something now hides the rest): it is still there.
        let overlaps = |q: &Primitive| old.primitives().any(|p| gjk_distance(&p, q) <= 0.0);
        let first = old.primitive(0);
        let taken = relocated
            .iter()
            .flat_map(|(_, o)| o.primitives())
            .any(|q| overlaps(&q))
            || new
                .iter()
                .enumerate()
                .any(|(j, q)| !fit_used[j] && phi_distance(&first, q).is_none() && overlaps(q));
        let refitted = new
            .iter()
            .enumerate()
            .any(|(j, q)| !fit_used[j] && phi_distance(&first, q).is_some() && overlaps(q));
        let s = Presence::of_object(&old, cur, cfg.hidden_tolerance);
        if !taken && (refitted || s.shows_surface()) {
            // Each known object lands in one of these lists once at most (MAX_OBJECTS).
            let _ = report.still_there.push(objects.track(k));
        } else if !taken && s.may_be_hidden(cfg.hidden_fraction) {
            let _ = report.hidden.push(objects.track(k));
        } else {
            let _ = gone.push(k);
        }
    }
    if let Some(k) = empty {
        let _ = gone.push(k);
    }
    // What a moved object's old fit explained is looked at again below: a fit may have been
    // larger than its object and taken in a neighbour it stood against.
    for (k, _) in relocated.iter() {
        mark_returns_of(cur, objects.get(*k), cfg.surface_tolerance, moved);
    }
    // Objects seen to move together are one rigid object (3.1, Eq. 3.1): the parts join the
    // one the robot moved (or the first of them).
    let joined = compose_moved_together(
        objects,
        &mut relocated,
        held.map(|a| a.object),
        cfg.together_tolerance,
    );
    for (k, o) in &relocated {
        if joined & (1 << k) == 0 {
            belief.stamp(*k, o);
            *objects.get_mut(*k) = o.clone();
        }
    }
    // A refitted object's old cells are unknown again (the rays through them are traced
    // below) and its new fit holds its own.
    for (k, p) in &refits {
        let o = Object::single(*p);
        mark_pixels(&cam, &objects.get(*k).aabb(), moved);
        belief.unknown_again(*k, objects.get(*k));
        belief.stamp(*k, &o);
        *objects.get_mut(*k) = o;
        // One entry per refit, per known object at most (MAX_OBJECTS).
        let _ = report.refitted.push(objects.track(*k));
    }
    // Gone objects leave the set, the last first so the earlier ids stay right; their cells
    // turn occluded, and the rays through where they were are traced again below. Objects
    // joined to another leave it too (their old cells were cleared, their new ones are the
    // other's).
    for k in (0..objects.len()).rev() {
        if gone.contains(&k) {
            mark_pixels(&cam, &objects.get(k).aabb(), moved);
            belief.forget(k);
            if let Some(t) = objects.remove(k) {
                // One track per removed object, per known object at most.
                let _ = report.vanished.push(t);
            }
        } else if joined & (1 << k) != 0 {
            belief.forget(k);
            if let Some(t) = objects.remove(k) {
                // One track per removed object, per known object at most.
                let _ = report.joined.push(t);
            }
        }
    }
    for (j, p) in new.iter().enumerate() {
        if fit_used[j] {
            continue;
        }
        // A fit overlapping or touching (within the surface tolerance) an object the set still
        // holds (relocated, kept, or added just now) is a second fit of that object, not a new
        // one: a sliver of a side its fit fell short of.
        if objects.iter().any(|o| {
            o.primitives()
                .any(|q| gjk_distance(&q, p) <= cfg.surface_tolerance)
        }) {
            report.sides_of_still_objects += 1;
            continue;
        }
        // Thinner than a cell: a sliver of a side seen edge-on, not an object (its returns stay
        // unexplained and their cells unknown).
        if thickness(&p.shape) < cfg.min_thickness {
            report.slivers += 1;
            continue;
        }
        let o = Object::single(*p);
        if let Ok(id) = objects.push(o.clone()) {
            belief.stamp(id, &o);
            // One track per object the set took: the set holds MAX_OBJECTS, so does the list.
            let _ = report.added.push(objects.track(id));
        }
    }
    // The frame's rays: every occluded cell crossed whole before a return is free now. Only
    // the moved pixels (and those where a forgotten object was) can free anything:
    // the others see what the last frame saw, and the belief holds that already.
    let axis = cam.pose.rotation * crate::geometry::math::Vec3::z();
    let w = cam.intrinsics.width as usize;
    let traced = |i: usize| cfg.trace_all || moved[i] != 0;
    let back = crate::belief::camera::Backprojection::of(&cam);
    for v in 0..cam.intrinsics.height {
        for u in 0..cam.intrinsics.width {
            let i = v as usize * w + u as usize;
            if !traced(i) {
                continue;
            }
            // A return, or the self-filtered arm: free up to it.
            let (z, free) = (cur.z(i), cur.free_z(i));
            if z <= 0.0 && free <= 0.0 {
                continue;
            }
            let ray = back.ray(u, v);
            belief.reveal_along(&ray, z.max(free) / ray.dir.dot(&axis));
        }
    }
    // Then the returns, once every ray has freed what it crossed: every pixel's, as a moved
    // ray may have freed a surface cell that an unmoved pixel's return lies in.
    let known = Explainer::labelled(
        objects.iter().enumerate().flat_map(|(id, o)| {
            o.primitives()
                .enumerate()
                .map(move |(part, p)| (p, primitive_label(id, part)))
        }),
        cfg.surface_tolerance,
    );
    no_free_cell_at_returns(
        cur,
        belief,
        &known,
        |_| ReturnOf::Other,
        cfg.surface_tolerance,
        cfg.unknown_depth,
    );
    Ok(report)
}

/// The fits of `new` (as bits) that may be `old` put down at `placed`: within
/// `place_tolerance` of where it was put (nothing else known is there: the placement kept
/// clear of everything known), whatever their dimensions — a fit of a partly seen side is
/// smaller than the object, and the old fit may be the poorer one. For an object of one
/// primitive, of any type no thinner than `min_thickness`; for one of several, of its first
/// primitive's type (the others keep their place on it). None narrower along the jaws' axis
/// than they closed on, less [`JAW_WIDTH_TOLERANCE`].
fn fits_at_place(
    old: &Object,
    placed: &Object,
    new: &[Primitive],
    cfg: &UpdateConfig,
    closed: Option<&JawsClosed>,
) -> u64 {
    let (first, at) = (old.primitive(0), placed.primitive(0));
    let any_type = old.part_count() == 1;
    let mut out = 0;
    for (j, f) in new.iter().enumerate().take(64) {
        let kind = if any_type {
            thickness(&f.shape) >= cfg.min_thickness
        } else {
            phi_distance(&first, f).is_some()
        };
        let wide = closed.is_none_or(|j| extent_along(f, &j.axis) >= j.width - JAW_WIDTH_TOLERANCE);
        if kind && wide && gjk_distance(&at, f) <= cfg.place_tolerance {
            out |= 1 << j;
        }
    }
    out
}

/// How far from a still object's fit the returns are segmented with its own to fit it again
/// (m): as far as a first fit of a partly seen object usually falls short of it.
pub const REFIT_REACH: f32 = 0.05;

/// How many moved returns that nothing known explains, within [`REFIT_REACH`] of a still
/// object, have it fitted again.
pub const REFIT_MIN_RETURNS: u32 = 50;

/// The pixels marked in `moved` whose return lies within [`REFIT_REACH`] of `o` and that
/// `known` does not explain.
fn unexplained_near(frame: &DepthFrame<'_>, o: &Object, known: &Explainer, moved: &[u8]) -> u32 {
    let mut count = 0;
    let marked = |i: usize| moved.get(i).is_some_and(|&m| m != 0);
    for_returns_near(frame, o, REFIT_REACH, marked, |_, q| {
        count += u32::from(!known.explains(q));
    });
    count
}

/// Calls `f` with the index and point of every return of `frame` within `reach` of `o`, among
/// the pixels `keep` accepts (asked before the pixel's point is computed).
fn for_returns_near(
    frame: &DepthFrame<'_>,
    o: &Object,
    reach: f32,
    keep: impl Fn(usize) -> bool,
    mut f: impl FnMut(usize, &crate::geometry::math::Point3),
) {
    let cam = &frame.camera;
    let w = cam.intrinsics.width as usize;
    let near = Explainer::new(o.primitives(), reach);
    let mut b = o.aabb();
    b.min -= crate::geometry::math::Vec3::repeat(reach);
    b.max += crate::geometry::math::Vec3::repeat(reach);
    let r = cam.rect_of(&b).intersect(&cam.full_rect());
    let back = crate::belief::camera::Backprojection::of(cam);
    for v in r.v0 as usize..r.v1 as usize {
        for u in r.u0 as usize..r.u1 as usize {
            let i = v * w + u;
            let z = frame.z(i);
            if z <= 0.0 || !keep(i) {
                continue;
            }
            let q = back.point_at(u, v, z);
            if near.explains(&q) {
                f(i, &q);
            }
        }
    }
}

/// The one known object within `d` of `p` (0: overlapping it), if there is exactly one.
fn only_near(objects: &ObjectSet, p: &Primitive, d: f32) -> Option<ObjectId> {
    let mut over = objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.primitives().any(|q| gjk_distance(&q, p) <= d));
    match (over.next(), over.next()) {
        (Some((k, _)), None) => Some(k),
        _ => None,
    }
}

/// Whether `p` explains (within `tol`) at least half of the returns of `frame` that `o`
/// explains: a fit of more of the same object, not of a neighbour beside it.
fn explains_most_of(frame: &DepthFrame<'_>, o: &Object, p: &Primitive, tol: f32) -> bool {
    let by_p = Explainer::new(core::iter::once(*p), tol);
    let (mut of_o, mut both) = (0u32, 0u32);
    for_returns_near(
        frame,
        o,
        tol,
        |_| true,
        |_, q| {
            of_o += 1;
            both += u32::from(by_p.explains(q));
        },
    );
    of_o > 0 && 2 * both >= of_o
}

/// How far `p` reaches along the unit direction `d` (m), from its lowest point to its highest.
fn extent_along(p: &Primitive, d: &crate::geometry::math::Vec3) -> f32 {
    (p.support(d) - p.support(&-d)).dot(d)
}

/// `old` moved to where fit `f` of its first primitive is: rigidly for an object of several
/// primitives; a single primitive takes the fit's own dimensions (within e_φ, or the fit of a
/// placed object; a box's sides may have swapped).
fn moved_with(old: &Object, f: &Primitive) -> Object {
    if old.part_count() == 1 {
        return Object::single(*f);
    }
    let mut o = old.clone();
    o.pose = f.pose * old.primitive(0).pose.inverse() * old.pose;
    o
}

/// How far a put-down object's known shape is slid about where it was put, in x and y (m):
/// the placement's error and the object's slip in the gripper.
pub const PLACE_SEARCH: f32 = 0.02;

/// `placed` slid in x and y, by up to [`PLACE_SEARCH`], to where it explains `frame` best
/// ([`agreement`]): a 5 × 5 search at a centimetre, then 3 × 3 at 5 mm round the best. The
/// shape stays the known one; only where it stands is read from the frame.
fn registered(placed: &Object, frame: &DepthFrame<'_>, tolerance: f32) -> Object {
    use crate::geometry::math::Vec3;
    let score = |d: &Vec3| agreement(&placed.translated(d), frame, tolerance);
    let mut best = (Vec3::zeros(), score(&Vec3::zeros()));
    for (step, n) in [(PLACE_SEARCH / 2.0, 2i32), (PLACE_SEARCH / 4.0, 1)] {
        let centre = best.0;
        for i in -n..=n {
            for j in -n..=n {
                let d = centre + Vec3::new(i as f32 * step, j as f32 * step, 0.0);
                if (i, j) == (0, 0) {
                    continue;
                }
                let s = score(&d);
                if s > best.1 {
                    best = (d, s);
                }
            }
        }
    }
    placed.translated(&best.0)
}

/// How well `o` explains `frame`: the pixels where the frame shows its surface, less those
/// where the frame sees through it.
fn agreement(o: &Object, frame: &DepthFrame<'_>, tolerance: f32) -> i64 {
    let s = Presence::of_object(o, frame, tolerance);
    let through = s.covered - s.in_front - s.at_surface;
    i64::from(s.at_surface) - i64::from(through)
}

/// Joins relocated objects that moved together into one: two whose centres moved by the same
/// displacement (within `tol`, and by more than three times it) and that touched (within
/// `tol`) before. The parts join `first` if it is one of them, else the lower id. Returns the
/// joined objects as bits; their entries stay in `relocated` but must not be stamped.
fn compose_moved_together(
    objects: &ObjectSet,
    relocated: &mut heapless::Vec<(ObjectId, Object), MAX_OBJECTS>,
    first: Option<ObjectId>,
    tol: f32,
) -> ObjectMask {
    let shift = |k: ObjectId, o: &Object| centre(o) - centre(objects.get(k));
    // The root candidates in order: the object acted on first.
    relocated.sort_unstable_by_key(|&(k, _)| (Some(k) != first, k));
    let mut joined: ObjectMask = 0;
    for i in 0..relocated.len() {
        let (ki, _) = relocated[i];
        if joined & (1 << ki) != 0 {
            continue;
        }
        for j in i + 1..relocated.len() {
            let (kj, ref oj) = relocated[j];
            let (si, sj) = (shift(ki, &relocated[i].1), shift(kj, oj));
            let together = si.norm() > 3.0 * tol
                && (si - sj).norm() <= tol
                && crate::geometry::object::object_distance(objects.get(ki), objects.get(kj))
                    <= tol;
            if !together || joined & (1 << kj) != 0 {
                continue;
            }
            let mut root = relocated[i].1.clone();
            if oj.primitives().all(|p| root.push_part(p).is_ok()) {
                relocated[i].1 = root;
                joined |= 1 << kj;
            }
        }
    }
    joined
}

fn centre(o: &Object) -> crate::geometry::math::Vec3 {
    let b = o.aabb();
    (b.min.coords + b.max.coords) * 0.5
}

/// A shape's smallest extent (m).
/// Marks the pixels of `b`'s image rectangle moved (to be segmented or traced again).
fn mark_pixels(cam: &Camera, b: &crate::geometry::math::Aabb, moved: &mut [u8]) {
    let w = cam.intrinsics.width as usize;
    let r = cam.rect_of(b).intersect(&cam.full_rect());
    for v in r.v0..r.v1 {
        for u in r.u0..r.u1 {
            if let Some(m) = moved.get_mut(v as usize * w + u as usize) {
                *m |= MOVED;
            }
        }
    }
}

/// Marks [`UNEXPLAINED`] in `bits` the pixels of `frame` whose return lies within `tol` of
/// `o` (the returns `o` explains), to be looked at again.
fn mark_returns_of(frame: &DepthFrame<'_>, o: &Object, tol: f32, bits: &mut [u8]) {
    let n = bits.len();
    for_returns_near(frame, o, tol, |i| i < n, |i, _| bits[i] |= UNEXPLAINED);
}

/// Marks [`UNEXPLAINED`] in `bits` every pixel of `frame` whose return lies in the belief's
/// grid more than `tol` above the table, in a cell no object holds, farther than `tol` from
/// every known object — and so do its four neighbours (a lone pixel is noise). `tmp` (one
/// element per pixel) is scratch. Returns how many it marked.
pub fn mark_unexplained<const N: usize>(
    frame: &DepthFrame<'_>,
    belief: &Belief<N>,
    objects: &ObjectSet,
    tol: f32,
    bits: &mut [u8],
    tmp: &mut [u8],
) -> usize {
    let cam = &frame.camera;
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let n = w * h;
    if bits.len() < n || tmp.len() < n || frame.depth.len() < n {
        return 0;
    }
    let grid = belief.grid();
    let known = Explainer::new(objects.iter().flat_map(Object::primitives), tol);
    let back = crate::belief::camera::Backprojection::of(cam);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = frame.z(i);
            tmp[i] = 0;
            if z <= 0.0 {
                continue;
            }
            let p = back.point_at(u, v, z);
            if p.z <= grid.origin().z + tol {
                continue;
            }
            let Some(c) = grid.cell_of(&p) else { continue };
            if crate::belief::label_object(belief.label(c)).is_none() && !known.explains(&p) {
                tmp[i] = 1;
            }
        }
    }
    let mut count = 0;
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let i = v * w + u;
            if tmp[i] == 1
                && tmp[i - 1] == 1
                && tmp[i + 1] == 1
                && tmp[i - w] == 1
                && tmp[i + w] == 1
            {
                bits[i] |= UNEXPLAINED;
                count += 1;
            }
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::Intrinsics;
    use crate::geometry::math::{Point3, Pose, Vec3};
    use crate::geometry::object::Object;

    fn camera() -> Camera {
        Camera::new(
            Intrinsics::from_fov(64, 48, 1.0),
            Camera::look_at(
                Point3::new(0.0, -1.0, 0.8),
                Point3::new(0.0, 0.0, 0.05),
                Vec3::z(),
            )
            .unwrap(),
        )
        .unwrap()
    }

    fn can(x: f32, y: f32) -> Primitive {
        Primitive::new(
            Shape::Cylinder {
                radius: 0.04,
                height: 0.12,
            },
            Pose::translation(x, y, 0.0),
        )
    }

    /// The depth a camera would measure of `prims` over an empty floor at z = 0 (mm).
    fn render(cam: &Camera, prims: &[Primitive], out: &mut [u16]) {
        let floor = Primitive::new(
            Shape::Box {
                size: [4.0, 4.0, 0.01],
            },
            Pose::translation(0.0, 0.0, -0.005),
        );
        let axis = cam.pose.rotation * Vec3::z();
        for v in 0..cam.intrinsics.height {
            for u in 0..cam.intrinsics.width {
                let ray = cam.ray(u, v);
                let t = prims
                    .iter()
                    .chain(core::iter::once(&floor))
                    .filter_map(|p| p.ray_entry(&ray))
                    .reduce(f32::min);
                out[v as usize * cam.intrinsics.width as usize + u as usize] =
                    t.map_or(0, |t| (t * ray.dir.dot(&axis) * 1000.0) as u16);
            }
        }
    }

    #[test]
    fn an_object_on_moved_pixels_is_moved_and_the_others_stay() {
        let cam = camera();
        let mut objects = ObjectSet::new();
        objects.push(Object::single(can(-0.2, 0.0))).unwrap();
        objects.push(Object::single(can(0.2, 0.0))).unwrap();
        let (mut before, mut after) = ([0u16; 64 * 48], [0u16; 64 * 48]);
        render(&cam, &[can(-0.2, 0.0), can(0.2, 0.0)], &mut before);
        // The left can goes elsewhere.
        render(&cam, &[can(-0.2, 0.3), can(0.2, 0.0)], &mut after);
        fn frame(d: &[u16], camera: Camera) -> DepthFrame<'_> {
            DepthFrame {
                depth: d,
                camera,
                scale: 0.001,
                free_to: &[],
            }
        }
        let f = |d| frame(d, cam);
        let (b, a) = (&before[..], &after[..]);
        let mut moved = [0u8; 64 * 48];
        let mut tmp = [0u8; 64 * 48];
        crate::perception::change::moved_pixels(
            &f(b),
            &f(a),
            &crate::perception::change::ChangeConfig::default(),
            &mut moved,
            &mut tmp,
        )
        .unwrap();
        assert_eq!(moved_objects(&cam, &objects, &moved, MOVED_FRACTION), 0b01);
        // Nothing moved: nothing did.
        let still = [0u8; 64 * 48];
        assert_eq!(moved_objects(&cam, &objects, &still, MOVED_FRACTION), 0);
        // A bitmap of the wrong size rules nothing out.
        assert_eq!(
            moved_objects(&cam, &objects, &moved[..10], MOVED_FRACTION),
            0b11
        );
        // Gone from the table: not hidden (the floor is seen where it stood). Behind a box that
        // now stands in front of it: may be hidden.
        assert!(!may_be_hidden(&can(-0.2, 0.0), &f(a), 0.01, 0.5));
        let wall = Primitive::new(
            Shape::Box {
                size: [0.3, 0.05, 0.3],
            },
            Pose::translation(-0.2, -0.2, 0.15),
        );
        let mut hidden = [0u16; 64 * 48];
        render(&cam, &[wall, can(0.2, 0.0)], &mut hidden);
        assert!(may_be_hidden(&can(-0.2, 0.0), &f(&hidden), 0.01, 0.5));
    }

    /// Unexplained returns are those of what the set does not know, never those of a known
    /// object or the table; a lone pixel is not marked.
    #[test]
    fn the_returns_of_an_unknown_object_are_unexplained_and_no_others() {
        let cam = camera();
        let grid =
            crate::belief::grid::GridSpec::new(Point3::new(-0.5, -0.5, 0.0), [25, 25, 10], 0.04)
                .unwrap();
        let mut objects = ObjectSet::new();
        objects.push(Object::single(can(-0.2, 0.0))).unwrap();
        objects.push(Object::single(can(0.2, 0.0))).unwrap();
        let (belief, _) = Belief::<6250>::init(grid, &cam, &objects).unwrap();
        let unknown = Primitive::new(
            Shape::Box {
                size: [0.2, 0.2, 0.15],
            },
            Pose::translation(0.0, 0.3, 0.075),
        );
        let mut depth = [0u16; 64 * 48];
        render(&cam, &[can(-0.2, 0.0), can(0.2, 0.0), unknown], &mut depth);
        // One stray return floating over the table.
        depth[5 * 64 + 5] = 900;
        let frame = DepthFrame {
            depth: &depth,
            camera: cam,
            scale: 0.001,
            free_to: &[],
        };
        let (mut bits, mut tmp) = ([0u8; 64 * 48], [0u8; 64 * 48]);
        let n = mark_unexplained(&frame, &belief, &objects, 0.015, &mut bits, &mut tmp);
        assert!(n > 10, "{n}");
        let first_hit = |u: u16, v: u16| {
            let ray = cam.ray(u, v);
            let t = |p: &Primitive| p.ray_entry(&ray).unwrap_or(f32::INFINITY);
            let box_t = t(&unknown);
            box_t.is_finite() && box_t < t(&can(-0.2, 0.0)).min(t(&can(0.2, 0.0)))
        };
        for v in 0..48u16 {
            for u in 0..64u16 {
                if bits[v as usize * 64 + u as usize] & UNEXPLAINED != 0 {
                    assert!(
                        first_hit(u, v),
                        "pixel ({u}, {v}) marked, not on the unknown box"
                    );
                }
            }
        }
        assert_eq!(bits[5 * 64 + 5], 0, "a lone return is noise");
        // Knowing the box too, nothing is unexplained.
        objects.push(Object::single(unknown)).unwrap();
        let (belief, _) = Belief::<6250>::init(grid, &cam, &objects).unwrap();
        let mut bits = [0u8; 64 * 48];
        assert_eq!(
            mark_unexplained(&frame, &belief, &objects, 0.015, &mut bits, &mut tmp),
            0
        );
    }

    #[test]
    fn relocated_primitives_match_by_their_dimensions() {
        let a = can(0.0, 0.0);
        let b = Primitive::new(
            Shape::Box {
                size: [0.06, 0.09, 0.16],
            },
            Pose::identity(),
        );
        // The same box fitted with its sides the other way round, elsewhere.
        let b2 = Primitive::new(
            Shape::Box {
                size: [0.092, 0.058, 0.161],
            },
            Pose::translation(0.3, 0.1, 0.08),
        );
        let a2 = Primitive::new(
            Shape::Cylinder {
                radius: 0.041,
                height: 0.118,
            },
            Pose::translation(0.1, 0.2, 0.0),
        );
        let ball = Primitive::new(Shape::Sphere { radius: 0.04 }, Pose::identity());
        assert_eq!(phi_distance(&a, &ball), None);
        assert!((phi_distance(&b, &b2).unwrap() - 0.002).abs() < 1e-6);
        let mut out = [None; 2];
        match_relocated(&[a, b], &[b2, ball, a2], 0.005, 0, &mut out);
        assert_eq!(out, [Some(2), Some(0)]);
        // Beyond e_φ: no match.
        match_relocated(&[a, b], &[b2, ball, a2], 0.001, 0, &mut out);
        assert_eq!(out, [None, None]);
    }

    /// A fit where the object was put down is a candidate only if it is at least as wide along
    /// the jaws' axis as they closed on (less the tolerance); without a measurement, any is.
    #[test]
    fn a_fit_at_the_place_narrower_than_the_jaws_found_the_object_is_not_it() {
        let old = Object::single(can(0.0, 0.0));
        let placed = Object::single(can(0.3, 0.0));
        let slab = |depth: f32| {
            Primitive::new(
                Shape::Box {
                    size: [0.08, depth, 0.12],
                },
                Pose::translation(0.3, -0.01, 0.06),
            )
        };
        let new = [slab(0.03), slab(0.075), can(0.3, 0.0)];
        let cfg = UpdateConfig::default();
        assert_eq!(fits_at_place(&old, &placed, &new, &cfg, None), 0b111);
        // The jaws closed on 8 cm along y: the 3 cm slab is a part of the can.
        let across_y = JawsClosed {
            axis: Vec3::y(),
            width: 0.08,
        };
        assert_eq!(
            fits_at_place(&old, &placed, &new, &cfg, Some(&across_y)),
            0b110
        );
        // Along x every fit is 8 cm wide.
        let across_x = JawsClosed {
            axis: Vec3::x(),
            width: 0.08,
        };
        assert_eq!(
            fits_at_place(&old, &placed, &new, &cfg, Some(&across_x)),
            0b111
        );
    }

    /// A primitive's extent along a direction: a box's along its axes and its diagonal, a
    /// cylinder's across it.
    #[test]
    fn extents_along_directions() {
        let b = Primitive::new(
            Shape::Box {
                size: [0.1, 0.04, 0.2],
            },
            Pose::translation(1.0, 2.0, 0.1),
        );
        assert!((extent_along(&b, &Vec3::x()) - 0.1).abs() < 1e-5);
        assert!((extent_along(&b, &Vec3::y()) - 0.04).abs() < 1e-5);
        let d = Vec3::new(1.0, 1.0, 0.0).normalize();
        let want = (0.1 + 0.04) / 2f32.sqrt();
        assert!((extent_along(&b, &d) - want).abs() < 1e-5);
        let c = can(0.5, 0.5);
        assert!((extent_along(&c, &d) - 0.08).abs() < 1e-5);
        assert!((extent_along(&c, &Vec3::z()) - 0.12).abs() < 1e-5);
    }
}
