//! The last line before a joint target leaves for a drive: whatever the planner produced, a
//! target is inside the joint's limits (the URDF's) and no farther from the last target sent
//! than the velocity limit allows in one cycle; not-a-number holds the last target. Then the
//! conversion to drive counts, refused if it would not fit the drive's 32-bit position.

/// One joint's limits.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointLimit {
    /// Lower position limit (rad).
    pub lower: f32,
    /// Upper position limit (rad).
    pub upper: f32,
    /// Velocity limit (rad/s).
    pub velocity: f32,
}

/// Why no safe target exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GuardError {
    /// The slices do not have one element per joint.
    Lengths,
    /// A limit is not finite, lower > upper, or the velocity is not positive.
    BadLimit {
        /// Which joint.
        joint: usize,
    },
    /// The cycle time is not a finite positive number.
    BadCycle,
    /// The last target is not finite, or so far outside the limits that one cycle cannot
    /// bring it inside: nothing may be sent (hold and report).
    Unreachable {
        /// Which joint.
        joint: usize,
    },
    /// The position in counts would overflow the drive's 32-bit position.
    CountsOverflow {
        /// Which joint.
        joint: usize,
    },
}

impl core::fmt::Display for GuardError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GuardError::Lengths => write!(f, "limits, last and wanted targets differ in length"),
            GuardError::BadLimit { joint } => write!(f, "joint {joint}: unusable limits"),
            GuardError::BadCycle => write!(f, "the cycle time must be finite and positive"),
            GuardError::Unreachable { joint } => write!(
                f,
                "joint {joint}: the last target cannot reach the limits within one cycle"
            ),
            GuardError::CountsOverflow { joint } => {
                write!(f, "joint {joint}: the target does not fit in 32-bit counts")
            }
        }
    }
}

impl core::error::Error for GuardError {}

/// What the clamp changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Clamped {
    /// Joints held at a limit.
    pub position: u32,
    /// Joints slowed to the velocity limit.
    pub velocity: u32,
    /// Joints whose wanted target was not a number (held at the last target).
    pub not_a_number: u32,
}

/// Writes into `out` the targets to send: `wanted` moved inside `[lower, upper]` and within
/// `velocity · dt` of `last`. An error leaves `out` untouched and means: send nothing.
pub fn clamp_targets(
    limits: &[JointLimit],
    last: &[f32],
    wanted: &[f32],
    dt: f32,
    out: &mut [f32],
) -> Result<Clamped, GuardError> {
    let n = limits.len();
    if last.len() != n || wanted.len() != n || out.len() != n {
        return Err(GuardError::Lengths);
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(GuardError::BadCycle);
    }
    // Check everything first, so that an error writes nothing.
    for (j, l) in limits.iter().enumerate() {
        let ok = l.lower.is_finite()
            && l.upper.is_finite()
            && l.lower <= l.upper
            && l.velocity.is_finite()
            && l.velocity > 0.0;
        if !ok {
            return Err(GuardError::BadLimit { joint: j });
        }
        let step = l.velocity * dt;
        let reachable =
            last[j].is_finite() && last[j] >= l.lower - step && last[j] <= l.upper + step;
        if !reachable {
            return Err(GuardError::Unreachable { joint: j });
        }
    }
    let mut c = Clamped::default();
    for j in 0..n {
        let l = limits[j];
        let step = l.velocity * dt;
        let mut t = wanted[j];
        if t.is_nan() {
            c.not_a_number += 1;
            t = last[j];
        }
        let window = ((last[j] - step).max(l.lower), (last[j] + step).min(l.upper));
        if t < l.lower || t > l.upper {
            c.position += 1;
        }
        let inside = t.clamp(l.lower, l.upper);
        if inside < window.0 || inside > window.1 {
            c.velocity += 1;
        }
        out[j] = inside.clamp(window.0, window.1);
    }
    Ok(c)
}

/// A position in drive counts (`counts_per_rad` counts per radian), rounded.
pub fn to_counts(joint: usize, rad: f32, counts_per_rad: f32) -> Result<i32, GuardError> {
    let c = libm::roundf(rad * counts_per_rad);
    if c.is_finite() && c >= i32::MIN as f32 && c <= i32::MAX as f32 {
        Ok(c as i32)
    } else {
        Err(GuardError::CountsOverflow { joint })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limit() -> impl Strategy<Value = JointLimit> {
        (-6.0f32..0.0, 0.0f32..6.0, 0.1f32..4.0).prop_map(|(lower, upper, velocity)| JointLimit {
            lower,
            upper,
            velocity,
        })
    }

    proptest! {
        /// Whatever is wanted — far outside, NaN, infinite — what is sent is inside the limits
        /// and within one cycle's velocity of the last target; a target that was already fine
        /// is sent unchanged.
        #[test]
        fn what_is_sent_is_always_inside_the_limits_and_the_velocity(
            l in proptest::collection::vec(limit(), 6),
            last_frac in proptest::collection::vec(0.0f32..1.0, 6),
            wanted in proptest::collection::vec(
                prop_oneof![-100.0f32..100.0, Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)],
                6,
            ),
            dt in 0.001f32..0.01,
        ) {
            let mut last = [0.0f32; 6];
            for j in 0..6 {
                last[j] = l[j].lower + last_frac[j] * (l[j].upper - l[j].lower);
            }
            let mut out = [0.0f32; 6];
            clamp_targets(&l, &last, &wanted, dt, &mut out).unwrap();
            for j in 0..6 {
                prop_assert!(out[j] >= l[j].lower && out[j] <= l[j].upper);
                prop_assert!((out[j] - last[j]).abs() <= l[j].velocity * dt * (1.0 + 1e-5) + 1e-6);
                let fine = wanted[j] >= l[j].lower
                    && wanted[j] <= l[j].upper
                    && (wanted[j] - last[j]).abs() <= l[j].velocity * dt;
                if fine {
                    prop_assert_eq!(out[j], wanted[j]);
                }
            }
        }
    }

    #[test]
    fn bad_input_sends_nothing() {
        let l = [JointLimit {
            lower: -1.0,
            upper: 1.0,
            velocity: 1.0,
        }];
        let mut out = [7.0f32];
        let bad = [
            clamp_targets(&l, &[0.0], &[0.5], 0.0, &mut out),
            clamp_targets(&l, &[0.0, 0.0], &[0.5], 0.004, &mut out),
            clamp_targets(&l, &[f32::NAN], &[0.5], 0.004, &mut out),
            clamp_targets(&l, &[3.0], &[0.5], 0.004, &mut out),
            clamp_targets(
                &[JointLimit {
                    lower: 1.0,
                    upper: -1.0,
                    velocity: 1.0,
                }],
                &[0.0],
                &[0.5],
                0.004,
                &mut out,
            ),
        ];
        assert!(bad.iter().all(Result::is_err), "{bad:?}");
        assert_eq!(out, [7.0]);
        // Just outside by less than a cycle's step: brought inside.
        let c = clamp_targets(&l, &[1.002], &[1.5], 0.004, &mut out).unwrap();
        assert_eq!(out, [1.0]);
        assert_eq!(c.position, 1);
        assert_eq!(to_counts(0, 1.0, 1000.0), Ok(1000));
        assert!(to_counts(0, 1e9, 1e6).is_err());
        assert!(to_counts(0, f32::NAN, 1.0).is_err());
    }
}
