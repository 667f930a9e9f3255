//! Algorithm 2 and the belief from depth on adversarial depth images (NaN-free by nature —
//! u16 millimetres — but hostile: all equal, spikes, stripes, steps, random, holes), at small
//! sizes so that an execution takes milliseconds: an error with its reason or a belief whose
//! counts agree, never a panic or a hang.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_adapter::cmd::segment::{frame_belief, support_pose};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::OCCLUDED;
use gpmp_core::geometry::math::{Point3, Pose};

#[derive(arbitrary::Arbitrary, Debug)]
enum Pattern {
    Equal(u16),
    Spikes {
        base: u16,
        every: u8,
        value: u16,
    },
    Stripes {
        period: u8,
        a: u16,
        b: u16,
        vertical: bool,
    },
    Steps {
        from: u16,
        step: i16,
        width: u8,
    },
    Random(Vec<u16>),
}

#[derive(arbitrary::Arbitrary, Debug)]
struct Input {
    w: u8,
    h: u8,
    pattern: Pattern,
    /// One pixel in this many has no return (0: none).
    holes: u8,
    /// The camera's pose from the frame's own support plane, else looking straight down.
    auto_pose: bool,
    seed: u64,
}

fuzz_target!(|i: Input| {
    let (w, h) = (16 + i.w as usize % 65, 12 + i.h as usize % 49);
    let mut depth: Vec<u16> = (0..w * h)
        .map(|p| {
            let (x, y) = (p % w, p / w);
            match &i.pattern {
                Pattern::Equal(v) => *v,
                Pattern::Spikes { base, every, value } => {
                    if *every > 0 && p % *every as usize == 0 {
                        *value
                    } else {
                        *base
                    }
                }
                Pattern::Stripes {
                    period,
                    a,
                    b,
                    vertical,
                } => {
                    let c = if *vertical { x } else { y };
                    if (c / (*period as usize).max(1)) % 2 == 0 {
                        *a
                    } else {
                        *b
                    }
                }
                Pattern::Steps { from, step, width } => {
                    let k = (x / (*width as usize).max(1)) as i32;
                    (*from as i32 + k * *step as i32).clamp(0, u16::MAX as i32) as u16
                }
                Pattern::Random(v) => v.get(p % v.len().max(1)).copied().unwrap_or(0),
            }
        })
        .collect();
    if i.holes > 0 {
        for (p, d) in depth.iter_mut().enumerate() {
            if p % i.holes as usize == 0 {
                *d = 0;
            }
        }
    }
    let k = Intrinsics {
        width: w as u16,
        height: h as u16,
        fx: 0.9 * w as f32,
        fy: 0.9 * w as f32,
        cx: (w as f32 - 1.0) / 2.0,
        cy: (h as f32 - 1.0) / 2.0,
    };
    let pose = if i.auto_pose {
        match support_pose(&depth, k, i.seed) {
            Ok(p) => p,
            Err(_) => return,
        }
    } else {
        Pose::from_parts(
            nalgebra::Translation3::new(0.25, 0.25, 0.6),
            nalgebra::UnitQuaternion::from_euler_angles(core::f32::consts::PI, 0.0, 0.0),
        )
    };
    let cam = Camera::new(k, pose).expect("valid intrinsics");
    let grid = GridSpec::new(Point3::origin(), [25, 25, 15], 0.02).unwrap();
    if let Ok((belief, fits)) = frame_belief(&depth, &cam, grid, i.seed) {
        let recount = (0..grid.cells())
            .filter(|&c| belief.label(c) == OCCLUDED)
            .count();
        assert_eq!(recount, belief.occluded_count() as usize);
        assert!(fits.len() <= gpmp_core::perception::segment::MAX_FITS);
    }
});
