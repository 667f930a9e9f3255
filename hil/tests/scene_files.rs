//! Scene files: the documented format round-trips, and bad input gets an error naming the
//! field, from the library and from the command line, never a panic.

use gpmp_hil::world::scene::Scene;
use gpmp_hil::world::tabletop::{random_scene, Size};
use std::process::Command;

const GOOD: &str = r#"
[workspace]
origin = [0.0, 0.0, 0.0]
size = [0.6, 0.4, 0.3]
voxel = 0.02

[[object]]
name = "can"
type = "cylinder"
radius = 0.03
height = 0.1
position = [0.2, 0.2, 0.0]

[[object]]
type = "box"
size = [0.05, 0.08, 0.1]
position = [0.4, 0.2, 0.05]
yaw_deg = 30
"#;

fn err(text: &str) -> String {
    match Scene::from_toml(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn a_good_file_loads() {
    let s = Scene::from_toml(GOOD).unwrap();
    assert_eq!(s.objects.len(), 2);
    assert_eq!(s.grid.dims(), [30, 20, 15]);
    assert_eq!(s.objects[1].name, "box 1");
}

#[test]
fn study_scenes_round_trip_through_the_file_format() {
    for (size, n) in [(Size::Large, 6), (Size::Small, 4)] {
        let s = random_scene(size, n, 2, 7).unwrap();
        let back = Scene::from_toml(&s.to_toml().unwrap()).unwrap();
        assert_eq!(back.grid, s.grid);
        for (a, b) in s.objects.iter().zip(&back.objects) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.primitive.shape, b.primitive.shape);
            assert!(
                (a.primitive.pose.translation.vector - b.primitive.pose.translation.vector).norm()
                    < 1e-6
            );
            assert!(
                a.primitive
                    .pose
                    .rotation
                    .angle_to(&b.primitive.pose.rotation)
                    < 1e-3
            );
        }
        assert!((back.camera.position() - s.camera.position()).norm() < 1e-5);
    }
}

#[test]
fn bad_files_name_the_field() {
    let cases: [(&str, &str, &str); 12] = [
        (
            "position = [0.2, 0.2, 0.0]",
            "position = [0.59, 0.2, 0.0]",
            "object[0].position",
        ),
        ("radius = 0.03", "radius = -0.03", "object[0].radius"),
        (
            "size = [0.05, 0.08, 0.1]",
            "size = [0.05, 0.0, 0.1]",
            "object[1].size[1]",
        ),
        (
            "position = [0.4, 0.2, 0.05]",
            "position = [0.23, 0.2, 0.05]",
            "object[0] and object[1]",
        ),
        ("voxel = 0.02", "voxel = 0.0", "workspace.voxel"),
        ("voxel = 0.02", "voxel = 2.0", "workspace.voxel"),
        ("yaw_deg = 30", "yaw = 30", "unknown field `yaw`"),
        ("type = \"cylinder\"", "type = \"cone\"", "object[0].type"),
        ("height = 0.1\n", "", "object[0].height"),
        (
            "yaw_deg = 30",
            "orientation = [0.0, 0.0, 0.5, 0.5]",
            "object[1].orientation",
        ),
        (
            "size = [0.6, 0.4, 0.3]",
            "size = [0.6, -0.4, 0.3]",
            "workspace.size[1]",
        ),
        ("voxel = 0.02", "voxel = 0.002", "workspace"),
    ];
    for (from, to, field) in cases {
        let text = GOOD.replacen(from, to, 1);
        let e = err(&text);
        assert!(
            e.contains(field),
            "replacing {from:?} by {to:?}: error {e:?} does not name {field:?}"
        );
    }
    assert!(
        err("[workspace]\norigin = [0, 0, 0]\nsize = [1, 1, 1]\nvoxel = 0.05\nextra = 1\n")
            .contains("extra")
    );
    assert!(err("").contains("workspace"));
    let cam = "\n[camera]\nposition = [0.3, -0.5, 0.6]\nlook_at = [0.3, -0.5, 0.6]\nwidth = 64\nheight = 48\nhfov_deg = 60\n";
    assert!(err(&format!("{GOOD}{cam}")).contains("camera.look_at"));
    let big = "\n[camera]\nposition = [0.3, -0.5, 0.6]\nlook_at = [0.3, 0.2, 0.0]\nwidth = 640\nheight = 480\nhfov_deg = 60\n";
    assert!(err(&format!("{GOOD}{big}")).contains("camera.width"));
    let nan = "\n[camera]\nposition = [0.3, -0.5, 0.6]\nlook_at = [0.3, 0.2, 0.0]\nwidth = 64\nheight = 48\nfx = nan\nfy = 50.0\ncx = 32.0\ncy = 24.0\n";
    assert!(err(&format!("{GOOD}{nan}")).contains("camera.fx"));
}

#[test]
fn the_command_line_reports_bad_files_without_panicking() {
    let dir = std::env::temp_dir().join(format!("gpmp-hil-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, GOOD.replacen("radius = 0.03", "radius = -1", 1)).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_gpmp-hil"))
        .args(["singulate", "--scene"])
        .arg(&bad)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("object[0].radius") && !stderr.contains("panicked"),
        "{stderr}"
    );
    let missing = Command::new(env!("CARGO_BIN_EXE_gpmp-hil"))
        .args(["singulate", "--scene", "/nonexistent/scene.toml"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/scene.toml"));
    // A good file solves.
    let good = dir.join("good.toml");
    std::fs::write(&good, GOOD).unwrap();
    let ok = Command::new(env!("CARGO_BIN_EXE_gpmp-hil"))
        .args(["singulate", "--scene"])
        .arg(&good)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(stdout.contains("solved in"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}
