//! `gpmp-adapter`: the std side of gpmp on the robot — the file and wire formats it reads and
//! writes, and (in `main.rs`) the `gpmp` command.

pub mod camera_info;
pub mod depth_png;
pub mod pose_arg;
pub mod primitives_json;
pub mod segment_tool;
pub mod urdf_chain;
