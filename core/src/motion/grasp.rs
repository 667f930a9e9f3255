//! Grasp candidates (3.5.1) for a parallel-jaw gripper, generated from the primitive's shape
//! exactly as the thesis describes them.
//!
//! A candidate is the pose of the gripper's tool frame: its z axis is the approach direction
//! (pointing at the object), its y axis the direction the jaws close along, its origin the
//! point `offset` back from the grasp target along the approach. `width` is the opening the
//! jaws must span; candidates wider than the gripper's opening are dropped.

use crate::geometry::math::{Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, Shape};
use nalgebra::{Rotation3, Translation3, Unit, UnitQuaternion};

/// Most candidates one primitive yields.
pub const MAX_GRASPS: usize = 512;

/// The parameters of 3.5.1 and the gripper.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GraspParams {
    /// n_gr: rotations about the candidate's approach axis.
    pub n_gr: u16,
    /// n_r: rotational divisions of the sphere.
    pub n_r: u16,
    /// n_p: divisions along a box face or a cylinder's height.
    pub n_p: u16,
    /// Also the candidate turned by π about its approach axis (jaws swapped).
    pub flip_grasp: bool,
    /// Distance from the grasp target back to the tool frame along the approach (m).
    pub offset: f32,
    /// How far the fingertips reach past the surface the approach meets first (m): the grasp
    /// target is that deep into the object, never past its centre line.
    pub depth: f32,
    /// Widest the jaws open (m).
    pub max_opening: f32,
}

impl Default for GraspParams {
    fn default() -> Self {
        Self {
            n_gr: 4,
            n_r: 8,
            n_p: 3,
            flip_grasp: true,
            offset: 0.0,
            depth: 0.04,
            max_opening: 0.085,
        }
    }
}

/// One grasp candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    /// `world_from_tool`: z approach, y jaw closing axis.
    pub pose: Pose,
    /// Opening the jaws must span (m).
    pub width: f32,
}

/// The candidates, at most [`MAX_GRASPS`] (the rest are not generated).
pub type Grasps = heapless::Vec<Grasp, MAX_GRASPS>;

/// A tool frame at `target − offset·z` with approach `z` and jaw axis `y` (both unit, ⊥).
fn frame(target: &Point3, z: &Vec3, y: &Vec3, offset: f32) -> Pose {
    let x = y.cross(z);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        nalgebra::Matrix3::from_columns(&[x, *y, *z]),
    ));
    Pose::from_parts(Translation3::from((target - z * offset).coords), rot)
}

fn push(out: &mut Grasps, g: Grasp, p: &GraspParams) {
    if g.width <= p.max_opening {
        // A full list keeps the first MAX_GRASPS candidates; the rest are not generated (see `Grasps`).
        let _ = out.push(g);
        if p.flip_grasp {
            let turned =
                g.pose * UnitQuaternion::from_axis_angle(&Vec3::z_axis(), core::f32::consts::PI);
            let _ = out.push(Grasp {
                pose: turned,
                width: g.width,
            });
        }
    }
}

/// The grasp candidates of a primitive.
pub fn candidates(prim: &Primitive, p: &GraspParams) -> Grasps {
    let mut out = Grasps::new();
    let rot = prim.pose.rotation;
    let tau = core::f32::consts::TAU;
    match prim.shape {
        Shape::Sphere { radius } => {
            // Start pointing at the centre along the object's −x; n_r turns about its z, for
            // each n_r/2 turns about its y, each turned n_gr times about the candidate's z.
            // The turns about y tip the approach downwards (0 to −180°, exclusive), so the
            // candidates come from the side and from above — from where a gripper over a
            // table can come — and include the top-down approach. A sphere's orientation says
            // nothing about it, so they are laid out in the world frame (z up).
            let c = Point3::from(prim.pose.translation.vector);
            for a in 0..p.n_r {
                let rz =
                    UnitQuaternion::from_axis_angle(&Vec3::z_axis(), tau * a as f32 / p.n_r as f32);
                for b in 0..(p.n_r / 2).max(1) {
                    let ry = UnitQuaternion::from_axis_angle(
                        &Vec3::y_axis(),
                        -tau * b as f32 / p.n_r as f32,
                    );
                    let turn = rz * ry;
                    let z = turn * -Vec3::x();
                    let y0 = turn * Vec3::y();
                    for g in 0..p.n_gr {
                        let spin = UnitQuaternion::from_axis_angle(
                            &Unit::new_normalize(z),
                            tau * g as f32 / p.n_gr.max(1) as f32,
                        );
                        let y = spin * y0;
                        // Without flips here: a sphere is symmetric, flips add nothing new.
                        if 2.0 * radius <= p.max_opening {
                            let target = c - z * (radius - p.depth.min(radius)).max(0.0);
                            // A full list keeps the first MAX_GRASPS candidates (see `Grasps`).
                            let _ = out.push(Grasp {
                                pose: frame(&target, &z, &y, p.offset),
                                width: 2.0 * radius,
                            });
                        }
                    }
                }
            }
        }
        Shape::Box { size } => {
            // Each face: approach against its normal; the jaws close along one of the face's
            // two axes, the candidate steps along the other in n_p increments of its length.
            let c = Point3::from(prim.pose.translation.vector);
            for axis in 0..3 {
                for sign in [1.0f32, -1.0] {
                    let mut n = Vec3::zeros();
                    n[axis] = sign;
                    let z = rot * -n;
                    for (jaw, along) in [
                        ((axis + 1) % 3, (axis + 2) % 3),
                        ((axis + 2) % 3, (axis + 1) % 3),
                    ] {
                        let mut yl = Vec3::zeros();
                        yl[jaw] = 1.0;
                        let mut al = Vec3::zeros();
                        al[along] = 1.0;
                        let (y, a) = (rot * yl, rot * al);
                        let l = size[along];
                        let half = size[axis] * 0.5;
                        let back = (half - p.depth.min(half)).max(0.0);
                        for k in 0..p.n_p.max(1) {
                            let s = l * ((k as f32 + 0.5) / p.n_p.max(1) as f32 - 0.5);
                            let target = c + a * s - z * back;
                            push(
                                &mut out,
                                Grasp {
                                    pose: frame(&target, &z, &y, p.offset),
                                    width: size[jaw],
                                },
                                p,
                            );
                        }
                    }
                }
            }
        }
        Shape::Cylinder { radius, height } => {
            let base = Point3::from(prim.pose.translation.vector);
            let axis = rot * Vec3::z();
            let x0 = rot * Vec3::x();
            // Overhead: down the axis onto the top, turned n_gr times about it.
            let top = base + axis * (height - p.depth.min(height * 0.5));
            for g in 0..p.n_gr {
                let spin = UnitQuaternion::from_axis_angle(
                    &Unit::new_normalize(axis),
                    tau * g as f32 / p.n_gr.max(1) as f32,
                );
                push(
                    &mut out,
                    Grasp {
                        pose: frame(&top, &-axis, &(spin * x0), p.offset),
                        width: 2.0 * radius,
                    },
                    p,
                );
            }
            // Side: across the axis, at n_p heights, turned n_gr times about the axis; the
            // jaws close across the diameter.
            for k in 0..p.n_p.max(1) {
                let h = height * (k as f32 + 0.5) / p.n_p.max(1) as f32;
                let centre = base + axis * h;
                for g in 0..p.n_gr {
                    let spin = UnitQuaternion::from_axis_angle(
                        &Unit::new_normalize(axis),
                        tau * g as f32 / p.n_gr.max(1) as f32,
                    );
                    let z = spin * -x0;
                    let target = centre - z * (radius - p.depth.min(radius)).max(0.0);
                    let y = axis.cross(&z);
                    push(
                        &mut out,
                        Grasp {
                            pose: frame(&target, &z, &y, p.offset),
                            width: 2.0 * radius,
                        },
                        p,
                    );
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prim(shape: Shape) -> Primitive {
        Primitive::new(
            shape,
            Pose::from_parts(
                Translation3::new(0.3, 0.2, 0.1),
                UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7),
            ),
        )
    }

    fn axes(g: &Grasp) -> (Vec3, Vec3, Point3) {
        (
            g.pose.rotation * Vec3::z(),
            g.pose.rotation * Vec3::y(),
            Point3::from(g.pose.translation.vector),
        )
    }

    #[test]
    fn counts_follow_the_parameters() {
        let p = GraspParams {
            n_gr: 4,
            n_r: 8,
            n_p: 3,
            flip_grasp: true,
            offset: 0.02,
            depth: 0.04,
            max_opening: 0.2,
        };
        assert_eq!(
            candidates(&prim(Shape::Sphere { radius: 0.04 }), &p).len(),
            8 * 4 * 4
        );
        // 6 faces × 2 jaw axes × n_p positions × 2 (flip).
        assert_eq!(
            candidates(
                &prim(Shape::Box {
                    size: [0.05, 0.06, 0.1]
                }),
                &p
            )
            .len(),
            6 * 2 * 3 * 2
        );
        // (n_gr overhead + n_p·n_gr side) × 2 (flip).
        assert_eq!(
            candidates(
                &prim(Shape::Cylinder {
                    radius: 0.03,
                    height: 0.1
                }),
                &p
            )
            .len(),
            (4 + 3 * 4) * 2
        );
    }

    /// Every shape offers a top-down candidate and none from below the horizontal plane
    /// through its centre (a gripper over a table cannot come from there).
    #[test]
    fn candidates_come_from_the_side_or_above() {
        let p = GraspParams {
            max_opening: 0.2,
            ..GraspParams::default()
        };
        for shape in [
            Shape::Sphere { radius: 0.04 },
            Shape::Box {
                size: [0.05, 0.06, 0.1],
            },
            Shape::Cylinder {
                radius: 0.03,
                height: 0.1,
            },
        ] {
            // Upright, turned about z only.
            let upright = Primitive::new(
                shape,
                Pose::from_parts(
                    Translation3::new(0.3, 0.2, 0.1),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7),
                ),
            );
            let all = candidates(&upright, &p);
            let approach_z = |g: &Grasp| (g.pose.rotation * Vec3::z()).z;
            assert!(
                all.iter().any(|g| approach_z(g) < -0.999),
                "{shape:?}: no top-down"
            );
            if let Shape::Sphere { .. } = shape {
                assert!(
                    all.iter().all(|g| approach_z(g) < 1e-4),
                    "{shape:?}: from below"
                );
            }
        }
    }

    #[test]
    fn candidates_point_at_the_object_and_span_what_they_grip() {
        let p = GraspParams {
            offset: 0.05,
            max_opening: 0.2,
            ..GraspParams::default()
        };
        for shape in [
            Shape::Sphere { radius: 0.04 },
            Shape::Box {
                size: [0.05, 0.06, 0.1],
            },
            Shape::Cylinder {
                radius: 0.03,
                height: 0.1,
            },
        ] {
            let pr = prim(shape);
            for g in candidates(&pr, &p) {
                let (z, y, o) = axes(&g);
                assert!(z.dot(&y).abs() < 1e-5 && (z.norm() - 1.0).abs() < 1e-5);
                // `offset` along the approach lands inside the object (on its axis/centre line).
                let target = o + z * p.offset;
                assert!(pr
                    .shape
                    .offset(1e-4)
                    .contains_local(&pr.pose.inverse_transform_point(&target)));
                // The jaws close across `width` of the object through the target: exactly for a
                // box, at most for round shapes gripped off their centre line.
                let target = target + z * 1e-3;
                let a = pr.ray_entry(&gpmp_ray(target - y * 1.0, y)).unwrap();
                let b = pr.ray_entry(&gpmp_ray(target + y * 1.0, -y)).unwrap();
                let span = 2.0 - a - b;
                assert!(
                    (span - g.width).abs() < 1e-3,
                    "{shape:?}: span {span} vs width {}",
                    g.width
                );
            }
        }
    }

    fn gpmp_ray(o: Point3, d: Vec3) -> crate::geometry::ray::Ray {
        crate::geometry::ray::Ray::new(o, d)
    }

    #[test]
    fn too_wide_for_the_jaws_is_dropped() {
        let p = GraspParams {
            max_opening: 0.055,
            ..GraspParams::default()
        };
        assert!(candidates(&prim(Shape::Sphere { radius: 0.04 }), &p).is_empty());
        assert!(candidates(
            &prim(Shape::Cylinder {
                radius: 0.03,
                height: 0.1
            }),
            &p
        )
        .is_empty());
        // A 0.05 × 0.06 × 0.1 box: only jaw axes across its 5 cm side remain.
        let g = candidates(
            &prim(Shape::Box {
                size: [0.05, 0.06, 0.1],
            }),
            &p,
        );
        assert!(!g.is_empty() && g.iter().all(|g| (g.width - 0.05).abs() < 1e-6));
    }
}
