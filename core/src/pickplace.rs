//! One pick-and-place as the arm executes it (3.5): approach, grasp, lift, transport, place,
//! release, retreat. Grasp candidates (3.5.1) are tried in order until one can be reached and
//! carried to the placement; if none can, the object is not graspable now.

use crate::belief::Belief;
use crate::collision::{config_collides, ArmShape, HeightMap, Obstacles};
use crate::grasp::{candidates, Grasp, GraspParams};
use crate::kinematics::{ik_accepting, Chain, IkParams, MAX_JOINTS};
use crate::math::{Pose, Vec3};
use crate::object::{ObjectId, ObjectSet};
use crate::rrt::{motion_valid, rrt_connect, MotionError, Path, RrtParams, Tree, Q};

/// The arm and how it moves.
#[derive(Clone, Debug)]
pub struct ArmSetup {
    /// Kinematics, base pose included.
    pub chain: Chain,
    /// Collision shape.
    pub shape: ArmShape,
    /// Where each pick-and-place starts.
    pub home: Q,
    /// Grasp candidate parameters and the gripper.
    pub grasp: GraspParams,
    /// Inverse kinematics.
    pub ik: IkParams,
    /// Path search.
    pub rrt: RrtParams,
    /// Approach and retreat distance along the tool axis (m).
    pub approach: f32,
    /// Lift height above the table before transport (m).
    pub lift: f32,
    /// Clearance from obstacles (m).
    pub margin: f32,
    /// Height of the table top (m).
    pub table_z: f32,
    /// Grasp candidates tried at most.
    pub max_candidates: usize,
}

/// Why a pick-and-place could not be planned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickPlaceError {
    /// The jaws cannot span any candidate.
    NoGrasp,
    /// No candidate can be reached without collision: not graspable at this step. The stage
    /// the most successful candidate got to (0 pre-grasp pose, 1 grasp pose, 2 approach,
    /// 3 path from home, 4 lift).
    NotGraspable(u8),
    /// Grasps can be reached but none carried to the placement.
    NoPlacement,
    /// Path storage ran out.
    Capacity,
}

/// A planned pick-and-place.
#[derive(Clone, Debug)]
pub struct PickPlacePlan {
    /// The grasp used.
    pub grasp: Grasp,
    /// Joint waypoints from home to the retreat, every edge collision-checked.
    pub waypoints: Path,
    /// Index of the waypoint where the jaws close.
    pub close_at: usize,
    /// Index of the waypoint where the jaws open.
    pub open_at: usize,
    /// Candidates tried.
    pub tried: usize,
}

fn up_by(p: &Pose, h: f32) -> Pose {
    let mut q = *p;
    q.translation.vector += Vec3::new(0.0, 0.0, h);
    q
}

fn back_by(p: &Pose, d: f32) -> Pose {
    p * Pose::translation(0.0, 0.0, -d)
}

/// Plans moving object `k` by `translation`.
#[allow(clippy::too_many_arguments)]
pub fn plan_pick_place<const N: usize, const M: usize>(
    arm: &ArmSetup,
    belief: &Belief<N>,
    objects: &ObjectSet,
    k: ObjectId,
    translation: &Vec3,
    rng: &mut impl rand_core::RngCore,
    ta: &mut Tree<M>,
    tb: &mut Tree<M>,
    heights: &mut HeightMap,
) -> Result<PickPlacePlan, PickPlaceError> {
    heights.fill(belief);
    let heights: &HeightMap = heights;
    let obj = objects.get(k);
    let dof = arm.chain.dof();
    let mut reached_any = false;
    let mut furthest = 0u8;
    let prim = obj.primitive(0);
    let mut grasps = candidates(&prim, &arm.grasp);
    if grasps.is_empty() {
        return Err(PickPlaceError::NoGrasp);
    }
    // From above first: a top-down approach keeps the gripper clear of the table and of the
    // unseen space round the object's foot (stable sort: 3.5.1's order among equals).
    let down = |g: &Grasp| (g.pose.rotation * Vec3::z()).z < -0.5;
    let mut ordered = crate::grasp::Grasps::new();
    for g in grasps
        .iter()
        .filter(|g| down(g))
        .chain(grasps.iter().filter(|g| !down(g)))
    {
        let _ = ordered.push(*g);
    }
    grasps = ordered;
    let world = Obstacles {
        belief,
        ignore: None,
        margin: arm.margin,
        ignore_box: None,
        heights: Some(heights),
    };
    // Near the object, its own cells and the unseen cells round it where the jaws close (one
    // cell beyond its box) do not count.
    let mut grip = obj.aabb();
    let g = belief.grid().voxel();
    grip.min -= Vec3::repeat(g);
    grip.max += Vec3::repeat(g);
    let near = Obstacles {
        belief,
        ignore: Some(k),
        margin: arm.margin,
        ignore_box: Some(grip),
        heights: Some(heights),
    };
    for (tried, g) in grasps.iter().take(arm.max_candidates).enumerate() {
        let grasp = g.pose;
        let pre = back_by(&grasp, arm.approach);
        let lift = up_by(&grasp, arm.lift);
        let mut place = grasp;
        place.translation.vector += translation;
        let pre_place = up_by(&place, arm.lift);
        let retreat = back_by(&place, arm.approach);
        let tool_from_object = grasp.inverse() * obj.pose;
        let carried = Some((obj, &tool_from_object));
        let mut free =
            |q: &Q| !config_collides(&arm.chain, &arm.shape, &q[..dof], &world, arm.table_z, None);
        let mut close =
            |q: &Q| !config_collides(&arm.chain, &arm.shape, &q[..dof], &near, arm.table_z, None);
        let mut carrying = |q: &Q| {
            !config_collides(
                &arm.chain,
                &arm.shape,
                &q[..dof],
                &near,
                arm.table_z,
                carried,
            )
        };
        let as_q = |sol: &[f32]| -> Q {
            let mut q = [0.0; MAX_JOINTS];
            q[..dof].copy_from_slice(sol);
            q
        };
        let solve =
            |target: &Pose, seed: &Q, rng: &mut _, ok: &mut dyn FnMut(&Q) -> bool| -> Option<Q> {
                ik_accepting(&arm.chain, target, &seed[..dof], &arm.ik, rng, |s| {
                    ok(&as_q(s))
                })
                .ok()
                .map(|s| as_q(s.as_slice()))
            };
        // Reach the object.
        let Some(q_pre) = solve(&pre, &arm.home, rng, &mut free) else {
            continue;
        };
        furthest = furthest.max(1);
        let Some(q_grasp) = solve(&grasp, &q_pre, rng, &mut close) else {
            continue;
        };
        furthest = furthest.max(2);
        if !motion_valid(&q_pre, &q_grasp, dof, arm.rrt.check, &mut close) {
            continue;
        }
        furthest = furthest.max(3);
        let to_pre = match rrt_connect(
            &arm.chain, &arm.home, &q_pre, &mut free, &arm.rrt, rng, ta, tb,
        ) {
            Ok(p) => p,
            Err(MotionError::Capacity) => return Err(PickPlaceError::Capacity),
            Err(_) => continue,
        };
        furthest = furthest.max(4);
        let Some(q_lift) = solve(&lift, &q_grasp, rng, &mut carrying) else {
            continue;
        };
        if !motion_valid(&q_grasp, &q_lift, dof, arm.rrt.check, &mut carrying) {
            continue;
        }
        reached_any = true;
        // Carry it over and put it down.
        let Some(q_pp) = solve(&pre_place, &q_lift, rng, &mut carrying) else {
            continue;
        };
        let Some(q_place) = solve(&place, &q_pp, rng, &mut carrying) else {
            continue;
        };
        if !motion_valid(&q_pp, &q_place, dof, arm.rrt.check, &mut carrying) {
            continue;
        }
        let transport = match rrt_connect(
            &arm.chain,
            &q_lift,
            &q_pp,
            &mut carrying,
            &arm.rrt,
            rng,
            ta,
            tb,
        ) {
            Ok(p) => p,
            Err(MotionError::Capacity) => return Err(PickPlaceError::Capacity),
            Err(_) => continue,
        };
        let Some(q_ret) = solve(&retreat, &q_place, rng, &mut close) else {
            continue;
        };
        if !motion_valid(&q_place, &q_ret, dof, arm.rrt.check, &mut close) {
            continue;
        }
        let mut waypoints = Path::new();
        let cap = |_| PickPlaceError::Capacity;
        for q in &to_pre {
            waypoints.push(*q).map_err(cap)?;
        }
        waypoints.push(q_grasp).map_err(cap)?;
        let close_at = waypoints.len() - 1;
        // The transport path starts at the lift pose and ends over the placement.
        for q in &transport {
            waypoints.push(*q).map_err(cap)?;
        }
        waypoints.push(q_place).map_err(cap)?;
        let open_at = waypoints.len() - 1;
        waypoints.push(q_ret).map_err(cap)?;
        return Ok(PickPlacePlan {
            grasp: *g,
            waypoints,
            close_at,
            open_at,
            tried: tried + 1,
        });
    }
    Err(if reached_any {
        PickPlaceError::NoPlacement
    } else {
        PickPlaceError::NotGraspable(furthest)
    })
}
