//! `robot.toml`, as `gpmp check-config` reads it: refused with every problem named, or a setup
//! (its files — the URDF, the camera_info — are the repository's, next to adapter/robot.toml).
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_adapter::formats::config::{RobotConfig, Setup};

fuzz_target!(|text: &str| {
    let Ok(file) = toml::from_str::<RobotConfig>(text) else {
        return;
    };
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../adapter");
    match Setup::check(file, &dir) {
        Ok(s) => {
            assert_eq!(s.drives.len(), s.axes.len());
        }
        Err(problems) => assert!(!problems.is_empty()),
    }
});
