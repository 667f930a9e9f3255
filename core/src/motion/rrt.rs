//! RRT-connect (Kuffner & LaValle 2000) in joint space, with fixed-capacity trees and a
//! caller's generator, and shortcut smoothing. Edges are checked by conservative advancement:
//! each checked state tells what fraction of the remaining edge the robot surely crosses
//! without contact ([`Validity::free_fraction`]), and the next check is placed no farther than
//! that — so no contact can slip between two checked states, however thin the obstacle. The
//! problem ([`MotionProblem`]), the validity checker ([`Validity`]) and the planner are
//! separate, as OMPL keeps them.

use crate::motion::kinematics::{Chain, MAX_JOINTS};
use crate::sampling::uniform_below;

/// A configuration, unused joints zero.
pub type Q = [f32; MAX_JOINTS];
/// Most waypoints of a path.
pub const MAX_PATH: usize = 256;
/// A path of waypoints from start to goal.
pub type Path = heapless::Vec<Q, MAX_PATH>;

/// Why no path was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionError {
    /// The start is in collision.
    StartInCollision,
    /// The goal is in collision.
    GoalInCollision,
    /// No path within the iteration budget.
    NotFound,
    /// A tree or the path ran out of capacity.
    Capacity,
}

impl core::fmt::Display for MotionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            MotionError::StartInCollision => "the start is in collision",
            MotionError::GoalInCollision => "the goal is in collision",
            MotionError::NotFound => "no path within the iteration budget",
            MotionError::Capacity => "a search tree or the path ran out of capacity",
        })
    }
}

impl core::error::Error for MotionError {}

/// Parameters of the search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RrtParams {
    /// Iterations (each one extension of one tree and a connect attempt of the other).
    pub max_iterations: u32,
    /// Longest extension (rad, max over joints).
    pub step: f32,
    /// Shortcut attempts after a path is found.
    pub shortcuts: u32,
}

impl Default for RrtParams {
    fn default() -> Self {
        Self {
            max_iterations: 300,
            step: 0.3,
            shortcuts: 60,
        }
    }
}

/// What the search asks of the world.
pub trait Validity {
    /// `None` if `q` collides; otherwise a fraction `τ > 0` such that the straight move from
    /// `q` to `q + τ·delta` surely touches nothing (any `τ` when `delta` is zero).
    fn free_fraction(&mut self, q: &Q, delta: &Q) -> Option<f32>;
    /// Whether `q` is free.
    fn valid(&mut self, q: &Q) -> bool {
        self.free_fraction(q, &[0.0; MAX_JOINTS]).is_some()
    }
}

/// A plain state test looked at every `step` (rad, max norm over the first `dof` joints) along
/// an edge: for tests that cannot say how far from contact a state is.
pub struct FixedStep<F> {
    /// The state test.
    pub valid: F,
    /// Joint-space spacing of the checks.
    pub step: f32,
    /// Joints in use.
    pub dof: usize,
}

impl<F: FnMut(&Q) -> bool> Validity for FixedStep<F> {
    fn free_fraction(&mut self, q: &Q, delta: &Q) -> Option<f32> {
        let len = (0..self.dof).map(|i| delta[i].abs()).fold(0.0, f32::max);
        (self.valid)(q).then_some(if len > 0.0 {
            self.step / len
        } else {
            f32::INFINITY
        })
    }
}

/// States looked at on one edge, at most: an edge needing more is refused.
pub const MAX_EDGE_CHECKS: usize = 1 << 16;

/// A tree of at most `M` nodes.
pub struct Tree<const M: usize> {
    nodes: [Q; M],
    parent: [u16; M],
    len: usize,
}

impl<const M: usize> Tree<M> {
    /// An empty tree.
    pub const fn new() -> Self {
        Self {
            nodes: [[0.0; MAX_JOINTS]; M],
            parent: [0; M],
            len: 0,
        }
    }
    fn reset(&mut self, root: &Q) {
        self.nodes[0] = *root;
        self.parent[0] = u16::MAX;
        self.len = 1;
    }
    fn add(&mut self, q: Q, parent: usize) -> Option<usize> {
        if self.len >= M || M > u16::MAX as usize {
            return None;
        }
        self.nodes[self.len] = q;
        self.parent[self.len] = parent as u16;
        self.len += 1;
        Some(self.len - 1)
    }
    fn nearest(&self, q: &Q, dof: usize) -> usize {
        let mut best = (0, f32::INFINITY);
        for i in 0..self.len {
            let d = dist2(&self.nodes[i], q, dof);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }
}

impl<const M: usize> Default for Tree<M> {
    fn default() -> Self {
        Self::new()
    }
}

fn dist2(a: &Q, b: &Q, dof: usize) -> f32 {
    (0..dof).map(|i| (a[i] - b[i]) * (a[i] - b[i])).sum()
}

fn max_norm(a: &Q, b: &Q, dof: usize) -> f32 {
    (0..dof).map(|i| (a[i] - b[i]).abs()).fold(0.0, f32::max)
}

/// Whether the straight joint-space move from `a` to `b` stays valid: states are looked at
/// from `a` on, each next one as far along as the last one's free fraction allows, `b` last.
pub fn motion_valid(a: &Q, b: &Q, valid: &mut impl Validity) -> bool {
    let mut delta = [0.0; MAX_JOINTS];
    for i in 0..MAX_JOINTS {
        delta[i] = b[i] - a[i];
    }
    let mut t = 0.0f32;
    for _ in 0..MAX_EDGE_CHECKS {
        let mut q = *a;
        for i in 0..MAX_JOINTS {
            q[i] = a[i] + delta[i] * t;
        }
        let Some(tau) = valid.free_fraction(&q, &delta) else {
            return false;
        };
        if t >= 1.0 {
            return true;
        }
        if tau.is_nan() || tau <= 0.0 {
            return false;
        }
        t = (t + tau).min(1.0);
    }
    false
}

enum Extend {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

fn extend<const M: usize>(
    tree: &mut Tree<M>,
    target: &Q,
    dof: usize,
    p: &RrtParams,
    valid: &mut impl Validity,
) -> Extend {
    let near = tree.nearest(target, dof);
    let from = tree.nodes[near];
    let d = max_norm(&from, target, dof);
    let (q_new, reached) = if d <= p.step {
        (*target, true)
    } else {
        let mut q = from;
        for i in 0..dof {
            q[i] = from[i] + (target[i] - from[i]) * (p.step / d);
        }
        (q, false)
    };
    if !motion_valid(&from, &q_new, valid) {
        return Extend::Trapped;
    }
    match tree.add(q_new, near) {
        None => Extend::Trapped,
        Some(i) if reached => Extend::Reached(i),
        Some(i) => Extend::Advanced(i),
    }
}

/// What a motion is asked to do, as OMPL's `ProblemDefinition` states it: the state space
/// (the chain's joints and limits), the start and the goal.
#[derive(Clone, Copy, Debug)]
pub struct MotionProblem<'a> {
    /// The chain whose joint space is searched.
    pub chain: &'a Chain,
    /// The start configuration, within the chain's limits.
    pub start: &'a Q,
    /// The goal configuration, within the chain's limits.
    pub goal: &'a Q,
}

/// A collision-free joint path from the problem's start to its goal, then shortcut; `valid`
/// is the validity checker, `ta` and `tb` the two trees' storage. Every loop is bounded.
pub fn rrt_connect<const M: usize>(
    problem: &MotionProblem<'_>,
    valid: &mut impl Validity,
    p: &RrtParams,
    rng: &mut impl rand_core::RngCore,
    ta: &mut Tree<M>,
    tb: &mut Tree<M>,
) -> Result<Path, MotionError> {
    let MotionProblem { chain, start, goal } = *problem;
    let dof = chain.dof();
    if !valid.valid(start) {
        return Err(MotionError::StartInCollision);
    }
    if !valid.valid(goal) {
        return Err(MotionError::GoalInCollision);
    }
    // The straight move first: often it is free.
    if motion_valid(start, goal, valid) {
        let mut path = Path::new();
        // An empty path has room for two waypoints (MAX_PATH ≥ 2).
        let _ = path.push(*start);
        let _ = path.push(*goal);
        return Ok(path);
    }
    ta.reset(start);
    tb.reset(goal);
    let mut a_is_start = true;
    for _ in 0..p.max_iterations {
        let mut target = [0.0; MAX_JOINTS];
        if rng.next_u32() % 10 == 0 {
            // Goal bias: one sample in ten is the other tree's root.
            target = if a_is_start { *goal } else { *start };
        } else {
            for (i, j) in chain.joints().iter().enumerate() {
                let u = (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
                target[i] = j.lower + (j.upper - j.lower) * u;
            }
        }
        let (grow, other) = if a_is_start {
            (&mut *ta, &mut *tb)
        } else {
            (&mut *tb, &mut *ta)
        };
        let new = match extend(grow, &target, dof, p, valid) {
            Extend::Trapped => None,
            Extend::Advanced(i) | Extend::Reached(i) => Some(i),
        };
        if let Some(i) = new {
            let q_new = grow.nodes[i];
            // Connect: extend the other tree towards q_new until it gets there or is stuck.
            let limit = (max_norm(&other.nodes[other.nearest(&q_new, dof)], &q_new, dof) / p.step)
                as usize
                + 2;
            for _ in 0..limit {
                match extend(other, &q_new, dof, p, valid) {
                    Extend::Trapped => break,
                    Extend::Advanced(_) => {}
                    Extend::Reached(j) => {
                        let (si, gi) = if a_is_start { (i, j) } else { (j, i) };
                        let mut path = join(ta, tb, si, gi)?;
                        shortcut(&mut path, p, valid, rng);
                        return Ok(path);
                    }
                }
            }
        }
        a_is_start = !a_is_start;
    }
    Err(MotionError::NotFound)
}

/// The path root(ta) → node `si` = node `gi` → root(tb).
fn join<const M: usize>(
    ta: &Tree<M>,
    tb: &Tree<M>,
    si: usize,
    gi: usize,
) -> Result<Path, MotionError> {
    let mut path = Path::new();
    let mut i = si;
    for _ in 0..M {
        path.push(ta.nodes[i]).map_err(|_| MotionError::Capacity)?;
        if ta.parent[i] == u16::MAX {
            break;
        }
        i = ta.parent[i] as usize;
    }
    path.reverse();
    let mut j = tb.parent[gi];
    for _ in 0..M {
        if j == u16::MAX {
            break;
        }
        path.push(tb.nodes[j as usize])
            .map_err(|_| MotionError::Capacity)?;
        j = tb.parent[j as usize];
    }
    Ok(path)
}

/// Random shortcuts: two waypoints joined directly where that move is valid.
pub fn shortcut(
    path: &mut Path,
    p: &RrtParams,
    valid: &mut impl Validity,
    rng: &mut impl rand_core::RngCore,
) {
    for _ in 0..p.shortcuts {
        if path.len() < 3 {
            return;
        }
        let a = uniform_below(rng, path.len());
        let b = uniform_below(rng, path.len());
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        if b <= a + 1 {
            continue;
        }
        if motion_valid(&path[a], &path[b], valid) {
            let mut kept = Path::new();
            for (i, q) in path.iter().enumerate() {
                if i <= a || i >= b {
                    // A subset of `path`, of the same capacity.
                    let _ = kept.push(*q);
                }
            }
            *path = kept;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::{Pose, Vec3};
    use crate::motion::kinematics::{Joint, JointKind};
    use rand_chacha::rand_core::SeedableRng;

    /// A planar two-link arm (1 m links) for readable obstacles: a wall the tip must go round.
    fn planar() -> Chain {
        let j = |x: f32| Joint {
            kind: JointKind::Revolute,
            origin: Pose::translation(x, 0.0, 0.0),
            axis: Vec3::z(),
            lower: -3.0,
            upper: 3.0,
            max_velocity: 1.0,
        };
        Chain::new(
            Pose::identity(),
            &[j(0.0), j(1.0)],
            Pose::translation(1.0, 0.0, 0.0),
        )
        .unwrap()
    }

    #[test]
    fn finds_a_path_round_a_wall_and_every_checked_state_is_free() {
        let chain = planar();
        // Forbidden: the tip inside a disc of 0.4 m at (0, 1.5).
        let free = |q: &Q| {
            let t = chain.fk(&q[..2]).translation.vector;
            (t - Vec3::new(0.0, 1.5, 0.0)).norm() > 0.4
        };
        let mut valid = FixedStep {
            valid: free,
            step: 0.02,
            dof: 2,
        };
        let start = [1.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let goal = [1.9, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut ta, mut tb) = (Tree::<1024>::new(), Tree::<1024>::new());
        let p = RrtParams::default();
        let path = rrt_connect(
            &MotionProblem {
                chain: &chain,
                start: &start,
                goal: &goal,
            },
            &mut valid,
            &p,
            &mut rng,
            &mut ta,
            &mut tb,
        )
        .unwrap();
        assert_eq!(path.first().unwrap()[..2], start[..2]);
        assert_eq!(path.last().unwrap()[..2], goal[..2]);
        // Re-check at a tenth of the planner's step: no state between waypoints collides.
        let mut fine = FixedStep {
            valid: free,
            step: 0.002,
            dof: 2,
        };
        for w in path.windows(2) {
            assert!(motion_valid(&w[0], &w[1], &mut fine));
        }
    }

    #[test]
    fn refuses_colliding_ends_and_gives_up_in_bounded_time() {
        let chain = planar();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let (mut ta, mut tb) = (Tree::<256>::new(), Tree::<256>::new());
        let p = RrtParams {
            max_iterations: 200,
            ..RrtParams::default()
        };
        let z = [0.0; MAX_JOINTS];
        let mut g = z;
        g[0] = 2.5;
        assert_eq!(
            rrt_connect(
                &MotionProblem {
                    chain: &chain,
                    start: &z,
                    goal: &g
                },
                &mut FixedStep {
                    valid: |_: &Q| false,
                    step: 0.02,
                    dof: 2
                },
                &p,
                &mut rng,
                &mut ta,
                &mut tb
            ),
            Err(MotionError::StartInCollision)
        );
        // The goal walled off: joint 0 may not cross 1.0.
        let mut only_left = FixedStep {
            valid: |q: &Q| q[0] < 1.0 || q[0] > 2.0,
            step: 0.02,
            dof: 2,
        };
        assert_eq!(
            rrt_connect(
                &MotionProblem {
                    chain: &chain,
                    start: &z,
                    goal: &g
                },
                &mut only_left,
                &p,
                &mut rng,
                &mut ta,
                &mut tb
            ),
            Err(MotionError::NotFound)
        );
    }

    #[test]
    fn an_edge_is_refused_when_a_state_on_it_collides_or_the_clearance_is_not_positive() {
        let a = [0.0; MAX_JOINTS];
        let mut b = a;
        b[0] = 1.0;
        // A thin wall at q0 = 0.5 is found at a step of 0.02 …
        let wall = |q: &Q| (q[0] - 0.5).abs() > 0.011;
        let mut v = FixedStep {
            valid: wall,
            step: 0.02,
            dof: 1,
        };
        assert!(!motion_valid(&a, &b, &mut v));
        // … and missed at 0.15: the step must fit the clearance, which is the caller's bound.
        let mut coarse = FixedStep {
            valid: wall,
            step: 0.15,
            dof: 1,
        };
        assert!(motion_valid(&a, &b, &mut coarse));
        let mut zero = FixedStep {
            valid: |_: &Q| true,
            step: 0.0,
            dof: 1,
        };
        assert!(!motion_valid(&a, &b, &mut zero));
        let mut nan = FixedStep {
            valid: |_: &Q| true,
            step: f32::NAN,
            dof: 1,
        };
        assert!(!motion_valid(&a, &b, &mut nan));
        // A zero-length edge is its one state.
        assert!(motion_valid(&a, &a, &mut zero));
    }
}
