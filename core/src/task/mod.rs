//! The task abstraction of 3.2: a reward over (x̃, a, x̃′) and a task-complete test over x̃.
//!
//! The planner predicts each action's outcome as a [`Prediction`] and asks the task for its
//! reward; a new task (3.8) is a new implementation of [`Task`], with no change to the planner.

pub mod groceries;
pub mod singulation;

use crate::belief::Belief;
use crate::geometry::object::{
    object_distance, object_distance_capped, Object, ObjectId, ObjectSet, MAX_OBJECTS,
};

/// A task: what to reward and when to stop.
pub trait Task {
    /// R(x̃, a, x̃′) for the predicted outcome of one action.
    fn reward<const N: usize>(&self, p: &Prediction<'_, N>) -> f32;

    /// Whether x̃ (with its objects) completes the task.
    fn is_complete<const N: usize>(&self, belief: &Belief<N>, objects: &ObjectSet) -> bool;

    /// The distance beyond which the task does not care how far apart objects are; the
    /// planner caches distances up to it ([`Prediction::nearest_distance`]). 0: none needed.
    fn distance_horizon(&self) -> f32 {
        0.0
    }
}

/// Pairwise object distances of x̃, each capped at a horizon.
#[derive(Clone, Debug)]
pub struct DistanceTable {
    n: usize,
    cap: f32,
    d: [[f32; MAX_OBJECTS]; MAX_OBJECTS],
}

impl DistanceTable {
    /// An empty table.
    pub const fn new() -> Self {
        Self {
            n: 0,
            cap: 0.0,
            d: [[0.0; MAX_OBJECTS]; MAX_OBJECTS],
        }
    }

    /// Fills the table for `objects` with distances capped at `cap`.
    pub fn fill(&mut self, objects: &ObjectSet, cap: f32) {
        self.n = objects.len();
        self.cap = cap;
        for i in 0..self.n {
            self.d[i][i] = f32::INFINITY;
            for j in (i + 1)..self.n {
                let d = object_distance_capped(objects.get(i), objects.get(j), cap);
                self.d[i][j] = d;
                self.d[j][i] = d;
            }
        }
    }

    /// The capped distance between `i` and `j`.
    pub fn get(&self, i: ObjectId, j: ObjectId) -> f32 {
        self.d[i][j]
    }
}

impl Default for DistanceTable {
    fn default() -> Self {
        Self::new()
    }
}

/// The predicted result x̃′ of moving one object, as the planner hands it to a task.
#[derive(Clone, Copy)]
pub struct Prediction<'a, const N: usize> {
    /// x̃.
    pub belief: &'a Belief<N>,
    /// The objects of x̃.
    pub objects: &'a ObjectSet,
    /// The object picked.
    pub moved: ObjectId,
    /// That object at its placement.
    pub moved_to: &'a Object,
    /// Cells occluded in x̃ that are seen in x̃′: R_v of Eq. 3.14.
    pub revealed: u32,
    /// Capped distances from the moved object (at its placement) to every other, when the
    /// planner computed them; `None` makes [`Prediction::nearest_distance`] compute directly.
    pub(crate) moved_distances: Option<&'a [f32; MAX_OBJECTS]>,
    pub(crate) table: Option<&'a DistanceTable>,
    pub(crate) horizon: f32,
}

impl<'a, const N: usize> Prediction<'a, N> {
    /// A prediction without cached distances (distances are computed when asked).
    pub fn direct(
        belief: &'a Belief<N>,
        objects: &'a ObjectSet,
        moved: ObjectId,
        moved_to: &'a Object,
        revealed: u32,
        horizon: f32,
    ) -> Self {
        Self {
            belief,
            objects,
            moved,
            moved_to,
            revealed,
            moved_distances: None,
            table: None,
            horizon,
        }
    }

    /// Object `i` in x̃′.
    pub fn object_after(&self, i: ObjectId) -> &Object {
        if i == self.moved {
            self.moved_to
        } else {
            self.objects.get(i)
        }
    }

    /// Occluded cells left in x̃′.
    pub fn occluded_after(&self) -> u32 {
        self.belief.occluded_count() - self.revealed
    }

    /// min(min_{j ≠ i} d(O_i′, O_j′), horizon): the distance from object `i` to its nearest
    /// neighbour in x̃′ (fixtures are no neighbours), capped at the task's horizon (the horizon
    /// itself when `i` is alone).
    pub fn nearest_distance(&self, i: ObjectId) -> f32 {
        let n = self.objects.len();
        let mut m = self.horizon;
        match (self.table, self.moved_distances) {
            (Some(t), Some(md)) => {
                for j in 0..n {
                    if j == i || self.objects.get(j).is_fixed() {
                        continue;
                    }
                    let d = if i == self.moved {
                        md[j]
                    } else if j == self.moved {
                        md[i]
                    } else {
                        t.get(i, j)
                    };
                    m = m.min(d);
                }
            }
            _ => {
                for j in 0..n {
                    if j != i && !self.objects.get(j).is_fixed() {
                        let (a, b) = if i < j { (i, j) } else { (j, i) };
                        m = m.min(object_distance(self.object_after(a), self.object_after(b)));
                    }
                }
            }
        }
        m
    }
}
