//! A camera pose on the command line (`x,y,z,qx,qy,qz,qw`): refused or a finite rigid pose.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    if let Ok(p) = gpmp_adapter::formats::pose::parse(text) {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        assert!(t.iter().chain(q.iter()).all(|v| v.is_finite()), "{p:?}");
        assert!((q.norm() - 1.0).abs() < 1e-3, "{p:?}");
    }
});
