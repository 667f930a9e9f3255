//! The box model: its axes from one side face resting on the table (constrained: turning
//! about the table's normal only) or from two faces (3.3), its extent along each axis from a
//! connected set of inliers — the median of a seen face's points, the farthest point where a
//! face is hidden — and, when constrained, its yaw from the circular mean of its side normals.

use super::histogram::Histogram;
use super::{Context, Model, Points, SampleConsensusModel};
use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, Shape};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// A box hypothesis (its axes and a point on a face) or fit (bounded: its centre and edges).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxModel {
    /// The anchor point the hypothesis came from; once bounded, the centroid (3.3's origin).
    pub origin: Point3,
    /// The box's axes, as the rotation's columns.
    pub rot: Rotation3<f32>,
    /// Edge lengths along the axes (m); zero until bounded.
    pub size: [f32; 3],
    /// Whether the extents have been computed.
    pub bounded: bool,
}

/// How far a box hypothesis reaches from its anchor (m).
const BOX_REACH: f32 = 0.35;

impl SampleConsensusModel for BoxModel {
    fn sample_size(constrained: bool) -> usize {
        if constrained {
            1
        } else {
            2
        }
    }

    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self> {
        let up = ctx.table.n;
        let (origin, rot) = if ctx.constrained {
            // A side face: its normal, flattened, is one of the box's horizontal axes.
            let (p, n) = s[0];
            let x = (n - up * n.dot(&up)).try_normalize(1e-3)?;
            if n.dot(&up).abs() > 0.5 {
                return None;
            }
            let y = up.cross(&x);
            (
                p,
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, up])),
            )
        } else {
            let ((p1, n1), (_, n2)) = (s[0], s[1]);
            let x = n1;
            let y = (n2 - x * n2.dot(&x)).try_normalize(1e-3)?;
            if n1.dot(&n2).abs() > 0.35 {
                return None;
            }
            let z = x.cross(&y);
            (
                p1,
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
            )
        };
        Some(BoxModel {
            origin,
            rot,
            size: [0.0; 3],
            bounded: false,
        })
    }

    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        let q = self.rot.inverse_transform_vector(&(p - self.origin));
        if !self.bounded {
            // Within reach of the anchor, on a face (normal along an axis), or on an edge or
            // corner (normal between two or three axes).
            if q.norm_squared() >= BOX_REACH * BOX_REACH {
                return false;
            }
            let c = self.rot.inverse_transform_vector(n).abs();
            let aligned = c.iter().any(|&x| x > ctx.cos_normal);
            let edge = c.iter().filter(|&&x| x > 0.55).count() >= 2;
            return aligned || edge;
        }
        // Eq. 3.12: the distance to the nearest face, and that face's normal.
        let half = Vec3::new(self.size[0], self.size[1], self.size[2]) * 0.5;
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
        e * e + ctx.normal_term(n, &(self.rot * fnorm)) < 1.0
    }

    fn same_as(&self, other: &Self) -> bool {
        (self.origin - other.origin).norm() < 0.02
    }

    /// The yaw (constrained: the circular mean of the side normals), then each extent from the
    /// face that bounds it; a constrained box's bottom face is the table.
    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        if pts.idx.len() < 8 {
            return None;
        }
        let mut out = *self;
        out.bounded = true;
        let up = ctx.table.n;
        if ctx.constrained {
            let (x0, y0) = (self.rot * Vec3::x(), self.rot * Vec3::y());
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
                out.rot =
                    Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(up), dyaw) * self.rot;
            }
        }
        // Each extent from the face that bounds it: where a face is seen (points whose
        // normal is that axis), the median of its points' coordinate; where it is hidden,
        // the farthest of all points.
        let mut lo = [0.0f32; 3];
        let mut hi = [0.0f32; 3];
        for (ax, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
            let a = out.rot.matrix().column(ax).into_owned();
            let coord = |p: &Point3| (p - self.origin).dot(&a);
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
            lo[2] = -ctx.table.height(&self.origin);
        }
        let mid = Vec3::new(
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        );
        out.origin = self.origin + out.rot * mid;
        out.size = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        Some(out)
    }

    fn plausible(&self, ctx: &Context) -> bool {
        let ok = |x: f32| x.is_finite() && x >= ctx.min_size * 0.5 && x <= ctx.max_size * 2.5;
        self.bounded && self.size.iter().all(|&s| ok(s))
    }

    /// The bottom face moved to `height`; the top face stays.
    fn standing_at(&self, ctx: &Context, height: f32) -> Option<Self> {
        if !ctx.constrained || !self.bounded {
            return None;
        }
        // Constrained, the box's third axis is the table's normal.
        let shift = height - (ctx.table.height(&self.origin) - 0.5 * self.size[2]);
        if !(height >= 0.0 && shift < self.size[2]) {
            return None;
        }
        let mut out = *self;
        out.size[2] -= shift;
        out.origin += ctx.table.n * (0.5 * shift);
        Some(out)
    }

    fn surface_gap(&self, p: &Point3) -> f32 {
        let q = self.rot.inverse_transform_vector(&(p - self.origin));
        let e = Vec3::new(
            q.x.abs() - self.size[0] * 0.5,
            q.y.abs() - self.size[1] * 0.5,
            q.z.abs() - self.size[2] * 0.5,
        );
        let outside = Vec3::new(e.x.max(0.0), e.y.max(0.0), e.z.max(0.0)).norm();
        if outside > 0.0 {
            outside
        } else {
            e.x.max(e.y).max(e.z)
        }
    }

    fn to_primitive(&self) -> Primitive {
        let q = UnitQuaternion::from_rotation_matrix(&self.rot);
        let pose = Pose::from_parts(nalgebra::Translation3::from(self.origin.coords), q);
        Primitive::new(Shape::Box { size: self.size }, pose)
    }

    fn into_model(self) -> Model {
        Model::Box(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::sac::tests::ctx;
    use proptest::prelude::*;

    /// An unbounded box hypothesis's inlier test as it reads: the normal's angle to each axis,
    /// then the reach; and how near the answer lies to a threshold.
    fn unbounded_is_inlier_reference(
        m: &BoxModel,
        ctx: &Context,
        p: &Point3,
        n: &Vec3,
    ) -> (bool, f32) {
        let q = m.rot.inverse_transform_vector(&(p - m.origin));
        let c = [0, 1, 2].map(|i| n.dot(&m.rot.matrix().column(i).into_owned()).abs());
        let aligned = c.iter().any(|&x| x > ctx.cos_normal);
        let edge = c.iter().filter(|&&x| x > 0.55).count() >= 2;
        let margin = c
            .iter()
            .map(|&x| (x - ctx.cos_normal).abs().min((x - 0.55).abs()))
            .fold((q.norm() - BOX_REACH).abs(), f32::min);
        ((aligned || edge) && q.norm() < BOX_REACH, margin)
    }

    proptest! {
        #[test]
        fn the_unbounded_inlier_test_answers_as_the_reference(
            yaw in -3.2f32..3.2,
            p in (-0.5f32..0.5, -0.5f32..0.5, -0.5f32..0.5),
            n in (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
        ) {
            let ctx = ctx();
            let m = BoxModel {
                origin: Point3::new(0.1, 0.0, 0.05),
                rot: Rotation3::from_axis_angle(&Vec3::z_axis(), yaw),
                size: [0.0; 3],
                bounded: false,
            };
            let Some(n) = Vec3::new(n.0, n.1, n.2).try_normalize(1e-3) else {
                return Ok(());
            };
            let q = m.origin + Vec3::new(p.0, p.1, p.2);
            // Anywhere, and with a normal along an axis.
            let along = m.rot * (Vec3::x() + n * 0.2).normalize();
            for n in [n, along] {
                let (expected, margin) = unbounded_is_inlier_reference(&m, &ctx, &q, &n);
                if margin > 1e-4 {
                    prop_assert_eq!(m.is_inlier(&ctx, &q, &n, 0.005), expected);
                }
            }
        }
    }
}
