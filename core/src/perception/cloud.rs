//! Depth image → organised point cloud in the world frame, and per-point surface normals.

use super::{need, PerceptionError};
use crate::belief::camera::Camera;
use crate::geometry::math::{Point3, Vec3};

/// A depth frame: u16 depth along the optical axis (0 = no return), row-major, and the
/// camera that took it.
#[derive(Clone, Copy, Debug)]
pub struct DepthFrame<'a> {
    /// Depth values, `width × height`.
    pub depth: &'a [u16],
    /// Intrinsics and `world_from_optical`.
    pub camera: Camera,
    /// Metres per depth unit (0.001 for millimetres).
    pub scale: f32,
    /// Free space seen without a return: for a pixel whose `depth` is 0, the depth (same units)
    /// up to which its ray is known to cross free space — the robot self-filter's arm surface
    /// (the camera saw the arm there, so nothing stood before it); 0 where nothing is known.
    /// Empty: no pixel has any.
    pub free_to: &'a [u16],
}

impl DepthFrame<'_> {
    /// Checks size, camera and scale.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        Camera::new(self.camera.intrinsics, self.camera.pose).map_err(PerceptionError::Camera)?;
        let n = self.camera.pixels();
        if self.depth.len() != n {
            return Err(PerceptionError::WrongSize {
                expected: n,
                got: self.depth.len(),
            });
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(PerceptionError::BadScale);
        }
        if !self.free_to.is_empty() && self.free_to.len() != n {
            return Err(PerceptionError::WrongSize {
                expected: n,
                got: self.free_to.len(),
            });
        }
        Ok(())
    }

    /// Depth of pixel `i` in metres (0 for none).
    pub fn z(&self, i: usize) -> f32 {
        self.depth[i] as f32 * self.scale
    }

    /// For a pixel without a return, the depth in metres up to which its ray is known free
    /// ([`DepthFrame::free_to`]); 0 for none, and for every pixel with a return.
    pub fn free_z(&self, i: usize) -> f32 {
        if self.depth[i] != 0 {
            return 0.0;
        }
        self.free_to.get(i).map_or(0.0, |&d| d as f32 * self.scale)
    }
}

/// A point that is not there.
pub const NO_POINT: Point3 = Point3::new(f32::NAN, f32::NAN, f32::NAN);

/// Back-projects every pixel through the pinhole model into the world frame; pixels without a
/// return become [`NO_POINT`]. Returns the number of valid points.
pub fn backproject(
    frame: &DepthFrame<'_>,
    points: &mut [Point3],
) -> Result<usize, PerceptionError> {
    frame.validate()?;
    let k = frame.camera.intrinsics;
    let n = frame.camera.pixels();
    need(points, n, "points")?;
    let back = crate::belief::camera::Backprojection::of(&frame.camera);
    let mut valid = 0;
    for v in 0..k.height as usize {
        for u in 0..k.width as usize {
            let i = u + k.width as usize * v;
            let z = frame.z(i);
            points[i] = if z > 0.0 {
                valid += 1;
                back.point_at(u, v, z)
            } else {
                NO_POINT
            };
        }
    }
    Ok(valid)
}

/// How normals are estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NormalConfig {
    /// Edge-preserving: the window never reaches across a depth edge and scales with depth
    /// (PCL's integral-image normals with a depth-change map). Off: a fixed window.
    pub edge_aware: bool,
    /// Half-window (m) at the surface, edge-aware mode.
    pub window: f32,
    /// Half-window (px) in fixed mode and the largest in edge-aware mode.
    pub max_px: u16,
    /// A depth step larger than this fraction of the depth is an edge.
    pub edge_fraction: f32,
}

impl Default for NormalConfig {
    fn default() -> Self {
        Self {
            edge_aware: true,
            window: 0.012,
            max_px: 8,
            edge_fraction: 0.02,
        }
    }
}

impl NormalConfig {
    /// The thesis's plain estimate: a fixed 5 × 5 window, edges ignored.
    pub fn plain() -> Self {
        Self {
            edge_aware: false,
            window: 0.0,
            max_px: 2,
            edge_fraction: 0.0,
        }
    }
}

/// Work space of [`estimate_normals`]: `integral` of length 4·(w+1)·(h+1), `edge_dist` of w·h.
pub struct NormalBuffers<'a> {
    /// Integral images of x, y, z (in [`INTEGRAL_UNIT`]s) and the valid count.
    pub integral: &'a mut [i64],
    /// City-block distance (px) to the nearest depth edge.
    pub edge_dist: &'a mut [u16],
}

/// The integral images' unit of length (m): coordinates are summed as integers of it, so a
/// window's sum is exact wherever it lies in the frame (in `f32`, the sum of a frame's points
/// keeps about seven digits, and a window's difference of two such sums far fewer), and
/// nothing wider than `f32` is needed in floating point.
pub const INTEGRAL_UNIT: f32 = 1e-6;

/// `x` in whole [`INTEGRAL_UNIT`]s (truncated: under a unit off), saturated to `i32`
/// (±2.1 km): a frame's sums stay within `i64`.
fn units(x: f32) -> i64 {
    (x * (1.0 / INTEGRAL_UNIT)) as i32 as i64
}

/// Surface normals from averaged 3-D gradients: the mean point of the window's right half
/// minus its left half, and of its lower half minus its upper half, crossed, oriented towards
/// the camera. A pixel whose window holds no valid points on some side has no normal (NaN).
/// `only`, when given as `(labels, value)`, restricts the work to the pixels whose label is
/// `value` (the others get no normal).
pub fn estimate_normals(
    frame: &DepthFrame<'_>,
    points: &[Point3],
    cfg: &NormalConfig,
    bufs: NormalBuffers<'_>,
    normals: &mut [Vec3],
    only: Option<(&[u8], u8)>,
) -> Result<usize, PerceptionError> {
    frame.validate()?;
    let k = frame.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let n = w * h;
    need(points, n, "points")?;
    need(normals, n, "normals")?;
    need(bufs.integral, 4 * (w + 1) * (h + 1), "integral")?;
    need(bufs.edge_dist, n, "edge_dist")?;
    let integral = bufs.integral;
    let dist = bufs.edge_dist;
    let wanted = |i: usize| only.is_none_or(|(l, want)| l.get(i) == Some(&want));
    // Only the pixels wanted and the windows round them are looked at: the rectangle holding
    // them, grown by the largest window and a pixel (the means reach that far, and the
    // distance to an edge matters only up to it).
    let (mut u0, mut u1, mut v0, mut v1) = (w, 0, h, 0);
    for v in 0..h {
        for u in 0..w {
            let i = u + w * v;
            if wanted(i) && points[i].x.is_finite() {
                (u0, u1, v0, v1) = (u0.min(u), u1.max(u + 1), v0.min(v), v1.max(v + 1));
            }
        }
    }
    normals[..n].fill(Vec3::new(f32::NAN, f32::NAN, f32::NAN));
    if u0 >= u1 {
        return Ok(0);
    }
    let reach = cfg.max_px as usize + 1;
    let (u0, v0) = (u0.saturating_sub(reach), v0.saturating_sub(reach));
    let (u1, v1) = ((u1 + reach).min(w), (v1 + reach).min(h));
    // Integral images of the rectangle, four planes of (rw+1)(rh+1).
    let stride = u1 - u0 + 1;
    let plane = stride * (v1 - v0 + 1);
    let at = |u: usize, v: usize| (u - u0) + stride * (v - v0);
    integral[..4 * plane].fill(0);
    for v in v0..v1 {
        let mut row = [0i64; 4];
        for u in u0..u1 {
            let p = points[u + w * v];
            if p.x.is_finite() {
                row[0] += units(p.x);
                row[1] += units(p.y);
                row[2] += units(p.z);
                row[3] += 1;
            }
            for c in 0..4 {
                integral[c * plane + at(u + 1, v + 1)] =
                    integral[c * plane + at(u + 1, v)] + row[c];
            }
        }
    }
    // Distance to the nearest depth edge in the rectangle (two-pass city-block transform).
    if cfg.edge_aware {
        for v in v0..v1 {
            for u in u0..u1 {
                let i = u + w * v;
                let z = frame.z(i);
                // A depth jump to a neighbour that has a return: missing returns are not edges
                // (their pixels just add nothing to the window's means).
                let jump = |j: usize| {
                    let zj = frame.z(j);
                    zj > 0.0 && (zj - z).abs() > cfg.edge_fraction * z
                };
                let edge = z > 0.0
                    && ((u + 1 < w && jump(i + 1))
                        || (v + 1 < h && jump(i + w))
                        || (u > 0 && jump(i - 1))
                        || (v > 0 && jump(i - w)));
                dist[i] = if edge { 0 } else { u16::MAX };
            }
        }
        for v in v0..v1 {
            for u in u0..u1 {
                let i = u + w * v;
                let mut d = dist[i];
                if u > u0 {
                    d = d.min(dist[i - 1].saturating_add(1));
                }
                if v > v0 {
                    d = d.min(dist[i - w].saturating_add(1));
                }
                dist[i] = d;
            }
        }
        for v in (v0..v1).rev() {
            for u in (u0..u1).rev() {
                let i = u + w * v;
                let mut d = dist[i];
                if u + 1 < u1 {
                    d = d.min(dist[i + 1].saturating_add(1));
                }
                if v + 1 < v1 {
                    d = d.min(dist[i + w].saturating_add(1));
                }
                dist[i] = d;
            }
        }
    }
    let sum = |c: usize, a0: usize, b0: usize, a1: usize, b1: usize| -> i64 {
        // Sum over [a0, a1) × [b0, b1).
        integral[c * plane + at(a1, b1)]
            - integral[c * plane + at(a0, b1)]
            - integral[c * plane + at(a1, b0)]
            + integral[c * plane + at(a0, b0)]
    };
    let mean = |a0: usize, b0: usize, a1: usize, b1: usize| -> Option<Vec3> {
        let cnt = sum(3, a0, b0, a1, b1);
        (cnt > 0).then(|| {
            // The window's exact sum rounded once to f32: the mean to f32's own precision.
            let per = INTEGRAL_UNIT / cnt as f32;
            let m = |c| sum(c, a0, b0, a1, b1) as f32 * per;
            Vec3::new(m(0), m(1), m(2))
        })
    };
    let eye = frame.camera.position();
    let mut count = 0;
    for v in v0..v1 {
        for u in u0..u1 {
            let i = u + w * v;
            let p = points[i];
            if !p.x.is_finite() || !wanted(i) {
                continue;
            }
            let s = if cfg.edge_aware {
                let z = frame.z(i);
                let want = libm::roundf(cfg.window * k.fx / z) as usize;
                let s = want
                    .min(cfg.max_px as usize)
                    .min((dist[i] as usize).saturating_sub(1));
                if s < 1 {
                    continue;
                }
                s
            } else {
                cfg.max_px as usize
            };
            if u < s || v < s || u + s >= w || v + s >= h {
                continue;
            }
            let (Some(r), Some(l), Some(d), Some(t)) = (
                mean(u + 1, v - s, u + s + 1, v + s + 1),
                mean(u - s, v - s, u, v + s + 1),
                mean(u - s, v + 1, u + s + 1, v + s + 1),
                mean(u - s, v - s, u + s + 1, v),
            ) else {
                continue;
            };
            let nrm = (r - l).cross(&(d - t));
            let Some(mut nrm) = nrm.try_normalize(1e-12) else {
                continue;
            };
            if nrm.dot(&(eye - p)) < 0.0 {
                nrm = -nrm;
            }
            normals[i] = nrm;
            count += 1;
        }
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::Intrinsics;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    const W: usize = 64;
    const H: usize = 48;

    /// A W × H camera at `eye` looking at `at`, z up.
    fn camera(eye: Point3, at: Point3) -> Camera {
        let pose = Camera::look_at(eye, at, Vec3::z()).unwrap();
        Camera::new(Intrinsics::from_fov(W as u16, H as u16, 1.0), pose).unwrap()
    }

    /// `depth` (mm) as `cam` took it, back-projected into `points`.
    fn frame_of<'a>(depth: &'a [u16], cam: Camera, points: &mut [Point3]) -> DepthFrame<'a> {
        let frame = DepthFrame {
            depth,
            camera: cam,
            scale: 0.001,
            free_to: &[],
        };
        backproject(&frame, points).unwrap();
        frame
    }

    #[test]
    fn normals_of_the_wanted_pixels_are_those_of_the_whole_frame() {
        let cam = camera(Point3::new(0.3, -0.6, 0.9), Point3::new(0.3, 0.2, 0.0));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let mut depth = [0u16; W * H];
        let mut points = [NO_POINT; W * H];
        let mut labels = [0u8; W * H];
        let mut integral = [0i64; 4 * (W + 1) * (H + 1)];
        let mut edge = [0u16; W * H];
        let mut all = [Vec3::zeros(); W * H];
        let mut some = [Vec3::zeros(); W * H];
        for trial in 0..20 {
            // A slanted plane with random steps (depth edges), holes and noise.
            let mut steps = [(0usize, 0usize, 0usize, 0usize, 0u16); 4];
            for st in &mut steps {
                let (u, v) = (rng.next_u32() as usize % W, rng.next_u32() as usize % H);
                let (a, b) = (rng.next_u32() as usize % 16, rng.next_u32() as usize % 12);
                *st = (u, v, u + a, v + b, (rng.next_u32() % 200) as u16);
            }
            for v in 0..H {
                for u in 0..W {
                    let mut d = 900 + (v as u16) * 5 + (rng.next_u32() % 4) as u16;
                    for &(u0, v0, u1, v1, dz) in &steps {
                        if (u0..u1).contains(&u) && (v0..v1).contains(&v) {
                            d -= dz;
                        }
                    }
                    depth[u + W * v] = if rng.next_u32() % 50 == 0 { 0 } else { d };
                }
            }
            let frame = frame_of(&depth, cam, &mut points);
            // A random small region of wanted pixels (none in some trials).
            labels.fill(0);
            let (cu, cv) = (rng.next_u32() as usize % W, rng.next_u32() as usize % H);
            let r = (trial % 5) * 3;
            for v in cv.saturating_sub(r)..(cv + r).min(H) {
                for u in cu.saturating_sub(r)..(cu + r).min(W) {
                    labels[u + W * v] = u8::from(rng.next_u32() % 3 != 0);
                }
            }
            // Windows up to the largest (8 px here), and the plain fixed window.
            let cfg = if trial % 4 == 3 {
                NormalConfig::plain()
            } else {
                NormalConfig {
                    window: 0.15,
                    ..NormalConfig::default()
                }
            };
            let bufs = NormalBuffers {
                integral: &mut integral,
                edge_dist: &mut edge,
            };
            estimate_normals(&frame, &points, &cfg, bufs, &mut all, None).unwrap();
            let bufs = NormalBuffers {
                integral: &mut integral,
                edge_dist: &mut edge,
            };
            let got = estimate_normals(&frame, &points, &cfg, bufs, &mut some, Some((&labels, 1)))
                .unwrap();
            let mut want = 0;
            for i in 0..W * H {
                if labels[i] == 1 && all[i].x.is_finite() {
                    want += 1;
                    assert!((some[i] - all[i]).norm() < 1e-6, "pixel {i}");
                } else {
                    assert!(some[i].x.is_nan(), "pixel {i} not wanted");
                }
            }
            assert_eq!(got, want);
        }
    }

    /// The integral images against the plain sums they stand for: each half-window's mean
    /// point summed directly, on a frame seen from metres away from the world's origin (where
    /// a float sum over the whole frame would lose the window's digits).
    #[test]
    fn integral_image_normals_agree_with_directly_summed_windows() {
        let cam = camera(Point3::new(3.3, -2.6, 1.9), Point3::new(3.3, -1.8, 1.0));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut depth = [0u16; W * H];
        let mut points = [NO_POINT; W * H];
        let mut integral = [0i64; 4 * (W + 1) * (H + 1)];
        let mut edge = [0u16; W * H];
        let mut normals = [Vec3::zeros(); W * H];
        let cfg = NormalConfig::plain();
        let s = cfg.max_px as usize;
        for _ in 0..10 {
            let (a, b) = (rng.next_u32() % 7, rng.next_u32() % 9);
            for v in 0..H {
                for u in 0..W {
                    let d = 1100 + (v as u32) * a + (u as u32) * b + rng.next_u32() % 6;
                    depth[u + W * v] = if rng.next_u32() % 9 == 0 { 0 } else { d as u16 };
                }
            }
            let frame = frame_of(&depth, cam, &mut points);
            let bufs = NormalBuffers {
                integral: &mut integral,
                edge_dist: &mut edge,
            };
            estimate_normals(&frame, &points, &cfg, bufs, &mut normals, None).unwrap();
            // Mean of the valid points of [a0, a1) × [b0, b1), offset from the window's
            // centre pixel so that the sum keeps its digits.
            let mean = |c: Point3, a0: usize, b0: usize, a1: usize, b1: usize| {
                let (mut sum, mut n) = (Vec3::zeros(), 0);
                for v in b0..b1 {
                    for u in a0..a1 {
                        let p = points[u + W * v];
                        if p.x.is_finite() {
                            sum += p - c;
                            n += 1;
                        }
                    }
                }
                (n > 0).then(|| c + sum / n as f32)
            };
            let (mut compared, eye) = (0, cam.position());
            for v in s..H - s {
                for u in s..W - s {
                    let i = u + W * v;
                    let c = points[i];
                    if !c.x.is_finite() {
                        assert!(normals[i].x.is_nan());
                        continue;
                    }
                    let (Some(r), Some(l), Some(d), Some(t)) = (
                        mean(c, u + 1, v - s, u + s + 1, v + s + 1),
                        mean(c, u - s, v - s, u, v + s + 1),
                        mean(c, u - s, v + 1, u + s + 1, v + s + 1),
                        mean(c, u - s, v - s, u + s + 1, v),
                    ) else {
                        assert!(normals[i].x.is_nan());
                        continue;
                    };
                    let mut want = (r - l).cross(&(d - t)).normalize();
                    if want.dot(&(eye - c)) < 0.0 {
                        want = -want;
                    }
                    assert!(
                        (normals[i] - want).norm() < 1e-3,
                        "pixel {i}: {:?} against {want:?}",
                        normals[i]
                    );
                    compared += 1;
                }
            }
            assert!(compared > W * H / 2, "{compared}");
        }
    }
}
