//! Primitives as JSON: an array of
//! `{"type": "sphere"|"cylinder"|"box", "params": {…}, "position": [x, y, z],
//!   "orientation": [qx, qy, qz, qw], "inliers": n}` in the world frame, origins as in 3.3
//! (sphere: centre; cylinder: centre of the bottom face, z along the axis; box: centroid).

use anyhow::{bail, Context, Result};
use gpmp_core::geometry::math::Pose;
use gpmp_core::geometry::primitive::{Primitive, Shape};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// Type-specific parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Params {
    /// Cylinder (listed first: it has both fields).
    Cylinder {
        /// Radius (m).
        radius: f32,
        /// Height (m).
        height: f32,
    },
    /// Sphere.
    Sphere {
        /// Radius (m).
        radius: f32,
    },
    /// Box.
    Box {
        /// Edge lengths along its x, y, z (m).
        size: [f32; 3],
    },
}

/// One primitive record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Record {
    /// "sphere", "cylinder" or "box".
    #[serde(rename = "type")]
    pub kind: String,
    /// Its dimensions.
    pub params: Params,
    /// Origin (m, world).
    pub position: [f32; 3],
    /// Orientation as [qx, qy, qz, qw].
    pub orientation: [f32; 4],
    /// Supporting points (fits) or visible pixels (ground truth).
    pub inliers: u32,
}

/// The record of a primitive.
pub fn record(p: &Primitive, inliers: u32) -> Record {
    let t = p.pose.translation.vector;
    let q = p.pose.rotation.quaternion().coords;
    let (kind, params) = match p.shape {
        Shape::Sphere { radius } => ("sphere", Params::Sphere { radius }),
        Shape::Cylinder { radius, height } => ("cylinder", Params::Cylinder { radius, height }),
        Shape::Box { size } => ("box", Params::Box { size }),
    };
    Record {
        kind: kind.into(),
        params,
        position: [t.x, t.y, t.z],
        orientation: [q.x, q.y, q.z, q.w],
        inliers,
    }
}

/// The primitive a record describes, checked.
pub fn primitive(r: &Record) -> Result<Primitive> {
    let shape = match (r.kind.as_str(), &r.params) {
        ("sphere", Params::Sphere { radius }) => Shape::Sphere { radius: *radius },
        ("cylinder", Params::Cylinder { radius, height }) => Shape::Cylinder {
            radius: *radius,
            height: *height,
        },
        ("box", Params::Box { size }) => Shape::Box { size: *size },
        (k, _) => bail!("primitive: type '{k}' does not match its params"),
    };
    shape.validate().context("primitive params")?;
    let q = Quaternion::new(
        r.orientation[3],
        r.orientation[0],
        r.orientation[1],
        r.orientation[2],
    );
    if !((q.norm() - 1.0).abs() < 1e-3) || r.position.iter().any(|x| !x.is_finite()) {
        bail!("primitive: position must be finite and orientation a unit quaternion");
    }
    Ok(Primitive::new(
        shape,
        Pose::from_parts(
            Translation3::new(r.position[0], r.position[1], r.position[2]),
            UnitQuaternion::from_quaternion(q),
        ),
    ))
}

/// JSON text of primitives with their inlier counts.
pub fn to_json(prims: &[(Primitive, u32)]) -> String {
    let recs: Vec<Record> = prims.iter().map(|(p, n)| record(p, *n)).collect();
    serde_json::to_string_pretty(&recs).unwrap_or_else(|_| "[]".into())
}

/// Parses JSON text of primitives.
pub fn from_json(text: &str) -> Result<Vec<(Primitive, u32)>> {
    let recs: Vec<Record> = serde_json::from_str(text).context("primitives JSON")?;
    recs.iter()
        .enumerate()
        .map(|(i, r)| {
            primitive(r)
                .map(|p| (p, r.inliers))
                .with_context(|| format!("primitive {i}"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let prims = vec![
            (
                Primitive::new(
                    Shape::Sphere { radius: 0.05 },
                    Pose::translation(0.1, 0.2, 0.05),
                ),
                10,
            ),
            (
                Primitive::new(
                    Shape::Cylinder {
                        radius: 0.03,
                        height: 0.1,
                    },
                    Pose::translation(0.3, 0.2, 0.0),
                ),
                20,
            ),
            (
                Primitive::new(
                    Shape::Box {
                        size: [0.1, 0.2, 0.3],
                    },
                    Pose::translation(0.5, 0.2, 0.15),
                ),
                30,
            ),
        ];
        let back = from_json(&to_json(&prims)).unwrap();
        assert_eq!(back.len(), 3);
        for ((a, n), (b, m)) in prims.iter().zip(&back) {
            assert_eq!(a.shape, b.shape);
            assert_eq!(n, m);
        }
        assert!(from_json(r#"[{"type":"sphere","params":{"radius":-1},"position":[0,0,0],"orientation":[0,0,0,1],"inliers":1}]"#).is_err());
    }
}
