//! ROS camera_info YAML: refused with a reason or intrinsics a camera accepts, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    if let Ok(k) = gpmp_adapter::formats::camera_info::parse(text) {
        // What parses is a camera: a pose makes it one, and it writes back to the same.
        let cam =
            gpmp_core::belief::camera::Camera::new(k, gpmp_core::geometry::math::Pose::identity());
        assert!(cam.is_ok(), "{k:?} parsed but is no camera");
        let again = gpmp_adapter::formats::camera_info::to_yaml(&k, "fuzz");
        let back = gpmp_adapter::formats::camera_info::parse(&again).expect("own YAML parses");
        assert_eq!(back, k);
    }
});
