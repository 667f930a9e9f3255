//! Sample consensus for the three primitive models of 3.3, laid out as PCL's
//! `sample_consensus`: one model per shape ([`sphere`], [`cylinder`], [`cuboid`]) behind one
//! trait, [`SampleConsensusModel`] — a hypothesis from a minimal sample of oriented points,
//! the normal-aware inlier test of Eq. 3.11 (sphere, cylinder) or the surface distance of
//! Eq. 3.12 (box), the bounds the sample leaves open computed and refined on a connected set of
//! inliers — and one estimator, [`ransac`], Algorithm 2's line 6 for any of them.
//!
//! *Constrained* models use the table found by `filter_cloud`: cylinders stand upright on it,
//! spheres and boxes rest on it (boxes turn about its normal only), so a sphere or box comes
//! from one oriented point and a cylinder from two. Unconstrained models are the thesis's:
//! any axis, any orientation, two oriented points each.
//!
//! [`Model`] holds a fit of any of the three shapes for the code that handles them alike
//! (Algorithm 2's loop, the fits' pixels); it only forwards to the shape's own model.

pub mod cuboid;
pub mod cylinder;
pub mod ransac;
pub mod sphere;

use crate::belief::sensor::SensorModel;
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::Primitive;
use crate::perception::plane::Plane;
use nalgebra::{Matrix3, Rotation3};

pub use cuboid::BoxModel;
pub use cylinder::CylinderModel;
pub use sphere::SphereModel;

/// Primitive type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Kind {
    /// Sphere.
    Sphere,
    /// Cylinder.
    Cylinder,
    /// Box.
    Box,
}

/// The order Algorithm 2 tries the types in (line 5).
pub const KINDS: [Kind; 3] = [Kind::Cylinder, Kind::Sphere, Kind::Box];

/// What the models need to know about the scene and the sensor.
#[derive(Clone, Copy, Debug)]
pub struct Context {
    /// The table.
    pub table: Plane,
    /// Where the camera is.
    pub eye: Point3,
    /// Use the table constraints.
    pub constrained: bool,
    /// Inlier tolerance from the sensor model (else `fixed_tolerance`).
    pub sensor_inliers: bool,
    /// The sensor.
    pub sensor: SensorModel,
    /// Inlier distance when the sensor model is not used (m).
    pub fixed_tolerance: f32,
    /// Cosine of the largest angle between a point's normal and the model's.
    pub cos_normal: f32,
    /// Smallest radius or box edge accepted (m).
    pub min_size: f32,
    /// Largest radius or box edge accepted (m).
    pub max_size: f32,
}

impl Context {
    /// The distance tolerance at point `p` with normal `n`: 3 σ of the sensor's axial noise
    /// at that range and incidence (plus half a quantisation step), or the fixed one.
    pub fn tolerance(&self, p: &Point3, n: &Vec3) -> f32 {
        if !self.sensor_inliers {
            return self.fixed_tolerance;
        }
        let d = p - self.eye;
        let z = d.norm();
        let cos = (-d.dot(n) / z).clamp(-1.0, 1.0);
        self.sensor.tolerance(z, libm::acosf(cos), 3.0).max(0.002)
    }

    fn normal_term(&self, n: &Vec3, m: &Vec3) -> f32 {
        (1.0 - n.dot(m)) / (1.0 - self.cos_normal)
    }

    /// Whether `r` is an acceptable radius or edge for a hypothesis.
    fn size_ok(&self, r: f32) -> bool {
        r.is_finite() && r >= self.min_size && r <= self.max_size
    }
}

/// Oriented points given by index into a frame's point, normal and tolerance buffers.
#[derive(Clone, Copy)]
pub struct Points<'a> {
    /// Pixel indices.
    pub idx: &'a [u32],
    /// The frame's points.
    pub points: &'a [Point3],
    /// The frame's normals.
    pub normals: &'a [Vec3],
    /// Each point's distance tolerance.
    pub tol: &'a [f32],
}

impl Points<'_> {
    fn iter(&self) -> impl Iterator<Item = (Point3, Vec3)> + Clone + '_ {
        self.idx
            .iter()
            .map(|&i| (self.points[i as usize], self.normals[i as usize]))
    }
    fn iter_tol(&self) -> impl Iterator<Item = (Point3, Vec3, f32)> + Clone + '_ {
        self.idx.iter().map(|&i| {
            (
                self.points[i as usize],
                self.normals[i as usize],
                self.tol[i as usize],
            )
        })
    }
}

/// One primitive shape as a sample-consensus model (PCL's `SampleConsensusModel`). A value is
/// a hypothesis until [`refine`](SampleConsensusModel::refine) has computed the bounds the
/// sample left open; then it is a bounded fit.
pub trait SampleConsensusModel: Copy {
    /// Oriented points a hypothesis needs.
    fn sample_size(constrained: bool) -> usize;

    /// A hypothesis from oriented points `(p, n)` (normals towards the camera), or `None` when
    /// they do not describe a plausible primitive of the type.
    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self>;

    /// Eq. 3.11 / 3.12 for `(p, n)`: whether it is an inlier of the model (bounded or not).
    /// `tol` is the point's distance tolerance ([`Context::tolerance`], computed once per
    /// point).
    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool;

    /// Whether two hypotheses describe the same primitive (RANSAC keeps the better).
    fn same_as(&self, other: &Self) -> bool;

    /// The bounds RANSAC left open from a connected set of inliers (3.3), and the parameters
    /// refined by least squares on them; `None` when they do not determine a model.
    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self>;

    /// Whether a bounded model is a plausible object.
    fn plausible(&self, ctx: &Context) -> bool;

    /// How far `p` lies outside the bounded model's solid (≤ 0 inside).
    fn surface_gap(&self, p: &Point3) -> f32;

    /// The bounded model as a primitive with the origins of 3.3.
    fn to_primitive(&self) -> Primitive;

    /// The model among the others.
    fn into_model(self) -> Model;
}

/// A hypothesis or fit of any of the three shapes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Model {
    /// A sphere.
    Sphere(SphereModel),
    /// A cylinder.
    Cylinder(CylinderModel),
    /// A box.
    Box(BoxModel),
}

/// Forwards a call to the shape's own model.
macro_rules! each_shape {
    ($model:expr, $m:ident => $call:expr) => {
        match $model {
            Model::Sphere($m) => $call,
            Model::Cylinder($m) => $call,
            Model::Box($m) => $call,
        }
    };
}

impl Model {
    /// Its type.
    pub fn kind(&self) -> Kind {
        match self {
            Model::Sphere(_) => Kind::Sphere,
            Model::Cylinder(_) => Kind::Cylinder,
            Model::Box(_) => Kind::Box,
        }
    }

    /// [`SampleConsensusModel::is_inlier`].
    pub fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        each_shape!(self, m => m.is_inlier(ctx, p, n, tol))
    }

    /// [`SampleConsensusModel::refine`].
    pub fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Model> {
        each_shape!(self, m => m.refine(ctx, pts).map(SampleConsensusModel::into_model))
    }

    /// [`SampleConsensusModel::plausible`].
    pub fn plausible(&self, ctx: &Context) -> bool {
        each_shape!(self, m => m.plausible(ctx))
    }

    /// [`SampleConsensusModel::surface_gap`].
    pub fn surface_gap(&self, p: &Point3) -> f32 {
        each_shape!(self, m => m.surface_gap(p))
    }

    /// Whether a bounded model explains point `p` regardless of its normal: it lies inside the
    /// primitive or within twice the tolerance of its surface. Used to take a fit's points out.
    pub fn explains(&self, p: &Point3, tol: f32) -> bool {
        self.surface_gap(p) <= 2.0 * tol
    }

    /// [`SampleConsensusModel::to_primitive`].
    pub fn to_primitive(&self) -> Primitive {
        each_shape!(self, m => m.to_primitive())
    }
}

/// Two sample normals of a curved primitive must differ by more than this angle (cos 10°).
const MIN_TURN_COS: f32 = 0.9848;

/// A Gauss–Newton refinement has converged when no parameter moves by this much (m) in a step.
const CONVERGED: f32 = 1e-5;

/// A right-handed frame whose z axis is `z`.
fn frame_from_z(z: Vec3) -> Rotation3<f32> {
    let helper = if z.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let x = helper.cross(&z).normalize().cross(&z).normalize() * -1.0;
    let y = z.cross(&x);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}
