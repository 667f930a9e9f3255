//! Serial kinematic chains as a URDF describes them (a fixed origin per joint, then a motion
//! about or along the joint's axis), their forward kinematics, and a bounded numeric inverse
//! kinematics by damped least squares.

use crate::geometry::math::{Point3, Pose, Vec3};
use nalgebra::{SMatrix, SVector, Translation3, Unit, UnitQuaternion};

/// Most joints a chain holds.
pub const MAX_JOINTS: usize = 8;

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum JointKind {
    /// Rotation about the axis (rad).
    Revolute,
    /// Translation along the axis (m).
    Prismatic,
}

/// One actuated joint: URDF's `<origin>` (parent link → joint frame at q = 0), `<axis>` in the
/// joint frame, `<limit>`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Joint {
    /// Kind of motion.
    pub kind: JointKind,
    /// `parent_from_joint` at q = 0.
    pub origin: Pose,
    /// Unit axis in the joint frame.
    pub axis: Vec3,
    /// Lower position limit.
    pub lower: f32,
    /// Upper position limit.
    pub upper: f32,
    /// Largest speed (rad/s or m/s).
    pub max_velocity: f32,
}

impl Joint {
    /// `parent_from_child` at position `q`.
    pub fn transform(&self, q: f32) -> Pose {
        let motion = match self.kind {
            JointKind::Revolute => Pose::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Unit::new_unchecked(self.axis), q),
            ),
            JointKind::Prismatic => Pose::from_parts(
                Translation3::from(self.axis * q),
                UnitQuaternion::identity(),
            ),
        };
        self.origin * motion
    }
}

/// Why a chain was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChainError {
    /// More joints than [`MAX_JOINTS`].
    TooManyJoints,
    /// Joint `n` has an axis that is not a finite non-zero vector.
    BadAxis(usize),
    /// Joint `n` has limits that are not finite with lower ≤ upper, or a non-positive speed.
    BadLimits(usize),
}

impl core::fmt::Display for ChainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ChainError::TooManyJoints => {
                write!(f, "the chain has more than {MAX_JOINTS} actuated joints")
            }
            ChainError::BadAxis(i) => {
                write!(f, "joint {i}: the axis must be a finite non-zero vector")
            }
            ChainError::BadLimits(i) => write!(
                f,
                "joint {i}: limits must be finite with lower <= upper and a positive velocity"
            ),
        }
    }
}

impl core::error::Error for ChainError {}

/// A serial chain from the robot's base to its tool frame.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Chain {
    /// `world_from_base`.
    pub base: Pose,
    joints: heapless::Vec<Joint, MAX_JOINTS>,
    /// `last_link_from_tool` (the fixed joints after the last actuated one).
    pub tool: Pose,
    /// The closed-form IK of a UR-class arm, where this chain is one.
    analytic: Option<crate::motion::ur_ik::UrGeometry>,
}

/// Joint positions of a chain.
pub type Config = heapless::Vec<f32, MAX_JOINTS>;

impl Chain {
    /// A chain, checked (axes normalised).
    pub fn new(base: Pose, joints: &[Joint], tool: Pose) -> Result<Self, ChainError> {
        let mut js = heapless::Vec::new();
        for (i, j) in joints.iter().enumerate() {
            let n = j.axis.norm();
            if !(n.is_finite() && n > 1e-9) {
                return Err(ChainError::BadAxis(i));
            }
            if !(j.lower.is_finite()
                && j.upper.is_finite()
                && j.lower <= j.upper
                && j.max_velocity.is_finite()
                && j.max_velocity > 0.0)
            {
                return Err(ChainError::BadLimits(i));
            }
            js.push(Joint {
                axis: j.axis / n,
                ..*j
            })
            .map_err(|_| ChainError::TooManyJoints)?;
        }
        Ok(Self {
            base,
            joints: js,
            tool,
            analytic: None,
        })
    }

    /// The chain with a closed-form IK; the caller vouches that the geometry is this chain's
    /// (the IK checks every solution by FK all the same and drops one that misses).
    pub fn with_analytic(mut self, g: crate::motion::ur_ik::UrGeometry) -> Self {
        self.analytic = Some(g);
        self
    }

    /// The closed-form IK geometry, if any.
    pub fn analytic(&self) -> Option<&crate::motion::ur_ik::UrGeometry> {
        self.analytic.as_ref()
    }

    /// The actuated joints, base first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Whether every position lies within its limits.
    pub fn within_limits(&self, q: &[f32]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.joints)
                .all(|(x, j)| *x >= j.lower && *x <= j.upper)
    }

    /// `world_from_tool` at `q` (missing entries count as 0).
    pub fn fk(&self, q: &[f32]) -> Pose {
        let mut t = self.base;
        for (i, j) in self.joints.iter().enumerate() {
            t *= j.transform(q.get(i).copied().unwrap_or(0.0));
        }
        t * self.tool
    }

    /// `world_from_joint_frame` of every joint at `q` (after its motion), then the tool.
    pub fn frames(&self, q: &[f32], out: &mut [Pose; MAX_JOINTS + 1]) {
        let mut t = self.base;
        for (i, j) in self.joints.iter().enumerate() {
            t *= j.transform(q.get(i).copied().unwrap_or(0.0));
            out[i] = t;
        }
        out[self.joints.len()] = t * self.tool;
    }

    /// The geometric Jacobian of the tool (rows: linear, angular velocity in the world).
    fn jacobian(&self, q: &[f32]) -> SMatrix<f32, 6, MAX_JOINTS> {
        let mut frames = [Pose::identity(); MAX_JOINTS + 1];
        self.frames(q, &mut frames);
        let tip = Point3::from(frames[self.dof()].translation.vector);
        let mut jac = SMatrix::<f32, 6, MAX_JOINTS>::zeros();
        for (i, j) in self.joints.iter().enumerate() {
            let f = frames[i];
            let axis = f.rotation * j.axis;
            let (lin, ang) = match j.kind {
                JointKind::Revolute => (
                    axis.cross(&(tip - Point3::from(f.translation.vector))),
                    axis,
                ),
                JointKind::Prismatic => (axis, Vec3::zeros()),
            };
            for r in 0..3 {
                jac[(r, i)] = lin[r];
                jac[(r + 3, i)] = ang[r];
            }
        }
        jac
    }
}

/// Settings of [`ik`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkParams {
    /// Iterations per attempt.
    pub iterations: u16,
    /// Attempts (the first from the seed, the others from random configurations).
    pub attempts: u16,
    /// Position tolerance (m).
    pub position_tol: f32,
    /// Orientation tolerance (rad).
    pub angle_tol: f32,
    /// Damping λ of the least squares.
    pub damping: f32,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            iterations: 100,
            attempts: 8,
            position_tol: 1e-4,
            angle_tol: 1e-3,
            damping: 0.05,
        }
    }
}

/// The target was not reached within the bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unreachable {
    /// Smallest position error found (m).
    pub position_error: f32,
}

fn pose_error(current: &Pose, target: &Pose) -> SVector<f32, 6> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    SVector::<f32, 6>::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Joint positions that put the tool at `target`, within the limits: damped least squares from
/// `seed`, then from random configurations; every loop bounded.
pub fn ik(
    chain: &Chain,
    target: &Pose,
    seed: &[f32],
    p: &IkParams,
    rng: &mut impl rand_core::RngCore,
) -> Result<Config, Unreachable> {
    ik_accepting(chain, target, seed, p, rng, |_| true)
}

/// [`ik`], keeping only solutions `accept` takes (e.g. collision-free ones): an attempt that
/// converges to a refused solution gives way to the next start.
pub fn ik_accepting(
    chain: &Chain,
    target: &Pose,
    seed: &[f32],
    p: &IkParams,
    rng: &mut impl rand_core::RngCore,
    mut accept: impl FnMut(&[f32]) -> bool,
) -> Result<Config, Unreachable> {
    if let Some(g) = chain.analytic() {
        return ik_closed_form(chain, g, target, seed, p, accept);
    }
    let n = chain.dof();
    let mut best = f32::INFINITY;
    for attempt in 0..p.attempts.max(1) {
        let mut q = Config::new();
        for (i, j) in chain.joints().iter().enumerate() {
            let start = if attempt == 0 {
                seed.get(i).copied().unwrap_or(0.0)
            } else {
                let u = (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
                j.lower + (j.upper - j.lower) * u
            };
            // One value per joint: dof ≤ MAX_JOINTS, the capacity.
            let _ = q.push(start.clamp(j.lower, j.upper));
        }
        for _ in 0..p.iterations {
            let e = pose_error(&chain.fk(&q), target);
            let (ep, er) = (
                libm::sqrtf(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]),
                libm::sqrtf(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]),
            );
            best = best.min(ep);
            if ep <= p.position_tol && er <= p.angle_tol {
                if accept(&q) {
                    return Ok(q);
                }
                break;
            }
            let j = chain.jacobian(&q);
            // dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e
            let jjt =
                j * j.transpose() + SMatrix::<f32, 6, 6>::identity() * (p.damping * p.damping);
            let Some(inv) = jjt.try_inverse() else { break };
            let dq = j.transpose() * (inv * e);
            for (i, jt) in chain.joints().iter().enumerate().take(n) {
                q[i] = (q[i] + dq[i]).clamp(jt.lower, jt.upper);
            }
        }
    }
    Err(Unreachable {
        position_error: best,
    })
}

/// [`ik_accepting`] for a chain with a closed form: every solution, moved by whole turns to lie
/// within the limits as near the seed as it can, checked by FK, nearest the seed first.
fn ik_closed_form(
    chain: &Chain,
    g: &crate::motion::ur_ik::UrGeometry,
    target: &Pose,
    seed: &[f32],
    p: &IkParams,
    mut accept: impl FnMut(&[f32]) -> bool,
) -> Result<Config, Unreachable> {
    let tau = core::f32::consts::TAU;
    let seed_at = |i: usize| seed.get(i).copied().unwrap_or(0.0);
    let flange = g.flange_for(&chain.base, target);
    let mut found: heapless::Vec<(f32, Config), 8> = heapless::Vec::new();
    let mut best = f32::INFINITY;
    for sol in g.solve_flange(&flange, seed_at(5)) {
        let mut q = Config::new();
        for (i, j) in chain.joints().iter().enumerate().take(6) {
            // The whole-turn shift nearest the seed that lies within the limits.
            let k0 = libm::roundf((seed_at(i) - sol[i]) / tau);
            let best_k = [k0, k0 - 1.0, k0 + 1.0, k0 - 2.0, k0 + 2.0]
                .into_iter()
                .map(|k| sol[i] + k * tau)
                .filter(|x| *x >= j.lower && *x <= j.upper)
                .min_by(|a, b| {
                    (a - seed_at(i))
                        .abs()
                        .partial_cmp(&(b - seed_at(i)).abs())
                        .unwrap_or(core::cmp::Ordering::Equal)
                });
            match best_k {
                Some(x) => {
                    // One value per joint: dof ≤ MAX_JOINTS, the capacity.
                    let _ = q.push(x);
                }
                None => break,
            }
        }
        if q.len() != chain.dof() {
            continue;
        }
        let e = pose_error(&chain.fk(&q), target);
        let ep = libm::sqrtf(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        let er = libm::sqrtf(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
        best = best.min(ep);
        if ep > p.position_tol || er > p.angle_tol {
            continue;
        }
        let d: f32 = (0..q.len()).map(|i| (q[i] - seed_at(i)).abs()).sum();
        // solve_flange yields at most 8 solutions, the capacity.
        let _ = found.push((d, q));
    }
    found.sort_unstable_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(core::cmp::Ordering::Equal));
    for (_, q) in found {
        if accept(&q) {
            return Ok(q);
        }
    }
    Err(Unreachable {
        position_error: best,
    })
}

/// The UR5e arm from its published DH parameters (Universal Robots: d1 = 0.1625,
/// a2 = −0.425, a3 = −0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m; α = π/2, 0, 0, π/2,
/// −π/2, 0), as URDF-style joints about z, base at `base`, tool `tool` past the flange.
pub fn ur5e(base: Pose, tool: Pose) -> Chain {
    let (d, a, alpha) = ur5e_dh();
    let mut joints = [Joint {
        kind: JointKind::Revolute,
        origin: Pose::identity(),
        axis: Vec3::z(),
        lower: -core::f32::consts::TAU,
        upper: core::f32::consts::TAU,
        max_velocity: core::f32::consts::PI,
    }; 6];
    // Standard DH: T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i). As URDF joints (origin, then rotation
    // about z), joint i's origin is the previous DH link's Tz(d) Tx(a) Rx(α) tail.
    let mut prev = Pose::identity();
    for i in 0..6 {
        joints[i].origin = prev;
        // Tz(d) Tx(a) is the translation (a, 0, d) in the frame turned by θ.
        prev = Pose::translation(a[i], 0.0, d[i])
            * UnitQuaternion::from_axis_angle(&Vec3::x_axis(), alpha[i]);
    }
    for (i, j) in joints.iter_mut().enumerate() {
        if i >= 3 {
            j.max_velocity = core::f32::consts::TAU;
        }
    }
    let geometry = crate::motion::ur_ik::UrGeometry {
        d1: d[0],
        a2: a[1],
        a3: a[2],
        d4: d[3],
        d5: d[4],
        d6: d[5],
        tool_from_flange: tool.inverse(),
    };
    Chain::new(base, &joints, prev * tool)
        .unwrap_or_else(|_| unreachable!("the UR5e table is valid"))
        .with_analytic(geometry)
}

/// `chain` with the UR5e's closed-form IK attached if it is a UR5e — whatever its base, its
/// tool and the way its URDF writes the joint origins: FK must agree with the DH arm's (same
/// base, same tool) to 1e-5 m and 1e-4 rad on 32 spread configurations. Any other chain is
/// returned as it is (and solved numerically).
pub fn with_ur5e_closed_form(chain: Chain) -> Chain {
    if chain.dof() != 6 || chain.analytic().is_some() {
        return chain;
    }
    let (d, _, _) = ur5e_dh();
    // The DH flange lies d6 along the last joint's z: the chain's tool seen from there.
    let tool = Pose::translation(0.0, 0.0, d[5]).inverse() * chain.tool;
    let dh = ur5e(chain.base, tool);
    let same = (0..32).all(|k| {
        let q: [f32; 6] = core::array::from_fn(|i| {
            let x = libm::sinf(1.7 * (k * 6 + i) as f32 + 0.3) * 3.0;
            x.clamp(chain.joints()[i].lower, chain.joints()[i].upper)
        });
        let (a, b) = (chain.fk(&q), dh.fk(&q));
        (a.translation.vector - b.translation.vector).norm() < 1e-5
            && a.rotation.angle_to(&b.rotation) < 1e-4
    });
    match (same, dh.analytic()) {
        (true, Some(g)) => chain.with_analytic(*g),
        _ => chain,
    }
}

/// The UR5e's DH table (d, a, α).
pub fn ur5e_dh() -> ([f32; 6], [f32; 6], [f32; 6]) {
    let h = core::f32::consts::FRAC_PI_2;
    (
        [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
        [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
        [h, 0.0, 0.0, h, -h, 0.0],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    /// FK from the DH product, written out independently of the chain.
    fn dh_fk(q: &[f32]) -> Pose {
        let (d, a, alpha) = ur5e_dh();
        let mut m = nalgebra::Matrix4::<f32>::identity();
        for i in 0..6 {
            let (ct, st) = (libm::cosf(q[i]), libm::sinf(q[i]));
            let (ca, sa) = (libm::cosf(alpha[i]), libm::sinf(alpha[i]));
            #[rustfmt::skip]
            let t = nalgebra::Matrix4::new(
                ct, -st * ca, st * sa, a[i] * ct,
                st, ct * ca, -ct * sa, a[i] * st,
                0.0, sa, ca, d[i],
                0.0, 0.0, 0.0, 1.0,
            );
            m *= t;
        }
        let r = nalgebra::Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
        Pose::from_parts(
            Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    #[test]
    fn fk_agrees_with_the_dh_product_and_ik_round_trips() {
        let closed = ur5e(Pose::identity(), Pose::identity());
        // The same chain without its closed form: the numeric solver.
        let chain = Chain::new(closed.base, closed.joints(), closed.tool).unwrap();
        assert!(chain.analytic().is_none() && closed.analytic().is_some());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut u = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
        let mut rng2 = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut solved = 0;
        for _ in 0..50 {
            let q: [f32; 6] = [
                u() * 3.0,
                u() * 2.0,
                u() * 2.5,
                u() * 3.0,
                u() * 3.0,
                u() * 3.0,
            ];
            let a = chain.fk(&q);
            let b = dh_fk(&q);
            assert!(
                (a.translation.vector - b.translation.vector).norm() < 1e-5,
                "fk differs: {:?} vs {:?}",
                a.translation,
                b.translation
            );
            assert!(a.rotation.angle_to(&b.rotation) < 1e-4);
            // IK from a perturbed seed reaches the same tool pose.
            let seed: [f32; 6] = core::array::from_fn(|i| q[i] + 0.3);
            if let Ok(sol) = ik(&chain, &a, &seed, &IkParams::default(), &mut rng2) {
                let back = chain.fk(&sol);
                assert!((back.translation.vector - a.translation.vector).norm() < 2e-4);
                assert!(chain.within_limits(&sol));
                solved += 1;
            }
        }
        assert!(solved >= 45, "IK solved {solved}/50");
        // Out of reach: 3 m away.
        let far = Pose::translation(3.0, 0.0, 0.0);
        assert!(ik(&chain, &far, &[0.0; 6], &IkParams::default(), &mut rng2).is_err());
        assert!(ik(&closed, &far, &[0.0; 6], &IkParams::default(), &mut rng2).is_err());
    }

    /// The closed form, on an arm with a base and a tool offset: every solution reaches the
    /// target, the configuration the target came from is among them, and most poses have all
    /// eight.
    #[test]
    fn the_closed_form_finds_every_branch() {
        let base = Pose::from_parts(
            Translation3::new(0.5, 0.75, 0.02),
            UnitQuaternion::from_euler_angles(0.01, -0.02, -1.57),
        );
        let chain = ur5e(base, Pose::translation(0.0, 0.01, 0.15));
        let g = *chain.analytic().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut u = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
        let mut eight = 0;
        for _ in 0..200 {
            let q: [f32; 6] = core::array::from_fn(|_| u() * 3.1);
            let target = chain.fk(&q);
            let sols = g.solve_flange(&g.flange_for(&chain.base, &target), q[5]);
            eight += usize::from(sols.len() == 8);
            let mut original = false;
            for s in &sols {
                let back = chain.fk(s);
                assert!(
                    (back.translation.vector - target.translation.vector).norm() < 1e-4,
                    "{q:?} → {s:?}"
                );
                assert!(back.rotation.angle_to(&target.rotation) < 1e-3);
                let same = (0..6).all(|i| {
                    let d = (s[i] - q[i]).rem_euclid(core::f32::consts::TAU);
                    d.min(core::f32::consts::TAU - d) < 2e-3
                });
                original |= same;
            }
            assert!(original, "{q:?} not among {sols:?}");
            // And through `ik`: away from the elbow and wrist singularities (where two branches
            // meet), the solution nearest a seed close to q is q.
            if libm::sinf(q[2]).abs() < 0.1 || libm::sinf(q[4]).abs() < 0.1 {
                continue;
            }
            let seed: [f32; 6] = core::array::from_fn(|i| q[i] + 0.05);
            let sol = ik(&chain, &target, &seed, &IkParams::default(), &mut rng2()).unwrap();
            assert!(
                (0..6).all(|i| (sol[i] - q[i]).abs() < 2e-3),
                "{q:?} → {sol:?}"
            );
        }
        // Measured: 148 of 200 (the other branches of the rest lie out of reach).
        assert!(eight > 120, "{eight}/200 with eight solutions");
    }

    fn rng2() -> rand_chacha::ChaCha8Rng {
        rand_chacha::ChaCha8Rng::seed_from_u64(1)
    }

    #[test]
    fn bad_chains_are_refused() {
        let j = Joint {
            kind: JointKind::Revolute,
            origin: Pose::identity(),
            axis: Vec3::zeros(),
            lower: -1.0,
            upper: 1.0,
            max_velocity: 1.0,
        };
        assert_eq!(
            Chain::new(Pose::identity(), &[j], Pose::identity()),
            Err(ChainError::BadAxis(0))
        );
        let j2 = Joint {
            axis: Vec3::z(),
            lower: 1.0,
            upper: -1.0,
            ..j
        };
        assert_eq!(
            Chain::new(Pose::identity(), &[j2], Pose::identity()),
            Err(ChainError::BadLimits(0))
        );
        let j3 = Joint {
            axis: Vec3::z(),
            ..j
        };
        assert_eq!(
            Chain::new(Pose::identity(), &[j3; 9], Pose::identity()),
            Err(ChainError::TooManyJoints)
        );
    }
}
