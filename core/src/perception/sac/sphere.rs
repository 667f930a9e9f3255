//! The sphere model: its centre and radius from one oriented point resting on the table
//! (constrained) or from two (3.3), refined by geometric least squares.

use super::{Context, Model, Points, SampleConsensusModel, CONVERGED, MIN_TURN_COS};
use crate::geometry::least_squares::LeastSquares;
use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, Shape};
use nalgebra::{Rotation3, UnitQuaternion};

/// A sphere hypothesis or fit: a sphere has no open bounds, so a fit differs from its
/// hypothesis only by the refined parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereModel {
    /// Centre.
    pub centre: Point3,
    /// Radius (m).
    pub radius: f32,
    /// Whether it has been refined on a connected set of inliers.
    pub bounded: bool,
}

impl SampleConsensusModel for SphereModel {
    fn sample_size(constrained: bool) -> usize {
        if constrained {
            1
        } else {
            2
        }
    }

    fn hypothesize(ctx: &Context, s: &[(Point3, Vec3)]) -> Option<Self> {
        let up = ctx.table.n;
        let sphere = |centre, radius| {
            Some(SphereModel {
                centre,
                radius,
                bounded: false,
            })
        };
        if ctx.constrained {
            // Centre c = p − r·n at height r above the table: h(p) − r·(n·up) = r.
            let (p, n) = s[0];
            let r = ctx.table.height(&p) / (1.0 + n.dot(&up));
            ctx.size_ok(r).then_some(())?;
            sphere(p - n * r, r)
        } else {
            let ((p1, n1), (p2, n2)) = (s[0], s[1]);
            let dn = n1 - n2;
            if n1.dot(&n2) > MIN_TURN_COS {
                return None;
            }
            let r = (p1 - p2).dot(&dn) / dn.norm_squared();
            ctx.size_ok(r).then_some(())?;
            let (c1, c2) = (p1 - n1 * r, p2 - n2 * r);
            if (c1 - c2).norm() > 0.2 * r {
                return None;
            }
            sphere(nalgebra::center(&c1, &c2), r)
        }
    }

    fn is_inlier(&self, ctx: &Context, p: &Point3, n: &Vec3, tol: f32) -> bool {
        let d = p - self.centre;
        let dist = d.norm();
        if dist <= 0.0 {
            return false;
        }
        let e = (dist - self.radius) / tol;
        e * e + ctx.normal_term(n, &(d / dist)) < 1.0
    }

    fn same_as(&self, other: &Self) -> bool {
        (self.centre - other.centre).norm() < 0.02 && (self.radius - other.radius).abs() < 0.01
    }

    /// Geometric least squares, Σ (|p − c| − r)², by Gauss–Newton from the hypothesis, over the
    /// points within 3 tolerances of the current sphere (trimmed); a constrained sphere rests
    /// on the table.
    fn refine(&self, ctx: &Context, pts: Points<'_>) -> Option<Self> {
        if pts.idx.len() < 8 {
            return None;
        }
        let (mut c, mut r) = (self.centre, self.radius);
        for _ in 0..6 {
            let mut ls = LeastSquares::<4>::new();
            for (p, _, tol) in pts.iter_tol() {
                let d = p - c;
                let dist = d.norm();
                let res = dist - r;
                if dist <= 0.0 || res.abs() > 3.0 * tol {
                    continue;
                }
                let g = -d / dist;
                ls.add(&[g.x, g.y, g.z, -1.0], -res);
            }
            if ls.rows() < 8 {
                return None;
            }
            let step = ls.solve()?;
            c += Vec3::new(step[0], step[1], step[2]);
            r += step[3];
            if step.iter().all(|d| d.abs() < CONVERGED) {
                break;
            }
        }
        let mut out = SphereModel {
            centre: c,
            radius: r,
            bounded: true,
        };
        if ctx.constrained {
            // Resting on the table: the centre's height is the radius.
            let up = ctx.table.n;
            let h = ctx.table.height(&out.centre);
            let rr = 0.5 * (out.radius + h);
            out.centre -= up * (h - rr);
            out.radius = rr;
        }
        Some(out)
    }

    fn plausible(&self, ctx: &Context) -> bool {
        self.bounded
            && self.radius.is_finite()
            && self.radius >= ctx.min_size * 0.5
            && self.radius <= ctx.max_size
    }

    fn surface_gap(&self, p: &Point3) -> f32 {
        (p - self.centre).norm() - self.radius
    }

    fn to_primitive(&self) -> Primitive {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::identity());
        let pose = Pose::from_parts(nalgebra::Translation3::from(self.centre.coords), q);
        Primitive::new(
            Shape::Sphere {
                radius: self.radius,
            },
            pose,
        )
    }

    fn into_model(self) -> Model {
        Model::Sphere(self)
    }
}
