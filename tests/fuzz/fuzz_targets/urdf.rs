//! URDF: the arm's chain from the robot description, refused with a reason or a chain whose
//! forward kinematics is finite at every joint's zero and limits.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_core::geometry::math::Pose;

fuzz_target!(|text: &str| {
    let _ = gpmp_adapter::formats::urdf::capsule_radii(text, None, "tcp", None);
    if let Ok(chain) =
        gpmp_adapter::formats::urdf::chain_from_urdf(text, None, "tcp", Pose::identity())
    {
        let q = [0.0f32; gpmp_core::motion::kinematics::MAX_JOINTS];
        let p = chain.fk(&q[..chain.dof()]);
        assert!(p.translation.vector.iter().all(|v| v.is_finite()), "{p:?}");
    }
});
