//! The robot seen in its own frame (a robot self-filter, as ROS's `robot_self_filter` does):
//! the pixels where the arm's capsules, at the configuration it had when the frame was taken,
//! are the first thing the ray meets lose their return, so that nothing of the arm is taken for
//! the scene — no primitive fitted to it, no moved object, no cell made unknown. What such a
//! pixel still says is kept apart: its ray crossed free space up to the arm, and the belief
//! frees those cells; what lies behind the arm is kept as it was.

use crate::belief::camera::Camera;
use crate::geometry::math::Vec3;
use crate::motion::collision::Capsule;
use crate::perception::PerceptionError;

/// Clears (sets to 0, "no return") every pixel of `depth` whose ray meets one of `capsules`
/// grown by `margin` (m) no farther than its return plus `margin`: the arm, or a return seen
/// through the model's error round it. `scale` is metres per unit of `depth`. Returns how many
/// pixels it cleared.
///
/// `free_to` (empty, or one element per pixel) receives what such a pixel still tells: its
/// ray crossed free space up to where it meets the grown arm (or its return, if nearer), in
/// `depth`'s units — [`DepthFrame::free_to`](super::cloud::DepthFrame::free_to) — and 0 for
/// every other pixel. As for a scan's points on the robot in MoveIt's occupancy map: the ray
/// to them clears space, the points themselves are not obstacles.
pub fn clear_robot_pixels(
    camera: &Camera,
    depth: &mut [u16],
    scale: f32,
    capsules: &[Capsule],
    margin: f32,
    free_to: &mut [u16],
) -> Result<usize, PerceptionError> {
    let n = camera.pixels();
    if depth.len() != n {
        return Err(PerceptionError::WrongSize {
            expected: n,
            got: depth.len(),
        });
    }
    if !free_to.is_empty() && free_to.len() != n {
        return Err(PerceptionError::WrongSize {
            expected: n,
            got: free_to.len(),
        });
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(PerceptionError::BadScale);
    }
    let margin = if margin.is_finite() {
        margin.max(0.0)
    } else {
        0.0
    };
    free_to.fill(0);
    let w = camera.intrinsics.width as usize;
    let axis = camera.pose.rotation * Vec3::z();
    // Depth units along the optical axis of a distance `t` along a ray.
    let units =
        |t: f32, dot: f32| -> u16 { libm::floorf(t * dot / scale).clamp(0.0, 65535.0) as u16 };
    let mut cleared = 0;
    for c in capsules {
        let grown = Capsule {
            radius: c.radius + margin,
            ..*c
        };
        let rect = camera
            .rect_of(&grown.aabb(0.0))
            .intersect(&camera.full_rect());
        for v in rect.v0..rect.v1 {
            for u in rect.u0..rect.u1 {
                let i = v as usize * w + u as usize;
                let was_arm = free_to.get(i).is_some_and(|&f| f > 0);
                if depth[i] == 0 && !was_arm {
                    continue;
                }
                let ray = camera.ray(u, v);
                let Some(t) = grown.ray_entry(&ray) else {
                    continue;
                };
                let dot = ray.dir.dot(&axis);
                if was_arm {
                    // Cleared for another link: free only up to the nearer of the two.
                    free_to[i] = free_to[i].min(units(t, dot));
                    continue;
                }
                // The return's distance along the ray.
                let along = depth[i] as f32 * scale / dot;
                if along >= t - margin {
                    if let Some(f) = free_to.get_mut(i) {
                        *f = units(t.min(along), dot).max(1);
                    }
                    depth[i] = 0;
                    cleared += 1;
                }
            }
        }
    }
    Ok(cleared)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::Intrinsics;
    use crate::geometry::math::Point3;
    use crate::geometry::ray::Ray;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    fn unit(rng: &mut impl RngCore) -> f32 {
        (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }

    /// The reference: march along the ray in 0.1 mm steps.
    fn marched_entry(c: &Capsule, ray: &Ray) -> Option<f32> {
        (0..40_000)
            .map(|i| i as f32 * 1e-4)
            .find(|&t| c.axis_distance(&ray.at(t)) <= c.radius)
    }

    #[test]
    fn the_capsule_entry_matches_marching_along_the_ray() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut hits = 0;
        for _ in 0..400 {
            let p = |rng: &mut rand_chacha::ChaCha8Rng| {
                Point3::new(unit(rng) - 0.5, unit(rng) - 0.5, unit(rng))
            };
            let c = Capsule {
                a: p(&mut rng),
                b: p(&mut rng),
                radius: 0.02 + 0.1 * unit(&mut rng),
            };
            let origin = Point3::new(2.0 * unit(&mut rng) - 1.0, -2.0, 2.0 * unit(&mut rng));
            // Aim near the axis, so that most rays meet the capsule and some graze it.
            let along = unit(&mut rng);
            let target =
                c.a + (c.b - c.a) * along + (p(&mut rng) - Point3::new(0.0, 0.0, 0.5)) * 0.3;
            let ray = Ray::new(origin, target - origin);
            let (fast, slow) = (c.ray_entry(&ray), marched_entry(&c, &ray));
            match (fast, slow) {
                (Some(f), Some(s)) => {
                    hits += 1;
                    assert!((f - s).abs() < 1e-3, "{c:?} {ray:?}: {f} vs {s}");
                }
                (None, None) => {}
                // A graze within the marching step either way.
                (Some(f), None) => assert!(c.axis_distance(&ray.at(f)) > c.radius - 1e-3),
                (None, Some(s)) => assert!(c.axis_distance(&ray.at(s)) > c.radius - 1e-3),
            }
        }
        assert!(hits > 100, "only {hits} rays met their capsule");
        // From inside: entered at once.
        let c = Capsule {
            a: Point3::origin(),
            b: Point3::new(0.0, 0.0, 1.0),
            radius: 0.1,
        };
        let inside = Ray::new(Point3::new(0.0, 0.0, 0.5), Vec3::x());
        assert_eq!(c.ray_entry(&inside), Some(0.0));
        // Along the axis, from outside: the end ball.
        let along = Ray::new(Point3::new(0.0, 0.0, -1.0), Vec3::z());
        assert!((c.ray_entry(&along).unwrap() - 0.9).abs() < 1e-5);
    }

    #[test]
    fn only_the_pixels_where_the_arm_is_first_lose_their_return() {
        let cam = Camera::new(
            Intrinsics::from_fov(64, 48, 1.0),
            Camera::look_at(Point3::new(0.0, -1.0, 0.0), Point3::origin(), Vec3::z()).unwrap(),
        )
        .unwrap();
        // A wall 1 m behind the origin everywhere, a vertical arm link at the origin.
        let mut depth = [2000u16; 64 * 48];
        let link = Capsule {
            a: Point3::new(0.0, 0.0, -0.3),
            b: Point3::new(0.0, 0.0, 0.3),
            radius: 0.05,
        };
        // One pixel sees something in front of the arm (0.5 m from the camera).
        let (u, v) = (32usize, 24usize);
        depth[v * 64 + u] = 500;
        let mut free = [7u16; 64 * 48];
        let n = clear_robot_pixels(&cam, &mut depth, 0.001, &[link], 0.01, &mut free).unwrap();
        assert!(n > 0);
        assert_eq!(depth[v * 64 + u], 500, "a return in front of the arm stays");
        let grown = Capsule {
            radius: link.radius + 0.01,
            ..link
        };
        for v in 0..48u16 {
            for u in 0..64u16 {
                let i = v as usize * 64 + u as usize;
                let ray = cam.ray(u, v);
                if grown.ray_entry(&ray).is_none() {
                    assert_eq!(depth[i], 2000, "pixel ({u}, {v}) does not see the arm");
                } else if link.ray_entry(&ray).is_some() && (u, v) != (32, 24) {
                    assert_eq!(depth[i], 0, "pixel ({u}, {v}) sees the arm");
                }
            }
        }
        assert_eq!(depth.iter().filter(|&&d| d == 0).count(), n);
        // What a cleared pixel still tells: free up to the grown arm, in depth units.
        let axis = cam.pose.rotation * Vec3::z();
        for v in 0..48u16 {
            for u in 0..64u16 {
                let i = v as usize * 64 + u as usize;
                if depth[i] != 0 {
                    assert_eq!(free[i], 0, "pixel ({u}, {v}) kept its return");
                    continue;
                }
                let ray = cam.ray(u, v);
                let t = grown
                    .ray_entry(&ray)
                    .expect("a cleared pixel meets the arm");
                let expect = t * ray.dir.dot(&axis) * 1000.0;
                assert!(
                    (free[i] as f32 - expect).abs() <= 1.0,
                    "pixel ({u}, {v}): free to {} mm, the grown arm at {expect} mm",
                    free[i]
                );
            }
        }
        // A second link in front of the first on some rays: free only up to the nearer.
        let front = Capsule {
            a: Point3::new(-0.3, -0.4, 0.0),
            b: Point3::new(0.3, -0.4, 0.0),
            radius: 0.03,
        };
        let mut depth = [2000u16; 64 * 48];
        clear_robot_pixels(&cam, &mut depth, 0.001, &[link, front], 0.01, &mut free).unwrap();
        let front_grown = Capsule {
            radius: front.radius + 0.01,
            ..front
        };
        let mut both = 0;
        for v in 0..48u16 {
            for u in 0..64u16 {
                let i = v as usize * 64 + u as usize;
                let ray = cam.ray(u, v);
                let near = [grown.ray_entry(&ray), front_grown.ray_entry(&ray)]
                    .into_iter()
                    .flatten()
                    .fold(f32::INFINITY, f32::min);
                both += usize::from(
                    grown.ray_entry(&ray).is_some() && front_grown.ray_entry(&ray).is_some(),
                );
                if near.is_finite() {
                    let expect = near * ray.dir.dot(&axis) * 1000.0;
                    assert!((free[i] as f32 - expect).abs() <= 1.0, "({u}, {v})");
                } else {
                    assert_eq!(free[i], 0);
                }
            }
        }
        assert!(both > 0, "no ray meets both links");
        // A free_to of another size is an error.
        assert!(clear_robot_pixels(&cam, &mut depth, 0.001, &[link], 0.01, &mut [0; 10]).is_err());
        // Bad input: an error, nothing touched.
        let mut short = [1000u16; 10];
        assert!(clear_robot_pixels(&cam, &mut short, 0.001, &[link], 0.01, &mut []).is_err());
        assert!(clear_robot_pixels(&cam, &mut depth, f32::NAN, &[link], 0.01, &mut []).is_err());
    }
}
