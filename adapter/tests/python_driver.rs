//! The frame contract across languages: `adapter/examples/publish_depth.py`, a driver written
//! with iceoryx2's own Python bindings, publishes frames the adapter's camera link accepts and
//! reads in place. Needs Python with `iceoryx2==0.10.0` (`GPMP_PYTHON`, else `python3`); CI
//! installs it and sets `GPMP_REQUIRE_PYTHON=1`, so there a missing binding fails the test.

use std::process::Command;
use std::time::{Duration, Instant};

use gpmp_adapter::io::frame_ipc::{CameraLink, Polled};

#[test]
fn frames_from_the_python_driver_are_accepted() {
    let python = std::env::var("GPMP_PYTHON").unwrap_or_else(|_| "python3".into());
    let has = Command::new(&python)
        .args(["-c", "import iceoryx2"])
        .status()
        .is_ok_and(|s| s.success());
    if !has {
        assert!(
            std::env::var("GPMP_REQUIRE_PYTHON").is_err(),
            "{python} has no iceoryx2: pip install iceoryx2==0.10.0"
        );
        eprintln!("skipped: {python} has no iceoryx2 (pip install iceoryx2==0.10.0)");
        return;
    }
    let svc = format!("gpmp/test/python/{}", std::process::id());
    let k = gpmp_core::scenes::tabletop::depth_intrinsics();
    let mut link = CameraLink::new(&svc, k, Duration::from_millis(500)).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/publish_depth.py");
    let mut child = Command::new(&python)
        .args([script, "--service", &svc, "--frames", "20", "--rate", "50"])
        .spawn()
        .unwrap();
    let mut rejects = Vec::new();
    let mut got = Vec::new();
    let t0 = Instant::now();
    while got.len() < 5 && t0.elapsed() < Duration::from_secs(20) {
        if let Polled::Frame(f) = link.poll(&mut rejects) {
            let d = f.depth();
            assert_eq!(d.len(), 640 * 480);
            assert!(d
                .iter()
                .enumerate()
                .all(|(i, &v)| v == (i % 3000) as u16 + 500));
            got.push(f.header().frame_id);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "the driver script failed");
    assert!(rejects.is_empty(), "{rejects:?}");
    assert!(got.len() >= 5, "only {} frames arrived", got.len());
    assert!(got.windows(2).all(|w| w[1] > w[0]));
}
