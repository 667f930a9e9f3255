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
    /// Trajectory samples in which the open jaws met the true object they went for, or had
    /// let go of (its fit narrower than it, or off it by more than the jaws' clearance):
    /// apart from `collisions`, which are contacts with the objects the arm does not handle.
    pub jaw_contacts: usize,
    /// The first of them, as `first_contact`.
    pub first_jaw_contact: Option<String>,
    /// Actions refused before the one planned: the object not graspable (by the stage its best
    /// candidate failed at: pre-grasp pose, grasp pose, approach, lift, path from home), or no
    /// way to put it down at the placement.
    pub not_graspable: [usize; 5],
    /// See `not_graspable`.
    pub no_placement: usize,
    /// Where the objects found not graspable stood (their origins in the belief planned on).
    pub ungraspable: Vec<Point3>,
    /// The width across the jaws the grasp was planned for, and the true object's width
    /// between them where they closed (what the gripper reports; 0 with nothing between
    /// them) (m).
    pub jaws: Option<[f32; 2]>,
    /// The jaws' closing axis in the world where they closed (unit; zero if they did not).
    pub jaw_axis: gpmp_core::geometry::math::Vec3,
    /// How far the closing jaws slid the true object to centre it between them (m, world).
    pub slid: gpmp_core::geometry::math::Vec3,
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
    /// against all but the one it handles, the object in the gripper against the others
    /// (`ex.collisions`); and while the jaws are open, the arm against the object it goes for
    /// where it stands, and after the release where it was put (`ex.jaw_contacts`). With no
    /// true object handled (a pick of nothing, seen through the camera) the arm carries
    /// nothing. Where the jaws close, the width of the true object between them is recorded in
    /// `ex.jaws`, and the object slides across them until it is centred (`ex.slid`).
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
        // The object in the gripper and where it sits in it: centred between the jaws.
        let grasp_tool = plan
            .waypoints
            .get(plan.close_at)
            .map_or(plan.grasp.pose, |q| chain.fk(&q[..dof]));
        let held = handled.map(|h| {
            let obj = crate::world::physics::centred_between_jaws(truth, h, &grasp_tool);
            ex.slid = obj.pose.translation.vector - truth.get(h).pose.translation.vector;
            let tool_from_object = grasp_tool.inverse() * obj.pose;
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
        if plan.waypoints.get(plan.close_at).is_some() {
            let measured = crate::world::physics::between_jaws(truth, &grasp_tool, plan.opening)
                .filter(|&(o, _)| Some(o) == handled)
                .map_or(0.0, |(_, w)| w);
            ex.jaws = Some([plan.grasp.width, measured]);
            ex.jaw_axis = grasp_tool.rotation * gpmp_core::geometry::math::Vec3::y();
        }
        // The handled object after the release: where the jaws let it go, come to rest on the
        // table again as the world puts it down (`World::execute_gripped`): the jaws' slide
        // counts across the table only, what their centring lifted drops back.
        let released = held.as_ref().and_then(|(obj, tool_from_object)| {
            let q = plan.waypoints.get(plan.open_at)?;
            let mut o = obj.clone();
            o.pose = chain.fk(&q[..dof]) * tool_from_object;
            o.pose.translation.vector.z -= ex.slid.z;
            Some(o)
        });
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
                let arm_meets = |o: &gpmp_core::geometry::object::Object| {
                    caps[..nc]
                        .iter()
                        .position(|c| o.primitives().any(|p| gjk_distance(c, &p) <= 0.0))
                };
                let mut hit = others().find_map(|o| {
                    arm_meets(truth.get(o)).map(|c| {
                        format!(
                            "capsule {c} met object {o}; {}",
                            belief_there(belief, &caps[c], truth.get(o))
                        )
                    })
                });
                // The open jaws and the object they go for, or have let go of.
                let own = match (s < plan.close_at, s >= plan.open_at, handled) {
                    (true, _, Some(h)) => Some((h, truth.get(h))),
                    (_, true, Some(h)) => released.as_ref().map(|o| (h, o)),
                    _ => None,
                };
                let jaws = own.and_then(|(h, o)| {
                    arm_meets(o).map(|c| {
                        format!(
                            "capsule {c} met object {h} with the jaws open; {}",
                            belief_there(belief, &caps[c], o)
                        )
                    })
                });
                if let Some(what) = jaws {
                    ex.jaw_contacts += 1;
                    ex.first_jaw_contact.get_or_insert_with(|| {
                        format!("segment {s} of {} ({what})", plan.waypoints.len() - 1)
                    });
                }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sim::World;
    use crate::world::tabletop::{random_scene, Size};
    use gpmp_core::geometry::math::Vec3;
    use gpmp_core::geometry::object::Object;
    use gpmp_core::geometry::primitive::{Primitive, Shape};
    use rand::SeedableRng;

    /// The first pick-and-place the arm can plan on the study's first large N = 4 scene seen
    /// from the true objects: each object moved 0.25 m along the table, in turn.
    fn first_plan() -> (ArmRig, World<'static>, Action, PickPlacePlan) {
        let scene = Box::leak(Box::new(random_scene(Size::Large, 4, 0, 1).unwrap()));
        let world = World::new(scene).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let arm = gpmp_core::scenes::tabletop::arm_for(&scene.grid, &mut rng).unwrap();
        let mut rig = ArmRig::new(arm);
        let ranked: Vec<Action> = (0..world.known.len())
            .flat_map(|object| {
                [Vec3::x(), -Vec3::x(), Vec3::y(), -Vec3::y()].map(|d| Action {
                    object,
                    support: 0,
                    column: (0, 0),
                    translation: d * 0.25,
                })
            })
            .collect();
        let (found, _) = rig.plan_first(&world.belief, &world.known, &ranked, &mut rng);
        let (action, plan) = found.expect("some pick-and-place of the scene can be planned");
        (rig, world, action, plan)
    }

    fn run(
        rig: &mut ArmRig,
        world: &World,
        truth: &ObjectSet,
        a: &Action,
        plan: &PickPlacePlan,
    ) -> Executed {
        let mut ex = Executed::default();
        let handled = Some(world.known_to_scene[a.object]);
        rig.execute(plan, &world.belief, truth, handled, &mut ex)
            .unwrap();
        ex
    }

    #[test]
    fn the_jaws_report_the_width_between_them_and_centre_what_they_close_on() {
        let (mut rig, world, a, plan) = first_plan();
        let s = world.known_to_scene[a.object];
        // As known: no contact, the width planned for, nothing slid.
        let ex = run(&mut rig, &world, &world.truth, &a, &plan);
        assert_eq!(
            ex.collisions + ex.jaw_contacts,
            0,
            "{:?} {:?}",
            ex.first_contact,
            ex.first_jaw_contact
        );
        let [planned, measured] = ex.jaws.unwrap();
        assert!(
            (planned - measured).abs() < 1e-3,
            "{planned} against {measured}"
        );
        assert!(ex.slid.norm() < 1e-3, "{:?}", ex.slid);
        // Off the tool centre across the jaws by less than the clearance each side: the jaws
        // still go round it, close on its width and slide it to their centre.
        let grasp_tool = rig
            .arm
            .chain
            .fk(&plan.waypoints[plan.close_at][..rig.arm.chain.dof()]);
        let y = grasp_tool.rotation * Vec3::y();
        let off = 0.5 * (plan.opening - planned) - 0.008;
        assert!(off > 0.0);
        let mut shifted = world.truth.clone();
        *shifted.get_mut(s) = world.truth.get(s).translated(&(y * off));
        let ex = run(&mut rig, &world, &shifted, &a, &plan);
        assert_eq!(
            ex.collisions + ex.jaw_contacts,
            0,
            "{:?} {:?}",
            ex.first_contact,
            ex.first_jaw_contact
        );
        assert!((ex.jaws.unwrap()[1] - planned).abs() < 1e-3);
        assert!(
            (ex.slid + y * off).norm() < 1e-3,
            "{:?} against {:?}",
            ex.slid,
            -y * off
        );
    }

    #[test]
    fn open_jaws_that_meet_the_object_they_go_for_are_a_contact() {
        let (mut rig, world, a, plan) = first_plan();
        let s = world.known_to_scene[a.object];
        // The true object wider than the jaws open, all round: the fingers come down on it.
        let bb = world.truth.get(s).aabb();
        let grow = plan.opening;
        let c = 0.5 * (bb.min.coords + bb.max.coords);
        let wide = Primitive::new(
            Shape::Box {
                size: [
                    bb.max.x - bb.min.x + grow,
                    bb.max.y - bb.min.y + grow,
                    bb.max.z - bb.min.z,
                ],
            },
            gpmp_core::geometry::math::Pose::translation(c.x, c.y, c.z),
        );
        let mut truth = world.truth.clone();
        *truth.get_mut(s) = Object::single(wide);
        let ex = run(&mut rig, &world, &truth, &a, &plan);
        assert!(ex.jaw_contacts > 0);
        let first = ex.first_jaw_contact.unwrap();
        assert!(
            first.contains(&format!("met object {s} with the jaws open")),
            "{first}"
        );
    }
}
