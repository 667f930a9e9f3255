//! Time-parameterised paths respect every joint's position (they stay between the waypoints,
//! which lie within the limits), speed and acceleration limits; bad limits and small buffers
//! are errors.

use gpmp_core::motion::kinematics::MAX_JOINTS;
use gpmp_core::motion::rrt::Q;
use gpmp_core::motion::trajectory::{parameterise, TimingError, TimingLimits};
use proptest::prelude::*;

fn limits() -> TimingLimits {
    let mut v = [0.0; MAX_JOINTS];
    let mut a = [0.0; MAX_JOINTS];
    for i in 0..MAX_JOINTS {
        v[i] = 1.0 + i as f32 * 0.5;
        a[i] = 2.0 + i as f32;
    }
    TimingLimits {
        velocity: v,
        acceleration: a,
        dt: 0.004,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]
    /// Every sample stays within the waypoints' range on every joint (so within the joint
    /// limits that hold the waypoints), respects the speed and acceleration limits, and the
    /// path's ends are hit.
    #[test]
    fn samples_respect_the_limits(pts in prop::collection::vec(prop::collection::vec(-3.0f32..3.0, 6), 2..6)) {
        let path: Vec<Q> = pts.iter().map(|p| { let mut q = [0.0; MAX_JOINTS]; q[..6].copy_from_slice(p); q }).collect();
        let l = limits();
        let mut out = vec![[0.0; MAX_JOINTS]; 100_000];
        let (n, _) = parameterise(&path, 6, &l, &mut out).unwrap();
        prop_assert_eq!(out[0], path[0]);
        prop_assert_eq!(out[n - 1], *path.last().unwrap());
        for q in &out[..n] {
            for i in 0..6 {
                let lo = path.iter().map(|p| p[i]).fold(f32::INFINITY, f32::min);
                let hi = path.iter().map(|p| p[i]).fold(f32::NEG_INFINITY, f32::max);
                prop_assert!(q[i] >= lo - 1e-5 && q[i] <= hi + 1e-5, "joint {} at {} outside [{}, {}]", i, q[i], lo, hi);
            }
        }
        for k in 1..n {
            for i in 0..6 {
                let v = (out[k][i] - out[k - 1][i]) / l.dt;
                prop_assert!(v.abs() <= l.velocity[i] * 1.001 + 1e-3, "speed {} > {}", v, l.velocity[i]);
                if k + 1 < n {
                    let acc = (out[k + 1][i] - 2.0 * out[k][i] + out[k - 1][i]) / (l.dt * l.dt);
                    prop_assert!(acc.abs() <= l.acceleration[i] * 1.01 + 0.5, "acceleration {} > {}", acc, l.acceleration[i]);
                }
            }
        }
    }
}

#[test]
fn bad_limits_and_small_buffers_are_errors() {
    let mut l = limits();
    l.velocity[0] = 0.0;
    let path = [[0.0; MAX_JOINTS], [1.0; MAX_JOINTS]];
    let mut out = [[0.0; MAX_JOINTS]; 10];
    assert_eq!(
        parameterise(&path, 6, &l, &mut out),
        Err(TimingError::BadLimits)
    );
    assert_eq!(
        parameterise(&path, 6, &limits(), &mut out),
        Err(TimingError::Capacity)
    );
}
