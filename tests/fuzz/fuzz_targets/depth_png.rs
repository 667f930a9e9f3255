//! 16-bit depth PNG: refused with a reason or an image of exactly width × height values.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(img) = gpmp_adapter::formats::depth_png::decode(data) {
        assert_eq!(img.data.len(), img.width as usize * img.height as usize);
    }
});
