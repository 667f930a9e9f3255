//! Time parameterisation of a joint path under per-joint velocity and acceleration limits,
//! sampled at the drive cycle: each straight segment runs a trapezoidal velocity profile,
//! starting and ending at rest, scaled so the joint that needs longest sets its pace and no
//! joint exceeds its limits.

use crate::motion::rrt::{MAX_PATH, Q};

/// Per-joint limits and the sampling period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimingLimits {
    /// Largest speed per joint (rad/s).
    pub velocity: Q,
    /// Largest acceleration per joint (rad/s²).
    pub acceleration: Q,
    /// Sampling period (s; 0.004 for a 4 ms drive cycle).
    pub dt: f32,
}

/// Why no trajectory came out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimingError {
    /// A limit is not finite and positive, or dt is not.
    BadLimits,
    /// The samples do not fit the buffer.
    Capacity,
}

impl core::fmt::Display for TimingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            TimingError::BadLimits => {
                "a velocity or acceleration limit, or the cycle, is not finite and positive"
            }
            TimingError::Capacity => "the trajectory's samples do not fit the buffer",
        })
    }
}

impl core::error::Error for TimingError {}

/// Duration of the normalised trapezoid s: 0 → 1 with peak speed `v` and acceleration `a`.
fn trapezoid_time(v: f32, a: f32) -> (f32, f32) {
    // Accelerate for v/a; if that already covers half the way, it is a triangle.
    let t_acc = v / a;
    if a * t_acc * t_acc >= 1.0 {
        let t = libm::sqrtf(1.0 / a);
        (2.0 * t, t)
    } else {
        (t_acc * 2.0 + (1.0 - a * t_acc * t_acc) / v, t_acc)
    }
}

fn trapezoid_s(t: f32, total: f32, t_acc: f32, a: f32) -> f32 {
    let v = a * t_acc;
    if t <= 0.0 {
        0.0
    } else if t < t_acc {
        0.5 * a * t * t
    } else if t <= total - t_acc {
        0.5 * a * t_acc * t_acc + v * (t - t_acc)
    } else if t < total {
        let r = total - t;
        1.0 - 0.5 * a * r * r
    } else {
        1.0
    }
}

/// Samples `path` (dof joints) into `out` at `limits.dt`; returns the number of samples and
/// the duration (s). The first sample is the start, the last the goal.
pub fn parameterise(
    path: &[Q],
    dof: usize,
    limits: &TimingLimits,
    out: &mut [Q],
) -> Result<(usize, f32), TimingError> {
    if !(limits.dt.is_finite() && limits.dt > 0.0)
        || (0..dof).any(|i| {
            !(limits.velocity[i].is_finite()
                && limits.velocity[i] > 0.0
                && limits.acceleration[i].is_finite()
                && limits.acceleration[i] > 0.0)
        })
    {
        return Err(TimingError::BadLimits);
    }
    let mut n = 0;
    let mut push = |q: Q| -> Result<(), TimingError> {
        if n >= out.len() {
            return Err(TimingError::Capacity);
        }
        out[n] = q;
        n += 1;
        Ok(())
    };
    let Some(first) = path.first() else {
        return Ok((0, 0.0));
    };
    push(*first)?;
    let mut total_time = 0.0;
    for w in path.windows(2).take(MAX_PATH) {
        let (a, b) = (w[0], w[1]);
        // Normalised limits: the joint with the least slack per unit of its own travel decides.
        let (mut vs, mut as_) = (f32::INFINITY, f32::INFINITY);
        for i in 0..dof {
            let d = (b[i] - a[i]).abs();
            if d > 0.0 {
                vs = vs.min(limits.velocity[i] / d);
                as_ = as_.min(limits.acceleration[i] / d);
            }
        }
        if !vs.is_finite() {
            continue;
        }
        let (t, t_acc) = trapezoid_time(vs, as_);
        let steps = libm::ceilf(t / limits.dt) as usize;
        for k in 1..=steps {
            let s = trapezoid_s(k as f32 * limits.dt, t, t_acc, as_);
            let mut q = if k == steps { b } else { a };
            if k < steps {
                for i in 0..dof {
                    q[i] = a[i] + (b[i] - a[i]) * s;
                }
            }
            push(q)?;
        }
        total_time += steps as f32 * limits.dt;
    }
    Ok((n, total_time))
}
