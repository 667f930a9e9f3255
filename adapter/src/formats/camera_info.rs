//! Intrinsics in the ROS `sensor_msgs/CameraInfo` YAML format (as written by
//! `camera_calibration` and read by `camera_info_manager`). Distortion must be zero: frames
//! are expected rectified.

use anyhow::{bail, Context, Result};
use gpmp_core::belief::camera::Intrinsics;
use serde::{Deserialize, Serialize};

#[derive(Debug, Serialize, Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
struct CameraInfo {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    camera_name: Option<String>,
    camera_matrix: Matrix,
    #[serde(default)]
    distortion_model: Option<String>,
    #[serde(default)]
    distortion_coefficients: Option<Matrix>,
    #[serde(default)]
    rectification_matrix: Option<Matrix>,
    #[serde(default)]
    projection_matrix: Option<Matrix>,
}

/// Parses camera_info YAML text into checked intrinsics.
pub fn parse(text: &str) -> Result<Intrinsics> {
    let ci: CameraInfo =
        serde_norway::from_str(text).context("camera_info: not the ROS camera_info YAML format")?;
    let k = &ci.camera_matrix;
    if k.rows != 3 || k.cols != 3 || k.data.len() != 9 {
        bail!("camera_info.camera_matrix: must be 3 × 3 with 9 values");
    }
    if ci.image_width == 0
        || ci.image_height == 0
        || ci.image_width > u16::MAX as u32
        || ci.image_height > u16::MAX as u32
    {
        bail!(
            "camera_info.image_width, image_height: must be between 1 and 65535 (got {} × {})",
            ci.image_width,
            ci.image_height
        );
    }
    if let Some(d) = &ci.distortion_coefficients {
        if d.data.iter().any(|x| *x != 0.0) {
            bail!("camera_info.distortion_coefficients: must be zero (rectify the frames first)");
        }
    }
    let intr = Intrinsics {
        width: ci.image_width as u16,
        height: ci.image_height as u16,
        fx: k.data[0] as f32,
        fy: k.data[4] as f32,
        cx: k.data[2] as f32,
        cy: k.data[5] as f32,
    };
    if k.data[1] != 0.0
        || k.data[3] != 0.0
        || k.data[6] != 0.0
        || k.data[7] != 0.0
        || k.data[8] != 1.0
    {
        bail!("camera_info.camera_matrix: must be [fx, 0, cx, 0, fy, cy, 0, 0, 1]");
    }
    intr.validate().context("camera_info.camera_matrix")?;
    Ok(intr)
}

/// Reads a camera_info YAML file.
pub fn read(path: &std::path::Path) -> Result<Intrinsics> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&text).with_context(|| format!("in {}", path.display()))
}

/// The camera_info YAML of intrinsics (no distortion).
pub fn to_yaml(k: &Intrinsics, name: &str) -> String {
    let (fx, fy, cx, cy) = (k.fx as f64, k.fy as f64, k.cx as f64, k.cy as f64);
    let ci = CameraInfo {
        image_width: k.width as u32,
        image_height: k.height as u32,
        camera_name: Some(name.to_string()),
        camera_matrix: Matrix {
            rows: 3,
            cols: 3,
            data: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        },
        distortion_model: Some("plumb_bob".into()),
        distortion_coefficients: Some(Matrix {
            rows: 1,
            cols: 5,
            data: vec![0.0; 5],
        }),
        rectification_matrix: Some(Matrix {
            rows: 3,
            cols: 3,
            data: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        }),
        projection_matrix: Some(Matrix {
            rows: 3,
            cols: 4,
            data: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }),
    };
    serde_norway::to_string(&ci).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_refuses_nonsense() {
        let k = Intrinsics {
            width: 640,
            height: 480,
            fx: 570.5,
            fy: 570.5,
            cx: 319.5,
            cy: 239.5,
        };
        assert_eq!(parse(&to_yaml(&k, "x")).unwrap(), k);
        let bad = to_yaml(&k, "x").replace("570.5", "-570.5");
        assert!(format!("{:#}", parse(&bad).unwrap_err()).contains("camera_matrix"));
        let nan = to_yaml(&k, "x").replacen("570.5", ".nan", 1);
        assert!(parse(&nan).is_err());
        assert!(parse("hello: world").is_err());
    }
}
