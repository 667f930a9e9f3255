//! `gpmp-hil`: stand-ins for gpmp's world and hardware, and the studies run on them.
//!
//! ```text
//!  studies   the 4.2 singulation study, groceries (3.8), the perception and motion reports
//!    │
//!  rig       simulated CiA 402 drives, the drives and camera processes, the cell as processes,
//!    │       the bus log checked against CiA 402
//!  world     scenes, the simulated world and Algorithm 1 in it, the depth renderer, physics,
//!            the world seen through the camera, the arm in the world
//!  report    statistics, plots, pictures of beliefs and of the arm
//! ```
//!
//! The binary's subcommands live in `src/cmd/`, one file each.

pub mod report;
pub mod rig;
pub mod studies;
pub mod world;
