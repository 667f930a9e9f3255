//! `gpmp-adapter`: gpmp on the robot's onboard computer — the process `gpmp` (in `main.rs`)
//! and everything it is built from. It owns every socket, file and clock; the planning itself
//! is `gpmp-core`'s.
//!
//! ```text
//!  cmd       the commands: `gpmp run` (the task on the robot), `gpmp segment` / `belief`
//!   │
//!  engine    Algorithm 1 step by step on core, and ranked actions → drive samples (no I/O)
//!   │
//!  io        iceoryx2 depth frames in, CAN ports, the real-time CAN cycle
//!  formats   robot.toml, checkpoints, camera_info YAML, depth PNG, primitives JSON, URDF, poses
//! ```

pub mod cmd;
pub mod engine;
pub mod formats;
pub mod io;
