//! The three primitive models of 3.3, one estimator interface (as PCL's sample_consensus):
//! a hypothesis from a minimal sample of oriented points, the normal-aware inlier test of
//! Eq. 3.11 (sphere, cylinder) or the surface distance of Eq. 3.12 (box), and the bounds the
//! sample leaves open computed from a connected set of inliers.
//!
//! *Constrained* models use the table found by `filter_cloud`: cylinders stand upright on it,
//! spheres and boxes rest on it (boxes turn about its normal only), so a sphere or box comes
//! from one oriented point and a cylinder from two. Unconstrained models are the thesis's:
//! any axis, any orientation, two oriented points each.

use crate::belief::sensor::SensorModel;
use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, Shape};
use crate::perception::plane::Plane;
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3, Vector4};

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
    /// Smallest and largest radius or box edge accepted (m).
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
}

/// A fitted or hypothesised model. Before [`refine`] only the parameters RANSAC estimates are
/// set; after it the model is bounded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// Type.
    pub kind: Kind,
    /// Sphere centre; cylinder axis point (its base once bounded); box anchor (its centre once
    /// bounded).
    pub origin: Point3,
    /// Frame: the cylinder's axis is its z; the box's axes are its columns.
    pub rot: Rotation3<f32>,
    /// Sphere or cylinder radius.
    pub radius: f32,
    /// Cylinder height in `size[2]`; box edge lengths.
    pub size: [f32; 3],
    /// Whether the open bounds have been computed.
    pub bounded: bool,
}

/// Oriented points a hypothesis needs.
pub fn sample_size(kind: Kind, constrained: bool) -> usize {
    match (kind, constrained) {
        (Kind::Cylinder, _) => 2,
        (_, true) => 1,
        (_, false) => 2,
    }
}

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

/// Intersects the lines `p_i + s·n_i` projected onto the plane ⊥ `axis`; returns the point in
/// that plane (through `p1`) and both distances to it.
fn circle_centre(
    p1: &Point3,
    n1: &Vec3,
    p2: &Point3,
    n2: &Vec3,
    axis: &Vec3,
) -> Option<(Point3, f32, f32)> {
    let flat = |v: &Vec3| v - axis * v.dot(axis);
    let (m1, m2) = (flat(n1), flat(n2));
    let d = flat(&(p2 - p1));
    // Solve s·m1 − t·m2 = d in the plane (least squares via the 2 × 2 normal equations).
    let a11 = m1.dot(&m1);
    let a12 = -m1.dot(&m2);
    let a22 = m2.dot(&m2);
    let b1 = m1.dot(&d);
    let b2 = -m2.dot(&d);
    let det = a11 * a22 - a12 * a12;
    if det.abs() < 1e-6 * a11.max(1e-12) * a22.max(1e-12) || det.abs() < 1e-12 {
        return None;
    }
    let s = (b1 * a22 - a12 * b2) / det;
    let t = (a11 * b2 - a12 * b1) / det;
    let c = p1 + m1 * s;
    let c2 = p1 + d + m2 * t;
    if (c - c2).norm() > 0.01 {
        return None;
    }
    // Normals point out of the surface: the centre lies behind both points.
    if s > 0.0 || t > 0.0 {
        return None;
    }
    Some((c, flat(&(p1 - c)).norm(), flat(&(p1 + d - c)).norm()))
}

/// A hypothesis from oriented points `(p, n)` (normals towards the camera), or `None` when
/// they do not describe a plausible primitive of the type.
pub fn hypothesize(kind: Kind, ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Model> {
    let up = ctx.table.n;
    let ok = |r: f32| r.is_finite() && r >= ctx.min_size && r <= ctx.max_size;
    let model = |origin, rot, radius| {
        Some(Model {
            kind,
            origin,
            rot,
            radius,
            size: [0.0; 3],
            bounded: false,
        })
    };
    match (kind, ctx.constrained) {
        (Kind::Sphere, true) => {
            // Centre c = p − r·n at height r above the table: h(p) − r·(n·up) = r.
            let (p, n) = s[0];
            let r = ctx.table.height(&p) / (1.0 + n.dot(&up));
            ok(r).then_some(())?;
            model(p - n * r, Rotation3::identity(), r)
        }
        (Kind::Sphere, false) => {
            let ((p1, n1), (p2, n2)) = (s[0], s[1]);
            let dn = n1 - n2;
            if n1.dot(&n2) > MIN_TURN_COS {
                return None;
            }
            let r = (p1 - p2).dot(&dn) / dn.norm_squared();
            ok(r).then_some(())?;
            let (c1, c2) = (p1 - n1 * r, p2 - n2 * r);
            if (c1 - c2).norm() > 0.2 * r {
                return None;
            }
            model(nalgebra::center(&c1, &c2), Rotation3::identity(), r)
        }
        (Kind::Cylinder, constrained) => {
            let ((p1, n1), (p2, n2)) = (s[0], s[1]);
            let axis = if constrained {
                up
            } else {
                let a = n1.cross(&n2).try_normalize(1e-3)?;
                if a.dot(&up) < 0.0 {
                    -a
                } else {
                    a
                }
            };
            // Both normals must lie across the axis, and turn by more than normal noise between
            // the two points: two points of a flat face would give any radius at all.
            if n1.dot(&axis).abs() > 0.5 || n2.dot(&axis).abs() > 0.5 {
                return None;
            }
            let flat = |v: &Vec3| (v - axis * v.dot(&axis)).normalize();
            if flat(&n1).dot(&flat(&n2)) > MIN_TURN_COS {
                return None;
            }
            let (c, r1, r2) = circle_centre(&p1, &n1, &p2, &n2, &axis)?;
            let r = 0.5 * (r1 + r2);
            if !ok(r) || (r1 - r2).abs() > 0.15 * r + 0.002 {
                return None;
            }
            model(c, frame_from_z(axis), r)
        }
        (Kind::Box, true) => {
            // A side face: its normal, flattened, is one of the box's horizontal axes.
            let (p, n) = s[0];
            let x = (n - up * n.dot(&up)).try_normalize(1e-3)?;
            if n.dot(&up).abs() > 0.5 {
                return None;
            }
            let y = up.cross(&x);
            model(
                p,
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, up])),
                0.0,
            )
        }
        (Kind::Box, false) => {
            let ((p1, n1), (_, n2)) = (s[0], s[1]);
            let x = n1;
            let y = (n2 - x * n2.dot(&x)).try_normalize(1e-3)?;
            if n1.dot(&n2).abs() > 0.35 {
                return None;
            }
            let z = x.cross(&y);
            model(
                p1,
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
                0.0,
            )
        }
    }
}

/// Two sample normals of a curved primitive must differ by more than this angle (cos 10°).
const MIN_TURN_COS: f32 = 0.9848;

/// How far a box hypothesis reaches from its anchor (m).
const BOX_REACH: f32 = 0.35;

/// Eq. 3.11 / 3.12 for `(p, n)`: whether it is an inlier of the model (bounded or not).
/// `tol` is the point's distance tolerance ([`Context::tolerance`], computed once per point).
pub fn is_inlier(m: &Model, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
    match m.kind {
        Kind::Sphere => {
            let d = p - m.origin;
            let dist = d.norm();
            if dist <= 0.0 {
                return false;
            }
            let e = (dist - m.radius) / tol;
            e * e + ctx.normal_term(n, &(d / dist)) < 1.0
        }
        Kind::Cylinder => {
            let axis = m.rot * Vec3::z();
            let d = p - m.origin;
            let t = d.dot(&axis);
            let rho_v = d - axis * t;
            let rho = rho_v.norm();
            let h = m.size[2];
            if m.bounded && (t < -tol || t > h + tol) {
                return false;
            }
            // The top cap, once the height is known (before, any disc of points facing up would
            // vouch for any radius).
            if n.dot(&axis) > ctx.cos_normal {
                return m.bounded && rho < m.radius + tol && (t - h).abs() < tol;
            }
            if rho <= 0.0 {
                return false;
            }
            let e = (rho - m.radius) / tol;
            e * e + ctx.normal_term(n, &(rho_v / rho)) < 1.0
        }
        Kind::Box => {
            let q = m.rot.inverse_transform_vector(&(p - m.origin));
            if !m.bounded {
                // On a face (normal along an axis), or on an edge or corner (normal between two
                // or three axes), within reach of the anchor.
                let c = [0, 1, 2].map(|i| n.dot(&m.rot.matrix().column(i).into_owned()).abs());
                let aligned = c.iter().any(|&x| x > ctx.cos_normal);
                let edge = c.iter().filter(|&&x| x > 0.55).count() >= 2;
                return (aligned || edge) && q.norm() < BOX_REACH;
            }
            // Eq. 3.12: the distance to the nearest face, and that face's normal.
            let half = Vec3::new(m.size[0], m.size[1], m.size[2]) * 0.5;
            let outside = Vec3::new(
                (q.x.abs() - half.x).max(0.0),
                (q.y.abs() - half.y).max(0.0),
                (q.z.abs() - half.z).max(0.0),
            );
            let mut face = 0;
            let mut best = f32::INFINITY;
            for i in 0..3 {
                let d = (half[i] - q[i].abs()).abs();
                if d < best {
                    best = d;
                    face = i;
                }
            }
            let dist = if outside.norm_squared() > 0.0 {
                outside.norm()
            } else {
                best
            };
            let mut fnorm = Vec3::zeros();
            fnorm[face] = if q[face] >= 0.0 { 1.0 } else { -1.0 };
            let e = dist / tol;
            e * e + ctx.normal_term(n, &(m.rot * fnorm)) < 1.0
        }
    }
}

/// Whether a bounded model explains point `p` regardless of its normal: it lies inside the
/// primitive or within twice the tolerance of its surface. Used to take a fit's points out.
pub fn explains(m: &Model, p: &Point3, tol: f32) -> bool {
    surface_gap(m, p) <= 2.0 * tol
}

/// How far `p` lies outside the bounded model's solid (≤ 0 inside).
pub fn surface_gap(m: &Model, p: &Point3) -> f32 {
    match m.kind {
        Kind::Sphere => (p - m.origin).norm() - m.radius,
        Kind::Cylinder => {
            let axis = m.rot * Vec3::z();
            let d = p - m.origin;
            let t = d.dot(&axis);
            let rho = (d - axis * t).norm();
            let radial = rho - m.radius;
            let axial = (-t).max(t - m.size[2]);
            if radial <= 0.0 && axial <= 0.0 {
                radial.max(axial)
            } else {
                libm::hypotf(radial.max(0.0), axial.max(0.0))
            }
        }
        Kind::Box => {
            let q = m.rot.inverse_transform_vector(&(p - m.origin));
            let e = Vec3::new(
                q.x.abs() - m.size[0] * 0.5,
                q.y.abs() - m.size[1] * 0.5,
                q.z.abs() - m.size[2] * 0.5,
            );
            let outside = Vec3::new(e.x.max(0.0), e.y.max(0.0), e.z.max(0.0)).norm();
            if outside > 0.0 {
                outside
            } else {
                e.x.max(e.y).max(e.z)
            }
        }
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

/// Computes the bounds RANSAC left open from a connected set of inliers (3.3) and refines the
/// estimated parameters by least squares on them: the sphere by an algebraic sphere fit, the
/// cylinder by a circle fit across its axis and its extent along it, the box by its yaw (when
/// constrained: the circular mean of its side normals) and its extent along each axis.
/// Constrained cylinders and boxes reach down to the table; constrained spheres rest on it.
pub fn refine(m: &Model, ctx: &Context, pts: Points<'_>) -> Option<Model> {
    if pts.idx.len() < 8 {
        return None;
    }
    let mut out = *m;
    out.bounded = true;
    let up = ctx.table.n;
    match m.kind {
        Kind::Sphere => {
            // Geometric least squares, Σ (|p − c| − r)², by Gauss–Newton from the hypothesis,
            // over the points within 3 tolerances of the current sphere (trimmed).
            let (mut c, mut r) = (m.origin, m.radius);
            for _ in 0..6 {
                let (mut jtj, mut jtr, mut used) =
                    (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros(), 0);
                for (p, _, tol) in pts.iter_tol() {
                    let d = p - c;
                    let dist = d.norm();
                    let res = dist - r;
                    if dist <= 0.0 || res.abs() > 3.0 * tol {
                        continue;
                    }
                    let g = -d / dist;
                    let row = Vector4::new(g.x as f64, g.y as f64, g.z as f64, -1.0);
                    jtj += row * row.transpose();
                    jtr += row * res as f64;
                    used += 1;
                }
                if used < 8 {
                    return None;
                }
                let step = jtj.lu().solve(&-jtr)?;
                c += Vec3::new(step[0] as f32, step[1] as f32, step[2] as f32);
                r += step[3] as f32;
            }
            out.origin = c;
            out.radius = r;
            if ctx.constrained {
                // Resting on the table: the centre's height is the radius.
                let h = ctx.table.height(&out.origin);
                let rr = 0.5 * (out.radius + h);
                out.origin -= up * (h - rr);
                out.radius = rr;
            }
        }
        Kind::Cylinder => {
            let axis = m.rot * Vec3::z();
            let (e1, e2) = (m.rot * Vec3::x(), m.rot * Vec3::y());
            let o = m.origin;
            // Circle across the axis by geometric least squares (Gauss–Newton from the
            // hypothesis) over the side points within 3 tolerances (trimmed); the extent along
            // the axis over all the points near the surface.
            let (mut a, mut b, mut r) = (0.0f32, 0.0f32, m.radius);
            for _ in 0..6 {
                let (mut jtj, mut jtr, mut used) =
                    (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros(), 0);
                for (p, nrm, tol) in pts.iter_tol() {
                    if nrm.dot(&axis).abs() >= 0.5 {
                        continue;
                    }
                    let d = p - o;
                    let (x, y) = (d.dot(&e1) - a, d.dot(&e2) - b);
                    let rho = libm::sqrtf(x * x + y * y);
                    let res = rho - r;
                    if rho <= 0.0 || res.abs() > 3.0 * tol {
                        continue;
                    }
                    let row = Vector3::new((-x / rho) as f64, (-y / rho) as f64, -1.0);
                    jtj += row * row.transpose();
                    jtr += row * res as f64;
                    used += 1;
                }
                if used < 8 {
                    return None;
                }
                let step = jtj.lu().solve(&-jtr)?;
                a += step[0] as f32;
                b += step[1] as f32;
                r += step[2] as f32;
            }
            let (mut tmin, mut tmax) = (f32::INFINITY, f32::NEG_INFINITY);
            for (p, _, tol) in pts.iter_tol() {
                let d = p - o;
                let (x, y) = (d.dot(&e1) - a, d.dot(&e2) - b);
                let rho = libm::sqrtf(x * x + y * y);
                if rho <= r + 2.0 * tol {
                    let t = d.dot(&axis);
                    tmin = tmin.min(t);
                    tmax = tmax.max(t);
                }
            }
            if !(tmax > tmin) {
                return None;
            }
            let c = o + e1 * a + e2 * b;
            let r2 = (r * r) as f64;
            out.radius = libm::sqrt(r2) as f32;
            if ctx.constrained {
                // Standing on the table: the base where the axis meets it.
                let base = c - axis * ctx.table.height(&c);
                out.origin = base;
                out.size[2] = (o + axis * tmax - base).dot(&axis);
            } else {
                out.origin = c + axis * tmin;
                out.size[2] = tmax - tmin;
            }
            if !(out.size[2] > 0.0) {
                return None;
            }
        }
        Kind::Box => {
            if ctx.constrained {
                let (x0, y0) = (m.rot * Vec3::x(), m.rot * Vec3::y());
                let (mut c4, mut s4) = (0.0f32, 0.0f32);
                for (_, nrm) in pts.iter() {
                    if nrm.dot(&up).abs() < 0.5 {
                        let a = 4.0 * libm::atan2f(nrm.dot(&y0), nrm.dot(&x0));
                        c4 += libm::cosf(a);
                        s4 += libm::sinf(a);
                    }
                }
                if c4 != 0.0 || s4 != 0.0 {
                    let dyaw = libm::atan2f(s4, c4) / 4.0;
                    out.rot = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(up), dyaw)
                        * m.rot;
                }
            }
            // Each extent from the face that bounds it: where a face is seen (points whose
            // normal is that axis), the median of its points' coordinate; where it is hidden,
            // the farthest of all points.
            let mut lo = [0.0f32; 3];
            let mut hi = [0.0f32; 3];
            for (ax, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
                let a = out.rot.matrix().column(ax).into_owned();
                let coord = |p: &Point3| (p - m.origin).dot(&a);
                let all = Histogram::of(pts.iter().map(|(p, _)| coord(&p)))?;
                let plus = Histogram::of(
                    pts.iter()
                        .filter(|(_, n)| n.dot(&a) > ctx.cos_normal)
                        .map(|(p, _)| coord(&p)),
                );
                let minus = Histogram::of(
                    pts.iter()
                        .filter(|(_, n)| n.dot(&a) < -ctx.cos_normal)
                        .map(|(p, _)| coord(&p)),
                );
                *h = plus
                    .filter(|x| x.count >= 20)
                    .map(|x| x.quantile(0.5))
                    .unwrap_or_else(|| all.quantile(1.0));
                *l = minus
                    .filter(|x| x.count >= 20)
                    .map(|x| x.quantile(0.5))
                    .unwrap_or_else(|| all.quantile(0.0));
            }
            if ctx.constrained {
                // Resting on the table: the bottom face is the table.
                lo[2] = -ctx.table.height(&m.origin);
            }
            let mid = Vec3::new(
                0.5 * (lo[0] + hi[0]),
                0.5 * (lo[1] + hi[1]),
                0.5 * (lo[2] + hi[2]),
            );
            out.origin = m.origin + out.rot * mid;
            out.size = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        }
    }
    Some(out)
}

/// A fixed-size histogram of values, for quantiles without storing the values.
struct Histogram {
    lo: f32,
    width: f32,
    bins: [u32; 256],
    count: u32,
}

impl Histogram {
    /// The histogram of the values (`None` when there are none). Two passes over a clonable
    /// iterator: one for the range, one for the counts.
    fn of<I: Iterator<Item = f32> + Clone>(values: I) -> Option<Histogram> {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for v in values.clone() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !(hi >= lo) {
            return None;
        }
        let width = ((hi - lo) / 256.0).max(1e-6);
        let mut h = Histogram {
            lo,
            width,
            bins: [0; 256],
            count: 0,
        };
        for v in values {
            let b = (((v - lo) / width) as usize).min(255);
            h.bins[b] += 1;
            h.count += 1;
        }
        Some(h)
    }

    /// The value below which fraction `q` of the values lie (bin centre).
    fn quantile(&self, q: f32) -> f32 {
        let target = (q * self.count as f32).max(1.0);
        let mut acc = 0.0;
        for (i, &b) in self.bins.iter().enumerate() {
            acc += b as f32;
            if acc >= target {
                return self.lo + (i as f32 + 0.5) * self.width;
            }
        }
        self.lo + 256.0 * self.width
    }
}

/// The longest arc (rad) around a cylinder's axis over which its side inliers' normals are
/// spread without a gap of more than 10°. A cylinder's visible side spans a wide arc; a flat
/// face that a wide cylinder happens to fit spans a narrow one, and a box's corner gives two
/// narrow clusters — the thesis's box-sides-as-cylinders failure (4.1).
pub fn side_arc(m: &Model, ctx: &Context, pts: Points<'_>) -> f32 {
    const BINS: usize = 36;
    let mut hist = [0u16; BINS];
    let axis = m.rot * Vec3::z();
    let (e1, e2) = (m.rot * Vec3::x(), m.rot * Vec3::y());
    for (p, n, tol) in pts.iter_tol() {
        if n.dot(&axis).abs() < 0.5 && is_inlier(m, ctx, &p, &n, tol) {
            let a = libm::atan2f(n.dot(&e2), n.dot(&e1));
            let b = (((a + core::f32::consts::PI) / core::f32::consts::TAU * BINS as f32) as usize)
                .min(BINS - 1);
            hist[b] = hist[b].saturating_add(1);
        }
    }
    // A bin counts when it holds a fair share of the side points, not a few noisy normals.
    let total: u32 = hist.iter().map(|&h| h as u32).sum();
    let need = (total / 50).max(3) as u16;
    let filled = |i: usize| hist[i % BINS] >= need;
    let mut best = 0;
    for start in 0..BINS {
        if filled(start) && !filled(start + BINS - 1) {
            let mut len = 0;
            while len < BINS && filled(start + len) {
                len += 1;
            }
            best = best.max(len);
        }
    }
    if (0..BINS).all(filled) {
        best = BINS;
    }
    best as f32 * core::f32::consts::TAU / BINS as f32
}

/// Whether a bounded model is a plausible object.
pub fn plausible(m: &Model, ctx: &Context) -> bool {
    let ok = |x: f32| x.is_finite() && x >= ctx.min_size * 0.5 && x <= ctx.max_size * 2.5;
    let radius_ok =
        m.radius.is_finite() && m.radius >= ctx.min_size * 0.5 && m.radius <= ctx.max_size;
    m.bounded
        && match m.kind {
            Kind::Sphere => radius_ok,
            Kind::Cylinder => radius_ok && ok(m.size[2]),
            Kind::Box => m.size.iter().all(|&s| ok(s)),
        }
}

/// The bounded model as a primitive with the origins of 3.3.
pub fn to_primitive(m: &Model) -> Primitive {
    let q = UnitQuaternion::from_rotation_matrix(&m.rot);
    let pose = Pose::from_parts(nalgebra::Translation3::from(m.origin.coords), q);
    let shape = match m.kind {
        Kind::Sphere => Shape::Sphere { radius: m.radius },
        Kind::Cylinder => Shape::Cylinder {
            radius: m.radius,
            height: m.size[2],
        },
        Kind::Box => Shape::Box { size: m.size },
    };
    Primitive::new(shape, pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> Context {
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

    #[test]
    fn cylinder_refinement_recovers_radius_and_height_from_a_half_arc() {
        let (cx, cy, r, h) = (0.2f32, 0.1f32, 0.033f32, 0.1f32);
        let mut pts = [Point3::origin(); 400];
        let mut nrm = [Vec3::zeros(); 400];
        let mut idx = [0u32; 400];
        for i in 0..400 {
            let a = -core::f32::consts::PI * (0.1 + 0.8 * (i % 40) as f32 / 40.0);
            let z = h * (i / 40) as f32 / 10.0 + 0.005;
            pts[i] = Point3::new(cx + r * libm::cosf(a), cy + r * libm::sinf(a), z);
            nrm[i] = Vec3::new(libm::cosf(a), libm::sinf(a), 0.0);
            idx[i] = i as u32;
        }
        pts[399].z = h;
        let c = ctx();
        let hyp = hypothesize(Kind::Cylinder, &c, &[(pts[5], nrm[5]), (pts[25], nrm[25])]).unwrap();
        assert!((hyp.radius - r).abs() < 1e-3, "hypothesis r {}", hyp.radius);
        let tol = [0.004f32; 400];
        let m = refine(
            &hyp,
            &c,
            Points {
                idx: &idx,
                points: &pts,
                normals: &nrm,
                tol: &tol,
            },
        )
        .unwrap();
        assert!((m.radius - r).abs() < 1e-3, "refined r {}", m.radius);
        assert!(
            (m.origin.x - cx).abs() < 1e-3
                && (m.origin.y - cy).abs() < 1e-3
                && m.origin.z.abs() < 1e-4
        );
        assert!((m.size[2] - h).abs() < 1e-3, "height {}", m.size[2]);
    }
}
