//! The cylinder model: its axis and radius from two oriented points (upright on the table when
//! constrained), its extent along the axis from a connected set of inliers (3.3), the circle
//! refined by geometric least squares; and the arc test against flat faces taken for wide
//! cylinders. Constrained, a cylinder may also lie on the table ([`LyingCylinderModel`], from
//! one oriented point).

use super::{frame_from_z, Context, Model, Points, SampleConsensusModel, CONVERGED, MIN_TURN_COS};
use crate::geometry::least_squares::LeastSquares;
use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, Shape};
use nalgebra::{Rotation3, UnitQuaternion};

/// A cylinder hypothesis (an infinite one about its axis) or fit (bounded along it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderModel {
    /// A point on the axis; once bounded, the centre of the bottom face (3.3's origin).
    pub origin: Point3,
    /// The frame: the axis is its z.
    pub rot: Rotation3<f32>,
    /// Radius (m).
    pub radius: f32,
    /// Extent along the axis from `origin` (m); 0 until bounded.
    pub height: f32,
    /// Whether the extent along the axis has been computed.
    pub bounded: bool,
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

impl CylinderModel {
    /// The axis direction.
    pub fn axis(&self) -> Vec3 {
        self.rot * Vec3::z()
    }

    /// Whether the axis is the table's normal (an upright cylinder; else one lying on it).
    fn upright(&self, ctx: &Context) -> bool {
        self.axis().dot(&ctx.table.n) > 0.99
    }

    /// A hypothesis about `axis` through two oriented points: both normals must lie across
    /// the axis, and turn by more than normal noise between the points (two points of a flat
    /// face would give any radius at all).
    fn about(ctx: &Context, s: &[(Point3, Vec3)], axis: Vec3) -> Option<Self> {
        let ((p1, n1), (p2, n2)) = (s[0], s[1]);
        if n1.dot(&axis).abs() > 0.5 || n2.dot(&axis).abs() > 0.5 {
            return None;
        }
        let flat = |v: &Vec3| (v - axis * v.dot(&axis)).normalize();
        if flat(&n1).dot(&flat(&n2)) > MIN_TURN_COS {
            return None;
        }
        let (c, r1, r2) = circle_centre(&p1, &n1, &p2, &n2, &axis)?;
        let r = 0.5 * (r1 + r2);
        if !ctx.size_ok(r) || (r1 - r2).abs() > 0.15 * r + 0.002 {
            return None;
        }
        Some(CylinderModel {
            origin: c,
            rot: frame_from_z(axis),
            radius: r,
            height: 0.0,
            bounded: false,
        })
    }

    /// The longest arc (rad) around the axis over which the side inliers' normals are spread
    /// without a gap of more than 10°. A cylinder's visible side spans a wide arc; a flat face
    /// that a wide cylinder happens to fit spans a narrow one, and a box's corner gives two
    /// narrow clusters — the thesis's box-sides-as-cylinders failure (4.1).
    pub fn side_arc(&self, ctx: &Context, pts: Points<'_>) -> f32 {
        const BINS: usize = 36;
        let mut hist = [0u16; BINS];
        let axis = self.axis();
        let (e1, e2) = (self.rot * Vec3::x(), self.rot * Vec3::y());
        for (p, n, tol) in pts.iter_tol() {
            if n.dot(&axis).abs() < 0.5 && self.is_inlier(ctx, &p, &n, tol) {
                let a = libm::atan2f(n.dot(&e2), n.dot(&e1));
                let b = (((a + core::f32::consts::PI) / core::f32::consts::TAU * BINS as f32)
                    as usize)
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
}

impl SampleConsensusModel for CylinderModel {
    fn sample_size(_constrained: bool) -> usize {
        2
    }

    /// Unconstrained: the axis across both normals. Constrained: upright.
    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self> {
        let up = ctx.table.n;
        let axis = if ctx.constrained {
            up
        } else {
            let a = s[0].1.cross(&s[1].1).try_normalize(1e-3)?;
            if a.dot(&up) < 0.0 {
                -a
            } else {
                a
            }
        };
        Self::about(ctx, s, axis)
    }

    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        let axis = self.axis();
        let d = p - self.origin;
        let t = d.dot(&axis);
        let h = self.height;
        if self.bounded && (t < -tol || t > h + tol) {
            return false;
        }
        let rho_v = d - axis * t;
        let rho2 = rho_v.norm_squared();
        let outer = self.radius + tol;
        // The caps, once the height is known (before, any disc of points facing up would vouch
        // for any radius): an upright cylinder shows its top, a lying one either end.
        let along = n.dot(&axis);
        if along > ctx.cos_normal {
            return self.bounded && rho2 < outer * outer && (t - h).abs() < tol;
        }
        if along < -ctx.cos_normal {
            return self.bounded && rho2 < outer * outer && t.abs() < tol;
        }
        // The side: within a tolerance of the radius (the test below fails otherwise, its
        // normal term being at least 0), then by Eq. 3.12 with the normal.
        let inner = self.radius - tol;
        if rho2 <= 0.0 || rho2 >= outer * outer || (inner > 0.0 && rho2 <= inner * inner) {
            return false;
        }
        let rho = libm::sqrtf(rho2);
        let e = (rho - self.radius) / tol;
        e * e + ctx.normal_term(n, &(rho_v / rho)) < 1.0
    }

    fn same_as(&self, other: &Self) -> bool {
        (self.origin - other.origin).norm() < 0.02 && (self.radius - other.radius).abs() < 0.01
    }

    /// The circle across the axis by geometric least squares (Gauss–Newton from the
    /// hypothesis) over the side points within 3 tolerances (trimmed); the extent along the
    /// axis over all the points near the surface. A constrained cylinder stands on the table.
    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        if pts.idx.len() < 8 {
            return None;
        }
        let mut out = *self;
        out.bounded = true;
        let axis = self.axis();
        let (e1, e2) = (self.rot * Vec3::x(), self.rot * Vec3::y());
        let o = self.origin;
        let (mut a, mut b, mut r) = (0.0f32, 0.0f32, self.radius);
        for _ in 0..6 {
            let mut ls = LeastSquares::<3>::new();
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
                ls.add(&[-x / rho, -y / rho, -1.0], -res);
            }
            if ls.rows() < 8 {
                return None;
            }
            let step = ls.solve()?;
            a += step[0];
            b += step[1];
            r += step[2];
            if step.iter().all(|d| d.abs() < CONVERGED) {
                break;
            }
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
        out.radius = r.abs();
        if ctx.constrained && self.upright(ctx) {
            // Standing on the table: the base where the axis meets it.
            let base = c - axis * ctx.table.height(&c);
            out.origin = base;
            out.height = (o + axis * tmax - base).dot(&axis);
        } else {
            out.origin = c + axis * tmin;
            out.height = tmax - tmin;
        }
        if !(out.height > 0.0) {
            return None;
        }
        Some(out)
    }

    /// Its size within the context's bounds; constrained and lying, its circle still resting
    /// on the table (its centre a radius above it, within a fifth of the radius and 5 mm).
    fn plausible(&self, ctx: &Context) -> bool {
        let ok = |x: f32| x.is_finite() && x >= ctx.min_size * 0.5 && x <= ctx.max_size * 2.5;
        let rests = !ctx.constrained
            || self.upright(ctx)
            || (ctx.table.height(&self.origin) - self.radius).abs() <= 0.2 * self.radius + 0.005;
        self.bounded
            && self.radius.is_finite()
            && self.radius >= ctx.min_size * 0.5
            && self.radius <= ctx.max_size
            && ok(self.height)
            && rests
    }

    /// The base moved along the axis to `height`; the top stays.
    fn standing_at(&self, ctx: &Context, height: f32) -> Option<Self> {
        if !ctx.constrained || !self.bounded || !self.upright(ctx) {
            return None;
        }
        // Constrained, the axis is the table's normal and the origin the base on the table.
        let shift = height - ctx.table.height(&self.origin);
        if !(height >= 0.0 && shift < self.height) {
            return None;
        }
        let mut out = *self;
        out.origin += self.axis() * shift;
        out.height -= shift;
        Some(out)
    }

    fn surface_gap(&self, p: &Point3) -> f32 {
        let axis = self.axis();
        let d = p - self.origin;
        let t = d.dot(&axis);
        let rho = (d - axis * t).norm();
        let radial = rho - self.radius;
        let axial = (-t).max(t - self.height);
        if radial <= 0.0 && axial <= 0.0 {
            radial.max(axial)
        } else {
            libm::hypotf(radial.max(0.0), axial.max(0.0))
        }
    }

    fn to_primitive(&self) -> Primitive {
        let q = UnitQuaternion::from_rotation_matrix(&self.rot);
        let pose = Pose::from_parts(nalgebra::Translation3::from(self.origin.coords), q);
        Primitive::new(
            Shape::Cylinder {
                radius: self.radius,
                height: self.height,
            },
            pose,
        )
    }

    fn into_model(self) -> Model {
        Model::Cylinder(self)
    }
}

/// A cylinder lying on the table (constrained only): its axis level, its circle resting on the
/// table. One oriented point gives it: the axis lies across the normal and level (along
/// n × up), and the centre lies a radius behind the point and a radius above the table, so
/// r = h / (1 + n·up) for a point at height h — the resting sphere's construction in the plane
/// across the axis. A fit is a [`CylinderModel`]: bounding, refinement and the rest are its.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LyingCylinderModel(pub CylinderModel);

impl SampleConsensusModel for LyingCylinderModel {
    fn sample_size(_constrained: bool) -> usize {
        1
    }

    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self> {
        let up = ctx.table.n;
        let (p, n) = s[0];
        if !ctx.constrained {
            return None;
        }
        // A normal facing straight up (the top line) or down leaves the axis open.
        let axis = n.cross(&up).try_normalize(0.3)?;
        let r = ctx.table.height(&p) / (1.0 + n.dot(&up));
        if !ctx.size_ok(r) {
            return None;
        }
        Some(LyingCylinderModel(CylinderModel {
            origin: p - n * r,
            rot: frame_from_z(axis),
            radius: r,
            height: 0.0,
            bounded: false,
        }))
    }

    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        self.0.is_inlier(ctx, p, n, tol)
    }

    fn same_as(&self, other: &Self) -> bool {
        self.0.same_as(&other.0) && self.0.axis().dot(&other.0.axis()).abs() > MIN_TURN_COS
    }

    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        self.0.refine(ctx, pts).map(LyingCylinderModel)
    }

    fn plausible(&self, ctx: &Context) -> bool {
        self.0.plausible(ctx)
    }

    fn surface_gap(&self, p: &Point3) -> f32 {
        self.0.surface_gap(p)
    }

    fn to_primitive(&self) -> Primitive {
        self.0.to_primitive()
    }

    fn into_model(self) -> Model {
        Model::Cylinder(self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::sac::tests::ctx;
    use proptest::prelude::*;

    /// [`CylinderModel::is_inlier`] as Eq. 3.12 reads, with the distance from the axis
    /// worked out first; and how near the answer lies to a threshold (below 1e-4: either
    /// answer is right in single precision).
    fn is_inlier_reference(
        m: &CylinderModel,
        ctx: &Context,
        p: &Point3,
        n: &Vec3,
        tol: f32,
    ) -> (bool, f32) {
        let axis = m.axis();
        let d = p - m.origin;
        let t = d.dot(&axis);
        let rho_v = d - axis * t;
        let rho = rho_v.norm();
        let h = m.height;
        let near_end = (t + tol).abs().min((t - h - tol).abs());
        if m.bounded && (t < -tol || t > h + tol) {
            return (false, near_end);
        }
        let along = n.dot(&axis);
        let rim = (rho - m.radius - tol).abs();
        if along > ctx.cos_normal {
            let cap = ((t - h).abs() - tol).abs();
            return (
                m.bounded && rho < m.radius + tol && (t - h).abs() < tol,
                rim.min(cap),
            );
        }
        if along < -ctx.cos_normal {
            let cap = (t.abs() - tol).abs();
            return (
                m.bounded && rho < m.radius + tol && t.abs() < tol,
                rim.min(cap),
            );
        }
        if rho <= 0.0 {
            return (false, 1.0);
        }
        let e = (rho - m.radius) / tol;
        let score = e * e + ctx.normal_term(n, &(rho_v / rho));
        (score < 1.0, (score - 1.0).abs().min(near_end))
    }

    proptest! {
        #[test]
        fn the_inlier_test_answers_as_the_reference(
            axis in (-1.0f32..1.0, -1.0f32..1.0, 0.2f32..1.0),
            radius in 0.01f32..0.1,
            height in 0.02f32..0.3,
            bounded in any::<bool>(),
            p in (-0.2f32..0.2, -0.2f32..0.2, -0.1f32..0.4),
            n in (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
            tol in 0.002f32..0.02,
        ) {
            let ctx = ctx();
            let z = Vec3::new(axis.0, axis.1, axis.2).normalize();
            let m = CylinderModel {
                origin: Point3::new(0.01, -0.02, 0.0),
                rot: frame_from_z(z),
                radius,
                height,
                bounded,
            };
            let Some(n) = Vec3::new(n.0, n.1, n.2).try_normalize(1e-3) else {
                return Ok(());
            };
            // Anywhere, and near the side with a normal near the side's, where the answers
            // change.
            let q = Point3::new(p.0, p.1, p.2);
            let out = (q - m.origin) - z * (q - m.origin).dot(&z);
            let Some(radial) = out.try_normalize(1e-3) else {
                return Ok(());
            };
            let side = m.origin + radial * (radius + 0.5 * tol * n.x) + z * (p.2 + 0.1);
            let tilted = (radial + n * 0.3).normalize();
            for (q, n) in [(q, n), (side, tilted)] {
                let (expected, margin) = is_inlier_reference(&m, &ctx, &q, &n, tol);
                if margin > 1e-4 {
                    prop_assert_eq!(m.is_inlier(&ctx, &q, &n, tol), expected);
                }
            }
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
        let hyp = CylinderModel::hypothesize(&c, &[(pts[5], nrm[5]), (pts[25], nrm[25])]).unwrap();
        assert!((hyp.radius - r).abs() < 1e-3, "hypothesis r {}", hyp.radius);
        let tol = [0.004f32; 400];
        let m = hyp
            .refine(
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
        assert!((m.height - h).abs() < 1e-3, "height {}", m.height);
    }

    /// A can lying on the table along x, seen over its upper half: one oriented point gives
    /// the lying hypothesis (axis level, circle on the table), refinement the radius, the axis
    /// and the length; a point facing straight up gives none, and no upright cylinder fits.
    #[test]
    fn a_lying_cylinder_comes_from_one_point_and_refines_to_its_size() {
        let (x0, y0, r, len) = (0.1f32, 0.2f32, 0.033f32, 0.12f32);
        let mut pts = [Point3::origin(); 400];
        let mut nrm = [Vec3::zeros(); 400];
        let mut idx = [0u32; 400];
        for i in 0..400 {
            // Angles from 10° to 170° over the top, along the whole length.
            let a = core::f32::consts::PI * (0.05 + 0.9 * (i % 40) as f32 / 40.0);
            let n = Vec3::new(0.0, libm::cosf(a), libm::sinf(a));
            pts[i] = Point3::new(x0 + len * (i / 40) as f32 / 9.0, y0, r) + n * r;
            nrm[i] = n;
            idx[i] = i as u32;
        }
        let c = ctx();
        let hyp = LyingCylinderModel::hypothesize(&c, &[(pts[47], nrm[47])]).unwrap();
        assert!(
            (hyp.0.radius - r).abs() < 1e-4,
            "hypothesis r {}",
            hyp.0.radius
        );
        assert!(hyp.0.axis().x.abs() > 0.999, "axis {}", hyp.0.axis());
        let up = (Point3::new(x0, y0, 2.0 * r), Vec3::z());
        assert_eq!(LyingCylinderModel::hypothesize(&c, &[up]), None);
        let tol = [0.004f32; 400];
        let pts_of = Points {
            idx: &idx,
            points: &pts,
            normals: &nrm,
            tol: &tol,
        };
        let m = hyp.refine(&c, pts_of).unwrap().0;
        assert!((m.radius - r).abs() < 1e-3, "refined r {}", m.radius);
        assert!(m.axis().x.abs() > 0.999, "axis {}", m.axis());
        assert!((m.height - len).abs() < 2e-3, "length {}", m.height);
        let mid = m.origin + m.axis() * (0.5 * m.height);
        assert!(
            (mid - Point3::new(x0 + 0.5 * len, y0, r)).norm() < 2e-3,
            "{mid}"
        );
        assert!(m.standing_at(&c, 0.05).is_none());
        // Upright hypotheses from the same points: the normals do not lie across the table's normal.
        assert!(CylinderModel::hypothesize(&c, &[(pts[5], nrm[5]), (pts[25], nrm[25])]).is_none());
    }
}
