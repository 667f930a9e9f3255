//! `gpmp-adapter`: the std side of gpmp on the robot — the file and wire formats it reads and
//! writes, and (in `main.rs`) the `gpmp` command.

pub mod arm_plan;
pub mod bus;
pub mod camera_info;
pub mod can_port;
pub mod checkpoint;
pub mod config;
pub mod depth_png;
pub mod frame_ipc;
pub mod pipeline;
pub mod pose_arg;
pub mod primitives_json;
pub mod realtime;
pub mod run;
pub mod segment_tool;
pub mod urdf_chain;

/// Rays of the planner's camera: at most 160 × 120.
pub const RAYS: usize = 160 * 120;
