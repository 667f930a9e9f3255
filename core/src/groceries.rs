//! The put-away-groceries task (3.8): every grocery onto its own shelf of a cabinet, the
//! counter table seen whole, and the shelves left easy to look into.
//!
//! Three food types, told apart by their primitive as 3.8 pairs them: fruits are spheres,
//! food boxes boxes, food cans cylinders. Each has one shelf, a flat rectangular supporting
//! surface ([`Support`]) at its own height; the same footprint convolution that finds places
//! on the table finds them on each shelf (the planner's [`crate::planner::PlannerConfig::supports`]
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
//!   hidden. The planner scores R_visibility(x̃′) − R_visibility(x̃): the change an action
//!   makes (the thesis defines the reward by x̃′ and x̃). The constant R_visibility(x̃) is the
//!   same for every action of one choice, so the greedy choice is Eq. 3.20's;
//!   [`Groceries::reward_of`] gives Eq. 3.20's value itself.
//!
//! Task complete: R_shelf = |O_scene| (every known grocery wholly on its shelf) and fewer than
//! V_max_unknown occluded voxels — of the ones a camera can ever see: the cells no ray reaches
//! even in the empty scene (just under each board, at the back) are left out.

use crate::belief::{label_object, Belief};
use crate::grid::GridSpec;
use crate::object::{Object, ObjectId, ObjectSet};
use crate::primitive::Shape;
use crate::support::Support;
use crate::task::{Prediction, Task};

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

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Food::Fruit => "fruit",
            Food::Box => "food box",
            Food::Can => "food can",
        }
    }

    /// Index in [`Food::ALL`].
    pub fn index(self) -> usize {
        match self {
            Food::Fruit => 0,
            Food::Box => 1,
            Food::Can => 2,
        }
    }
}

/// The food type of an object: that of its first primitive; `None` for a fixture.
pub fn food_of(o: &Object) -> Option<Food> {
    if o.is_fixed() || o.part_count() == 0 {
        return None;
    }
    Some(match o.primitive(0).shape {
        Shape::Sphere { .. } => Food::Fruit,
        Shape::Box { .. } => Food::Box,
        Shape::Cylinder { .. } => Food::Can,
    })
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

impl Groceries {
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

    /// Whether every known grocery is wholly on its shelf (R_shelf = |O_scene|).
    pub fn all_put_away(&self, objects: &ObjectSet) -> bool {
        objects
            .iter()
            .filter(|o| food_of(o).is_some())
            .all(|o| self.on_correct_shelf(o) >= 1.0 - 1e-4)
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
                let mut n = 0;
                for k in s.k0 as usize..s.k1 as usize {
                    for i in s.i0 as usize..s.i1 as usize {
                        n += row_hidden(s, |j| view(i, j, k));
                    }
                }
                n
            })
            .sum::<u32>() as f32)
    }

    /// R_visibility(x̃′) − R_visibility(x̃) for the prediction: only the rows of cells that
    /// held the moved object or will hold it change, and only those are traced.
    pub fn visibility_change<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        let g = &self.grid;
        let from = g.cell_range(&p.objects.get(p.moved).aabb());
        let to = g.cell_range(&p.moved_to.aabb());
        let moved = p.moved;
        let before = |i: usize, j: usize, k: usize| label_object(p.belief.label(g.index(i, j, k)));
        let after = |i: usize, j: usize, k: usize| {
            let in_new = (to[0].0..to[0].1).contains(&i)
                && (to[1].0..to[1].1).contains(&j)
                && (to[2].0..to[2].1).contains(&k)
                && p.moved_to.contains(&g.center(i, j, k));
            if in_new {
                return Some(moved);
            }
            before(i, j, k).filter(|&o| o != moved)
        };
        let mut change = 0i64;
        for s in &self.shelves {
            let rows = |r: &[(usize, usize); 3]| {
                (
                    (r[0].0.max(s.i0 as usize), r[0].1.min(s.i1 as usize)),
                    (r[2].0.max(s.k0 as usize), r[2].1.min(s.k1 as usize)),
                    r[1].0 < s.j1 as usize && r[1].1 > s.j0 as usize,
                )
            };
            let (fi, fk, f_in) = rows(&from);
            let (ti, tk, t_in) = rows(&to);
            for k in s.k0 as usize..s.k1 as usize {
                for i in s.i0 as usize..s.i1 as usize {
                    let hit_from = f_in && (fi.0..fi.1).contains(&i) && (fk.0..fk.1).contains(&k);
                    let hit_to = t_in && (ti.0..ti.1).contains(&i) && (tk.0..tk.1).contains(&k);
                    if !(hit_from || hit_to) {
                        continue;
                    }
                    let b = row_hidden(s, |j| before(i, j, k)) as i64;
                    let a = row_hidden(s, |j| after(i, j, k)) as i64;
                    change -= a - b;
                }
            }
        }
        change as f32
    }

    /// Eq. 3.20's value itself for a prediction, R_visibility(x̃′) traced whole (see the
    /// module notes: the planner's [`Task::reward`] differs from it by β·R_visibility(x̃)).
    pub fn reward_of<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        self.reward(p) + self.beta * self.visibility(p.belief)
    }

    fn shelf_reward_after<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        (0..p.objects.len())
            .map(|i| self.on_correct_shelf(p.object_after(i)))
            .sum()
    }
}

/// The cells of one row of shelf `s` (`owner(j)`: the object in its cell j) the fresh view
/// cannot see: after the first cell holding an object (front to back, +y), every cell not of
/// that object.
fn row_hidden(s: &Support, owner: impl Fn(usize) -> Option<ObjectId>) -> u32 {
    let mut first: Option<ObjectId> = None;
    let mut hidden = 0;
    for j in s.j0 as usize..s.j1 as usize {
        let o = owner(j);
        match first {
            None => first = o,
            Some(f) => {
                if o != Some(f) {
                    hidden += 1;
                }
            }
        }
    }
    hidden
}

impl Task for Groceries {
    /// R_shelf + α·C_table + β·(R_visibility(x̃′) − R_visibility(x̃)): Eq. 3.20 less the
    /// constant β·R_visibility(x̃) (module notes).
    fn reward<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        let mut r = self.shelf_reward_after(p) - self.alpha * p.occluded_after() as f32;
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
