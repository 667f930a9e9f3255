//! The `gpmp` command on bad input: a message and exit code 1, never a panic.

use std::process::Command;

fn gpmp(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gpmp"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_inputs_are_reported() {
    let dir = std::env::temp_dir().join(format!("gpmp-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let k = gpmp_core::camera::Intrinsics {
        fx: 570.5,
        fy: 570.5,
        ..gpmp_core::study::depth_intrinsics()
    };
    std::fs::write(
        dir.join("ci.yaml"),
        gpmp_adapter::camera_info::to_yaml(&k, "t"),
    )
    .unwrap();
    image::RgbImage::new(640, 480)
        .save(dir.join("rgb.png"))
        .unwrap();
    image::GrayImage::new(640, 480)
        .save(dir.join("gray8.png"))
        .unwrap();
    gpmp_adapter::depth_png::write(&dir.join("zero.png"), 640, 480, &vec![0u16; 640 * 480])
        .unwrap();
    std::fs::write(
        dir.join("nan.yaml"),
        gpmp_adapter::camera_info::to_yaml(&k, "t").replacen("570.5", ".nan", 1),
    )
    .unwrap();
    let d = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let pose = "0.5,-0.9,0.8,-0.8637294,0,0,0.5039557";
    for (depth, ci, pose, want) in [
        (d("rgb.png"), d("ci.yaml"), pose, "grey"),
        (d("gray8.png"), d("ci.yaml"), pose, "16 bits"),
        (d("zero.png"), d("nan.yaml"), pose, "camera_info"),
        (d("zero.png"), d("ci.yaml"), "1,2,3", "seven numbers"),
        (d("missing.png"), d("ci.yaml"), pose, "missing.png"),
    ] {
        let (code, err) = gpmp(&[
            "segment",
            "--depth",
            &depth,
            "--camera-info",
            &ci,
            "--camera-pose",
            pose,
        ]);
        assert_eq!(code, Some(1), "{err}");
        assert!(
            err.contains(want) && !err.contains("panicked"),
            "wanted {want:?} in {err:?}"
        );
    }
    // An all-zero frame is not an error: no table, no primitives.
    let out = Command::new(env!("CARGO_BIN_EXE_gpmp"))
        .args([
            "segment",
            "--depth",
            &d("zero.png"),
            "--camera-info",
            &d("ci.yaml"),
            "--camera-pose",
            pose,
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "[]");
    let (code, err) = gpmp(&[
        "belief",
        "--depth",
        &d("zero.png"),
        "--camera-info",
        &d("ci.yaml"),
        "--camera-pose",
        pose,
        "--grid",
        "0,0,0,1,1",
        "--out",
        &d("b.json"),
    ]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--grid"));
    let _ = std::fs::remove_dir_all(&dir);
}
