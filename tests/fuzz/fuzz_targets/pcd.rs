//! Organized PCD clouds (ascii, binary, binary_compressed): refused with a reason or a cloud
//! of width × height points whose depth image has as many pixels.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = gpmp_adapter::formats::pcd::parse(data) {
        let n = c.width as usize * c.height as usize;
        assert_eq!(c.depth_mm().len(), n);
        let _ = c.intrinsics();
    }
});
