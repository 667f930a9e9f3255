//! A scene: the task space on the table, the camera, and the objects — built by the study's
//! generator or read from a TOML scene file (format in the README).

use anyhow::{bail, Context, Result};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet, MAX_OBJECTS};
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::plan::placement::MAX_COLUMNS;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use gpmp_core::capacity::{CELLS, RAYS};

/// A named object of one primitive.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// Human name.
    pub name: String,
    /// Shape and world pose.
    pub primitive: Primitive,
}

/// A whole scene, validated.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The voxel grid over the task space (its bottom face is the table top).
    pub grid: GridSpec,
    /// The camera whose rays build the belief.
    pub camera: Camera,
    /// Ground-truth objects.
    pub objects: Vec<SceneObject>,
    /// Structure never moved (3.8's cabinet): after the objects in the object set.
    pub fixtures: Vec<Object>,
    /// The surfaces objects may be put down on (the planner's); the floor unless given.
    pub supports: gpmp_core::plan::support::Supports,
}

impl Scene {
    /// The objects as a core object set (ids in file order), then the fixtures.
    pub fn object_set(&self) -> ObjectSet {
        let mut s = ObjectSet::new();
        for o in &self.objects {
            // Capacity is checked by `validate`.
            let _ = s.push(Object::single(o.primitive));
        }
        for f in &self.fixtures {
            let _ = s.push(f.clone());
        }
        s
    }

    /// Reads and validates a scene file.
    pub fn from_file(path: &std::path::Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading scene file {}", path.display()))?;
        Self::from_toml(&text).with_context(|| format!("in scene file {}", path.display()))
    }

    /// Parses and validates a scene from TOML text.
    pub fn from_toml(text: &str) -> Result<Scene> {
        let file: SceneFile =
            toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
        file.build()
    }

    /// The scene as TOML in the scene-file format.
    pub fn to_toml(&self) -> Result<String> {
        let o = self.grid.origin();
        let [nx, ny, nz] = self.grid.dims();
        let v = self.grid.voxel();
        let k = self.camera.intrinsics;
        let eye = self.camera.position();
        let fwd = self.camera.pose.rotation * Vec3::z();
        let target = eye + fwd * 1.0;
        let file = SceneFile {
            workspace: WorkspaceFile {
                origin: [o.x, o.y, o.z],
                size: [nx as f32 * v, ny as f32 * v, nz as f32 * v],
                voxel: v,
            },
            camera: Some(CameraFile {
                position: [eye.x, eye.y, eye.z],
                look_at: [target.x, target.y, target.z],
                width: k.width,
                height: k.height,
                fx: Some(k.fx),
                fy: Some(k.fy),
                cx: Some(k.cx),
                cy: Some(k.cy),
                hfov_deg: None,
            }),
            object: self
                .objects
                .iter()
                .map(|so| {
                    let p = so.primitive;
                    let t = p.pose.translation.vector;
                    let q = p.pose.rotation.quaternion().coords;
                    let (radius, height, size) = match p.shape {
                        Shape::Sphere { radius } => (Some(radius), None, None),
                        Shape::Cylinder { radius, height } => (Some(radius), Some(height), None),
                        Shape::Box { size } => (None, None, Some(size)),
                    };
                    ObjectFile {
                        name: Some(so.name.clone()),
                        r#type: shape_name(&p.shape).to_string(),
                        radius,
                        height,
                        size,
                        position: [t.x, t.y, t.z],
                        yaw_deg: None,
                        orientation: Some([q.x, q.y, q.z, q.w]),
                    }
                })
                .collect(),
        };
        toml::to_string(&file).context("writing the scene as TOML")
    }
}

/// The schema's name of a shape.
pub fn shape_name(s: &Shape) -> &'static str {
    match s {
        Shape::Sphere { .. } => "sphere",
        Shape::Cylinder { .. } => "cylinder",
        Shape::Box { .. } => "box",
    }
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    workspace: WorkspaceFile,
    camera: Option<CameraFile>,
    #[serde(default)]
    object: Vec<ObjectFile>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct WorkspaceFile {
    origin: [f32; 3],
    size: [f32; 3],
    voxel: f32,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    position: [f32; 3],
    look_at: [f32; 3],
    width: u16,
    height: u16,
    #[serde(skip_serializing_if = "Option::is_none")]
    fx: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fy: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cx: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cy: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hfov_deg: Option<f32>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    #[serde(skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    r#type: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    radius: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    height: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    size: Option<[f32; 3]>,
    position: [f32; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    yaw_deg: Option<f32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    orientation: Option<[f32; 4]>,
}

fn positive(field: &str, v: f32) -> Result<f32> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        bail!("{field}: must be a finite positive number (got {v})")
    }
}

fn finite3(field: &str, v: [f32; 3]) -> Result<Vec3> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vec3::new(v[0], v[1], v[2]))
    } else {
        bail!("{field}: every component must be finite (got {v:?})")
    }
}

/// Objects closer than this are taken to overlap (they may touch).
const OVERLAP_TOLERANCE: f32 = 0.0005;
/// How far an object may poke out of the task space before it counts as outside.
const OUTSIDE_TOLERANCE: f32 = 0.001;

impl SceneFile {
    fn build(self) -> Result<Scene> {
        let w = &self.workspace;
        let origin = finite3("workspace.origin", w.origin)?;
        let voxel = positive("workspace.voxel", w.voxel)?;
        let mut size = [0.0; 3];
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            size[i] = positive(&format!("workspace.size[{i}] ({axis})"), w.size[i])?;
            let cells = (size[i] / voxel).round();
            if cells < 1.0 {
                bail!(
                    "workspace.voxel: {voxel} m gives zero voxels along {axis} (size {} m)",
                    size[i]
                );
            }
        }
        let grid = GridSpec::covering(
            Point3::from(origin),
            Vec3::new(size[0], size[1], size[2]),
            voxel,
        )
        .context("workspace")?;
        if grid.cells() > CELLS {
            bail!("workspace: {} voxels, more than the planner's capacity of {CELLS}; use a larger voxel or a smaller space", grid.cells());
        }
        if grid.columns() > MAX_COLUMNS {
            bail!(
                "workspace: {} columns, more than placement's capacity of {MAX_COLUMNS}",
                grid.columns()
            );
        }
        let camera = match &self.camera {
            None => gpmp_core::scenes::tabletop::camera_for(&grid),
            Some(c) => c.build()?,
        };
        if camera.pixels() > RAYS {
            bail!(
                "camera.width, camera.height: {} × {} rays, more than the planner's capacity of {RAYS}",
                camera.intrinsics.width,
                camera.intrinsics.height
            );
        }
        if self.object.len() > MAX_OBJECTS {
            bail!(
                "object: {} objects, more than the capacity of {MAX_OBJECTS}",
                self.object.len()
            );
        }
        let mut objects = Vec::new();
        for (i, o) in self.object.iter().enumerate() {
            objects.push(o.build(i)?);
        }
        let bounds = grid.aabb();
        for (i, o) in objects.iter().enumerate() {
            let bb = o.primitive.aabb();
            for a in 0..3 {
                if bb.min[a] < bounds.min[a] - OUTSIDE_TOLERANCE
                    || bb.max[a] > bounds.max[a] + OUTSIDE_TOLERANCE
                {
                    let axis = ["x", "y", "z"][a];
                    bail!(
                        "object[{i}].position: '{}' lies outside the workspace along {axis} (it spans {:.3}..{:.3} m, the workspace {:.3}..{:.3} m)",
                        o.name, bb.min[a], bb.max[a], bounds.min[a], bounds.max[a]
                    );
                }
            }
        }
        for i in 0..objects.len() {
            for j in (i + 1)..objects.len() {
                let a = shrunk(&objects[i].primitive);
                let b = shrunk(&objects[j].primitive);
                if gjk_distance(&a, &b) <= 0.0 {
                    bail!(
                        "object[{i}] and object[{j}]: '{}' and '{}' overlap",
                        objects[i].name,
                        objects[j].name
                    );
                }
            }
        }
        Ok(Scene {
            grid,
            camera,
            objects,
            fixtures: Vec::new(),
            supports: Default::default(),
        })
    }
}

fn shrunk(p: &Primitive) -> Primitive {
    Primitive::new(p.shape.offset(-OVERLAP_TOLERANCE * 0.5), p.pose)
}

impl CameraFile {
    fn build(&self) -> Result<Camera> {
        let eye = Point3::from(finite3("camera.position", self.position)?);
        let target = Point3::from(finite3("camera.look_at", self.look_at)?);
        if self.width == 0 || self.height == 0 {
            bail!("camera.width, camera.height: must be at least 1 pixel");
        }
        let intr = match (self.fx, self.fy, self.cx, self.cy, self.hfov_deg) {
            (Some(fx), Some(fy), Some(cx), Some(cy), None) => Intrinsics {
                width: self.width,
                height: self.height,
                fx: positive("camera.fx", fx)?,
                fy: positive("camera.fy", fy)?,
                cx,
                cy,
            },
            (None, None, None, None, Some(h)) => {
                let h = positive("camera.hfov_deg", h)?;
                if h >= 179.0 {
                    bail!("camera.hfov_deg: must be below 179 degrees (got {h})");
                }
                Intrinsics::from_fov(self.width, self.height, h.to_radians())
            }
            _ => bail!("camera: give either fx, fy, cx and cy, or hfov_deg alone"),
        };
        intr.validate().context("camera")?;
        let pose = Camera::look_at(eye, target, Vec3::z()).ok_or_else(|| {
            anyhow::anyhow!(
                "camera.look_at: must differ from camera.position and not look straight up or down"
            )
        })?;
        Camera::new(intr, pose).context("camera")
    }
}

impl ObjectFile {
    fn build(&self, i: usize) -> Result<SceneObject> {
        let f = |name: &str| format!("object[{i}].{name}");
        let need = |v: Option<f32>, name: &str| -> Result<f32> {
            match v {
                Some(x) => positive(&f(name), x),
                None => bail!("{}: required for a {}", f(name), self.r#type),
            }
        };
        let forbid = |present: bool, name: &str| -> Result<()> {
            if present {
                bail!("{}: not a parameter of a {}", f(name), self.r#type)
            }
            Ok(())
        };
        let shape = match self.r#type.as_str() {
            "sphere" => {
                forbid(self.height.is_some(), "height")?;
                forbid(self.size.is_some(), "size")?;
                Shape::Sphere {
                    radius: need(self.radius, "radius")?,
                }
            }
            "cylinder" => {
                forbid(self.size.is_some(), "size")?;
                Shape::Cylinder {
                    radius: need(self.radius, "radius")?,
                    height: need(self.height, "height")?,
                }
            }
            "box" => {
                forbid(self.radius.is_some(), "radius")?;
                forbid(self.height.is_some(), "height")?;
                let Some(s) = self.size else {
                    bail!("{}: required for a box", f("size"))
                };
                for (a, x) in s.iter().enumerate() {
                    positive(&f(&format!("size[{a}]")), *x)?;
                }
                Shape::Box { size: s }
            }
            other => bail!(
                "{}: unknown primitive type '{other}' (expected sphere, cylinder or box)",
                f("type")
            ),
        };
        let t = finite3(&f("position"), self.position)?;
        let rot = match (self.yaw_deg, self.orientation) {
            (Some(_), Some(_)) => bail!(
                "{}: give yaw_deg or orientation, not both",
                f("orientation")
            ),
            (Some(y), None) => {
                if !y.is_finite() {
                    bail!("{}: must be finite", f("yaw_deg"));
                }
                UnitQuaternion::from_euler_angles(0.0, 0.0, y.to_radians())
            }
            (None, Some(q)) => {
                let q = Quaternion::new(q[3], q[0], q[1], q[2]);
                let n = q.norm();
                if !(n.is_finite() && (n - 1.0).abs() < 1e-3) {
                    bail!(
                        "{}: must be a unit quaternion [qx, qy, qz, qw] (norm {n})",
                        f("orientation")
                    );
                }
                UnitQuaternion::from_quaternion(q)
            }
            (None, None) => UnitQuaternion::identity(),
        };
        Ok(SceneObject {
            name: self
                .name
                .clone()
                .unwrap_or_else(|| format!("{} {i}", self.r#type)),
            primitive: Primitive::new(shape, Pose::from_parts(Translation3::from(t), rot)),
        })
    }
}
