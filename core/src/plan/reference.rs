//! The straightforward prediction the fast planner is tested against: copy x̃, apply the
//! action, re-trace every camera ray, count what is left occluded, and compute every distance
//! afresh. Slow by design (the thesis's Table 4.2 spent minutes per action this way).

use crate::belief::camera::Camera;
use crate::belief::Belief;
use crate::geometry::object::{ObjectId, ObjectSet};
use crate::plan::select::{evaluate_actions, Action, PlanError, PlannerConfig, Scratch};
use crate::task::{Prediction, Task};

/// x̃′ of an action by brute force: the object lifted out (its cells freed), put down at its
/// placement, and every ray of the camera traced again through the moved scene.
pub fn predict<const N: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    action: &Action,
) -> (Belief<N>, ObjectSet) {
    let mut next = belief.clone();
    let mut after = objects.clone();
    let k: ObjectId = action.object;
    next.clear(k, objects.get(k));
    let target = action.target(objects);
    *after.get_mut(k) = target.clone();
    next.stamp(k, &target);
    next.observe(camera, &after);
    (next, after)
}

/// The reward of one action computed the straightforward way.
pub fn reward<T: Task, const N: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    task: &T,
    action: &Action,
) -> (f32, u32) {
    let (next, after) = predict(belief, objects, camera, action);
    let revealed = belief.occluded_count() - next.occluded_count();
    let p = Prediction::direct(
        belief,
        objects,
        action.object,
        after.get(action.object),
        revealed,
        task.distance_horizon(),
    );
    (task.reward(&p), revealed)
}

/// Whether x̃ is closed: re-tracing every ray against its objects frees nothing more.
pub fn is_closed<const N: usize>(belief: &Belief<N>, objects: &ObjectSet, camera: &Camera) -> bool {
    let mut b = belief.clone();
    b.observe(camera, objects);
    b.occluded_count() == belief.occluded_count()
}

/// The greedy choice made with reference rewards: every action the planner enumerates (the
/// placements are the same; only the scoring differs), scored by [`reward`]. Returns
/// (action, reward, revealed) of the first maximum.
pub fn select_greedy<T: Task, const N: usize, const R: usize, const E: usize>(
    belief: &Belief<N>,
    objects: &ObjectSet,
    camera: &Camera,
    task: &T,
    cfg: &PlannerConfig,
    s: &mut Scratch<N, R, E>,
) -> Result<Option<(Action, f32, u32)>, PlanError> {
    let mut best: Option<(Action, f32, u32)> = None;
    evaluate_actions(belief, objects, camera, task, cfg, s, |a| {
        let (r, v) = reward(belief, objects, camera, task, &a.action);
        if best.as_ref().is_none_or(|b| r > b.1) {
            best = Some((a.action, r, v));
        }
    })?;
    Ok(best)
}
