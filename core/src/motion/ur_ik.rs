//! Closed-form inverse kinematics of Universal-Robots-class arms (after Hawkins 2013,
//! "Analytic inverse kinematics for the Universal Robots UR-5/UR-10 arms", derived here for
//! the standard DH convention `T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)` with
//! `α = (π/2, 0, 0, π/2, −π/2, 0)`, `d₂ = d₃ = 0`, `a₁ = a₄ = a₅ = a₆ = 0`): up to eight
//! solutions — shoulder left/right × wrist flip × elbow up/down — in a few microseconds, where
//! a numeric solver needs restarts and may miss the one branch that is free.
//!
//! With `z₁ = (sin θ₁, −cos θ₁, 0)` the shared direction of joints 2–4:
//! - the wrist centre `p₀₅ = p − d₆ z₆` lies `d₄` along `z₁`: `θ₁ = φ + asin(d₄/R)` or
//!   `φ + π − asin(d₄/R)`, `(R, φ)` the polar form of `p₀₅`'s x and y;
//! - `z₁` seen from the tool is `(s₅c₆, −s₅s₆, c₅)`: `c₅ = z₆·z₁`, `θ₆ = atan2(−y₆·z₁, x₆·z₁)`;
//! - joints 2 and 3 are a planar pair reaching frame 4's origin `(x, y)` in frame 1, and
//!   `θ₂ + θ₃ + θ₄` is the turn of frame 4 about `z₁`.

use crate::geometry::math::{Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

/// The geometry an arm needs for the closed form: its DH lengths and where the chain's tool
/// frame sits on the DH flange.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct UrGeometry {
    /// d₁ (m).
    pub d1: f32,
    /// a₂ (m, negative on UR arms).
    pub a2: f32,
    /// a₃ (m).
    pub a3: f32,
    /// d₄ (m).
    pub d4: f32,
    /// d₅ (m).
    pub d5: f32,
    /// d₆ (m).
    pub d6: f32,
    /// `tool_from_flange`: the DH frame 6 seen from the chain's tool frame.
    pub tool_from_flange: Pose,
}

/// Solutions of one target, each angle in (−π, π].
pub type Solutions = heapless::Vec<[f32; 6], 8>;

fn dh(theta: f32, d: f32, a: f32, alpha: f32) -> Pose {
    Pose::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vec3::z_axis(), theta),
    ) * Pose::from_parts(
        Translation3::new(a, 0.0, d),
        UnitQuaternion::from_axis_angle(&Vec3::x_axis(), alpha),
    )
}

fn wrap(a: f32) -> f32 {
    let t = core::f32::consts::TAU;
    let mut x = a % t;
    if x > core::f32::consts::PI {
        x -= t;
    }
    if x <= -core::f32::consts::PI {
        x += t;
    }
    x
}

impl UrGeometry {
    /// Every joint solution putting the DH flange at `flange` (in the DH base frame); where
    /// the wrist is singular (θ₅ = 0 or π), θ₆ is taken from `theta6_hint`.
    pub fn solve_flange(&self, flange: &Pose, theta6_hint: f32) -> Solutions {
        use core::f32::consts::{FRAC_PI_2, PI};
        let mut out = Solutions::new();
        let r = flange.rotation.to_rotation_matrix();
        let m = r.matrix();
        let (x6, y6, z6) = (m.column(0), m.column(1), m.column(2));
        let p = flange.translation.vector;
        let p05 = p - z6 * self.d6;
        let rr = libm::hypotf(p05.x, p05.y);
        if !(rr.is_finite() && rr >= self.d4.abs() && rr > 1e-9) {
            return out;
        }
        let phi = libm::atan2f(p05.y, p05.x);
        let s = libm::asinf((self.d4 / rr).clamp(-1.0, 1.0));
        for t1 in [phi + s, phi + PI - s] {
            let (s1, c1) = libm::sincosf(t1);
            let c5 = (z6.x * s1 - z6.y * c1).clamp(-1.0, 1.0);
            let a5 = libm::acosf(c5);
            for t5 in [a5, -a5] {
                let s5 = libm::sinf(t5);
                let t6 = if s5.abs() < 1e-6 {
                    theta6_hint
                } else {
                    libm::atan2f(-(y6.x * s1 - y6.y * c1) / s5, (x6.x * s1 - x6.y * c1) / s5)
                };
                // Frame 4 seen from frame 1.
                let t01 = dh(t1, self.d1, 0.0, FRAC_PI_2);
                let t45 = dh(t5, self.d5, 0.0, -FRAC_PI_2);
                let t56 = dh(t6, self.d6, 0.0, 0.0);
                let t14 = t01.inverse() * flange * t56.inverse() * t45.inverse();
                let (x, y) = (t14.translation.vector.x, t14.translation.vector.y);
                let c3 = (x * x + y * y - self.a2 * self.a2 - self.a3 * self.a3)
                    / (2.0 * self.a2 * self.a3);
                if !(-1.0..=1.0).contains(&c3) {
                    continue;
                }
                let a3 = libm::acosf(c3);
                for t3 in [a3, -a3] {
                    let s3 = libm::sinf(t3);
                    let t2 =
                        libm::atan2f(y, x) - libm::atan2f(self.a3 * s3, self.a2 + self.a3 * c3);
                    // R14 = Rz(θ2 + θ3 + θ4) Rx(π/2).
                    let m14 = (t14.rotation
                        * UnitQuaternion::from_axis_angle(&Vec3::x_axis(), -FRAC_PI_2))
                    .to_rotation_matrix();
                    let t234 = libm::atan2f(m14.matrix()[(1, 0)], m14.matrix()[(0, 0)]);
                    let t4 = t234 - t2 - t3;
                    // At most 8 solutions (2 shoulder × 2 wrist × 2 elbow), the capacity.
                    let _ = out.push([wrap(t1), wrap(t2), wrap(t3), wrap(t4), wrap(t5), wrap(t6)]);
                }
            }
        }
        out
    }

    /// The DH flange pose for a tool target of a chain with base `base`.
    pub fn flange_for(&self, base: &Pose, target: &Pose) -> Pose {
        base.inverse() * target * self.tool_from_flange
    }
}
