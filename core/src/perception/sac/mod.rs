//! Sample consensus for the three primitive models of 3.3, laid out as PCL's
//! `sample_consensus`: one model per shape ([`sphere`], [`cylinder`], [`cuboid`]) behind one
//! trait, [`SampleConsensusModel`] — a hypothesis from a minimal sample of oriented points,
//! the normal-aware inlier test of Eq. 3.11 (sphere, cylinder) or the surface distance of
//! Eq. 3.12 (box), the bounds the sample leaves open computed and refined on a connected set of
//! inliers — and one estimator, [`ransac`], Algorithm 2's line 6 for any of them.
//!
//! *Constrained* models use the table found by `filter_cloud`: cylinders stand upright on it,
//! spheres and boxes rest on it (boxes turn about its normal only), so a sphere or box comes
//! from one oriented point and a cylinder from two. [`revolved`] fits what those leave — an
//! upright solid of revolution such as a bowl — as the upright cylinder that holds it. Unconstrained models are the thesis's:
//! any axis, any orientation, two oriented points each.
//!
//! [`Model`] holds a fit of any of the three shapes for the code that handles them alike
//! (Algorithm 2's loop, the fits' pixels); it only forwards to the shape's own model.

pub mod cuboid;
pub mod cylinder;
pub mod histogram;
pub mod ransac;
pub mod revolved;
pub mod sphere;

use crate::belief::sensor::SensorModel;
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::Primitive;
use crate::perception::plane::Plane;
use nalgebra::{Matrix3, Rotation3};

pub use cuboid::BoxModel;
pub use cylinder::{CylinderModel, LyingCylinderModel};
pub use revolved::RevolvedModel;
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
    pub(crate) fn iter(&self) -> impl Iterator<Item = (Point3, Vec3)> + Clone + '_ {
        self.idx
            .iter()
            .map(|&i| (self.points[i as usize], self.normals[i as usize]))
    }
    pub(crate) fn iter_tol(&self) -> impl Iterator<Item = (Point3, Vec3, f32)> + Clone + '_ {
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

    /// The bounded fit standing at `height` above the table: a constrained fit with its bottom
    /// moved to that height and its top where it was (an object resting on another, whose
    /// support is that one's top). `None` where the fit has no bottom to move (a sphere, an
    /// unconstrained fit) or `height` is below the table or not below its top.
    fn standing_at(&self, _ctx: &Context, _height: f32) -> Option<Self> {
        None
    }

    /// [`standing_at`](SampleConsensusModel::standing_at) the height of its own lowest points
    /// ([`support_height`]), when they do not reach down to the table.
    fn on_own_points(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        self.standing_at(ctx, support_height(ctx, pts)?)
    }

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

    /// [`SampleConsensusModel::same_as`] across the shapes: models of two shapes are never
    /// the same, and two cylinders are the same only with their axes within 10°
    /// (an upright and a lying can of one place are not).
    pub fn same_as(&self, other: &Model) -> bool {
        match (self, other) {
            (Model::Sphere(a), Model::Sphere(b)) => a.same_as(b),
            (Model::Cylinder(a), Model::Cylinder(b)) => {
                a.same_as(b) && a.axis().dot(&b.axis()).abs() > MIN_TURN_COS
            }
            (Model::Box(a), Model::Box(b)) => a.same_as(b),
            _ => false,
        }
    }

    /// Whether hypothesis `self` is one of the object that bounded `fit` is: a sphere about
    /// the same centre and radius ([`SampleConsensusModel::same_as`]); a cylinder about the
    /// same axis line (within 10° and 2 cm) of the same radius (within 1 cm); a box with the
    /// same axes (within 10°) whose anchor lies on the fit (within 1 cm).
    pub fn describes(&self, fit: &Model) -> bool {
        match (self, fit) {
            (Model::Sphere(h), Model::Sphere(f)) => h.same_as(f),
            (Model::Cylinder(h), Model::Cylinder(f)) => {
                let axis = f.axis();
                let d = h.origin - f.origin;
                h.axis().dot(&axis).abs() > MIN_TURN_COS
                    && (d - axis * d.dot(&axis)).norm() < 0.02
                    && (h.radius - f.radius).abs() < 0.01
            }
            (Model::Box(h), Model::Box(f)) => {
                let (hm, fm) = (h.rot.matrix(), f.rot.matrix());
                (0..3).all(|i| (0..3).any(|j| hm.column(i).dot(&fm.column(j)).abs() > MIN_TURN_COS))
                    && f.surface_gap(&h.origin) <= 0.01
            }
            _ => false,
        }
    }

    /// [`SampleConsensusModel::refine`].
    pub fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Model> {
        each_shape!(self, m => m.refine(ctx, pts).map(SampleConsensusModel::into_model))
    }

    /// [`SampleConsensusModel::plausible`].
    pub fn plausible(&self, ctx: &Context) -> bool {
        each_shape!(self, m => m.plausible(ctx))
    }

    /// [`SampleConsensusModel::standing_at`].
    pub fn standing_at(&self, ctx: &Context, height: f32) -> Option<Model> {
        each_shape!(self, m => m.standing_at(ctx, height).map(SampleConsensusModel::into_model))
    }

    /// [`SampleConsensusModel::on_own_points`].
    pub fn on_own_points(&self, ctx: &Context, pts: Points<'_>) -> Option<Model> {
        each_shape!(self, m => m.on_own_points(ctx, pts).map(SampleConsensusModel::into_model))
    }

    /// The height above the table of its highest point.
    pub fn top(&self, ctx: &Context) -> f32 {
        ctx.table.height(&self.to_primitive().support(&ctx.table.n))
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

    /// [`Model::explains`] for many points: the model's bounding ball found once, and a point
    /// farther from it than the tolerance's reach turned away before the exact test (it is
    /// farther from the solid too). The same answers as [`Model::explains`].
    pub fn explainer(&self) -> impl Fn(&Point3, f32) -> bool + '_ {
        let (centre, radius) = self.to_primitive().bounding_ball();
        move |p, tol| {
            let reach = radius + 2.0 * tol;
            (p - centre).norm_squared() <= reach * reach && self.explains(p, tol)
        }
    }

    /// [`SampleConsensusModel::to_primitive`].
    pub fn to_primitive(&self) -> Primitive {
        each_shape!(self, m => m.to_primitive())
    }
}

/// Lowest points less than this high above the table (m) reach down to it: the fit stands on
/// the table.
pub const MIN_SUPPORT_HEIGHT: f32 = 0.02;

/// The height above the table of the lowest of `pts` — their 2 % quantile, so that a few
/// stray returns below do not count — when that is at least [`MIN_SUPPORT_HEIGHT`]: the top of
/// whatever the points' object rests on. `None` when they reach down to the table or there
/// are none.
pub fn support_height(ctx: &Context, pts: Points<'_>) -> Option<f32> {
    let low =
        histogram::Histogram::of(pts.iter().map(|(p, _)| ctx.table.height(&p)))?.quantile(0.02);
    (low >= MIN_SUPPORT_HEIGHT).then_some(low)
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A constrained context on the table z = 0, the camera 1.28 m off, for the models' tests.
    pub(crate) fn ctx() -> Context {
        Context {
            table: Plane {
                n: Vec3::z(),
                d: 0.0,
            },
            eye: Point3::new(0.0, -1.0, 0.8),
            constrained: true,
            sensor_inliers: true,
            sensor: SensorModel::default(),
            fixed_tolerance: 0.006,
            cos_normal: libm::cosf(0.44),
            min_size: 0.015,
            max_size: 0.25,
        }
    }

    proptest::proptest! {
        /// Turning far points away first gives what the exact test gives.
        #[test]
        fn the_explainer_answers_as_explains(
            shape in 0u8..3,
            size in (0.02f32..0.2, 0.02f32..0.2, 0.02f32..0.3),
            yaw in -3.2f32..3.2,
            p in (-0.4f32..0.4, -0.4f32..0.4, -0.2f32..0.5),
            tol in 0.001f32..0.02,
        ) {
            let rot = Rotation3::from_axis_angle(&Vec3::z_axis(), yaw);
            let origin = Point3::new(0.05, -0.03, 0.0);
            let m = match shape {
                0 => Model::Sphere(SphereModel { centre: origin, radius: size.0, bounded: true }),
                1 => Model::Cylinder(CylinderModel {
                    origin,
                    rot,
                    radius: size.0,
                    height: size.2,
                    bounded: true,
                }),
                _ => Model::Box(BoxModel {
                    origin,
                    rot,
                    size: [size.0, size.1, size.2],
                    bounded: true,
                }),
            };
            let q = Point3::new(p.0, p.1, p.2);
            let explains = m.explainer();
            // Anywhere, and just off the solid's outermost point in that direction.
            let Some(d) = (q - origin).try_normalize(1e-3) else {
                return Ok(());
            };
            let off = m.to_primitive().support(&d) + d * (1.5 * tol);
            for q in [q, off] {
                if (m.surface_gap(&q) - 2.0 * tol).abs() > 1e-5 {
                    proptest::prop_assert_eq!(explains(&q, tol), m.explains(&q, tol));
                }
            }
        }
    }

    /// The lowest points' height (2 % quantile) is the support; points that reach the table
    /// give none.
    #[test]
    fn the_support_is_where_the_lowest_points_end() {
        let mut points = [Point3::origin(); 100];
        for (i, p) in points.iter_mut().enumerate() {
            *p = Point3::new(0.0, 0.0, 0.06 + 0.001 * i as f32);
        }
        // One stray return far below does not count.
        points[50].z = 0.001;
        let (normals, tol) = ([Vec3::z(); 100], [0.003; 100]);
        let idx: [u32; 100] = core::array::from_fn(|i| i as u32);
        let pts = Points {
            idx: &idx,
            points: &points,
            normals: &normals,
            tol: &tol,
        };
        let low = support_height(&ctx(), pts).unwrap();
        assert!((low - 0.061).abs() < 0.002, "{low}");
        for p in points.iter_mut().take(5) {
            p.z = 0.005;
        }
        let pts = Points {
            idx: &idx,
            points: &points,
            normals: &normals,
            tol: &tol,
        };
        assert_eq!(support_height(&ctx(), pts), None);
    }

    /// A box and a cylinder standing on the table, moved to stand at 6 cm, keep their top;
    /// no height below the table or above the top is taken.
    #[test]
    fn a_fit_stands_at_a_height_and_keeps_its_top() {
        let c = ctx();
        let boxed = BoxModel {
            origin: Point3::new(0.3, 0.1, 0.1),
            rot: Rotation3::identity(),
            size: [0.08, 0.1, 0.2],
            bounded: true,
        };
        let can = CylinderModel {
            origin: Point3::new(0.3, 0.1, 0.0),
            rot: Rotation3::identity(),
            radius: 0.04,
            height: 0.2,
            bounded: true,
        };
        for model in [boxed.into_model(), can.into_model()] {
            let top = model.top(&c);
            assert!((top - 0.2).abs() < 1e-5, "{model:?}");
            let on = model.standing_at(&c, 0.06).unwrap();
            assert!((on.top(&c) - top).abs() < 1e-5, "{on:?}");
            let bottom = on.to_primitive().aabb().min.z;
            assert!((bottom - 0.06).abs() < 1e-5, "{on:?}");
            // And back down to the table.
            let down = on.standing_at(&c, 0.0).unwrap();
            assert!(down.to_primitive().aabb().min.z.abs() < 1e-5, "{down:?}");
            assert_eq!(model.standing_at(&c, -0.01), None);
            assert_eq!(model.standing_at(&c, 0.2), None);
        }
        let unconstrained = Context {
            constrained: false,
            ..c
        };
        assert_eq!(boxed.into_model().standing_at(&unconstrained, 0.06), None);
    }
}
