//! One pick-and-place as the arm executes it (3.5): approach, grasp, lift, transport, place,
//! release, retreat. Grasp candidates (3.5.1) are tried in order until one can be reached and
//! carried to the placement; if none can, the object is not graspable now.

use crate::belief::distance_field::DistanceField;
use crate::belief::Belief;
use crate::geometry::math::{Pose, Vec3};
use crate::geometry::object::{ObjectId, ObjectSet};
use crate::motion::collision::{ArmShape, ArmValidity, HeightMap, Obstacles};
use crate::motion::grasp::{candidates, Grasp, GraspParams};
use crate::motion::kinematics::{ik_accepting, Chain, IkParams, MAX_JOINTS};
use crate::motion::rrt::{
    rrt_connect, MotionError, MotionProblem, Path, RrtParams, Tree, Validity, Q,
};
use crate::motion::straight::{straight_move, StraightParams, StraightPath};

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
    /// How straight the approach, lift, descent and retreat are.
    pub straight: StraightParams,
    /// Approach and retreat distance along the tool axis (m).
    pub approach: f32,
    /// Lift height before transport (m): the object is raised straight up by this, or by one
    /// or two [`LIFT_STEP`]s more where the unseen space behind taller objects reaches higher,
    /// and lowered onto the placement from the same height.
    pub lift: f32,
    /// Clearance from obstacles (m).
    pub margin: f32,
    /// Height of the table top (m).
    pub table_z: f32,
    /// Grasp candidates tried at most.
    pub max_candidates: usize,
}

impl ArmSetup {
    /// A UR5e-shaped arm on `chain`, starting from `home`, over a table at `table_z`, with
    /// gpmp's defaults: 8 cm approach and retreat, 12 cm lift, 1 cm clearance, at most 40
    /// grasp candidates, straight moves within 3 mm and 0.02 rad, and the default grasp, IK and
    /// path-search parameters.
    pub fn new(chain: Chain, home: Q, table_z: f32) -> Self {
        Self {
            chain,
            shape: ArmShape::ur5e(),
            home,
            grasp: GraspParams::default(),
            ik: IkParams::default(),
            rrt: RrtParams::default(),
            straight: StraightParams::default(),
            approach: 0.08,
            lift: 0.12,
            margin: 0.01,
            table_z,
            max_candidates: 40,
        }
    }
}

/// How much wider than the object the jaws open for the approach (m), at most to the
/// gripper's maximum: 2 cm each side, more than a fit to a depth frame is usually off its
/// object (a few millimetres, up to 1–2 cm for a partly seen one).
pub const JAW_CLEARANCE: f32 = 0.04;

/// The least room kept between a lifted object and what stands beside it (m).
pub const MIN_LIFT_MARGIN: f32 = 0.001;

/// How much higher each further lift height tried is (m).
pub const LIFT_STEP: f32 = 0.1;
/// Lift heights tried per candidate.
pub const LIFT_TRIES: usize = 3;

/// Why a pick-and-place could not be planned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickPlaceError {
    /// The jaws cannot span any candidate.
    NoGrasp,
    /// No candidate can be reached without collision: not graspable at this step. The stage
    /// at which the most successful candidate failed (0 pre-grasp pose, 1 grasp pose,
    /// 2 approach, 3 lift, 4 path from home).
    NotGraspable(u8),
    /// Grasps can be reached but none carried to the placement.
    NoPlacement,
    /// Path storage ran out.
    Capacity,
}

impl core::fmt::Display for PickPlaceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PickPlaceError::NoGrasp => f.write_str("the jaws cannot span any grasp candidate"),
            PickPlaceError::NotGraspable(stage) => {
                let at = match stage {
                    0 => "pre-grasp pose",
                    1 => "grasp pose",
                    2 => "approach",
                    3 => "lift",
                    _ => "path from home",
                };
                write!(
                    f,
                    "no grasp candidate can be reached without collision (best failed at the {at})"
                )
            }
            PickPlaceError::NoPlacement => {
                f.write_str("grasps can be reached but none carried to the placement")
            }
            PickPlaceError::Capacity => f.write_str("the path storage ran out"),
        }
    }
}

impl core::error::Error for PickPlaceError {}

/// A planned pick-and-place.
#[derive(Clone, Debug)]
pub struct PickPlacePlan {
    /// The grasp used.
    pub grasp: Grasp,
    /// Joint waypoints from home, through the grasp, the placement and the retreat above it,
    /// back to home; every edge collision-checked (the way home with the object at its
    /// placement).
    pub waypoints: Path,
    /// Index of the waypoint where the jaws close.
    pub close_at: usize,
    /// Index of the waypoint where the jaws open.
    pub open_at: usize,
    /// Candidates tried.
    pub tried: usize,
    /// The jaws' opening on the way to the grasp and after the release (m); the arm's shape
    /// with this opening is what was checked.
    pub opening: f32,
}

/// The working memory of planning pick-and-places on a belief of at most `N` cells with search
/// trees of `M` nodes: the trees, the belief's height map, and the distance fields of the
/// obstacles away from the object, near it, and round it in the gripper.
pub struct PlanScratch<const N: usize, const M: usize> {
    ta: Tree<M>,
    tb: Tree<M>,
    heights: HeightMap,
    world: DistanceField<N>,
    near: DistanceField<N>,
    away: DistanceField<N>,
}

impl<const N: usize, const M: usize> PlanScratch<N, M> {
    /// Empty scratch; `const`, so that it can be placed in a `static`.
    pub const fn new() -> Self {
        Self {
            ta: Tree::new(),
            tb: Tree::new(),
            heights: HeightMap::new(),
            world: DistanceField::new(),
            near: DistanceField::new(),
            away: DistanceField::new(),
        }
    }
}

impl<const N: usize, const M: usize> Default for PlanScratch<N, M> {
    fn default() -> Self {
        Self::new()
    }
}

/// The obstacles of planning object `k`'s pick-and-place: `world` — every blocked cell and
/// every known object's shape — and `near` — without the object itself and the unseen cells
/// round it where the jaws close (one cell beyond its box).
pub fn obstacles_for<'a, const N: usize>(
    belief: &'a Belief<N>,
    objects: &'a ObjectSet,
    k: ObjectId,
    margin: f32,
) -> (Obstacles<'a, N>, Obstacles<'a, N>) {
    let mut grip = objects.get(k).aabb();
    let g = belief.grid().voxel();
    grip.min -= Vec3::repeat(g);
    grip.max += Vec3::repeat(g);
    let world = Obstacles {
        belief,
        ignore: None,
        margin,
        ignore_box: None,
        heights: None,
        field: None,
        objects: Some(objects),
    };
    let near = Obstacles {
        ignore: Some(k),
        ignore_box: Some(grip),
        ..world
    };
    (world, near)
}

/// The lowest point of `g`'s fingers at the approach opening (m).
pub fn lowest_finger(g: &Grasp, arm: &ArmSetup) -> f32 {
    let opening = (g.width + JAW_CLEARANCE).min(arm.grasp.max_opening);
    crate::motion::collision::fingers(&g.pose, &arm.shape.opened(opening))
        .iter()
        .map(|c| c.a.z.min(c.b.z) - c.radius)
        .fold(f32::INFINITY, f32::min)
}

/// The least height of the object the fingertips hold when a grasp is raised clear of the
/// table (m).
pub const MIN_HOLD: f32 = 0.01;

/// `g` raised, where its fingers at the approach opening would come within the margin of the
/// table, until they clear it by the margin and 1 mm; `None` if that leaves the fingertips less
/// than [`MIN_HOLD`] below the object's top `top` (a can 3 cm tall is held by its upper part
/// instead of at its centre line, where the fingers would touch the table).
pub fn clear_of_table(g: &Grasp, top: f32, arm: &ArmSetup) -> Option<Grasp> {
    let lowest = lowest_finger(g, arm);
    let need = arm.table_z + arm.margin + 0.001 - lowest;
    if need <= 0.0 {
        return Some(*g);
    }
    let mut raised = *g;
    raised.pose.translation.vector.z += need;
    (raised.pose.translation.vector.z <= top - MIN_HOLD).then_some(raised)
}

/// How far below the object's top the fingertips reach in a shallow grasp (m).
pub const SHALLOW_HOLD: f32 = 0.02;

/// `g`, an approach from above, raised until its fingertips at the approach opening reach only
/// [`SHALLOW_HOLD`] below the object's top `top`; `None` if they already reach no lower. The
/// unseen cells just behind a tall object are in its own shadow, and that shadow begins
/// below its top edge: a shallow grasp keeps the far finger in what the camera saw past the
/// top, where a deep one would meet the shadow.
pub fn shallow(g: &Grasp, top: f32, arm: &ArmSetup) -> Option<Grasp> {
    let need = top - SHALLOW_HOLD - lowest_finger(g, arm);
    (need > 1e-3).then(|| {
        let mut raised = *g;
        raised.pose.translation.vector.z += need;
        raised
    })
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
pub fn plan_pick_place<const N: usize, const M: usize>(
    arm: &ArmSetup,
    belief: &Belief<N>,
    objects: &ObjectSet,
    k: ObjectId,
    translation: &Vec3,
    rng: &mut impl rand_core::RngCore,
    scratch: &mut PlanScratch<N, M>,
) -> Result<PickPlacePlan, PickPlaceError> {
    // Long by design: 3.5's sequence (approach, grasp, lift, transport, place, release,
    // retreat, home) per grasp candidate, with the checkers for each phase built from one
    // world; splitting it would pass a dozen shared poses and checkers around.
    let obj = objects.get(k);
    let prim = obj.primitive(0);
    let grasps = candidates(&prim, &arm.grasp);
    if grasps.is_empty() {
        return Err(PickPlaceError::NoGrasp);
    }
    // From above first: a top-down approach keeps the gripper clear of the table and of the
    // unseen space round the object's foot (stable sort: 3.5.1's order among equals); then
    // the same approaches holding only the object's top; then the rest.
    let down = |g: &Grasp| (g.pose.rotation * Vec3::z()).z < -0.5;
    let top = obj.aabb().max.z;
    let mut ordered = crate::motion::grasp::Grasps::new();
    for g in grasps
        .iter()
        .filter(|g| down(g))
        .filter_map(|g| clear_of_table(g, top, arm))
        .chain(
            grasps
                .iter()
                .filter(|g| down(g))
                .filter_map(|g| shallow(g, top, arm)),
        )
        .chain(
            grasps
                .iter()
                .filter(|g| !down(g))
                .filter_map(|g| clear_of_table(g, top, arm)),
        )
    {
        // At most MAX_GRASPS: the side approaches, last, are the ones left out.
        if ordered.push(g).is_err() {
            break;
        }
    }
    let PlanScratch {
        ta,
        tb,
        heights,
        world: world_field,
        near: near_field,
        away: away_field,
    } = scratch;
    heights.fill(belief);
    let (mut world, mut near) = obstacles_for(belief, objects, k, arm.margin);
    world.fill_field(world_field);
    near.fill_field(near_field);
    world.heights = Some(heights);
    world.field = Some(world_field);
    near.heights = Some(heights);
    near.field = Some(near_field);
    // Carrying: the object's own box, not the grip round it, is left out.
    let mut away = Obstacles {
        ignore_box: Some(obj.aabb()),
        field: None,
        ..near
    };
    away.fill_field(away_field);
    away.field = Some(away_field);
    let dof = arm.chain.dof();
    // The room the object stands in among the obstacles of the lift.
    let standing = Obstacles {
        margin: 0.0,
        ..near
    };
    let room = obj
        .primitives()
        .map(|p| standing.primitive_gap(&p).unwrap_or(0.0))
        .fold(f32::INFINITY, f32::min);
    let lift_margin = (room - arm.straight.position_tol).clamp(MIN_LIFT_MARGIN, arm.margin);
    // Whether some candidate can be grasped and lifted along a path from home (3.5's
    // "graspable"), and the pre-grasp configurations of those that could be lifted but not put
    // down, whose path from home is looked for only if no candidate succeeds.
    let mut reached_any = false;
    let mut lifted = heapless::Vec::<(Q, f32), 8>::new();
    let mut furthest = 0u8;
    let as_q = |sol: &[f32]| -> Q {
        let mut q = [0.0; MAX_JOINTS];
        q[..dof].copy_from_slice(sol);
        q
    };
    let solve = |target: &Pose, seed: &Q, rng: &mut _, v: &mut dyn Validity| -> Option<Q> {
        ik_accepting(&arm.chain, target, &seed[..dof], &arm.ik, rng, |s| {
            v.valid(&as_q(s))
        })
        .ok()
        .map(|s| as_q(s.as_slice()))
    };
    for (tried, g) in ordered.iter().take(arm.max_candidates).enumerate() {
        let grasp = g.pose;
        let pre = back_by(&grasp, arm.approach);
        let mut place = grasp;
        place.translation.vector += translation;
        let retreat = back_by(&place, arm.approach);
        let tool_from_object = grasp.inverse() * obj.pose;
        let opening = (g.width + JAW_CLEARANCE).min(arm.grasp.max_opening);
        let opened = arm.shape.opened(opening);
        let (chain, shape, table) = (&arm.chain, &opened, arm.table_z);
        let mut free = ArmValidity::new(chain, shape, world, table, None);
        let mut close = ArmValidity::new(chain, shape, near, table, None);
        let held = Some((obj, &tool_from_object));
        // Lifting out of the grip, the unseen cells round the object do not count, and the
        // object keeps the room it stands in (less the straight move's tolerance) where that
        // is less than the margin: a straight lift moves it along, not towards, what is
        // beside it. Once it is up and away, only the unseen cells inside its own box do not
        // count (nothing else can be there).
        let mut lifting =
            ArmValidity::new(chain, shape, near, table, held).with_carried_margin(lift_margin);
        let mut carrying = ArmValidity::new(chain, shape, away, table, held);
        // The poses and straight moves first (cheap), the two searched paths last.
        let Some(q_pre) = solve(&pre, &arm.home, rng, &mut free) else {
            continue;
        };
        furthest = furthest.max(1);
        let Some(q_grasp) = solve(&grasp, &q_pre, rng, &mut close) else {
            continue;
        };
        furthest = furthest.max(2);
        let line = |qa: &Q, qb: &Q, rng: &mut _, v: &mut ArmValidity<'_, N>| {
            straight_move(&arm.chain, qa, qb, &arm.straight, v, &mut |p, seed, v| {
                solve(p, seed, rng, v)
            })
            .ok()
        };
        let Some(approach) = line(&q_pre, &q_grasp, rng, &mut close) else {
            continue;
        };
        furthest = furthest.max(3);
        // Straight up, as high as it takes (within LIFT_TRIES heights).
        let mut lifted_to = None;
        for h in (0..LIFT_TRIES).map(|i| arm.lift + LIFT_STEP * i as f32) {
            if let Some(q) = solve(&up_by(&grasp, h), &q_grasp, rng, &mut lifting) {
                if carrying.valid(&q) {
                    if let Some(up) = line(&q_grasp, &q, rng, &mut lifting) {
                        lifted_to = Some((q, h, up));
                        break;
                    }
                }
            }
        }
        let Some((q_lift, height, lift_path)) = lifted_to else {
            continue;
        };
        let pre_place = up_by(&place, height);
        furthest = furthest.max(4);
        // Put it down and let go.
        let mut put_down = || -> Option<(Q, StraightPath, StraightPath)> {
            let q_pp = solve(&pre_place, &q_lift, rng, &mut carrying)?;
            let q_place = solve(&place, &q_pp, rng, &mut carrying)?;
            let down = line(&q_pp, &q_place, rng, &mut carrying)?;
            let q_ret = solve(&retreat, &q_place, rng, &mut close)?;
            let back = line(&q_place, &q_ret, rng, &mut close)?;
            Some((q_pp, down, back))
        };
        let Some((q_pp, descent, retreat_path)) = put_down() else {
            // Graspable, if the arm can get there: asked only if nothing else succeeds.
            if !reached_any {
                // At most 8 are kept: the fallback that looks for a path from home tries the first eight.
                let _ = lifted.push((q_pre, opening));
            }
            continue;
        };
        let to_pre = match rrt_connect(
            &MotionProblem {
                chain: &arm.chain,
                start: &arm.home,
                goal: &q_pre,
            },
            &mut free,
            &arm.rrt,
            rng,
            ta,
            tb,
        ) {
            Ok(p) => p,
            Err(MotionError::Capacity) => return Err(PickPlaceError::Capacity),
            Err(_) => continue,
        };
        reached_any = true;
        let transport = match rrt_connect(
            &MotionProblem {
                chain: &arm.chain,
                start: &q_lift,
                goal: &q_pp,
            },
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
        let q_ret = *retreat_path.last().unwrap_or(&q_pp);
        // Back home, with the object where it was put.
        let mut placed_set = objects.clone();
        *placed_set.get_mut(k) = obj.translated(translation);
        let back_world = Obstacles {
            objects: Some(&placed_set),
            ..world
        };
        let mut back = ArmValidity::new(chain, shape, back_world, table, None);
        let home_path = match rrt_connect(
            &MotionProblem {
                chain: &arm.chain,
                start: &q_ret,
                goal: &arm.home,
            },
            &mut back,
            &arm.rrt,
            rng,
            ta,
            tb,
        ) {
            Ok(p) => p,
            Err(MotionError::Capacity) => return Err(PickPlaceError::Capacity),
            Err(_) => continue,
        };
        let mut waypoints = Path::new();
        let cap = |_| PickPlaceError::Capacity;
        // Each piece starts where the one before it ends: the path to the pre-grasp pose, the
        // approach to the grasp, the lift, the transport over the placement, the descent, the
        // retreat and the way home.
        for q in &to_pre {
            waypoints.push(*q).map_err(cap)?;
        }
        for q in approach.iter().skip(1) {
            waypoints.push(*q).map_err(cap)?;
        }
        let close_at = waypoints.len() - 1;
        for q in lift_path.iter().skip(1).chain(transport.iter().skip(1)) {
            waypoints.push(*q).map_err(cap)?;
        }
        for q in descent.iter().skip(1) {
            waypoints.push(*q).map_err(cap)?;
        }
        let open_at = waypoints.len() - 1;
        for q in retreat_path.iter().skip(1).chain(home_path.iter().skip(1)) {
            waypoints.push(*q).map_err(cap)?;
        }
        return Ok(PickPlacePlan {
            grasp: *g,
            waypoints,
            close_at,
            open_at,
            tried: tried + 1,
            opening,
        });
    }
    if !reached_any {
        for (q_pre, opening) in &lifted {
            let opened = arm.shape.opened(*opening);
            let mut free = ArmValidity::new(&arm.chain, &opened, world, arm.table_z, None);
            match rrt_connect(
                &MotionProblem {
                    chain: &arm.chain,
                    start: &arm.home,
                    goal: q_pre,
                },
                &mut free,
                &arm.rrt,
                rng,
                ta,
                tb,
            ) {
                Ok(_) => {
                    reached_any = true;
                    break;
                }
                Err(MotionError::Capacity) => return Err(PickPlaceError::Capacity),
                Err(_) => {}
            }
        }
    }
    Err(if reached_any {
        PickPlaceError::NoPlacement
    } else {
        PickPlaceError::NotGraspable(furthest)
    })
}
