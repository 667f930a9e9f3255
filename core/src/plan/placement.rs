//! Placement locations by footprint convolution (3.5.2).
//!
//! 1. Project the belief, with the moved object taken out, onto the supporting surface: a
//!    column is free (1) when every cell in it is free.
//! 2. Dilate the obstacles (0) by a margin that reflects the placement error.
//! 3. Voxelise the object in a grid of the scene's voxel size and orientation anchored at the
//!    corner of its bounding box; its footprint marks each column the object meets.
//! 4. Convolve: a position is safe where the sum over the footprint equals the footprint's
//!    count. The object's (x, y) follows from the position; orientation and z are kept.

use crate::belief::grid::GridSpec;
use crate::belief::{label_object, Belief, FREE};
use crate::geometry::distance::gjk_distance;
use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::object::{Object, ObjectId};
use crate::geometry::primitive::{Primitive, Shape};
use crate::plan::support::Support;

/// Most columns (x × y cells) a grid may have for placement.
pub const MAX_COLUMNS: usize = 8192;
/// Most columns an object's footprint may span (32 × 32 cells).
pub const MAX_FOOTPRINT: usize = 1024;

/// Why placements could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlacementError {
    /// The grid has more columns than [`MAX_COLUMNS`].
    TooManyColumns,
    /// The object's footprint spans more than [`MAX_FOOTPRINT`] columns or more than the grid.
    ObjectTooLarge,
}

impl core::fmt::Display for PlacementError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            PlacementError::TooManyColumns => "the grid has more columns than placement supports",
            PlacementError::ObjectTooLarge => {
                "the object's footprint is larger than placement supports"
            }
        })
    }
}

impl core::error::Error for PlacementError {}

/// A bitmap over the grid's columns, x fastest: 1 = free.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnMap {
    nx: usize,
    ny: usize,
    bits: [u8; MAX_COLUMNS],
}

impl ColumnMap {
    /// An all-free map of `nx × ny` columns.
    pub fn new(nx: usize, ny: usize) -> Result<Self, PlacementError> {
        if nx * ny > MAX_COLUMNS {
            return Err(PlacementError::TooManyColumns);
        }
        Ok(Self {
            nx,
            ny,
            bits: [1; MAX_COLUMNS],
        })
    }
    /// A map of no columns, to be filled by [`free_columns`] or [`dilate`].
    pub const fn empty() -> Self {
        Self {
            nx: 0,
            ny: 0,
            bits: [1; MAX_COLUMNS],
        }
    }
    /// Columns along x.
    pub fn nx(&self) -> usize {
        self.nx
    }
    /// Columns along y.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Whether column `(i, j)` is free.
    pub fn free(&self, i: usize, j: usize) -> bool {
        self.bits[i + self.nx * j] != 0
    }
    /// Sets column `(i, j)`.
    pub fn set(&mut self, i: usize, j: usize, free: bool) {
        self.bits[i + self.nx * j] = free as u8;
    }
}

/// Step 1: the scene's footprint with object `moving` taken out (pass `None` to keep all).
pub fn free_columns<const N: usize>(
    belief: &Belief<N>,
    moving: Option<ObjectId>,
    out: &mut ColumnMap,
) {
    let g = belief.grid();
    free_columns_on(belief, moving, &Support::floor(g), (0, g.dims()[2]), out);
}

/// Step 1 on one supporting surface: a column is free when it is part of `support` and every
/// cell of `layers` (from [`Support::layers_for`]) in it is free or `moving`'s. With the
/// grid's floor and all its layers this is [`free_columns`].
pub fn free_columns_on<const N: usize>(
    belief: &Belief<N>,
    moving: Option<ObjectId>,
    support: &Support,
    layers: (usize, usize),
    out: &mut ColumnMap,
) {
    let g = belief.grid();
    let [nx, ny, _] = g.dims();
    out.nx = nx;
    out.ny = ny;
    for j in 0..ny {
        for i in 0..nx {
            let free = support.covers(i, j)
                && (layers.0..layers.1).all(|k| {
                    let l = belief.label(g.index(i, j, k));
                    l == FREE || (moving.is_some() && label_object(l) == moving)
                });
            out.set(i, j, free);
        }
    }
}

/// Step 1b, for perceived objects: blocks every column of `moving`'s own that [`free_columns`]
/// left free if a column within `clearance` columns (a square window) holds an occluded cell.
/// A fit may be larger than its object and hold part of one hidden behind it; what it holds
/// next to unseen space may be that, what it holds away from it can only be itself.
pub fn guard_own_columns<const N: usize>(
    belief: &Belief<N>,
    moving: ObjectId,
    clearance: usize,
    out: &mut ColumnMap,
) {
    let g = belief.grid();
    let [nx, ny, nz] = g.dims();
    if out.nx != nx || out.ny != ny {
        return;
    }
    let column_has = |i: usize, j: usize, what: &dyn Fn(u8) -> bool| {
        (0..nz).any(|k| what(belief.label(g.index(i, j, k))))
    };
    for j in 0..ny {
        for i in 0..nx {
            if !out.free(i, j) || !column_has(i, j, &|l| label_object(l) == Some(moving)) {
                continue;
            }
            let near_unseen =
                (j.saturating_sub(clearance)..(j + clearance + 1).min(ny)).any(|jj| {
                    (i.saturating_sub(clearance)..(i + clearance + 1).min(nx))
                        .any(|ii| column_has(ii, jj, &|l| l == crate::belief::OCCLUDED))
                });
            if near_unseen {
                out.set(i, j, false);
            }
        }
    }
}

/// Step 2: grows every blocked column by `margin` columns in x and y (a square window).
/// Outside the grid counts as free; placements stay inside it anyway.
pub fn dilate(src: &ColumnMap, margin: usize, out: &mut ColumnMap) {
    out.nx = src.nx;
    out.ny = src.ny;
    out.bits[..src.nx * src.ny].fill(1);
    for j in 0..src.ny {
        for i in 0..src.nx {
            if !src.free(i, j) {
                for jj in j.saturating_sub(margin)..(j + margin + 1).min(src.ny) {
                    for ii in i.saturating_sub(margin)..(i + margin + 1).min(src.nx) {
                        out.set(ii, jj, false);
                    }
                }
            }
        }
    }
}

/// Step 3: the columns an object covers, in a grid anchored at its bounding box's corner.
#[derive(Clone, Debug, PartialEq)]
pub struct Footprint {
    w: usize,
    h: usize,
    bits: [u8; MAX_FOOTPRINT],
    count: u32,
    anchor: Point3,
}

impl Footprint {
    /// Voxelises `object` at its current pose with the grid's voxel size.
    pub fn of(object: &Object, grid: &GridSpec) -> Result<Self, PlacementError> {
        let bb = object.aabb();
        let v = grid.voxel();
        // A hair's tolerance so a box exactly k voxels wide takes k columns, not k + 1.
        let w = libm::ceilf((bb.max.x - bb.min.x) / v - 1e-4).max(1.0) as usize;
        let h = libm::ceilf((bb.max.y - bb.min.y) / v - 1e-4).max(1.0) as usize;
        let [nx, ny, _] = grid.dims();
        if w * h > MAX_FOOTPRINT || w > nx || h > ny {
            return Err(PlacementError::ObjectTooLarge);
        }
        let mut fp = Footprint {
            w,
            h,
            bits: [0; MAX_FOOTPRINT],
            count: 0,
            anchor: bb.min,
        };
        let zh = bb.max.z - bb.min.z;
        for b in 0..h {
            for a in 0..w {
                let lo = Point3::new(bb.min.x + a as f32 * v, bb.min.y + b as f32 * v, bb.min.z);
                let column = column_box(lo, v, zh);
                if object
                    .primitives()
                    .any(|p| gjk_distance(&p, &column) <= 1e-5)
                {
                    fp.bits[a + w * b] = 1;
                    fp.count += 1;
                }
            }
        }
        Ok(fp)
    }

    /// Width and depth in columns.
    pub fn size(&self) -> (usize, usize) {
        (self.w, self.h)
    }
    /// Whether local column `(a, b)` is covered.
    pub fn covers(&self, a: usize, b: usize) -> bool {
        self.bits[a + self.w * b] != 0
    }
    /// Number of covered columns (the sum of the object's bitmap).
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The translation that puts the footprint's corner at the corner of column `(i, j)`.
    pub fn translation_to(&self, grid: &GridSpec, i: usize, j: usize) -> Vec3 {
        let o = grid.origin();
        let v = grid.voxel();
        Vec3::new(
            o.x + i as f32 * v - self.anchor.x,
            o.y + j as f32 * v - self.anchor.y,
            0.0,
        )
    }
}

fn column_box(lo: Point3, v: f32, zh: f32) -> Primitive {
    let size = [v, v, zh.max(v)];
    let c = lo + Vec3::new(v * 0.5, v * 0.5, zh * 0.5);
    Primitive::new(Shape::Box { size }, Pose::translation(c.x, c.y, c.z))
}

/// Step 4: the convolution of the dilated scene footprint with the object's footprint at
/// every position where the footprint lies inside the grid; `out[i + nx·j]` is the sum
/// (positions that stick out are left 0). Returns the number of safe positions.
pub fn convolve(free: &ColumnMap, fp: &Footprint, out: &mut [u16; MAX_COLUMNS]) -> usize {
    let (nx, ny) = (free.nx, free.ny);
    out[..nx * ny].fill(0);
    let mut safe = 0;
    if fp.w > nx || fp.h > ny {
        return 0;
    }
    for j in 0..=(ny - fp.h) {
        for i in 0..=(nx - fp.w) {
            let mut sum = 0u16;
            for b in 0..fp.h {
                for a in 0..fp.w {
                    if fp.covers(a, b) && free.free(i + a, j + b) {
                        sum += 1;
                    }
                }
            }
            out[i + nx * j] = sum;
            if sum as u32 == fp.count {
                safe += 1;
            }
        }
    }
    safe
}

/// Whether position `(i, j)` of a convolution is safe.
pub fn is_safe(
    conv: &[u16; MAX_COLUMNS],
    free: &ColumnMap,
    fp: &Footprint,
    i: usize,
    j: usize,
) -> bool {
    i + fp.w <= free.nx && j + fp.h <= free.ny && conv[i + free.nx * j] as u32 == fp.count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::OCCLUDED;

    fn grid() -> GridSpec {
        GridSpec::new(Point3::origin(), [20, 15, 10], 0.02).unwrap()
    }

    #[test]
    fn footprint_of_an_axis_aligned_box_is_its_rectangle() {
        let o = Object::single(Primitive::new(
            Shape::Box {
                size: [0.06, 0.04, 0.1],
            },
            Pose::translation(0.1, 0.1, 0.05),
        ));
        let fp = Footprint::of(&o, &grid()).unwrap();
        assert_eq!(fp.size(), (3, 2));
        assert_eq!(fp.count(), 6);
        // A sphere's footprint is a rounded patch: corners of its bounding square are empty.
        let s = Object::single(Primitive::new(
            Shape::Sphere { radius: 0.1 },
            Pose::translation(0.1, 0.1, 0.1),
        ));
        let fs = Footprint::of(&s, &grid()).unwrap();
        assert_eq!(fs.size(), (10, 10));
        assert!(!fs.covers(0, 0) && !fs.covers(9, 9) && fs.covers(1, 1) && fs.covers(5, 5));
        // Each corner loses the one cell wholly outside the circle (and the two it only touches
        // may go either way).
        assert!((88..=96).contains(&fs.count()), "{}", fs.count());
    }

    /// Brute force: a position is safe iff no blocked column lies within `margin` (Chebyshev)
    /// of a covered column, and every safe placement keeps the object out of every blocked
    /// cell by at least the margin, checked with exact distances to the cells.
    #[test]
    fn convolution_matches_a_brute_force_collision_check() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let g = grid();
        for trial in 0..20 {
            let belief = Belief::<3000>::unseen(g).unwrap();
            // Free everything but random cells, then put the object in.
            let shape = match trial % 3 {
                0 => Shape::Sphere { radius: 0.03 },
                1 => Shape::Cylinder {
                    radius: 0.025,
                    height: 0.08,
                },
                _ => Shape::Box {
                    size: [0.05, 0.07, 0.06],
                },
            };
            let yaw = (rng.next_u32() % 628) as f32 / 100.0;
            let obj = Object::single(Primitive::new(
                shape,
                Pose::from_parts(
                    nalgebra::Translation3::new(0.2, 0.15, 0.04),
                    nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                ),
            ));
            let mut labels_blocked = [false; 3000];
            for b in labels_blocked.iter_mut().take(g.cells()) {
                *b = rng.next_u32() % 100 < 2;
            }
            let mut belief = free_all_except(belief, &labels_blocked);
            belief.stamp(0, &obj);
            let margin = (trial % 3) as usize;
            let mut free = ColumnMap::new(1, 1).unwrap();
            free_columns(&belief, Some(0), &mut free);
            let mut dil = ColumnMap::new(1, 1).unwrap();
            dilate(&free, margin, &mut dil);
            let fp = Footprint::of(&obj, &g).unwrap();
            let mut conv = [0u16; MAX_COLUMNS];
            convolve(&dil, &fp, &mut conv);
            let [nx, ny, nz] = g.dims();
            let (w, h) = fp.size();
            for j in 0..=(ny - h) {
                for i in 0..=(nx - w) {
                    let mut collide = false;
                    for b in 0..h {
                        for a in 0..w {
                            if !fp.covers(a, b) {
                                continue;
                            }
                            for jj in (j + b).saturating_sub(margin)..(j + b + margin + 1).min(ny) {
                                for ii in
                                    (i + a).saturating_sub(margin)..(i + a + margin + 1).min(nx)
                                {
                                    for k in 0..nz {
                                        let l = belief.label(g.index(ii, jj, k));
                                        if l == OCCLUDED
                                            || (l != FREE && label_object(l) != Some(0))
                                        {
                                            collide = true;
                                        }
                                    }
                                }
                            }
                        }
                    }
                    assert_eq!(
                        is_safe(&conv, &dil, &fp, i, j),
                        !collide,
                        "trial {trial} at ({i},{j})"
                    );
                    if !collide {
                        let moved = obj.translated(&fp.translation_to(&g, i, j));
                        for idx in 0..g.cells() {
                            if belief.label(idx) == OCCLUDED {
                                let [ci, cj, ck] = g.coords(idx);
                                let cb = g.cell_box(ci, cj, ck);
                                let c = nalgebra::center(&cb.min, &cb.max);
                                let cell = Primitive::new(
                                    Shape::Box {
                                        size: [0.02, 0.02, 0.02],
                                    },
                                    Pose::translation(c.x, c.y, c.z),
                                );
                                let d = moved
                                    .primitives()
                                    .map(|p| gjk_distance(&p, &cell))
                                    .fold(f32::INFINITY, f32::min);
                                assert!(
                                    d >= margin as f32 * 0.02 - 1e-4,
                                    "safe placement within {d} of a blocked cell"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// The guard by its definition: a column the object holds stays free only if every column
    /// within the clearance is free of occluded cells; no other column changes.
    #[test]
    fn own_columns_next_to_unseen_space_are_blocked_and_no_others() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let g = grid();
        let [nx, ny, nz] = g.dims();
        for trial in 0..30 {
            let mut blocked = [false; 3000];
            for b in blocked.iter_mut().take(g.cells()) {
                *b = rng.next_u32() % 100 < 3;
            }
            let mut belief = free_all_except(Belief::<3000>::unseen(g).unwrap(), &blocked);
            let obj = Object::single(Primitive::new(
                Shape::Box {
                    size: [0.12, 0.1, 0.08],
                },
                Pose::translation(0.2, 0.15, 0.04),
            ));
            belief.stamp(0, &obj);
            let clearance = trial % 3;
            let mut plain = ColumnMap::new(1, 1).unwrap();
            free_columns(&belief, Some(0), &mut plain);
            let mut guarded = plain.clone();
            guard_own_columns(&belief, 0, clearance, &mut guarded);
            let column_has =
                |i: usize, j: usize, l: u8| (0..nz).any(|k| belief.label(g.index(i, j, k)) == l);
            let own = crate::belief::primitive_label(0, 0).unwrap();
            for j in 0..ny {
                for i in 0..nx {
                    let near_unseen = (0..ny).any(|jj| {
                        (0..nx).any(|ii| {
                            ii.abs_diff(i) <= clearance
                                && jj.abs_diff(j) <= clearance
                                && column_has(ii, jj, OCCLUDED)
                        })
                    });
                    let expect = plain.free(i, j) && !(column_has(i, j, own) && near_unseen);
                    assert_eq!(
                        guarded.free(i, j),
                        expect,
                        "trial {trial} column ({i}, {j})"
                    );
                }
            }
        }
    }

    fn free_all_except<const N: usize>(b: Belief<N>, blocked: &[bool]) -> Belief<N> {
        let g = *b.grid();
        let mut out = Belief::<N>::unseen(g).unwrap();
        // Free each cell with a ray from its centre that stops before the next cell, the public
        // way cells turn free.
        for idx in 0..g.cells() {
            if !blocked[idx] {
                let [i, j, k] = g.coords(idx);
                let ray = crate::geometry::ray::Ray::new(g.center(i, j, k), Vec3::z());
                out.reveal_along(&ray, g.voxel() * 0.75);
            }
        }
        out
    }
}
