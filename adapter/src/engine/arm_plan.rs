//! From a planned pick-and-place to what the drives follow: its trajectory sampled at the drive
//! cycle, with the gripper's opening and closing as an axis of its own.

use gpmp_core::canopen::master::MAX_DRIVES;
use gpmp_core::motion::kinematics::MAX_JOINTS;
use gpmp_core::motion::pickplace::{ArmSetup, PickPlacePlan};
use gpmp_core::motion::rrt::Q;
use gpmp_core::motion::trajectory::{parameterise, TimingLimits};

use crate::io::bus_cycle::Sample;

/// The arm's timing limits: the URDF's velocities, accelerations of twice them per second.
pub fn timing_limits(arm: &ArmSetup, dt: f32) -> TimingLimits {
    let mut limits = TimingLimits {
        velocity: [1.0; MAX_JOINTS],
        acceleration: [1.0; MAX_JOINTS],
        dt,
    };
    for (i, j) in arm.chain.joints().iter().enumerate() {
        limits.velocity[i] = j.max_velocity;
        limits.acceleration[i] = 2.0 * j.max_velocity;
    }
    limits
}

/// How the gripper moves within a pick-and-place.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jaws {
    /// Jaw speed (m/s).
    pub speed: f32,
    /// How far past the object's width the jaws are told to close (m).
    pub squeeze: f32,
    /// Time the jaws dwell closed before the width is read and the lift begins (s).
    pub settle: f32,
}

/// The plan sampled every `dt`: the arm's joints, then the gripper's opening as the last axis
/// (`axes` axes in all). The jaws open to the plan's opening at the start, close at
/// `close_at` (the arm still) to the grasp width less the squeeze, dwell, and the sample after
/// the dwell is marked for reading the width; at `open_at` they open again, and close back to
/// their starting opening at home.
pub fn samples_for(
    plan: &PickPlacePlan,
    arm: &ArmSetup,
    jaws: &Jaws,
    axes: usize,
    start_opening: f32,
    dt: f32,
    buf: &mut Vec<Q>,
) -> Result<Vec<Sample>, String> {
    let dof = arm.chain.dof();
    if axes != dof + 1 || axes > MAX_DRIVES {
        return Err(format!("{axes} axes for a {dof}-joint arm and a gripper"));
    }
    if !(jaws.speed > 0.0 && dt > 0.0) {
        return Err("jaw speed and cycle must be positive".into());
    }
    let limits = timing_limits(arm, dt);
    let closed = (plan.grasp.width - jaws.squeeze).max(0.0);
    let mut out: Vec<Sample> = Vec::new();
    let mut width = start_opening;
    let sample = |q: &Q, w: f32, mark: bool| {
        let mut s = Sample {
            q: [0.0; MAX_DRIVES],
            mark,
        };
        s.q[..dof].copy_from_slice(&q[..dof]);
        s.q[dof] = w;
        s
    };
    // The jaws move to `to` with the arm held at `q`.
    let jaw_move = |out: &mut Vec<Sample>, q: &Q, from: f32, to: f32| {
        let steps = ((to - from).abs() / (jaws.speed * dt)).ceil().max(1.0) as usize;
        for k in 1..=steps {
            out.push(sample(
                q,
                from + (to - from) * k as f32 / steps as f32,
                false,
            ));
        }
    };
    let first = plan.waypoints.first().ok_or("the plan has no waypoints")?;
    jaw_move(&mut out, first, width, plan.opening);
    width = plan.opening;
    if buf.len() < 200_000 {
        buf.resize(200_000, [0.0; MAX_JOINTS]);
    }
    for (s, w) in plan.waypoints.windows(2).enumerate() {
        if s == plan.close_at {
            jaw_move(&mut out, &w[0], width, closed);
            width = closed;
            let dwell = (jaws.settle / dt).ceil() as usize;
            for k in 0..dwell.max(1) {
                out.push(sample(&w[0], width, k + 1 == dwell.max(1)));
            }
        }
        if s == plan.open_at {
            jaw_move(&mut out, &w[0], width, plan.opening);
            width = plan.opening;
        }
        let (n, _) = parameterise(w, dof, &limits, buf)
            .map_err(|e| format!("timing segment {s} of the plan: {e:?}"))?;
        // The first sample repeats the segment's start.
        for q in &buf[1..n] {
            out.push(sample(q, width, false));
        }
    }
    // The plan ends at home, after the retreat: the jaws opened at `open_at` above.
    let last = *plan.waypoints.last().ok_or("the plan has no waypoints")?;
    jaw_move(&mut out, &last, width, start_opening);
    Ok(out)
}
