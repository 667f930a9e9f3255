//! From a ranked list of actions to the first one the arm can carry out (3.5): each is
//! planned in turn as a whole pick-and-place; an object found not graspable loses all its
//! remaining actions, so ranking and motion planning together cost one motion plan per
//! object that cannot be taken rather than one per action.

use crate::belief::Belief;
use crate::geometry::object::{ObjectId, ObjectSet, MAX_OBJECTS};
use crate::motion::pickplace::{
    plan_pick_place, ArmSetup, PickPlaceError, PickPlacePlan, PlanScratch,
};
use crate::plan::select::Action;

/// What looking for a feasible action found.
#[derive(Clone, Debug, Default)]
pub struct Tries {
    /// Actions tried until one could be planned.
    pub tried: usize,
    /// Refusals by the stage the object's best candidate failed at (pre-grasp pose, grasp
    /// pose, approach, lift, path from home).
    pub not_graspable: [usize; 5],
    /// Actions with no way to put the object down at the placement.
    pub no_placement: usize,
    /// The objects found not graspable, in the order they were found.
    pub ungraspable: heapless::Vec<ObjectId, MAX_OBJECTS>,
}

/// Plans the first of `ranked` (best first, at most `max_tries` tried) the arm can carry out;
/// an object found not graspable loses all its actions, and an action of an object `known`
/// does not hold is skipped. `None`: none could.
pub fn plan_first<const N: usize, const M: usize>(
    arm: &ArmSetup,
    belief: &Belief<N>,
    known: &ObjectSet,
    ranked: &[Action],
    max_tries: usize,
    rng: &mut impl rand_core::RngCore,
    scratch: &mut PlanScratch<N, M>,
) -> (Option<(Action, PickPlacePlan)>, Tries) {
    let mut ungraspable = [false; MAX_OBJECTS];
    let mut t = Tries::default();
    for a in ranked {
        if t.tried >= max_tries {
            break;
        }
        if a.object >= known.len() || ungraspable[a.object] {
            continue;
        }
        t.tried += 1;
        match plan_pick_place(arm, belief, known, a.object, &a.translation, rng, scratch) {
            Ok(p) => return (Some((*a, p)), t),
            Err(e @ (PickPlaceError::NoGrasp | PickPlaceError::NotGraspable(_))) => {
                ungraspable[a.object] = true;
                // Each object is marked once, and a set holds at most MAX_OBJECTS.
                let _ = t.ungraspable.push(a.object);
                if let PickPlaceError::NotGraspable(stage) = e {
                    t.not_graspable[(stage as usize).min(4)] += 1;
                }
            }
            Err(_) => t.no_placement += 1,
        }
    }
    (None, t)
}
