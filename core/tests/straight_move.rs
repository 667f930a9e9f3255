//! Straight tool moves on the reference arm: the tool follows the segment between the two
//! poses everywhere along the joint waypoints, where the plain joint-space move between the
//! same two solutions bows away from it.

use gpmp_core::geometry::math::{Pose, Vec3};
use gpmp_core::motion::kinematics::{ik, ur5e, Chain, IkParams, MAX_JOINTS};
use gpmp_core::motion::rrt::{FixedStep, Q};
use gpmp_core::motion::straight::{deviation, straight_move, StraightError, StraightParams};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn unit(rng: &mut ChaCha8Rng) -> f32 {
    (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32
}

fn solve(chain: &Chain, p: &Pose, seed: &Q, rng: &mut ChaCha8Rng) -> Option<Q> {
    let s = ik(chain, p, &seed[..6], &IkParams::default(), rng).ok()?;
    let mut q = [0.0; MAX_JOINTS];
    q[..6].copy_from_slice(&s);
    Some(q)
}

fn lerp(a: &Q, b: &Q, t: f32) -> Q {
    let mut q = [0.0; MAX_JOINTS];
    for i in 0..MAX_JOINTS {
        q[i] = a[i] + (b[i] - a[i]) * t;
    }
    q
}

/// The largest distance and turn of the tool from the segment over 40 states per edge.
fn worst(chain: &Chain, a: &Pose, b: &Pose, path: &[Q]) -> (f32, f32) {
    let mut w = (0.0f32, 0.0f32);
    for e in path.windows(2) {
        for k in 0..=40 {
            let (d, r) = deviation(a, b, &chain.fk(&lerp(&e[0], &e[1], k as f32 / 40.0)[..6]));
            w = (w.0.max(d), w.1.max(r));
        }
    }
    w
}

/// Random arm poses over a table, each moved straight by 5–30 cm in a random direction.
fn moves(n: usize) -> Vec<(Q, Q)> {
    let chain = ur5e(Pose::identity(), Pose::translation(0.0, 0.0, 0.15));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut out = Vec::new();
    while out.len() < n {
        let mut qa = [0.0; MAX_JOINTS];
        for (i, x) in [-1.0f32, -2.0, 0.6, -2.5, -2.0, -1.0].iter().enumerate() {
            qa[i] = x + unit(&mut rng) * [2.0f32, 1.2, 1.6, 2.0, 1.0, 2.0][i];
        }
        let a = chain.fk(&qa[..6]);
        let dir = Vec3::new(
            unit(&mut rng) - 0.5,
            unit(&mut rng) - 0.5,
            unit(&mut rng) - 0.5,
        );
        if dir.norm() < 0.1 {
            continue;
        }
        let b = Pose::from_parts(
            (a.translation.vector + dir.normalize() * (0.05 + 0.25 * unit(&mut rng))).into(),
            a.rotation,
        );
        if let Some(qb) = solve(&chain, &b, &qa, &mut rng) {
            let jump = (0..6).map(|i| (qb[i] - qa[i]).abs()).fold(0.0, f32::max);
            if jump < 1.0 {
                out.push((qa, qb));
            }
        }
    }
    out
}

#[test]
fn the_tool_follows_the_segment_where_the_joint_move_bows() {
    let chain = ur5e(Pose::identity(), Pose::translation(0.0, 0.0, 0.15));
    let p = StraightParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut laid, mut bowed, mut split) = (0, 0, 0);
    for (qa, qb) in moves(200) {
        let (a, b) = (chain.fk(&qa[..6]), chain.fk(&qb[..6]));
        let plain = worst(&chain, &a, &b, &[qa, qb]);
        if plain.0 > p.position_tol || plain.1 > p.angle_tol {
            bowed += 1;
        }
        let mut free = FixedStep {
            valid: |_: &Q| true,
            step: 0.05,
            dof: 6,
        };
        let mut ik_at = |pose: &Pose, seed: &Q, _: &mut _| solve(&chain, pose, seed, &mut rng);
        let Ok(path) = straight_move(&chain, &qa, &qb, &p, &mut free, &mut ik_at) else {
            continue;
        };
        laid += 1;
        split += usize::from(path.len() > 2);
        assert_eq!((path[0], path[path.len() - 1]), (qa, qb));
        // Looked at three points an edge, the tool keeps within the tolerance there and within
        // half as much again between them.
        let (d, r) = worst(&chain, &a, &b, &path);
        assert!(d <= 1.5 * p.position_tol, "{d} m off the segment");
        assert!(
            r <= 1.5 * p.angle_tol,
            "{r} rad off the segment's orientation"
        );
    }
    assert!(laid >= 180, "{laid} of 200 moves laid");
    assert!(bowed >= 50, "only {bowed} plain moves bowed");
    assert!(split >= bowed / 2, "{split} split, {bowed} bowed");
}

#[test]
fn a_wall_across_the_segment_stops_it() {
    let chain = ur5e(Pose::identity(), Pose::translation(0.0, 0.0, 0.15));
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (qa, qb) = moves(1)[0];
    let (a, b) = (chain.fk(&qa[..6]), chain.fk(&qb[..6]));
    // A plane halfway between the two tool positions, normal to the move.
    let n = (b.translation.vector - a.translation.vector).normalize();
    let mid = 0.5 * (a.translation.vector + b.translation.vector);
    let mut walled = FixedStep {
        valid: |q: &Q| (chain.fk(&q[..6]).translation.vector - mid).dot(&n) < 0.0,
        step: 0.002,
        dof: 6,
    };
    let mut ik_at = |pose: &Pose, seed: &Q, _: &mut _| solve(&chain, pose, seed, &mut rng);
    let e = straight_move(
        &chain,
        &qa,
        &qb,
        &StraightParams::default(),
        &mut walled,
        &mut ik_at,
    );
    assert!(matches!(e, Err(StraightError::Collides)), "{e:?}");
}
