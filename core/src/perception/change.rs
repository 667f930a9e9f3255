//! Which pixels changed between two frames of the same camera (3.6, `subtract_clouds`,
//! Eq. 3.13): a pixel moved when its point moved by more than `e_pc` — or by more than the
//! sensor's own noise allows at that depth, whichever is larger — or when it has a return in
//! one frame only. The moved bitmap is then opened (specks and the flicker of depth edges
//! removed) and closed (dilated, then eroded) so that the middle of a moved object whose points
//! landed at similar depths is filled in, as 3.6 describes.

use super::cloud::DepthFrame;
use super::{need, PerceptionError};
use crate::belief::sensor::SensorModel;

/// How pixel changes are decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChangeConfig {
    /// e_pc: the least point displacement that counts as motion (m).
    pub e_pc: f32,
    /// If given, a displacement must also exceed what two independent readings of this sensor
    /// differ by at the farther of the two depths: `k_sigma` · √2 axial standard deviations
    /// plus one depth step (the disparity quantisation).
    pub sensor: Option<SensorModel>,
    /// See `sensor`.
    pub k_sigma: f32,
    /// Half-width of the opening that first removes specks and the one-pixel flicker of depth
    /// edges (the sensor's lateral noise); 0 skips it.
    pub open_radius: u16,
    /// Half-width of the square window of the closing (pixels); 0 skips it.
    pub close_radius: u16,
}

impl Default for ChangeConfig {
    fn default() -> Self {
        Self {
            e_pc: 0.01,
            sensor: Some(SensorModel::default()),
            k_sigma: 3.0,
            open_radius: 1,
            close_radius: 2,
        }
    }
}

/// A moved pixel in the bitmap.
pub const MOVED: u8 = 1;

/// Eq. 3.13 per pixel into `out` (1 moved, 0 not), then the closing, using `tmp` as scratch
/// (both at least one element per pixel). Returns the number of moved pixels. The frames must
/// come from the same camera (intrinsics and pose).
pub fn moved_pixels(
    prev: &DepthFrame<'_>,
    cur: &DepthFrame<'_>,
    cfg: &ChangeConfig,
    out: &mut [u8],
    tmp: &mut [u8],
) -> Result<usize, PerceptionError> {
    prev.validate()?;
    cur.validate()?;
    if prev.camera != cur.camera {
        return Err(PerceptionError::FramesDiffer);
    }
    let k = cur.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let n = w * h;
    need(out, n, "moved")?;
    need(tmp, n, "tmp")?;
    for v in 0..h {
        let y = (v as f32 + 0.5 - k.cy) / k.fy;
        for u in 0..w {
            let i = v * w + u;
            let (z0, z1) = (prev.z(i), cur.z(i));
            out[i] = match (z0 > 0.0, z1 > 0.0) {
                (false, false) => 0,
                (true, false) | (false, true) => MOVED,
                (true, true) => {
                    // Both points lie on the pixel's ray: their distance is the depth change
                    // times the ray's length per unit depth.
                    let x = (u as f32 + 0.5 - k.cx) / k.fx;
                    let d = (z1 - z0).abs() * libm::sqrtf(x * x + y * y + 1.0);
                    let z = z0.max(z1);
                    let noise = cfg.sensor.map_or(0.0, |s| {
                        cfg.k_sigma * core::f32::consts::SQRT_2 * s.axial_sigma(z, 0.0)
                            + s.depth_step(z)
                    });
                    u8::from(d > cfg.e_pc.max(noise))
                }
            };
        }
    }
    let o = cfg.open_radius as usize;
    if o > 0 {
        // Opening: erode, then dilate.
        window::<false>(out, tmp, w, h, o);
        window::<true>(out, tmp, w, h, o);
    }
    let r = cfg.close_radius as usize;
    if r > 0 {
        // Closing: dilate (outside the image counts as still), then erode (outside counts as
        // moved, so a region touching the border is not eaten from it).
        window::<true>(out, tmp, w, h, r);
        window::<false>(out, tmp, w, h, r);
    }
    Ok(out[..n].iter().filter(|&&m| m == MOVED).count())
}

/// A square max (`DILATE`) or min filter of half-width `r`, separable: rows into `tmp`, then
/// columns back into `img`, each by a running count over the window.
fn window<const DILATE: bool>(img: &mut [u8], tmp: &mut [u8], w: usize, h: usize, r: usize) {
    // A hit is a moved pixel for the dilation, a still one for the erosion; outside the image
    // is never a hit (still for the dilation, moved for the erosion).
    let hit = |x: u8| usize::from(if DILATE { x == MOVED } else { x != MOVED });
    let out = |count: usize| u8::from((count > 0) == DILATE);
    for v in 0..h {
        let row = v * w;
        let (src, dst) = (&img[row..row + w], &mut tmp[row..row + w]);
        // Hits in [i − r, i + r]; the first window is 0..=r.
        let mut count: usize = src[..(r + 1).min(w)].iter().map(|&x| hit(x)).sum();
        for i in 0..w {
            dst[i] = out(count);
            if i + r + 1 < w {
                count += hit(src[i + r + 1]);
            }
            if i >= r {
                count -= hit(src[i - r]);
            }
        }
    }
    // Columns: a running count per column, all columns of a row at once (rows are contiguous).
    let mut counts = [0u16; 4096];
    for chunk in (0..w).step_by(counts.len()) {
        let cols = (w - chunk).min(counts.len());
        let c = &mut counts[..cols];
        c.fill(0);
        for v in 0..(r + 1).min(h) {
            for (k, n) in c.iter_mut().enumerate() {
                *n += hit(tmp[v * w + chunk + k]) as u16;
            }
        }
        for v in 0..h {
            for (k, n) in c.iter_mut().enumerate() {
                img[v * w + chunk + k] = out(*n as usize);
            }
            if v + r + 1 < h {
                let row = (v + r + 1) * w + chunk;
                for (k, n) in c.iter_mut().enumerate() {
                    *n += hit(tmp[row + k]) as u16;
                }
            }
            if v >= r {
                let row = (v - r) * w + chunk;
                for (k, n) in c.iter_mut().enumerate() {
                    *n -= hit(tmp[row + k]) as u16;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::camera::{Camera, Intrinsics};
    use crate::geometry::math::Pose;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    /// The closing by its definition: every pixel looks at its whole (2r+1)² window.
    fn close_reference(img: &[u8], w: usize, h: usize, r: usize) -> [u8; 4096] {
        let mut dil = [0u8; 4096];
        let mut out = [0u8; 4096];
        let at = |b: &[u8], u: isize, v: isize, outside: u8| {
            if u < 0 || v < 0 || u >= w as isize || v >= h as isize {
                outside
            } else {
                b[v as usize * w + u as usize]
            }
        };
        let r = r as isize;
        for v in 0..h as isize {
            for u in 0..w as isize {
                let mut any = false;
                for dv in -r..=r {
                    for du in -r..=r {
                        any |= at(img, u + du, v + dv, 0) == MOVED;
                    }
                }
                dil[v as usize * w + u as usize] = u8::from(any);
            }
        }
        for v in 0..h as isize {
            for u in 0..w as isize {
                let mut all = true;
                for dv in -r..=r {
                    for du in -r..=r {
                        all &= at(&dil, u + du, v + dv, MOVED) == MOVED;
                    }
                }
                out[v as usize * w + u as usize] = u8::from(all);
            }
        }
        out
    }

    fn frame(depth: &[u16]) -> DepthFrame<'_> {
        DepthFrame {
            depth,
            camera: Camera {
                intrinsics: Intrinsics::from_fov(64, 48, 1.0),
                pose: Pose::identity(),
            },
            scale: 0.001,
            free_to: &[],
        }
    }

    /// The separable running-count closing equals the definition on random bitmaps.
    #[test]
    fn the_closing_matches_its_definition() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (w, h, r) in [(64, 48, 2), (17, 9, 1), (5, 3, 3), (40, 30, 4)] {
            for _ in 0..20 {
                let mut img = [0u8; 4096];
                for x in img.iter_mut().take(w * h) {
                    *x = u8::from(rng.next_u32() % 7 == 0);
                }
                let want = close_reference(&img, w, h, r);
                let mut tmp = [0u8; 4096];
                window::<true>(&mut img, &mut tmp, w, h, r);
                window::<false>(&mut img, &mut tmp, w, h, r);
                assert_eq!(img[..w * h], want[..w * h], "{w}×{h} r {r}");
            }
        }
    }

    #[test]
    fn motion_noise_and_missing_returns() {
        let base = [1000u16; 64 * 48];
        let mut moved = base;
        // An object 5 cm nearer in a block; noise of 1 mm everywhere else; a pixel that lost
        // its return.
        for v in 10..20 {
            for u in 10..30 {
                moved[v * 64 + u] = 950;
            }
        }
        for (i, d) in moved.iter_mut().enumerate() {
            if *d == 1000 && i % 3 == 0 {
                *d = 1001;
            }
        }
        moved[40 * 64 + 50] = 0;
        let (mut out, mut tmp) = ([0u8; 64 * 48], [0u8; 64 * 48]);
        let cfg = ChangeConfig {
            open_radius: 0,
            close_radius: 0,
            ..ChangeConfig::default()
        };
        let count = moved_pixels(&frame(&base), &frame(&moved), &cfg, &mut out, &mut tmp).unwrap();
        assert_eq!(count, 10 * 20 + 1);
        assert_eq!(out[15 * 64 + 20], MOVED);
        assert_eq!(out[40 * 64 + 50], MOVED);
        assert_eq!(out[0], 0);
        // The same frame twice: nothing moved.
        assert_eq!(
            moved_pixels(
                &frame(&base),
                &frame(&base),
                &ChangeConfig::default(),
                &mut out,
                &mut tmp
            )
            .unwrap(),
            0
        );
        // A hole in the middle of a moved block is filled by the closing.
        let mut ring = base;
        for v in 10..20 {
            for u in 10..30 {
                if !(14..16).contains(&v) || !(18..21).contains(&u) {
                    ring[v * 64 + u] = 950;
                }
            }
        }
        moved_pixels(
            &frame(&base),
            &frame(&ring),
            &ChangeConfig::default(),
            &mut out,
            &mut tmp,
        )
        .unwrap();
        assert_eq!(out[15 * 64 + 19], MOVED);
    }

    #[test]
    fn frames_of_other_cameras_or_sizes_are_refused() {
        let d = [1000u16; 64 * 48];
        let a = frame(&d);
        let mut b = frame(&d);
        b.camera.pose = Pose::translation(0.1, 0.0, 0.0);
        let (mut out, mut tmp) = ([0u8; 64 * 48], [0u8; 64 * 48]);
        let cfg = ChangeConfig::default();
        assert_eq!(
            moved_pixels(&a, &b, &cfg, &mut out, &mut tmp),
            Err(PerceptionError::FramesDiffer)
        );
        let short = [1000u16; 10];
        assert!(moved_pixels(&a, &frame(&short), &cfg, &mut out, &mut tmp).is_err());
        assert!(matches!(
            moved_pixels(&a, &a, &cfg, &mut out[..10], &mut tmp),
            Err(PerceptionError::BufferTooSmall { .. })
        ));
    }
}
