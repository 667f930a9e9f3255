//! The camera link's check of a frame's header and payload size: any header and any size is
//! refused with a reason or is exactly the configured camera's frame.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_adapter::io::frame_ipc::{check_frame, DepthFrameHeader, LAYOUT_VERSION};
use gpmp_core::scenes::tabletop::depth_intrinsics;

#[derive(arbitrary::Arbitrary, Debug)]
struct Input {
    frame_id: u64,
    stamp_ns: u64,
    layout_version: u32,
    width: u32,
    height: u32,
    depth_scale: f32,
    k: [f32; 4],
    values: usize,
    last_id: Option<u64>,
    now_ns: u64,
    max_age_ms: u32,
    /// Take the camera's own intrinsics and layout instead of `k` (so that the later checks
    /// are reached).
    configured: bool,
}

fuzz_target!(|i: Input| {
    let camera = depth_intrinsics();
    let mut h = DepthFrameHeader {
        frame_id: i.frame_id,
        stamp_ns: i.stamp_ns,
        layout_version: i.layout_version,
        width: i.width,
        height: i.height,
        depth_scale: i.depth_scale,
        fx: i.k[0],
        fy: i.k[1],
        cx: i.k[2],
        cy: i.k[3],
    };
    if i.configured {
        h = DepthFrameHeader {
            frame_id: i.frame_id,
            stamp_ns: i.stamp_ns,
            depth_scale: i.depth_scale,
            ..DepthFrameHeader::new(0, 0, &camera, 0.001)
        };
    }
    let max_age = std::time::Duration::from_millis(i.max_age_ms.into());
    if check_frame(&h, i.values, &camera, i.last_id, i.now_ns, max_age).is_ok() {
        assert_eq!(h.layout_version, LAYOUT_VERSION);
        assert_eq!((h.width, h.height), (640, 480));
        assert_eq!(i.values, 640 * 480);
        assert!(h.depth_scale.is_finite() && h.depth_scale > 0.0);
        assert!(i.last_id.is_none_or(|l| h.frame_id > l));
    }
});
