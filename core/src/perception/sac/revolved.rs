//! An upright solid of revolution — a bowl, a vase, a bottle, a mug's body — by the cylinder
//! that holds it (constrained only). Its surface turns about a vertical axis, so every normal
//! lies in a plane through that axis: the normal's level part points straight at the axis or
//! away from it, whatever the wall's slope. Two oriented points give the axis (where the lines
//! along their level normals cross), an inlier is a point whose level normal is radial about
//! it (outer wall and inner wall alike), and the bounds are the widest and highest of a
//! connected set of inliers: the upright cylinder from the table to its top that holds the
//! object. The fit is a [`CylinderModel`] (the hull), so the planner and the belief treat it
//! as any upright cylinder.
//!
//! Algorithm 2 runs it on what its three models leave unexplained ([`crate::perception::segment`]):
//! a true cylinder or sphere is a solid of revolution too, and their own models fit them
//! tighter.

use super::histogram::Histogram;
use super::{frame_from_z, Context, CylinderModel, Model, Points, SampleConsensusModel};
use crate::geometry::math::{Point3, Vec3};
use crate::geometry::primitive::Primitive;

/// A normal whose level part is shorter than this (sin 12°) faces up or down: it says nothing
/// about where the axis is.
const MIN_LEVEL: f32 = 0.2;

/// A point nearer the axis than this (m) has no radial direction worth testing.
const MIN_RHO: f32 = 0.005;

/// Quantile of the inliers' distances from the axis taken as the hull's radius, and of their
/// heights as its height: the widest and highest, less a few stray returns.
const EXTENT_QUANTILE: f32 = 0.98;

/// The sample normals' level parts must turn by more than this (cos 20°) between the two
/// points: nearly parallel lines cross far off, where noise puts them.
const MIN_TURN_COS: f32 = 0.94;

/// A solid of revolution standing upright on the table: a hypothesis (its axis) or a fit (the
/// cylinder that holds it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RevolvedModel(pub CylinderModel);

impl RevolvedModel {
    /// The level offset of `p` from the axis and the level part of `n`.
    fn level(&self, ctx: &Context, p: &Point3, n: &Vec3) -> (Vec3, Vec3) {
        let up = ctx.table.n;
        let d = p - self.0.origin;
        (d - up * d.dot(&up), n - up * n.dot(&up))
    }

    /// Whether `n` at `p` lies in a plane through the axis (within the normal angle), and `p`
    /// off the axis.
    fn radial(&self, ctx: &Context, p: &Point3, n: &Vec3) -> bool {
        let (q, m) = self.level(ctx, p, n);
        let (qq, mm) = (q.norm_squared(), m.norm_squared());
        if qq < MIN_RHO * MIN_RHO || mm < MIN_LEVEL * MIN_LEVEL {
            return false;
        }
        let c = q.dot(&m);
        c * c >= ctx.cos_normal * ctx.cos_normal * qq * mm
    }

    /// The longest arc (rad) about the axis over which those of `pts` whose normals are
    /// radial lie without a gap of more than 10° (inside the hull, once bounded): a round
    /// object shows a wide one (its near wall outside, its far wall inside), a flat face that
    /// happens to have normals through some line a narrow one.
    pub fn arc(&self, ctx: &Context, pts: Points<'_>) -> f32 {
        const BINS: usize = 36;
        let mut hist = [0u16; BINS];
        let (e1, e2) = (self.0.rot * Vec3::x(), self.0.rot * Vec3::y());
        for (p, n, tol) in pts.iter_tol() {
            if (!self.0.bounded || self.0.surface_gap(&p) <= tol) && self.radial(ctx, &p, &n) {
                let (q, _) = self.level(ctx, &p, &n);
                let a = libm::atan2f(q.dot(&e2), q.dot(&e1));
                let b = (((a + core::f32::consts::PI) / core::f32::consts::TAU * BINS as f32)
                    as usize)
                    .min(BINS - 1);
                hist[b] = hist[b].saturating_add(1);
            }
        }
        let total: u32 = hist.iter().map(|&h| h as u32).sum();
        let need = (total / 100).max(3) as u16;
        let filled = |i: usize| hist[i % BINS] >= need;
        if (0..BINS).all(filled) {
            return core::f32::consts::TAU;
        }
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
        best as f32 * core::f32::consts::TAU / BINS as f32
    }
}

/// Where the level lines `p_i + s·m_i` (`m_i` the level normals) cross, in the plane ⊥ `up`
/// through `p1`; `None` when they are nearly parallel.
fn axis_point(p1: &Point3, m1: &Vec3, p2: &Point3, m2: &Vec3, up: &Vec3) -> Option<Point3> {
    let flat = |v: &Vec3| v - up * v.dot(up);
    let d = flat(&(p2 - p1));
    // s·m1 − t·m2 = d: the 2 × 2 normal equations.
    let (a11, a12, a22) = (m1.dot(m1), -m1.dot(m2), m2.dot(m2));
    let (b1, b2) = (m1.dot(&d), -m2.dot(&d));
    let det = a11 * a22 - a12 * a12;
    if !(det.abs() > 1e-9) {
        return None;
    }
    let s = (b1 * a22 - a12 * b2) / det;
    Some(p1 + m1 * s)
}

impl SampleConsensusModel for RevolvedModel {
    fn sample_size(_constrained: bool) -> usize {
        2
    }

    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self> {
        if !ctx.constrained {
            return None;
        }
        let up = ctx.table.n;
        let ((p1, n1), (p2, n2)) = (s[0], s[1]);
        let flat = |v: &Vec3| v - up * v.dot(&up);
        let (m1, m2) = (flat(&n1), flat(&n2));
        if m1.norm() < MIN_LEVEL || m2.norm() < MIN_LEVEL {
            return None;
        }
        let (u1, u2) = (m1.normalize(), m2.normalize());
        if u1.dot(&u2).abs() > MIN_TURN_COS {
            return None;
        }
        let c = axis_point(&p1, &u1, &p2, &u2, &up)?;
        let r = flat(&(p1 - c)).norm().max(flat(&(p2 - c)).norm());
        if !ctx.size_ok(r) {
            return None;
        }
        // The axis's foot on the table.
        let base = c - up * ctx.table.height(&c);
        Some(RevolvedModel(CylinderModel {
            origin: base,
            rot: frame_from_z(up),
            radius: r,
            height: 0.0,
            bounded: false,
        }))
    }

    /// Radial about the axis, within [`Context::max_size`] of it; once bounded, inside the
    /// hull (within `tol`) and radial or facing up or down (a rim, a floor: any axis holds
    /// those).
    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        if self.0.bounded {
            if self.0.surface_gap(p) > tol {
                return false;
            }
            let up = ctx.table.n;
            let m = n - up * n.dot(&up);
            return m.norm_squared() < MIN_LEVEL * MIN_LEVEL || self.radial(ctx, p, n);
        }
        let (q, _) = self.level(ctx, p, n);
        q.norm_squared() <= (ctx.max_size + tol) * (ctx.max_size + tol) && self.radial(ctx, p, n)
    }

    /// The same axis (within 1 cm).
    fn same_as(&self, other: &Self) -> bool {
        let up = self.0.axis();
        let d = other.0.origin - self.0.origin;
        (d - up * d.dot(&up)).norm() < 0.01
    }

    /// The axis by least squares over the level normal lines (each weighted by its level
    /// part's length squared), then the hull: the widest and highest of `pts`
    /// ([`EXTENT_QUANTILE`]).
    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        let up = ctx.table.n;
        let (e1, e2) = (self.0.rot * Vec3::x(), self.0.rot * Vec3::y());
        let o = self.0.origin;
        // Residual of line i at centre c (level coordinates): w⊥ᵢ · (c − pᵢ), w⊥ᵢ the level
        // normal turned by 90°.
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let mut lines = 0u32;
        for (p, n) in pts.iter() {
            let m = n - up * n.dot(&up);
            let (mx, my) = (m.dot(&e1), m.dot(&e2));
            if mx * mx + my * my < MIN_LEVEL * MIN_LEVEL {
                continue;
            }
            let (wx, wy) = (-my, mx);
            let d = p - o;
            let (px, py) = (d.dot(&e1), d.dot(&e2));
            let rhs = wx * px + wy * py;
            a11 += wx * wx;
            a12 += wx * wy;
            a22 += wy * wy;
            b1 += wx * rhs;
            b2 += wy * rhs;
            lines += 1;
        }
        let det = a11 * a22 - a12 * a12;
        if lines < 3 || !(det > 1e-9 * (a11 + a22) * (a11 + a22)) {
            return None;
        }
        let cx = (b1 * a22 - a12 * b2) / det;
        let cy = (a11 * b2 - a12 * b1) / det;
        let origin = o + e1 * cx + e2 * cy;
        let flat = |p: &Point3| {
            let d = p - origin;
            (d - up * d.dot(&up)).norm()
        };
        let radius = Histogram::of(pts.iter().map(|(p, _)| flat(&p)))?.quantile(EXTENT_QUANTILE);
        let height =
            Histogram::of(pts.iter().map(|(p, _)| ctx.table.height(&p)))?.quantile(EXTENT_QUANTILE);
        Some(RevolvedModel(CylinderModel {
            origin,
            rot: self.0.rot,
            radius,
            height,
            bounded: true,
        }))
    }

    fn plausible(&self, ctx: &Context) -> bool {
        self.0.bounded
            && ctx.size_ok(self.0.radius)
            && self.0.height.is_finite()
            && self.0.height >= ctx.min_size
            && self.0.height <= 2.0 * ctx.max_size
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

    /// Oriented points of a bowl about the vertical through (0.3, 0.1): a spherical cap of
    /// radius `r` whose centre lies at the rim's height `r`, its outer wall (normals out) and
    /// its inner wall 5 mm inside (normals in, towards the axis), over `turn` radians of
    /// azimuth from `from`.
    fn bowl(r: f32, from: f32, turn: f32) -> ([Point3; 400], [Vec3; 400]) {
        let centre = Point3::new(0.3, 0.1, r);
        let mut points = [Point3::origin(); 400];
        let mut normals = [Vec3::zeros(); 400];
        for i in 0..400 {
            let inner = i % 2 == 1;
            let a = from + turn * ((i / 2) % 20) as f32 / 19.0;
            // From the rim (level) down to near the foot.
            let e = 0.1 + 1.1 * ((i / 40) as f32 / 9.0);
            let dir = Vec3::new(
                libm::cosf(a) * libm::cosf(e),
                libm::sinf(a) * libm::cosf(e),
                -libm::sinf(e),
            );
            let rr = if inner { r - 0.005 } else { r };
            points[i] = centre + dir * rr;
            normals[i] = if inner { -dir } else { dir };
        }
        (points, normals)
    }

    fn pts<'a>(
        points: &'a [Point3],
        normals: &'a [Vec3],
        idx: &'a [u32],
        tol: &'a [f32],
    ) -> Points<'a> {
        Points {
            idx,
            points,
            normals,
            tol,
        }
    }

    /// Two points of a bowl's wall give its axis; refined on its points the hull is the
    /// cylinder from the table to the rim, as wide as the rim; its inliers spread over the arc
    /// they were drawn from.
    #[test]
    fn a_bowl_gives_its_axis_and_the_cylinder_that_holds_it() {
        let c = ctx();
        let r = 0.08;
        let (points, normals) = bowl(r, -2.6, 2.1);
        let idx: [u32; 400] = core::array::from_fn(|i| i as u32);
        let tol = [0.003f32; 400];
        // An outer point and an inner one, 60° apart in azimuth.
        let h =
            RevolvedModel::hypothesize(&c, &[(points[0], normals[0]), (points[139], normals[139])])
                .expect("a hypothesis");
        let axis_off = |m: &RevolvedModel| libm::hypotf(m.0.origin.x - 0.3, m.0.origin.y - 0.1);
        assert!(axis_off(&h) < 1e-3, "{h:?}");
        assert!(idx.iter().all(|&i| h.is_inlier(
            &c,
            &points[i as usize],
            &normals[i as usize],
            0.003
        )));
        let fit = h
            .refine(&c, pts(&points, &normals, &idx, &tol))
            .expect("a fit");
        assert!(fit.plausible(&c), "{fit:?}");
        assert!(axis_off(&fit) < 1e-3, "{fit:?}");
        assert!((fit.0.radius - r).abs() < 0.004, "{fit:?}");
        // The rim's height, from the table up.
        assert!(
            fit.0.origin.z.abs() < 1e-5 && (fit.0.height - r).abs() < 0.01,
            "{fit:?}"
        );
        let arc = fit.arc(&c, pts(&points, &normals, &idx, &tol));
        assert!((arc - 2.1).abs() < 0.3, "arc {arc}");
        // Every point of the bowl lies in the hull.
        assert!(points.iter().all(|p| fit.surface_gap(p) <= 0.003));
    }

    /// A flat face has one normal everywhere: no two of its points give an axis, and about an
    /// axis on its normal line the points whose normals pass near it span far less than the
    /// 120° a fit needs.
    #[test]
    fn a_flat_face_gives_no_axis_and_a_narrow_arc() {
        let c = ctx();
        let mut points = [Point3::origin(); 100];
        for (i, p) in points.iter_mut().enumerate() {
            *p = Point3::new(
                0.2 + 0.01 * (i % 10) as f32,
                0.0,
                0.01 + 0.01 * (i / 10) as f32,
            );
        }
        let normals = [-Vec3::y(); 100];
        assert_eq!(
            RevolvedModel::hypothesize(&c, &[(points[0], normals[0]), (points[55], normals[55])]),
            None
        );
        let on = RevolvedModel(CylinderModel {
            origin: Point3::new(0.245, 0.1, 0.0),
            rot: frame_from_z(Vec3::z()),
            radius: 0.1,
            height: 0.0,
            bounded: false,
        });
        let idx: [u32; 100] = core::array::from_fn(|i| i as u32);
        let tol = [0.003f32; 100];
        let arc = on.arc(&c, pts(&points, &normals, &idx, &tol));
        assert!(arc < 1.2, "arc {arc}");
    }

    proptest! {
        /// Any two points of any upright surface of revolution, with normals turned apart by
        /// more than 25° about its axis and tilted any way in their meridian planes (outer or
        /// inner wall), give its axis back.
        #[test]
        fn two_meridian_normals_give_the_axis(
            cx in -0.5f32..0.5, cy in -0.5f32..0.5,
            a1 in -3.1f32..3.1, turn in 0.45f32..2.7,
            rho in (0.02f32..0.14, 0.02f32..0.14),
            z in (0.0f32..0.25, 0.0f32..0.25),
            tilt in (-1.2f32..1.2, -1.2f32..1.2),
            inward in (any::<bool>(), any::<bool>()),
        ) {
            let c = ctx();
            let a2 = a1 + turn;
            let oriented = |a: f32, rho: f32, z: f32, tilt: f32, inward: bool| {
                let e = Vec3::new(libm::cosf(a), libm::sinf(a), 0.0);
                let p = Point3::new(cx, cy, z) + e * rho;
                let n = e * libm::cosf(tilt) + Vec3::z() * libm::sinf(tilt);
                (p, if inward { -n } else { n })
            };
            let s = [
                oriented(a1, rho.0, z.0, tilt.0, inward.0),
                oriented(a2, rho.1, z.1, tilt.1, inward.1),
            ];
            let h = RevolvedModel::hypothesize(&c, &s);
            prop_assert!(h.is_some());
            let h = h.unwrap();
            let off = libm::hypotf(h.0.origin.x - cx, h.0.origin.y - cy);
            prop_assert!(off < 1e-3, "{:?} off by {}", h, off);
            for (p, n) in s {
                prop_assert!(h.is_inlier(&c, &p, &n, 0.003));
            }
        }
    }
}
