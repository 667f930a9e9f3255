//! The files and strings the adapter reads and writes: the cell's [`config`] (`robot.toml`),
//! task [`checkpoint`]s, ROS [`camera_info`] YAML, 16-bit [`depth_png`] frames,
//! organized point clouds ([`pcd`]), [`primitives_json`], the arm's [`urdf`], and a [`pose`] on
//! the command line.

pub mod camera_info;
pub mod checkpoint;
pub mod config;
pub mod depth_png;
pub mod pcd;
pub mod pose;
pub mod primitives_json;
pub mod urdf;
