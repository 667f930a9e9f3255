//! No cell that holds a return is free. A return is a measured surface: the cell that holds
//! it is not empty, whatever rays crossed that cell beside it (OctoMap's scan insertion lets a
//! scan's occupied end cells outweigh its free ones in the same way). A return that a known
//! primitive explains gives its cell to that primitive (a surface cell whose centre the fit
//! leaves out); where none explains it, nothing else keeps motion out of its cell, so that
//! cell and the free cells just behind it along the ray are unseen again.

use crate::belief::camera::Backprojection;
use crate::belief::{Belief, FREE};
use crate::geometry::math::{Aabb, Point3, Vec3};
use crate::geometry::object::{MAX_OBJECTS, MAX_PARTS};
use crate::geometry::primitive::Primitive;
use crate::perception::cloud::DepthFrame;

/// How far above the table, and from every known primitive, a return must lie to be the
/// surface of something unknown (m).
pub const SURFACE_TOLERANCE: f32 = 0.015;

/// Behind such a return, how far along its ray the free cells are made unseen again (m).
pub const UNKNOWN_DEPTH: f32 = 0.04;

/// The known primitives grown by a tolerance, each with its box and, where known, its belief
/// label: whether a point lies within the tolerance of a known primitive, and of which.
pub struct Explainer {
    grown: heapless::Vec<(Aabb, Primitive, Option<u8>), { MAX_OBJECTS * MAX_PARTS }>,
}

impl Explainer {
    /// The primitives, grown by `tol` (m). Beyond the capacity (every part of
    /// [`MAX_OBJECTS`] objects) the rest explain nothing.
    pub fn new(primitives: impl Iterator<Item = Primitive>, tol: f32) -> Self {
        Self::labelled(primitives.map(|p| (p, None)), tol)
    }

    /// [`Explainer::new`] for primitives with their belief labels
    /// ([`crate::belief::primitive_label`]).
    pub fn labelled(primitives: impl Iterator<Item = (Primitive, Option<u8>)>, tol: f32) -> Self {
        let mut grown = heapless::Vec::new();
        for (q, label) in primitives {
            let g = Primitive::new(q.shape.offset(tol), q.pose);
            if grown.push((g.aabb(), g, label)).is_err() {
                break;
            }
        }
        Self { grown }
    }

    /// Whether `p` lies within the tolerance of a primitive.
    pub fn explains(&self, p: &Point3) -> bool {
        self.which(p).is_some()
    }

    /// The label of the first primitive within whose tolerance `p` lies (`Some(None)` for one
    /// without a label), `None` when there is none.
    pub fn which(&self, p: &Point3) -> Option<Option<u8>> {
        self.grown
            .iter()
            .find(|(b, g, _)| (0..3).all(|a| p[a] >= b.min[a] && p[a] <= b.max[a]) && g.contains(p))
            .map(|(_, _, l)| *l)
    }
}

/// What [`no_free_cell_at_returns`] makes of a pixel's return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReturnOf {
    /// The supporting surface: its cell goes to a primitive that explains it (the foot of a
    /// fit), else stays as it is.
    Table,
    /// Something on it.
    Other,
}

/// For every pixel's return that lies more than `floor` above the grid's bottom face (where
/// `trace` cannot tell the table's returns from others, they lie below it), in a free cell, as
/// `trace(i)` says: gives that cell to the labelled primitive of `known` that explains the
/// return ([`Belief::claim`]); where none explains a return of [`ReturnOf::Other`], makes that
/// cell and the free cells `depth` behind it along the pixel's ray occluded
/// ([`Belief::unknown_behind`]). Run it after every ray of the frame has freed what it crossed,
/// so that no ray frees such a cell again. Returns how many cells it changed.
pub fn no_free_cell_at_returns<const N: usize>(
    frame: &DepthFrame<'_>,
    belief: &mut Belief<N>,
    known: &Explainer,
    trace: impl Fn(usize) -> ReturnOf,
    floor: f32,
    depth: f32,
) -> u32 {
    let cam = &frame.camera;
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let n = (w * h).min(frame.depth.len());
    let axis = cam.pose.rotation * Vec3::z();
    let grid = *belief.grid();
    let floor = grid.origin().z + floor;
    let back = Backprojection::of(cam);
    let mut marked = 0;
    for i in 0..n {
        let z = frame.z(i);
        if z <= 0.0 {
            continue;
        }
        let of = trace(i);
        let (u, v) = (i % w, i / w);
        let p = back.point_at(u, v, z);
        if p.z <= floor {
            continue;
        }
        let Some(c) = grid.cell_of(&p) else { continue };
        if belief.label(c) != FREE {
            continue;
        }
        match known.which(&p) {
            Some(Some(label)) => {
                belief.claim(c, label);
                continue;
            }
            Some(None) => continue,
            None if of == ReturnOf::Table => continue,
            None => {}
        }
        {
            let ray = cam.ray(u as u16, v as u16);
            marked += belief.unknown_behind(&ray, z / ray.dir.dot(&axis), depth);
            // The traversal's rounding may place the return in the cell before: its own cell
            // is unseen in any case.
            marked += u32::from(belief.mark_unseen(c));
        }
    }
    marked
}
