//! `gpmp-hil`: stand-ins for gpmp's hardware and world — the scene simulator of the thesis's
//! study (4.2), its experiments, reports and pictures.

pub mod arm_picture;
pub mod bus_log;
pub mod camera_process;
pub mod cell;
pub mod cell_run;
pub mod drive;
pub mod drives_process;
pub mod experiment;
pub mod groceries;
pub mod motion;
pub mod motion_report;
pub mod perceived;
pub mod perception;
pub mod physics;
pub mod picture;
pub mod plot;
pub mod pool;
pub mod render;
pub mod scene;
pub mod sim;
pub mod stats;
pub mod study;
pub mod world_link;

/// Cells the study's beliefs hold: the large task space at 2 cm is 50 × 25 × 25 = 31 250.
pub const CELLS: usize = 32_768;
/// Rays the planner's scratch holds: the study camera has 160 × 120.
pub const RAYS: usize = 160 * 120;
