//! Straight tool moves — the approach to a grasp, the lift, the descent onto a placement, the
//! retreat — as joint waypoints whose tool path stays close to the straight segment between
//! the two poses, as a Cartesian path planner (MoveIt's `computeCartesianPath`) lays them.
//!
//! A straight joint-space move between two IK solutions is not a straight tool move: the
//! tool's path bows, and an object the gripper holds swings with it. The move is split where
//! it bows: each joint-space edge is sampled at a quarter, half and three quarters of the way,
//! and where the tool there lies farther from the segment than the position tolerance, or is
//! turned farther than the angle tolerance from the pose the segment has at that point, the
//! edge is halved at the segment's midpoint (IK seeded with the edge's joint midpoint, so it
//! stays on the same branch; a jump larger than the edge itself is refused). Every edge kept
//! is checked by conservative advancement ([`motion_valid`]). Bounded: at most
//! [`MAX_STRAIGHT_DEPTH`] halvings deep, [`MAX_STRAIGHT`] waypoints.
//!
//! No call here panics: the waypoint list's capacity covers the deepest split.

use crate::geometry::math::{Pose, Vec3};
use crate::motion::kinematics::{Chain, MAX_JOINTS};
use crate::motion::rrt::{motion_valid, Validity, Q};

/// Halvings of one straight move at most.
pub const MAX_STRAIGHT_DEPTH: usize = 5;
/// Waypoints of one straight move at most, its start included.
pub const MAX_STRAIGHT: usize = (1 << MAX_STRAIGHT_DEPTH) + 1;
/// The waypoints of a straight move, its start first and its end last.
pub type StraightPath = heapless::Vec<Q, MAX_STRAIGHT>;

/// How closely the tool follows the segment.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StraightParams {
    /// Largest distance of the tool from the segment (m).
    pub position_tol: f32,
    /// Largest turn of the tool from the segment's orientation at that point (rad).
    pub angle_tol: f32,
}

impl Default for StraightParams {
    /// 3 mm and 0.02 rad: a 16 cm box held at its middle moves its corners by under 2 mm more.
    fn default() -> Self {
        Self {
            position_tol: 0.003,
            angle_tol: 0.02,
        }
    }
}

/// Why a straight move could not be laid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StraightError {
    /// A point of the segment has no IK solution the checker accepts on the same branch.
    Unreachable,
    /// An edge of the move collides.
    Collides,
    /// The tool still bows out of tolerance after the deepest split.
    TooCurved,
}

impl core::fmt::Display for StraightError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            StraightError::Unreachable => {
                "a point of the straight move has no collision-free IK solution on the same branch"
            }
            StraightError::Collides => "an edge of the straight move collides",
            StraightError::TooCurved => {
                "the tool path bows out of tolerance after the deepest split"
            }
        })
    }
}

impl core::error::Error for StraightError {}

/// The pose a fraction `s` along the segment from `a` to `b` (position linear, orientation
/// spherical-linear).
pub fn along(a: &Pose, b: &Pose, s: f32) -> Pose {
    let t = a.translation.vector + (b.translation.vector - a.translation.vector) * s;
    // Antipodal orientations have no unique slerp: the start's is kept.
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, 1e-6)
        .unwrap_or(a.rotation);
    Pose::from_parts(t.into(), r)
}

/// How far pose `p` is from the segment `a`–`b`: its distance to the segment (m) and its
/// angle (rad) to the segment's pose at the nearest point.
pub fn deviation(a: &Pose, b: &Pose, p: &Pose) -> (f32, f32) {
    let (pa, pb, pp): (Vec3, Vec3, Vec3) = (
        a.translation.vector,
        b.translation.vector,
        p.translation.vector,
    );
    let d = pb - pa;
    let len2 = d.norm_squared();
    let s = if len2 > 0.0 {
        ((pp - pa).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let nearest = along(a, b, s);
    (
        (pp - nearest.translation.vector).norm(),
        p.rotation.angle_to(&nearest.rotation),
    )
}

fn lerp(a: &Q, b: &Q, t: f32) -> Q {
    let mut q = [0.0; MAX_JOINTS];
    for i in 0..MAX_JOINTS {
        q[i] = a[i] + (b[i] - a[i]) * t;
    }
    q
}

fn max_norm(a: &Q, b: &Q, dof: usize) -> f32 {
    (0..dof).map(|i| (a[i] - b[i]).abs()).fold(0.0, f32::max)
}

/// Whether the joint-space edge `qa`–`qb` keeps the tool within `p` of the segment `a`–`b`,
/// looked at a quarter, half and three quarters of the way.
fn edge_follows(chain: &Chain, qa: &Q, qb: &Q, a: &Pose, b: &Pose, p: &StraightParams) -> bool {
    let dof = chain.dof();
    [0.25f32, 0.5, 0.75].iter().all(|&t| {
        let (dp, da) = deviation(a, b, &chain.fk(&lerp(qa, qb, t)[..dof]));
        dp <= p.position_tol && da <= p.angle_tol
    })
}

/// The waypoints of the straight tool move from `qa` to `qb` (both solutions of the chain):
/// `qa` first, `qb` last, every edge checked by `valid`. `solve(pose, seed, valid)` is the
/// caller's IK, returning a solution `valid` accepts nearest `seed`, or `None`.
///
/// ```
/// use gpmp_core::geometry::math::Pose;
/// use gpmp_core::motion::kinematics::{ur5e, MAX_JOINTS};
/// use gpmp_core::motion::rrt::{FixedStep, Q};
/// use gpmp_core::motion::straight::{deviation, straight_move, StraightParams};
/// let chain = ur5e(Pose::identity(), Pose::identity());
/// let mut qa: Q = [0.0; MAX_JOINTS];
/// qa[..6].copy_from_slice(&[0.3, -1.2, 1.4, -1.6, -1.57, 0.0]);
/// let a = chain.fk(&qa[..6]);
/// let b = Pose::translation(0.0, 0.0, 0.2) * a;
/// use rand_chacha::rand_core::SeedableRng;
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let mut solve = |p: &Pose, seed: &Q, _: &mut _| -> Option<Q> {
///     let s = gpmp_core::motion::kinematics::ik(&chain, p, &seed[..6], &Default::default(), &mut rng).ok()?;
///     let mut q = [0.0; MAX_JOINTS];
///     q[..6].copy_from_slice(&s);
///     Some(q)
/// };
/// let mut free = FixedStep { valid: |_: &Q| true, step: 0.01, dof: 6 };
/// let qb = solve(&b, &qa, &mut free).unwrap();
/// let params = StraightParams::default();
/// let path = straight_move(&chain, &qa, &qb, &params, &mut free, &mut solve).unwrap();
/// assert_eq!(path.first(), Some(&qa));
/// assert_eq!(path.last(), Some(&qb));
/// for q in &path {
///     assert!(deviation(&a, &b, &chain.fk(&q[..6])).0 <= 1e-3);
/// }
/// ```
pub fn straight_move<V: Validity>(
    chain: &Chain,
    qa: &Q,
    qb: &Q,
    p: &StraightParams,
    valid: &mut V,
    solve: &mut dyn FnMut(&Pose, &Q, &mut V) -> Option<Q>,
) -> Result<StraightPath, StraightError> {
    let dof = chain.dof();
    let (a, b) = (chain.fk(&qa[..dof]), chain.fk(&qb[..dof]));
    let mut out = StraightPath::new();
    // Capacity MAX_STRAIGHT ≥ 1.
    let _ = out.push(*qa);
    // Edges still to lay, the next one on top: (start, its fraction, end, its fraction, depth).
    let mut todo = heapless::Vec::<(Q, f32, Q, f32, usize), { MAX_STRAIGHT_DEPTH + 2 }>::new();
    let _ = todo.push((*qa, 0.0, *qb, 1.0, 0));
    while let Some((q0, s0, q1, s1, depth)) = todo.pop() {
        if edge_follows(chain, &q0, &q1, &a, &b, p) {
            if !motion_valid(&q0, &q1, valid) {
                return Err(StraightError::Collides);
            }
            // At most 2^depth edges are kept, each adding one waypoint.
            out.push(q1).map_err(|_| StraightError::TooCurved)?;
            continue;
        }
        if depth >= MAX_STRAIGHT_DEPTH {
            return Err(StraightError::TooCurved);
        }
        let sm = 0.5 * (s0 + s1);
        let seed = lerp(&q0, &q1, 0.5);
        let qm = solve(&along(&a, &b, sm), &seed, valid).ok_or(StraightError::Unreachable)?;
        let span = max_norm(&q0, &q1, dof);
        if max_norm(&qm, &q0, dof) > span || max_norm(&qm, &q1, dof) > span {
            return Err(StraightError::Unreachable);
        }
        // Depth-first, the second half below the first: the stack holds one edge per level
        // and the last split's two halves, at most MAX_STRAIGHT_DEPTH + 2.
        let _ = todo.push((qm, sm, q1, s1, depth + 1));
        let _ = todo.push((q0, s0, qm, sm, depth + 1));
    }
    Ok(out)
}
