//! The world frame of a depth frame that comes without a camera pose: taken from the plane
//! the objects stand on.
//!
//! The frame: z up along the supporting plane's normal (towards the camera), the origin on
//! the plane below the centre of the points it holds, x along the camera's viewing direction
//! laid onto the plane (away from the camera), y = z × x (REP-103: x forward, y left, z up).
//! The table top is then z = 0, as in a scene file, and a grid of the table around the origin
//! covers what the camera sees of it.

use super::plane::{fit_support, Plane, TableConfig};
use crate::geometry::math::{Point3, Pose, Vec3};

/// The world frame that `support` (a plane in the camera's optical frame, its normal towards
/// the camera) defines, as `world_from_optical`: the origin below the centre of `points`
/// (optical frame; NaN for no return) that lie within `tolerance` of the plane; `None` when
/// none does. A camera looking straight along the normal has no viewing direction on the
/// plane: x is then its own x axis laid onto the plane.
pub fn world_from_support(support: &Plane, points: &[Point3], tolerance: f32) -> Option<Pose> {
    let z = support.n.try_normalize(1e-6)?;
    // The centre of the plane's points, summed relative to the first (f32 keeps the
    // precision of a table's extent that way).
    let mut first = None;
    let (mut sum, mut n) = (Vec3::zeros(), 0u32);
    for p in points
        .iter()
        .filter(|p| p.x.is_finite() && support.height(p).abs() < tolerance)
    {
        let f = *first.get_or_insert(*p);
        sum += p - f;
        n += 1;
    }
    let centre = first? + sum / n as f32;
    let origin = centre - z * support.height(&centre);
    // Forward: the optical axis laid onto the plane; the optical x axis where it has none.
    let on_plane = |v: Vec3| (v - z * z.dot(&v)).try_normalize(1e-3);
    let x = on_plane(Vec3::z()).or_else(|| on_plane(Vec3::x()))?;
    let y = z.cross(&x);
    // Columns: the world's axes in the optical frame; world_from_optical is its inverse.
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    let optical_from_world = Pose::from_parts(
        nalgebra::Translation3::from(origin.coords),
        nalgebra::UnitQuaternion::from_rotation_matrix(&r),
    );
    Some(optical_from_world.inverse())
}

/// [`fit_support`] and [`world_from_support`] on points in the optical frame: the camera's
/// pose in the world of its supporting plane, or `None` when no plane holds `min_support` of
/// the points.
pub fn camera_pose_from_support(
    points: &[Point3],
    cfg: &TableConfig,
    rng: &mut impl rand_core::RngCore,
) -> Option<Pose> {
    let support = fit_support(points, &Point3::origin(), cfg, rng)?;
    world_from_support(&support, points, cfg.tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::{Camera, Intrinsics};
    use rand_chacha::rand_core::SeedableRng;

    /// A camera 0.8 m above a table looking down at 50°, the table's points (and a box's
    /// on it) in its optical frame; then the pose found from them.
    #[test]
    fn a_table_seen_from_above_is_z_zero_and_the_camera_above_it() {
        let truth = Camera::look_at(
            Point3::new(0.1, -0.7, 0.8),
            Point3::new(0.3, 0.0, 0.0),
            Vec3::z(),
        )
        .unwrap();
        let k = Intrinsics::from_fov(80, 60, 1.0);
        let cam = Camera::new(k, truth).unwrap();
        let mut points = [Point3::origin(); 80 * 60];
        for v in 0..60 {
            for u in 0..80 {
                let ray = cam.ray(u, v);
                let t = -ray.origin.z / ray.dir.z;
                let mut p = ray.origin + ray.dir * t;
                // A box 10 cm tall in the middle of the view, as the points above it.
                if (20..40).contains(&u) && (20..30).contains(&v) {
                    p = ray.origin + ray.dir * (t * 0.9);
                }
                points[v as usize * 80 + u as usize] = truth.inverse_transform_point(&p);
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let pose = camera_pose_from_support(&points, &TableConfig::default(), &mut rng).unwrap();
        // The table's points at z = 0 in the found world, the camera 0.8 m above it.
        let table_z = points
            .iter()
            .enumerate()
            .filter(|(i, _)| !((20..40).contains(&(i % 80)) && (20..30).contains(&(i / 80))))
            .map(|(_, p)| (pose * p).z.abs())
            .fold(0.0f32, f32::max);
        assert!(table_z < 1e-4, "{table_z}");
        assert!((pose.translation.vector.z - 0.8).abs() < 1e-4, "{pose:?}");
        // x forward: the camera looks along +x (and down).
        let look = pose.rotation * Vec3::z();
        assert!(
            look.x > 0.5 && look.y.abs() < 1e-4 && look.z < 0.0,
            "{look:?}"
        );
    }

    #[test]
    fn no_plane_no_pose() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let none = [Point3::new(f32::NAN, 0.0, 0.0); 64];
        assert!(camera_pose_from_support(&none, &TableConfig::default(), &mut rng).is_none());
    }
}
