//! A pose on the command line: `x,y,z,qx,qy,qz,qw` (metres, unit quaternion; world frame).

use anyhow::{bail, Result};
use gpmp_core::geometry::math::Pose;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};

/// Parses `x,y,z,qx,qy,qz,qw`.
pub fn parse(s: &str) -> Result<Pose> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            anyhow::anyhow!("camera pose: expected seven numbers x,y,z,qx,qy,qz,qw (got '{s}')")
        })?;
    if v.len() != 7 {
        bail!(
            "camera pose: expected seven numbers x,y,z,qx,qy,qz,qw (got {})",
            v.len()
        );
    }
    if v.iter().any(|x| !x.is_finite()) {
        bail!("camera pose: every number must be finite");
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    let n = q.norm();
    if (n - 1.0).abs() > 1e-3 {
        bail!("camera pose: the quaternion must have unit length (norm {n})");
    }
    Ok(Pose::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Formats a pose as `x,y,z,qx,qy,qz,qw`.
pub fn format(p: &Pose) -> String {
    let t = p.translation.vector;
    let q = p.rotation.quaternion().coords;
    format!("{},{},{},{},{},{},{}", t.x, t.y, t.z, q.x, q.y, q.z, q.w)
}
