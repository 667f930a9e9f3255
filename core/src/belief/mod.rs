//! The voxel belief x̃ of 3.2: each cell free, occluded (never seen), or holding a primitive.
//!
//! A cell turns free only when a camera ray crosses it whole before striking a primitive, so a
//! cell that holds part of a surface is never taken for free space. Free cells never turn back
//! into occluded ones (3.2); only an object put there takes a free cell.

pub mod camera;
pub mod distance_field;
pub mod grid;
pub mod sensor;

use crate::belief::camera::{Camera, PixelRect};
use crate::belief::grid::{GridError, GridSpec};
use crate::geometry::math::Vec3;
use crate::geometry::object::{Object, ObjectId, ObjectSet, MAX_OBJECTS, MAX_PARTS};
use crate::geometry::ray::Ray;

/// Stored label of a free cell.
pub const FREE: u8 = 0;
/// Stored label of an occluded cell.
pub const OCCLUDED: u8 = 1;
const FIRST_PRIMITIVE: u8 = 2;

/// What a cell of the belief holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Seen, and empty.
    Free,
    /// Never seen.
    Occluded,
    /// Holds primitive `part` of object `object`.
    Primitive {
        /// Object id.
        object: ObjectId,
        /// Index of the primitive within the object.
        part: usize,
    },
}

/// The stored label of primitive `part` of object `object`; `None` past [`MAX_OBJECTS`]
/// objects or [`MAX_PARTS`] parts, which no label holds.
pub fn primitive_label(object: ObjectId, part: usize) -> Option<u8> {
    (object < MAX_OBJECTS && part < MAX_PARTS)
        .then(|| FIRST_PRIMITIVE + (object * MAX_PARTS + part) as u8)
}

/// The object a stored label belongs to, if it is a primitive's.
pub fn label_object(label: u8) -> Option<ObjectId> {
    (label >= FIRST_PRIMITIVE).then(|| (label - FIRST_PRIMITIVE) as usize / MAX_PARTS)
}

const _: () = assert!(MAX_OBJECTS * MAX_PARTS + FIRST_PRIMITIVE as usize <= 256);

/// The belief over a grid of at most `N` cells, in fixed storage.
#[derive(Clone, Debug, PartialEq)]
pub struct Belief<const N: usize> {
    grid: GridSpec,
    labels: [u8; N],
    occluded: u32,
}

/// Why stored labels do not make a belief.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelError {
    /// The grid does not fit the storage.
    Grid(GridError),
    /// Not one label per cell.
    Count {
        /// Cells of the grid.
        expected: usize,
        /// Labels given.
        got: usize,
    },
    /// A cell names an object that does not exist.
    UnknownObject {
        /// The cell.
        cell: usize,
    },
}

impl core::fmt::Display for LabelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LabelError::Grid(e) => write!(f, "{e}"),
            LabelError::Count { expected, got } => {
                write!(f, "{got} labels for a grid of {expected} cells")
            }
            LabelError::UnknownObject { cell } => {
                write!(f, "cell {cell} holds an object that is not known")
            }
        }
    }
}

impl core::error::Error for LabelError {}

/// Which objects some ray struck first: bit `i` for object `i`.
pub type StruckMask = u32;

impl<const N: usize> Belief<N> {
    /// A belief with every cell occluded (nothing seen yet).
    pub fn unseen(grid: GridSpec) -> Result<Self, GridError> {
        if grid.cells() > N {
            return Err(GridError::TooManyCells {
                cells: grid.cells(),
                capacity: N,
            });
        }
        let mut labels = [FREE; N];
        labels[..grid.cells()].fill(OCCLUDED);
        Ok(Self {
            grid,
            labels,
            occluded: grid.cells() as u32,
        })
    }

    /// The initial belief of 3.3 (`init_grid`): the primitives stamped into an unseen grid, then
    /// every camera ray traced. Returns the belief and which objects the camera saw.
    ///
    /// ```
    /// use gpmp_core::scenes::tabletop::{camera_for, grid_for, Size};
    /// use gpmp_core::{Belief, Cell, Object, ObjectSet, Point3, Pose, Primitive, Shape};
    ///
    /// let grid = grid_for(Size::Large); // 1 × 0.5 × 0.5 m of 2 cm cells, table top at z = 0
    /// let camera = camera_for(&grid); // in front of the table, looking down at it
    /// let can = Primitive::new(
    ///     Shape::Cylinder { radius: 0.05, height: 0.2 },
    ///     Pose::translation(0.5, 0.25, 0.0),
    /// );
    /// let mut objects = ObjectSet::new();
    /// objects.push(Object::single(can)).unwrap();
    /// let (belief, seen) = Belief::<32_768>::init(grid, &camera, &objects).unwrap();
    /// assert_eq!(seen, 0b1); // the camera saw object 0
    /// let at = |x, y, z| belief.cell(grid.cell_of(&Point3::new(x, y, z)).unwrap());
    /// assert_eq!(at(0.5, 0.25, 0.1), Cell::Primitive { object: 0, part: 0 });
    /// assert_eq!(at(0.5, 0.05, 0.1), Cell::Free); // between the camera and the can
    /// assert_eq!(at(0.5, 0.38, 0.01), Cell::Occluded); // low behind it
    /// ```
    pub fn init(
        grid: GridSpec,
        camera: &Camera,
        objects: &ObjectSet,
    ) -> Result<(Self, StruckMask), GridError> {
        let mut b = Self::unseen(grid)?;
        for (id, o) in objects.iter().enumerate() {
            b.stamp(id, o);
        }
        let struck = b.observe(camera, objects);
        Ok((b, struck))
    }

    /// A belief restored from its stored labels (a checkpoint): one label per cell of `grid`,
    /// x fastest, each free, occluded or a primitive of one of the first `objects` objects.
    pub fn from_labels(grid: GridSpec, labels: &[u8], objects: usize) -> Result<Self, LabelError> {
        if grid.cells() > N {
            return Err(LabelError::Grid(GridError::TooManyCells {
                cells: grid.cells(),
                capacity: N,
            }));
        }
        if labels.len() != grid.cells() {
            return Err(LabelError::Count {
                expected: grid.cells(),
                got: labels.len(),
            });
        }
        if let Some(cell) = labels
            .iter()
            .position(|&l| label_object(l).is_some_and(|o| o >= objects))
        {
            return Err(LabelError::UnknownObject { cell });
        }
        let mut b = Self {
            grid,
            labels: [FREE; N],
            occluded: 0,
        };
        b.labels[..labels.len()].copy_from_slice(labels);
        b.occluded = labels.iter().filter(|&&l| l == OCCLUDED).count() as u32;
        Ok(b)
    }

    /// The grid.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// The stored labels, one byte per cell, x fastest.
    pub fn labels(&self) -> &[u8] {
        &self.labels[..self.grid.cells()]
    }

    /// Cell `idx`.
    pub fn cell(&self, idx: usize) -> Cell {
        match self.labels[idx] {
            FREE => Cell::Free,
            OCCLUDED => Cell::Occluded,
            l => {
                let s = (l - FIRST_PRIMITIVE) as usize;
                Cell::Primitive {
                    object: s / MAX_PARTS,
                    part: s % MAX_PARTS,
                }
            }
        }
    }

    /// Stored label of cell `idx`.
    pub fn label(&self, idx: usize) -> u8 {
        self.labels[idx]
    }

    /// Number of occluded cells, Σ is_occluded(x̃, u, v, w).
    pub fn occluded_count(&self) -> u32 {
        self.occluded
    }

    /// Writes object `id` into every cell whose centre lies inside one of its primitives.
    pub fn stamp(&mut self, id: ObjectId, o: &Object) {
        for (part, p) in o.primitives().enumerate() {
            // Ids past the labels' range come from no set (it holds MAX_OBJECTS).
            let Some(label) = primitive_label(id, part) else {
                continue;
            };
            let [(x0, x1), (y0, y1), (z0, z1)] = self.grid.cell_range(&p.aabb());
            for k in z0..z1 {
                for j in y0..y1 {
                    for i in x0..x1 {
                        if p.contains(&self.grid.center(i, j, k)) {
                            let idx = self.grid.index(i, j, k);
                            if self.labels[idx] == OCCLUDED {
                                self.occluded -= 1;
                            }
                            self.labels[idx] = label;
                        }
                    }
                }
            }
        }
    }

    /// Frees the cells object `id` holds around its pose `o` (it was picked up: nothing else can
    /// be where it was).
    pub fn clear(&mut self, id: ObjectId, o: &Object) {
        self.relabel(id, o, FREE);
    }

    /// Makes occluded again the cells object `id` holds around its pose `o`: its fit was
    /// wrong there, and nothing is known of them until a ray sees through them.
    pub fn unknown_again(&mut self, id: ObjectId, o: &Object) {
        self.relabel(id, o, OCCLUDED);
    }

    /// Gives the cells object `id` holds around its pose `o` the label `to` (free or occluded):
    /// within a cell of its box, which holds the surface cells its returns gave it
    /// ([`Belief::claim`]).
    fn relabel(&mut self, id: ObjectId, o: &Object, to: u8) {
        let mut b = o.aabb();
        b.min -= Vec3::repeat(self.grid.voxel());
        b.max += Vec3::repeat(self.grid.voxel());
        let [(x0, x1), (y0, y1), (z0, z1)] = self.grid.cell_range(&b);
        for k in z0..z1 {
            for j in y0..y1 {
                for i in x0..x1 {
                    let idx = self.grid.index(i, j, k);
                    if label_object(self.labels[idx]) == Some(id) {
                        self.labels[idx] = to;
                        self.occluded += u32::from(to == OCCLUDED);
                    }
                }
            }
        }
    }

    /// Forgets object `id` after it left its [`ObjectSet`] ([`ObjectSet::remove`]): its cells
    /// become occluded again (until a ray sees through them), and the cells of the objects
    /// after it take their new, one lower, ids.
    pub fn forget(&mut self, id: ObjectId) {
        for l in self.labels.iter_mut().take(self.grid.cells()) {
            match label_object(*l) {
                Some(o) if o == id => {
                    *l = OCCLUDED;
                    self.occluded += 1;
                }
                Some(o) if o > id => *l -= MAX_PARTS as u8,
                _ => {}
            }
        }
    }

    /// Makes occluded the free cells `ray` passes from its return at `t_hit` to `depth`
    /// beyond it (the return's own cell first): a return that nothing known explains is the
    /// surface of something unknown, and what lies just behind it is unseen — the belief had
    /// freed those cells only on the word of a fit that was larger than its object. Returns how
    /// many it changed.
    pub fn unknown_behind(&mut self, ray: &Ray, t_hit: f32, depth: f32) -> u32 {
        let mut marked = 0;
        let labels = &mut self.labels;
        let mut t_entry = 0.0f32;
        self.grid.traverse(ray, |c, t_exit| {
            if t_entry > t_hit + depth {
                return false;
            }
            if t_exit > t_hit && labels[c] == FREE {
                labels[c] = OCCLUDED;
                marked += 1;
            }
            t_entry = t_exit;
            true
        });
        self.occluded += marked;
        marked
    }

    /// Makes cell `idx` occluded if it is free (it holds a surface nothing known explains);
    /// returns whether it did.
    pub fn mark_unseen(&mut self, idx: usize) -> bool {
        if self.labels[idx] == FREE {
            self.labels[idx] = OCCLUDED;
            self.occluded += 1;
            true
        } else {
            false
        }
    }

    /// Gives free cell `idx` the primitive label `label` (a return of that primitive's surface
    /// lies in it); returns whether it did. A cell not free keeps its label.
    pub fn claim(&mut self, idx: usize, label: u8) -> bool {
        let free = self.labels[idx] == FREE && label >= FIRST_PRIMITIVE;
        if free {
            self.labels[idx] = label;
        }
        free
    }

    /// Frees cell `idx` if it is occluded (something saw through it); returns whether it did.
    pub fn mark_seen(&mut self, idx: usize) -> bool {
        if self.labels[idx] == OCCLUDED {
            self.labels[idx] = FREE;
            self.occluded -= 1;
            true
        } else {
            false
        }
    }

    /// Frees every occluded cell that `ray` crosses whole before distance `t_hit`; returns how
    /// many it freed.
    pub fn reveal_along(&mut self, ray: &Ray, t_hit: f32) -> u32 {
        let mut freed = 0;
        let labels = &mut self.labels;
        self.grid.traverse(ray, |c, t_exit| {
            if t_exit > t_hit {
                return false;
            }
            if labels[c] == OCCLUDED {
                labels[c] = FREE;
                freed += 1;
            }
            true
        });
        self.occluded -= freed;
        freed
    }

    /// Traces every pixel's ray against `objects` (the primitives a real camera would strike)
    /// and frees the cells each crosses before its first hit. Returns the objects struck.
    pub fn observe(&mut self, camera: &Camera, objects: &ObjectSet) -> StruckMask {
        let rects = object_rects(camera, objects);
        let mut struck = 0;
        let k = camera.intrinsics;
        for v in 0..k.height {
            for u in 0..k.width {
                let ray = camera.ray(u, v);
                let (hit, t) = first_hit(objects, &rects, u, v, &ray, None);
                if let Some(h) = hit {
                    struck |= 1 << h;
                }
                self.reveal_along(&ray, t);
            }
        }
        struck
    }
}

/// The pixel rectangle each object can appear in.
pub fn object_rects(camera: &Camera, objects: &ObjectSet) -> [PixelRect; MAX_OBJECTS] {
    let mut rects = [PixelRect::default(); MAX_OBJECTS];
    for (i, o) in objects.iter().enumerate() {
        rects[i] = camera.rect_of(&o.aabb());
    }
    rects
}

/// The first object the ray through pixel `(u, v)` strikes and the distance to it
/// (`(None, ∞)` for a miss); `exclude` is left out. `rects` come from [`object_rects`].
pub fn first_hit(
    objects: &ObjectSet,
    rects: &[PixelRect; MAX_OBJECTS],
    u: u16,
    v: u16,
    ray: &Ray,
    exclude: Option<ObjectId>,
) -> (Option<ObjectId>, f32) {
    let mut best = (None, f32::INFINITY);
    for (i, o) in objects.iter().enumerate() {
        if Some(i) == exclude || !rects[i].contains(u, v) {
            continue;
        }
        for p in o.primitives() {
            if let Some(t) = p.ray_entry(ray) {
                if t < best.1 {
                    best = (Some(i), t);
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::{Point3, Pose};
    use crate::geometry::primitive::{Primitive, Shape};

    /// The occluded count is the number of occluded labels after any sequence of the
    /// belief's changes (so no decrement of it can pass zero).
    #[test]
    fn the_occluded_count_follows_every_change() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let grid = GridSpec::new(Point3::origin(), [8, 6, 5], 0.02).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let unit = |r: &mut rand_chacha::ChaCha8Rng| (r.next_u32() % 1000) as f32 / 1000.0;
        for _ in 0..50 {
            let mut b = Belief::<240>::unseen(grid).unwrap();
            for _ in 0..200 {
                let idx = (rng.next_u32() % 240) as usize;
                let id = (rng.next_u32() % 3) as usize;
                let at = Point3::new(
                    0.16 * unit(&mut rng),
                    0.12 * unit(&mut rng),
                    0.1 * unit(&mut rng),
                );
                let o = Object::single(Primitive::new(
                    Shape::Box {
                        size: [0.01 + 0.05 * unit(&mut rng); 3],
                    },
                    Pose::translation(at.x, at.y, at.z),
                ));
                let ray = Ray::new(
                    Point3::new(0.08, -0.5, 0.4),
                    (at - Point3::new(0.08, -0.5, 0.4)).normalize(),
                );
                match rng.next_u32() % 9 {
                    0 => b.stamp(id, &o),
                    1 => b.clear(id, &o),
                    2 => b.unknown_again(id, &o),
                    3 => b.forget(id),
                    4 => {
                        b.mark_seen(idx);
                    }
                    5 => {
                        b.mark_unseen(idx);
                    }
                    6 => {
                        b.claim(idx, primitive_label(id, 0).unwrap());
                    }
                    7 => {
                        b.reveal_along(&ray, 0.6 * unit(&mut rng));
                    }
                    _ => {
                        b.unknown_behind(&ray, 0.6 * unit(&mut rng), 0.04);
                    }
                }
                let counted = b.labels().iter().filter(|&&l| l == OCCLUDED).count() as u32;
                assert_eq!(b.occluded_count(), counted);
            }
        }
        assert_eq!(primitive_label(MAX_OBJECTS, 0), None);
        assert_eq!(primitive_label(0, MAX_PARTS), None);
        assert_eq!(
            primitive_label(MAX_OBJECTS - 1, MAX_PARTS - 1).and_then(label_object),
            Some(MAX_OBJECTS - 1)
        );
    }

    #[test]
    fn a_belief_restored_from_its_labels_is_the_same_belief() {
        let grid = GridSpec::new(Point3::origin(), [10, 1, 1], 0.02).unwrap();
        let mut b = Belief::<10>::unseen(grid).unwrap();
        for idx in 0..4 {
            b.mark_seen(idx);
        }
        let cube = Object::single(Primitive::new(
            Shape::Box { size: [0.019; 3] },
            Pose::translation(0.13, 0.01, 0.01),
        ));
        b.stamp(0, &cube);
        let back = Belief::<10>::from_labels(grid, b.labels(), 1).unwrap();
        assert_eq!(back, b);
        assert_eq!(back.occluded_count(), b.occluded_count());
        // Labels that do not fit, or name an object that is not known, are refused.
        assert_eq!(
            Belief::<10>::from_labels(grid, &b.labels()[..9], 1),
            Err(LabelError::Count {
                expected: 10,
                got: 9
            })
        );
        assert_eq!(
            Belief::<10>::from_labels(grid, b.labels(), 0),
            Err(LabelError::UnknownObject { cell: 6 })
        );
        let big = GridSpec::new(Point3::origin(), [11, 1, 1], 0.02).unwrap();
        assert!(matches!(
            Belief::<10>::from_labels(big, &[FREE; 11], 0),
            Err(LabelError::Grid(_))
        ));
    }

    /// Behind an unexplained return: the free cells from the return's own to `depth` beyond
    /// it turn occluded, none in front of it, none farther, and no object's cell.
    #[test]
    fn what_lies_just_behind_an_unknown_surface_is_unseen() {
        let grid = GridSpec::new(Point3::origin(), [10, 1, 1], 0.02).unwrap();
        let mut b = Belief::<10>::unseen(grid).unwrap();
        for idx in 0..grid.cells() {
            b.mark_seen(idx);
        }
        let cube = Object::single(Primitive::new(
            Shape::Box { size: [0.019; 3] },
            Pose::translation(0.13, 0.01, 0.01),
        ));
        b.stamp(0, &cube);
        assert_eq!(label_object(b.label(6)), Some(0));
        // Along x through the row's centres; the return at 0.09 m (cell 4), 0.05 m deep.
        let ray = Ray::new(
            Point3::new(0.0, 0.01, 0.01),
            crate::geometry::math::Vec3::x(),
        );
        let marked = b.unknown_behind(&ray, 0.09, 0.05);
        let labels: [u8; 10] = core::array::from_fn(|i| b.label(i));
        // Cells 4 to 7 begin before 0.14 m; cell 6 is the cube's.
        assert_eq!(marked, 3, "{labels:?}");
        for (i, &l) in labels.iter().enumerate() {
            let expect = match i {
                4 | 5 | 7 => OCCLUDED,
                6 => primitive_label(0, 0).unwrap(),
                _ => FREE,
            };
            assert_eq!(l, expect, "cell {i}: {labels:?}");
        }
        assert_eq!(b.occluded_count(), 3);
    }

    /// Forgetting an object makes its cells unseen again and renumbers the ones after it.
    #[test]
    fn forgetting_an_object_renumbers_the_rest() {
        let grid = GridSpec::new(Point3::origin(), [10, 10, 5], 0.02).unwrap();
        let mut b = Belief::<500>::unseen(grid).unwrap();
        for idx in 0..grid.cells() {
            b.mark_seen(idx);
        }
        let cube = |x: f32| {
            Object::single(Primitive::new(
                Shape::Box { size: [0.04; 3] },
                Pose::translation(x, 0.1, 0.03),
            ))
        };
        let mut set = ObjectSet::new();
        for x in [0.04, 0.1, 0.16] {
            let id = set.push(cube(x)).unwrap();
            b.stamp(id, set.get(id));
        }
        let count = |b: &Belief<500>, o: ObjectId| {
            b.labels()
                .iter()
                .filter(|&&l| label_object(l) == Some(o))
                .count()
        };
        let (c0, c2) = (count(&b, 0), count(&b, 2));
        assert!(c0 > 0 && b.occluded_count() == 0);
        set.remove(0);
        b.forget(0);
        assert_eq!(b.occluded_count() as usize, c0);
        assert_eq!(count(&b, 1), c2);
        assert_eq!(count(&b, 2), 0);
        let occluded = b.labels().iter().filter(|&&l| l == OCCLUDED).count();
        assert_eq!(occluded as u32, b.occluded_count());
    }
}
