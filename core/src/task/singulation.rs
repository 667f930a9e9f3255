//! The singulation task (3.7): separate every object from every other by at least e_s, and
//! see the scene well enough to trust it.

use crate::belief::Belief;
use crate::geometry::object::{object_distance, ObjectSet};
use crate::task::{Prediction, Task};

/// Parameters of 3.7 (the study of 4.2 uses β = 1, V_max_unknown = 5, e_s = 0.05 m).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Singulation {
    /// Singulation distance e_s (m).
    pub e_s: f32,
    /// Weight β of the revealed volume (per voxel).
    pub beta: f32,
    /// The task is complete only with fewer occluded voxels than this.
    pub v_max_unknown: u32,
}

impl Default for Singulation {
    fn default() -> Self {
        Self {
            e_s: 0.05,
            beta: 1.0,
            v_max_unknown: 5,
        }
    }
}

impl Singulation {
    /// d_eff of Eq. 3.15 in x̃′: Σ_i min(min_{j≠i} d(O_i, O_j), e_s).
    pub fn effective_distance<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        (0..p.objects.len())
            .filter(|&i| !p.objects.get(i).is_fixed())
            .map(|i| p.nearest_distance(i))
            .sum()
    }

    /// d_eff of Eq. 3.15 for a set of objects as they are.
    pub fn effective_distance_of(&self, objects: &ObjectSet) -> f32 {
        let n = objects.len();
        let movable = |i: &usize| !objects.get(*i).is_fixed();
        (0..n)
            .filter(movable)
            .map(|i| {
                (0..n)
                    .filter(|&j| j != i && movable(&j))
                    .map(|j| {
                        let (a, b) = if i < j { (i, j) } else { (j, i) };
                        object_distance(objects.get(a), objects.get(b))
                    })
                    .fold(self.e_s, f32::min)
            })
            .sum()
    }

    /// Whether every object is at least e_s from every other (d_eff = e_s·|O|); fixtures are
    /// not objects to singulate.
    pub fn singulated(&self, objects: &ObjectSet) -> bool {
        let n = objects.len();
        let movable = |i: usize| !objects.get(i).is_fixed();
        (0..n).filter(|&i| movable(i)).all(|i| {
            ((i + 1)..n)
                .filter(|&j| movable(j))
                .all(|j| object_distance(objects.get(i), objects.get(j)) >= self.e_s)
        })
    }
}

impl Task for Singulation {
    /// R = d_eff + β·R_v (Eq. 3.16), R_v counted in voxels as Eq. 3.14 sums indicators.
    fn reward<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        self.effective_distance(p) + self.beta * p.revealed as f32
    }

    fn is_complete<const N: usize>(&self, belief: &Belief<N>, objects: &ObjectSet) -> bool {
        belief.occluded_count() < self.v_max_unknown && self.singulated(objects)
    }

    fn distance_horizon(&self) -> f32 {
        self.e_s
    }
}
