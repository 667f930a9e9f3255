//! The put-away-groceries task (3.8): every grocery onto its own shelf of a cabinet, the
//! counter table seen whole, and the shelves left easy to look into.
//!
//! Three food types, told apart by their primitive as 3.8 pairs them: fruits are spheres,
//! food boxes boxes, food cans cylinders. Each has one shelf, a flat rectangular supporting
//! surface ([`Support`]) at its own height; the same footprint convolution that finds places
//! on the table finds them on each shelf (the planner's [`crate::plan::select::PlannerConfig::supports`]
//! lists the table and the shelves).
//!
//! The reward, Eq. 3.20, is R_shelf + α·C_table + β·R_visibility:
//! - R_shelf (Eq. 3.17): Σ over the known groceries of the fraction of each that is on its
//!   correct shelf — the share of its footprint (its box in x and y) over the shelf, when it
//!   rests on the shelf's surface (within half a cell); 0 elsewhere.
//! - C_table (Eq. 3.18): minus the occluded voxels of x̃′ (the sum runs over x̃′; the
//!   cabinet's own unseen cells, under its boards, are the same for every action).
//! - R_visibility (Eq. 3.19; Eq. 3.20 calls it R_family): minus the occluded voxels over the
//!   shelves of a belief x̃′_new traced afresh for a person facing the cabinet. Their rays run
//!   into it horizontally along +y, one through each row of cells of a shelf (the person
//!   looks straight in at every shelf's height); once a ray has met an object, every later
//!   cell it crosses that is not that object counts as occluded — a grocery behind another is
//!   hidden.
//!
//! The planner scores R_shelf and R_visibility by the change an action makes to them,
//! R(x̃′) − R(x̃) (the thesis defines this reward by x̃′ and x̃): only the moved grocery's
//! share and the rows of shelf cells it leaves or takes are evaluated, not every grocery and
//! row for each of thousands of actions. The constant R_shelf(x̃) + β·R_visibility(x̃) is the
//! same for every action of one choice, so the greedy choice is Eq. 3.20's;
//! [`Groceries::reward_of`] gives Eq. 3.20's value itself.
//!
//! Task complete: R_shelf = |O_scene| (every known grocery wholly on its shelf) and fewer than
//! V_max_unknown occluded voxels — of the ones a camera can ever see: the cells no ray reaches
//! even in the empty scene (just under each board, at the back) are left out.

use crate::belief::grid::GridSpec;
use crate::belief::{label_object, Belief};
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::object::{Object, ObjectId, ObjectSet, MAX_PARTS};
use crate::geometry::primitive::Shape;
use crate::geometry::ray::Ray;
use crate::plan::support::Support;
use crate::task::{Prediction, Task};

/// Most cells a shelf may be deep (its rows are read into fixed storage).
pub const MAX_ROW: usize = 64;

/// The food types of 3.8.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Food {
    /// Fruits: spheres.
    Fruit,
    /// Food boxes: boxes.
    Box,
    /// Food cans: cylinders.
    Can,
}

impl Food {
    /// All three, in shelf order of [`Groceries::shelves`].
    pub const ALL: [Food; 3] = [Food::Fruit, Food::Box, Food::Can];

    /// Index in [`Food::ALL`].
    pub fn index(self) -> usize {
        match self {
            Food::Fruit => 0,
            Food::Box => 1,
            Food::Can => 2,
        }
    }
}

/// The food type a primitive's shape stands for.
pub fn food_of_shape(shape: &Shape) -> Food {
    match shape {
        Shape::Sphere { .. } => Food::Fruit,
        Shape::Box { .. } => Food::Box,
        Shape::Cylinder { .. } => Food::Can,
    }
}

/// The food type of an object: that of its first primitive; `None` for a fixture.
pub fn food_of(o: &Object) -> Option<Food> {
    if o.is_fixed() || o.part_count() == 0 {
        return None;
    }
    Some(food_of_shape(&o.primitive(0).shape))
}

/// The cells no camera ray reaches with the `fixtures` alone: they stay unseen whatever the
/// robot does, and the task-complete test leaves them out ([`Groceries::unobservable`]).
pub fn unobservable_cells<const N: usize>(
    grid: GridSpec,
    camera: &crate::belief::camera::Camera,
    fixtures: &ObjectSet,
) -> Result<u32, crate::belief::grid::GridError> {
    Ok(Belief::<N>::init(grid, camera, fixtures)?
        .0
        .occluded_count())
}

/// The groceries task of 3.8.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Groceries {
    /// The grid the shelves are given in.
    pub grid: GridSpec,
    /// Each food type's shelf, in [`Food::ALL`] order.
    pub shelves: [Support; 3],
    /// Weight α of C_table (per voxel).
    pub alpha: f32,
    /// Weight β of R_visibility (per voxel).
    pub beta: f32,
    /// The task is complete only with fewer occluded voxels than this (of those a camera can
    /// see at all).
    pub v_max_unknown: u32,
    /// Voxels no camera ray reaches in the scene with no grocery in it (see the module notes).
    pub unobservable: u32,
}

/// Why a groceries task was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroceriesError {
    /// A shelf lies outside the task's grid.
    ShelfOutsideGrid {
        /// Its index in [`Groceries::shelves`].
        shelf: usize,
    },
    /// A shelf is deeper than [`MAX_ROW`] cells.
    ShelfTooDeep {
        /// Its index in [`Groceries::shelves`].
        shelf: usize,
    },
    /// A weight is negative or not finite.
    BadWeight,
}

impl core::fmt::Display for GroceriesError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GroceriesError::ShelfOutsideGrid { shelf } => {
                write!(f, "shelf {shelf} lies outside the grid")
            }
            GroceriesError::ShelfTooDeep { shelf } => {
                write!(f, "shelf {shelf} is deeper than {MAX_ROW} cells")
            }
            GroceriesError::BadWeight => f.write_str("α and β must be finite and not negative"),
        }
    }
}

impl core::error::Error for GroceriesError {}

impl Groceries {
    /// Checks the task can be evaluated as given: shelves inside the grid and at most
    /// [`MAX_ROW`] cells deep, weights finite and not negative.
    pub fn check(&self) -> Result<(), GroceriesError> {
        let [nx, ny, nz] = self.grid.dims();
        for (i, s) in self.shelves.iter().enumerate() {
            let inside = s.i0 < s.i1
                && s.j0 < s.j1
                && s.k0 < s.k1
                && s.i1 as usize <= nx
                && s.j1 as usize <= ny
                && s.k1 as usize <= nz;
            if !inside {
                return Err(GroceriesError::ShelfOutsideGrid { shelf: i });
            }
            if (s.j1 - s.j0) as usize > MAX_ROW {
                return Err(GroceriesError::ShelfTooDeep { shelf: i });
            }
        }
        let ok = |w: f32| w.is_finite() && w >= 0.0;
        if !(ok(self.alpha) && ok(self.beta)) {
            return Err(GroceriesError::BadWeight);
        }
        Ok(())
    }

    /// The shelf of food type `f`.
    pub fn shelf_of(&self, f: Food) -> &Support {
        &self.shelves[f.index()]
    }

    /// on_correct_shelf of Eq. 3.17: the fraction (0–1) of `o`'s footprint over its shelf,
    /// when it rests on that shelf's surface.
    pub fn on_correct_shelf(&self, o: &Object) -> f32 {
        let Some(f) = food_of(o) else { return 0.0 };
        let s = self.shelf_of(f);
        let bb = o.aabb();
        if libm::fabsf(bb.min.z - s.z(&self.grid)) > 0.5 * self.grid.voxel() {
            return 0.0;
        }
        let r = s.area(&self.grid);
        let w = (bb.max.x.min(r.max.x) - bb.min.x.max(r.min.x)).max(0.0);
        let h = (bb.max.y.min(r.max.y) - bb.min.y.max(r.min.y)).max(0.0);
        let area = (bb.max.x - bb.min.x) * (bb.max.y - bb.min.y);
        if area <= 0.0 {
            return 0.0;
        }
        (w * h / area).min(1.0)
    }

    /// R_shelf (Eq. 3.17) of a set of objects as they are.
    pub fn shelf_reward(&self, objects: &ObjectSet) -> f32 {
        objects.iter().map(|o| self.on_correct_shelf(o)).sum()
    }

    /// |O_scene|: the known groceries (fixtures are not).
    pub fn grocery_count(objects: &ObjectSet) -> usize {
        objects.iter().filter(|o| food_of(o).is_some()).count()
    }

    /// Whether `o` is a grocery wholly on its shelf.
    pub fn is_put_away(&self, o: &Object) -> bool {
        food_of(o).is_some() && self.on_correct_shelf(o) >= 1.0 - 1e-4
    }

    /// Whether every known grocery is wholly on its shelf (R_shelf = |O_scene|).
    pub fn all_put_away(&self, objects: &ObjectSet) -> bool {
        objects
            .iter()
            .filter(|o| food_of(o).is_some())
            .all(|o| self.is_put_away(o))
    }

    /// R_visibility (Eq. 3.19) of x̃ with its objects as they are: minus the shelf cells the
    /// fresh view cannot see. Cells are told by the belief's labels.
    pub fn visibility<const N: usize>(&self, belief: &Belief<N>) -> f32 {
        let view =
            |i: usize, j: usize, k: usize| label_object(belief.label(self.grid.index(i, j, k)));
        -(self
            .shelves
            .iter()
            .map(|s| {
                let (j0, depth) = (s.j0 as usize, ((s.j1 - s.j0) as usize).min(MAX_ROW));
                let mut n = 0;
                for k in s.k0 as usize..s.k1 as usize {
                    for i in s.i0 as usize..s.i1 as usize {
                        n += hidden_in_row(depth, |d| view(i, j0 + d, k));
                    }
                }
                n
            })
            .sum::<i64>() as f32)
    }

    /// R_visibility(x̃′) − R_visibility(x̃) for the prediction: only the rows of cells that
    /// held the moved object or will hold it change, and only those are traced. Where the
    /// moved object will be in a row is found by casting the row's line through it (a cell is
    /// its when the cell's centre lies inside, as [`Belief::stamp`] has it).
    pub fn visibility_change<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        let g = &self.grid;
        let (o, v) = (g.origin(), g.voxel());
        let from = g.cell_range(&p.objects.get(p.moved).aabb());
        let to = g.cell_range(&p.moved_to.aabb());
        let moved = p.moved;
        let parts: heapless::Vec<crate::geometry::primitive::Primitive, MAX_PARTS> =
            p.moved_to.primitives().collect();
        let mut change = 0i64;
        for s in &self.shelves {
            let (j0, j1) = (s.j0 as usize, s.j1 as usize);
            // The rows (i, k) of the shelf a cell range meets.
            let clip = |r: &[(usize, usize); 3]| {
                let i = (r[0].0.max(s.i0 as usize), r[0].1.min(s.i1 as usize));
                let k = (r[2].0.max(s.k0 as usize), r[2].1.min(s.k1 as usize));
                (r[1].0 < j1 && r[1].1 > j0 && i.0 < i.1 && k.0 < k.1).then_some((i, k))
            };
            let (f, t) = (clip(&from), clip(&to));
            let inside = |r: Option<((usize, usize), (usize, usize))>, i: usize, k: usize| {
                r.is_some_and(|(ri, rk)| (ri.0..ri.1).contains(&i) && (rk.0..rk.1).contains(&k))
            };
            let rows = [f, t];
            let (i_lo, i_hi) = rows
                .iter()
                .flatten()
                .fold((usize::MAX, 0), |(a, b), r| (a.min(r.0 .0), b.max(r.0 .1)));
            let (k_lo, k_hi) = rows
                .iter()
                .flatten()
                .fold((usize::MAX, 0), |(a, b), r| (a.min(r.1 .0), b.max(r.1 .1)));
            for k in k_lo..k_hi {
                for i in i_lo..i_hi {
                    let (in_f, in_t) = (inside(f, i, k), inside(t, i, k));
                    if !(in_f || in_t) {
                        continue;
                    }
                    let mut row: [Option<ObjectId>; MAX_ROW] = [None; MAX_ROW];
                    let depth = (j1 - j0).min(MAX_ROW);
                    for (d, cell) in row.iter_mut().enumerate().take(depth) {
                        *cell = label_object(p.belief.label(g.index(i, j0 + d, k)));
                    }
                    // The moved object's cells in this row after the action: where the row's
                    // line is inside it (one interval per part).
                    let mut spans = [(0.0f32, -1.0f32); MAX_PARTS];
                    if in_t {
                        let line = Ray {
                            origin: Point3::new(
                                o.x + (i as f32 + 0.5) * v,
                                o.y,
                                o.z + (k as f32 + 0.5) * v,
                            ),
                            dir: Vec3::y(),
                        };
                        for (span, part) in spans.iter_mut().zip(&parts) {
                            if let Some(sp) = part.ray_interval(&line) {
                                *span = sp;
                            }
                        }
                    }
                    let new_here = |d: usize| {
                        let y = ((j0 + d) as f32 + 0.5) * v;
                        spans.iter().any(|&(a, b)| a <= y && y <= b)
                    };
                    change -= row_change(&row[..depth], moved, in_f, new_here);
                }
            }
        }
        change as f32
    }

    /// Eq. 3.20's value itself for a prediction (see the module notes: the planner's
    /// [`Task::reward`] differs from it by R_shelf(x̃) + β·R_visibility(x̃)).
    pub fn reward_of<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        self.reward(p) + self.shelf_reward(p.objects) + self.beta * self.visibility(p.belief)
    }
}

/// The cells of a row of `n` (`owner(d)`: the object in its cell d, front to back) the fresh
/// view cannot see: after the first cell holding an object, every cell not of that object. (A
/// shelf deeper than [`MAX_ROW`] is refused by [`Groceries::check`]; its rows are read only
/// that far.)
fn hidden_in_row(n: usize, owner: impl Fn(usize) -> Option<ObjectId>) -> i64 {
    let mut first: Option<ObjectId> = None;
    let mut hidden = 0i64;
    for d in 0..n {
        let c = owner(d);
        match first {
            None => first = c,
            Some(f) => hidden += i64::from(c != Some(f)),
        }
    }
    hidden
}

/// How many more cells of one shelf row (`row[d]`: the object in its cell d, front to back)
/// the fresh view cannot see once object `moved` leaves the cells it held (`held`: whether it
/// held any here) and takes those where `new_here` holds.
fn row_change(
    row: &[Option<ObjectId>],
    moved: ObjectId,
    held: bool,
    new_here: impl Fn(usize) -> bool,
) -> i64 {
    let n = row.len();
    if !held {
        // The usual case, a grocery put down where it was not: its new cells are free ones (a
        // place is free), one run. In front of the row's first object they make it the row's
        // first and hide all behind them; behind it they were hidden and stay so.
        let Some(ja) = (0..n).find(|&d| new_here(d)) else {
            return 0;
        };
        let jb = (ja..n).find(|&d| !new_here(d)).unwrap_or(n);
        // (An object of parts may make more than one run, or a perceived one meet a cell of
        // another: then the row is traced in full below.)
        if row[ja..jb].iter().all(|c| c.is_none()) && !(jb..n).any(&new_here) {
            if row[..ja].iter().any(|c| c.is_some()) {
                return 0;
            }
            let before = match (jb..n).find(|&d| row[d].is_some()) {
                Some(f) => row[f..].iter().filter(|&&c| c != row[f]).count() as i64,
                None => 0,
            };
            return (n - jb) as i64 - before;
        }
    }
    row_change_traced(row, moved, new_here)
}

/// [`row_change`] the straightforward way: the row traced whole before and after.
fn row_change_traced(
    row: &[Option<ObjectId>],
    moved: ObjectId,
    new_here: impl Fn(usize) -> bool,
) -> i64 {
    let after = |d: usize| {
        if new_here(d) {
            Some(moved)
        } else {
            row[d].filter(|&x| x != moved)
        }
    };
    hidden_in_row(row.len(), after) - hidden_in_row(row.len(), |d| row[d])
}

impl Task for Groceries {
    /// (R_shelf(x̃′) − R_shelf(x̃)) + α·C_table + β·(R_visibility(x̃′) − R_visibility(x̃)):
    /// Eq. 3.20 less the constant R_shelf(x̃) + β·R_visibility(x̃) (module notes).
    fn reward<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        let shelf =
            self.on_correct_shelf(p.moved_to) - self.on_correct_shelf(p.objects.get(p.moved));
        let mut r = shelf - self.alpha * p.occluded_after() as f32;
        if self.beta != 0.0 {
            r += self.beta * self.visibility_change(p);
        }
        r
    }

    fn is_complete<const N: usize>(&self, belief: &Belief<N>, objects: &ObjectSet) -> bool {
        self.all_put_away(objects)
            && belief.occluded_count() < self.v_max_unknown.saturating_add(self.unobservable)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::{RngCore, SeedableRng};

    /// The shortcut of [`row_change`] gives what tracing the row whole gives, on random rows:
    /// runs of objects, gaps, the moved object in the row or not, its new cells anywhere
    /// (free or not, one run or two).
    #[test]
    fn the_row_shortcut_equals_tracing_the_row() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut shortcut = 0;
        for _ in 0..20_000 {
            let n = 1 + (rng.next_u32() % 20) as usize;
            let mut row: heapless::Vec<Option<ObjectId>, 32> = heapless::Vec::new();
            while row.len() < n {
                let run = 1 + (rng.next_u32() % 4) as usize;
                let c = match rng.next_u32() % 4 {
                    0 | 1 => None,
                    k => Some(k as usize),
                };
                for _ in 0..run.min(n - row.len()) {
                    // Bounded by n - row.len() just above: the row never outgrows its n cells.
                    let _ = row.push(c);
                }
            }
            let moved = 2 + (rng.next_u32() % 2) as usize;
            let held = row.contains(&Some(moved));
            let (a, b) = (
                (rng.next_u32() as usize) % (n + 1),
                (rng.next_u32() as usize) % (n + 1),
            );
            let (ja, jb) = (a.min(b), a.max(b));
            let second = (rng.next_u32() % 5 == 0).then(|| (rng.next_u32() as usize) % n);
            let new_here = |d: usize| (ja..jb).contains(&d) || second == Some(d);
            let fast = row_change(&row, moved, held, new_here);
            let slow = row_change_traced(&row, moved, new_here);
            assert_eq!(
                fast, slow,
                "row {row:?} moved {moved} new {ja}..{jb} + {second:?}"
            );
            if !held && row[..ja.min(n)].iter().all(|c| c.is_none()) && ja < jb {
                shortcut += 1;
            }
        }
        assert!(shortcut > 1000, "the shortcut was taken {shortcut} times");
    }
}
