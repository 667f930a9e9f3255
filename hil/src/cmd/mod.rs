//! The subcommands of `gpmp-hil`, one file each (its arguments and its run), and the
//! arguments they share.

pub mod args;
pub mod arm_pictures;
pub mod camera;
pub mod cell;
pub mod drives;
pub mod experiment;
pub mod groceries;
pub mod master_check;
pub mod motion_report;
pub mod osd_report;
pub mod perception_report;
pub mod render;
pub mod scene;
pub mod singulate;
