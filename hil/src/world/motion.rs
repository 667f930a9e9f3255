//! The arm in the simulated world: plans each chosen pick-and-place with core's motion planner
//! and executes it by sampling its trajectory at the drive cycle, checking every sample against
//! the true objects.

use anyhow::Context;
use std::time::Instant;

use gpmp_core::belief::{label_object, Belief, FREE, OCCLUDED};
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::Point3;
use gpmp_core::geometry::object::{ObjectId, ObjectSet};
use gpmp_core::motion::collision::{capsules, Capsule, MAX_CAPSULES};
use gpmp_core::motion::kinematics::MAX_JOINTS;
use gpmp_core::motion::pickplace::{ArmSetup, PickPlacePlan, PlanScratch};
use gpmp_core::motion::rrt::Q;
use gpmp_core::motion::trajectory::parameterise;
use gpmp_core::plan::select::Action;

use gpmp_core::capacity::CELLS;

/// Nodes per search tree.
pub const TREE: usize = 4096;
/// Drive cycle (s).
pub const DT: f32 = 0.004;
/// Actions tried, best first, before a step gives up.
pub const MAX_TRIES: usize = 60;

/// What the belief held in the cells of `object` (a true one) that `capsule` overlaps: how
/// many were free, unseen, or some known object's.
fn belief_there(
    belief: &Belief<CELLS>,
    capsule: &Capsule,
    object: &gpmp_core::geometry::object::Object,
) -> String {
    let g = belief.grid();
    let reach = capsule.radius + g.voxel() * 0.5 * 3f32.sqrt();
    let mut bounds = object.aabb();
    for a in 0..3 {
        bounds.min[a] = bounds.min[a].max(capsule.a[a].min(capsule.b[a]) - reach);
        bounds.max[a] = bounds.max[a].min(capsule.a[a].max(capsule.b[a]) + reach);
    }
    let (mut free, mut unseen) = (0, 0);
    let mut known: Vec<(ObjectId, usize)> = Vec::new();
    let [(x0, x1), (y0, y1), (z0, z1)] = g.cell_range(&bounds);
    for k in z0..z1 {
        for j in y0..y1 {
            for i in x0..x1 {
                let c = g.center(i, j, k);
                if capsule.axis_distance(&c) > reach || !object.contains(&c) {
                    continue;
                }
                let label = belief.label(g.index(i, j, k));
                match (label, label_object(label)) {
                    (FREE, _) => free += 1,
                    (OCCLUDED, _) | (_, None) => unseen += 1,
                    (_, Some(o)) => match known.iter_mut().find(|(k, _)| *k == o) {
                        Some((_, n)) => *n += 1,
                        None => known.push((o, 1)),
                    },
                }
            }
        }
    }
    let known: Vec<String> = known
        .iter()
        .map(|(o, n)| format!("{n} of known object {o}"))
        .collect();
    format!(
        "the belief there: {free} free, {unseen} unseen cells{}{}",
        if known.is_empty() { "" } else { ", " },
        known.join(", ")
    )
}

/// The arm, its planner's trees and a trajectory buffer.
pub struct ArmRig {
    /// The arm.
    pub arm: ArmSetup,
    scratch: Box<PlanScratch<CELLS, TREE>>,
    samples: Vec<Q>,
}

/// What executing one pick-and-place did.
#[derive(Clone, Debug, Default)]
pub struct Executed {
    /// Time to plan it, including the actions tried before (ms).
    pub plan_ms: f64,
    /// Actions tried until one could be planned.
    pub tried: usize,
    /// Joint-space length of the path (rad).
    pub path_rad: f32,
    /// Duration of the trajectory (s).
    pub duration_s: f32,
    /// Trajectory samples in which the arm or the carried object met a true object.
    pub collisions: usize,
    /// The first such contact: which segment, which body, which object.
    pub first_contact: Option<String>,
    /// Actions refused before the one planned: the object not graspable (by the stage its best
    /// candidate failed at: pre-grasp pose, grasp pose, approach, lift, path from home), or no
    /// way to put it down at the placement.
    pub not_graspable: [usize; 5],
    /// See `not_graspable`.
    pub no_placement: usize,
    /// Where the objects found not graspable stood (their origins in the belief planned on).
    pub ungraspable: Vec<Point3>,
}

impl ArmRig {
    /// The rig for an arm.
    pub fn new(arm: ArmSetup) -> Self {
        Self {
            arm,
            scratch: Box::new(PlanScratch::new()),
            samples: vec![[0.0; MAX_JOINTS]; 200_000],
        }
    }

    /// Plans the first action of `ranked` (best first) that can be carried out (the
    /// adapter's [`gpmp_core::motion::first_feasible::plan_first`]); an object found not graspable (3.5)
    /// loses all its actions this step. `None`: none could.
    pub fn plan_first(
        &mut self,
        belief: &Belief<CELLS>,
        known: &ObjectSet,
        ranked: &[Action],
        rng: &mut impl rand::RngCore,
    ) -> (Option<(Action, PickPlacePlan)>, Executed) {
        let t0 = Instant::now();
        let (found, t) = gpmp_core::motion::first_feasible::plan_first(
            &self.arm,
            belief,
            known,
            ranked,
            MAX_TRIES,
            rng,
            &mut self.scratch,
        );
        let ex = Executed {
            plan_ms: t0.elapsed().as_secs_f64() * 1e3,
            tried: t.tried,
            not_graspable: t.not_graspable,
            no_placement: t.no_placement,
            ungraspable: t
                .ungraspable
                .iter()
                .map(|&k| Point3::from(known.get(k).pose.translation.vector))
                .collect(),
            ..Executed::default()
        };
        (found, ex)
    }

    /// Samples the plan's trajectory and checks each sample against the true objects: the arm
    /// against all but the one it handles, the object in the gripper against the others. With
    /// no true object handled (a pick of nothing, seen through the camera) the arm is checked
    /// against them all and carries nothing.
    pub fn execute(
        &mut self,
        plan: &PickPlacePlan,
        belief: &Belief<CELLS>,
        truth: &ObjectSet,
        handled: Option<ObjectId>,
        ex: &mut Executed,
    ) -> anyhow::Result<()> {
        let chain = &self.arm.chain;
        let dof = chain.dof();
        let limits = gpmp_adapter::engine::arm_plan::timing_limits(&self.arm, DT);
        // The object in the gripper and where it sits in it.
        let held = handled.map(|h| {
            let obj = truth.get(h).clone();
            let tool_from_object = plan.grasp.pose.inverse() * obj.pose;
            (obj, tool_from_object)
        });
        ex.path_rad = plan
            .waypoints
            .windows(2)
            .map(|w| {
                (0..dof)
                    .map(|i| (w[1][i] - w[0][i]).powi(2))
                    .sum::<f32>()
                    .sqrt()
            })
            .sum();
        // The jaws as the planner checked them.
        let shape = self.arm.shape.opened(plan.opening);
        // Segment by segment, to know when the object is in the gripper.
        for (s, w) in plan.waypoints.windows(2).enumerate() {
            let carrying = s >= plan.close_at && s < plan.open_at;
            let (n, t) = parameterise(w, dof, &limits, &mut self.samples)
                .with_context(|| format!("timing segment {s} of the plan"))?;
            ex.duration_s += t;
            for q in &self.samples[..n] {
                let mut caps = [Capsule {
                    a: Point3::origin(),
                    b: Point3::origin(),
                    radius: 0.0,
                }; MAX_CAPSULES];
                let nc = capsules(chain, &shape, &q[..dof], &mut caps);
                let others = || (0..truth.len()).filter(|&o| Some(o) != handled);
                let mut hit = others().find_map(|o| {
                    let prims = || truth.get(o).primitives();
                    caps[..nc]
                        .iter()
                        .position(|c| prims().any(|p| gjk_distance(c, &p) <= 0.0))
                        .map(|c| {
                            format!(
                                "capsule {c} met object {o}; {}",
                                belief_there(belief, &caps[c], truth.get(o))
                            )
                        })
                });
                if let (true, None, Some((obj, tool_from_object))) = (carrying, &hit, &held) {
                    let mut moved = obj.clone();
                    moved.pose = chain.fk(&q[..dof]) * tool_from_object;
                    hit = others().find_map(|o| {
                        truth
                            .get(o)
                            .primitives()
                            .any(|p| moved.primitives().any(|h| gjk_distance(&h, &p) <= 0.0))
                            .then(|| format!("the carried object met object {o}"))
                    });
                }
                if let Some(what) = hit {
                    ex.collisions += 1;
                    ex.first_contact.get_or_insert_with(|| {
                        format!("segment {s} of {} ({what})", plan.waypoints.len() - 1)
                    });
                }
            }
        }
        Ok(())
    }
}
