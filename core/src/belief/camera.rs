//! The pinhole camera whose rays build the belief: ROS camera_info intrinsics and the pose of
//! the camera's optical frame (z forward, x right, y down) in the world.

use crate::geometry::math::{Aabb, Point3, Pose, Vec3};
use crate::geometry::ray::Ray;

/// Pinhole intrinsics in pixels (ROS `camera_info` K without distortion).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Intrinsics {
    /// Image width (pixels).
    pub width: u16,
    /// Image height (pixels).
    pub height: u16,
    /// Focal length along x (pixels).
    pub fx: f32,
    /// Focal length along y (pixels).
    pub fy: f32,
    /// Principal point x (pixels; pixel centres at integers).
    pub cx: f32,
    /// Principal point y (pixels).
    pub cy: f32,
}

/// Why intrinsics or a camera were refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraError {
    /// Zero width or height.
    EmptyImage,
    /// A focal length that is not finite and positive.
    BadFocal,
    /// A principal point that is not finite.
    BadPrincipalPoint,
    /// A pose that is not finite.
    BadPose,
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            CameraError::EmptyImage => "the image has zero width or height",
            CameraError::BadFocal => "focal lengths fx, fy must be finite and positive",
            CameraError::BadPrincipalPoint => "the principal point cx, cy must be finite",
            CameraError::BadPose => "the camera pose is not finite",
        })
    }
}

impl core::error::Error for CameraError {}

impl Intrinsics {
    /// Intrinsics of a `width × height` image with the given horizontal field of view (radians),
    /// square pixels and the principal point at the image centre.
    pub fn from_fov(width: u16, height: u16, hfov: f32) -> Self {
        let fx = (width as f32 * 0.5) / libm::tanf(hfov * 0.5);
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: (width as f32 - 1.0) * 0.5,
            cy: (height as f32 - 1.0) * 0.5,
        }
    }

    /// Checks the values can describe a camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::EmptyImage);
        }
        if !(self.fx.is_finite() && self.fx > 0.0 && self.fy.is_finite() && self.fy > 0.0) {
            return Err(CameraError::BadFocal);
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(CameraError::BadPrincipalPoint);
        }
        Ok(())
    }

    /// The same camera with the image shrunk by an integer factor (pixel centres kept in place).
    pub fn decimated(&self, factor: u16) -> Self {
        let f = factor.max(1) as f32;
        Self {
            width: self.width / factor.max(1),
            height: self.height / factor.max(1),
            fx: self.fx / f,
            fy: self.fy / f,
            cx: (self.cx + 0.5) / f - 0.5,
            cy: (self.cy + 0.5) / f - 0.5,
        }
    }
}

/// A rectangle of pixels `[u0, u1) × [v0, v1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct PixelRect {
    /// First column.
    pub u0: u16,
    /// One past the last column.
    pub u1: u16,
    /// First row.
    pub v0: u16,
    /// One past the last row.
    pub v1: u16,
}

impl PixelRect {
    /// The overlap of two rectangles (possibly empty).
    pub fn intersect(&self, o: &PixelRect) -> PixelRect {
        let u0 = self.u0.max(o.u0);
        let v0 = self.v0.max(o.v0);
        PixelRect {
            u0,
            u1: self.u1.min(o.u1).max(u0),
            v0,
            v1: self.v1.min(o.v1).max(v0),
        }
    }
    /// Whether it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.u0 >= self.u1 || self.v0 >= self.v1
    }
    /// Whether it holds pixel `(u, v)`.
    pub fn contains(&self, u: u16, v: u16) -> bool {
        u >= self.u0 && u < self.u1 && v >= self.v0 && v < self.v1
    }
}

/// A calibrated camera: intrinsics and `world_from_optical`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Camera {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose of the optical frame in the world.
    pub pose: Pose,
}

impl Camera {
    /// A camera, checked.
    pub fn new(intrinsics: Intrinsics, pose: Pose) -> Result<Self, CameraError> {
        intrinsics.validate()?;
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion().coords;
        if !(t.iter().all(|x| x.is_finite()) && q.iter().all(|x| x.is_finite())) {
            return Err(CameraError::BadPose);
        }
        Ok(Self { intrinsics, pose })
    }

    /// The optical-frame pose of a camera at `eye` looking at `target`, with the image's "up"
    /// (−y) as close to world `up` as the view allows. `None` if `eye == target` or the view is
    /// parallel to `up`.
    pub fn look_at(eye: Point3, target: Point3, up: Vec3) -> Option<Pose> {
        let z = (target - eye).try_normalize(1e-9)?;
        let x = z.cross(&up).try_normalize(1e-9)?; // right
        let y = z.cross(&x); // down
        let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
        let rot = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(m),
        );
        Some(Pose::from_parts(
            nalgebra::Translation3::from(eye.coords),
            rot,
        ))
    }

    /// Where the camera is.
    pub fn position(&self) -> Point3 {
        Point3::from(self.pose.translation.vector)
    }

    /// Number of pixels (= rays).
    pub fn pixels(&self) -> usize {
        self.intrinsics.width as usize * self.intrinsics.height as usize
    }

    /// The ray through the centre of pixel `(u, v)`, in the world frame.
    pub fn ray(&self, u: u16, v: u16) -> Ray {
        let k = &self.intrinsics;
        let d = Vec3::new((u as f32 - k.cx) / k.fx, (v as f32 - k.cy) / k.fy, 1.0);
        Ray::new(self.position(), self.pose.rotation * d)
    }

    /// The world point a return of depth `z` (along the optical axis) at pixel `(u, v)` came
    /// from: the pinhole model backwards.
    pub fn point_at(&self, u: usize, v: usize, z: f32) -> Point3 {
        let k = &self.intrinsics;
        self.pose
            * Point3::new(
                (u as f32 - k.cx) / k.fx * z,
                (v as f32 - k.cy) / k.fy * z,
                z,
            )
    }

    /// Pixel coordinates of a world point, or `None` when it is not in front of the camera.
    pub fn project(&self, p: &Point3) -> Option<(f32, f32)> {
        let c = self.pose.inverse_transform_point(p);
        if c.z <= 1e-6 {
            return None;
        }
        let k = &self.intrinsics;
        Some((k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy))
    }

    /// The whole image.
    pub fn full_rect(&self) -> PixelRect {
        PixelRect {
            u0: 0,
            u1: self.intrinsics.width,
            v0: 0,
            v1: self.intrinsics.height,
        }
    }

    /// A rectangle holding every pixel whose ray can meet the box `b`: the bounds of its
    /// projected corners, one pixel wider on each side; the whole image when part of the box is
    /// behind the camera.
    pub fn rect_of(&self, b: &Aabb) -> PixelRect {
        let (mut u0, mut u1, mut v0, mut v1) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        for c in b.corners() {
            let Some((u, v)) = self.project(&c) else {
                return self.full_rect();
            };
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        let k = &self.intrinsics;
        let clamp = |x: f32, hi: u16| -> u16 { x.clamp(0.0, hi as f32) as u16 };
        PixelRect {
            u0: clamp(libm::floorf(u0) - 1.0, k.width),
            u1: clamp(libm::ceilf(u1) + 2.0, k.width),
            v0: clamp(libm::floorf(v0) - 1.0, k.height),
            v1: clamp(libm::ceilf(v1) + 2.0, k.height),
        }
    }
}

/// [`Camera::point_at`] and [`Camera::ray`] for many pixels of one camera: the rotation as a
/// matrix and the focal lengths' reciprocals computed once, so each costs a few multiply-adds.
/// Both agree with the camera's own to rounding (a test holds them to 1e-6).
///
/// ```
/// use gpmp_core::belief::camera::{Backprojection, Camera, Intrinsics};
/// use gpmp_core::geometry::math::{Point3, Vec3};
/// let pose = Camera::look_at(Point3::new(0.0, -0.5, 0.8), Point3::origin(), Vec3::z()).unwrap();
/// let cam = Camera::new(Intrinsics::from_fov(64, 48, 1.0), pose).unwrap();
/// let fast = Backprojection::of(&cam);
/// let (a, b) = (fast.point_at(10, 20, 0.9), cam.point_at(10, 20, 0.9));
/// assert!((a - b).norm() < 1e-5);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backprojection {
    /// The optical frame's axes in the world (the rotation's columns).
    axes: nalgebra::Matrix3<f32>,
    origin: Vec3,
    inv_fx: f32,
    inv_fy: f32,
    cx: f32,
    cy: f32,
}

impl Backprojection {
    /// The backprojection of `camera`'s pixels.
    pub fn of(camera: &Camera) -> Self {
        let k = &camera.intrinsics;
        Self {
            axes: camera.pose.rotation.to_rotation_matrix().into_inner(),
            origin: camera.pose.translation.vector,
            inv_fx: 1.0 / k.fx,
            inv_fy: 1.0 / k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }

    /// The world point of a return of depth `z` at pixel `(u, v)`, as [`Camera::point_at`].
    #[inline]
    pub fn point_at(&self, u: usize, v: usize, z: f32) -> Point3 {
        let x = (u as f32 - self.cx) * self.inv_fx * z;
        let y = (v as f32 - self.cy) * self.inv_fy * z;
        let a = &self.axes;
        Point3::from(self.origin + a.column(0) * x + a.column(1) * y + a.column(2) * z)
    }

    /// The ray through the centre of pixel `(u, v)`, as [`Camera::ray`].
    #[inline]
    pub fn ray(&self, u: u16, v: u16) -> Ray {
        let x = (u as f32 - self.cx) * self.inv_fx;
        let y = (v as f32 - self.cy) * self.inv_fy;
        let a = &self.axes;
        Ray::new(
            Point3::from(self.origin),
            a.column(0) * x + a.column(1) * y + a.column(2),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_backprojection_agrees_with_point_at() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut u = move || rng.next_u32() as f32 / u32::MAX as f32;
        for _ in 0..200 {
            let eye = Point3::new(u() * 2.0 - 1.0, u() * 2.0 - 1.0, u() * 2.0 + 0.1);
            let target = Point3::new(u() - 0.5, u() - 0.5, 0.0);
            let Some(pose) = Camera::look_at(eye, target, Vec3::z()) else {
                continue;
            };
            let k = Intrinsics {
                width: 640,
                height: 480,
                fx: 300.0 + 400.0 * u(),
                fy: 300.0 + 400.0 * u(),
                cx: 280.0 + 80.0 * u(),
                cy: 200.0 + 80.0 * u(),
            };
            let cam = Camera::new(k, pose).unwrap();
            let fast = Backprojection::of(&cam);
            for _ in 0..100 {
                let (pu, pv) = ((u() * 640.0) as usize, (u() * 480.0) as usize);
                let z = 0.2 + 5.0 * u();
                let (a, b) = (fast.point_at(pu, pv, z), cam.point_at(pu, pv, z));
                assert!((a - b).norm() <= 1e-6 * z.max(1.0) + 1e-6, "{a} vs {b}");
                let (a, b) = (
                    fast.ray(pu as u16, pv as u16),
                    cam.ray(pu as u16, pv as u16),
                );
                assert!((a.origin - b.origin).norm() <= 1e-6, "{a:?} vs {b:?}");
                assert!((a.dir - b.dir).norm() <= 1e-6, "{a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let pose = Camera::look_at(
            Point3::new(0.5, -0.8, 0.9),
            Point3::new(0.5, 0.25, 0.0),
            Vec3::z(),
        )
        .unwrap();
        let cam = Camera::new(Intrinsics::from_fov(64, 48, 1.0), pose).unwrap();
        let (u, v) = cam.project(&Point3::new(0.5, 0.25, 0.0)).unwrap();
        assert!((u - 31.5).abs() < 1e-3 && (v - 23.5).abs() < 1e-3);
        // World up appears as image up (smaller v).
        let (_, v_up) = cam.project(&Point3::new(0.5, 0.25, 0.1)).unwrap();
        assert!(v_up < v);
        // A pixel's ray projects back onto that pixel.
        let r = cam.ray(10, 40);
        let (pu, pv) = cam.project(&r.at(1.0)).unwrap();
        assert!((pu - 10.0).abs() < 1e-3 && (pv - 40.0).abs() < 1e-3);
    }

    #[test]
    fn bad_intrinsics_are_refused() {
        let mut k = Intrinsics::from_fov(64, 48, 1.0);
        k.fx = f32::NAN;
        assert_eq!(Camera::new(k, Pose::identity()), Err(CameraError::BadFocal));
        k = Intrinsics::from_fov(0, 48, 1.0);
        assert_eq!(k.validate(), Err(CameraError::EmptyImage));
    }
}
