//! `gpmp-core`: the Geometric Primitive Manipulation Planner without an operating system.
//!
//! Everything here is `no_std`, allocation-free and deterministic: storage has fixed capacity
//! (const generics, `heapless`, caller-provided scratch), maths is `f32` through `nalgebra` and
//! `libm`, and randomness comes only from a caller's [`rand_core::RngCore`]. The thesis it
//! follows is `shared/seed/thesis.txt`; each module names its section.
//!
//! The layers, each using only those below it:
//!
//! ```text
//!  plan      task      motion    │ Algorithm 1: rank pick-and-places by a task's reward;
//!    │        │          │       │ the arm's grasps, motion and timing (3.4–3.8)
//!    └──── perception ───┘       │ Algorithm 2 (primitives from depth), Algorithm 3 (update)
//!              │                 │
//!           belief               │ voxel grid, pinhole camera, sensor model, x̃ (3.2)
//!              │                 │
//!          geometry              │ poses, primitives, objects, rays, GJK (3.1, 3.3)
//!
//!  canopen   (beside them)       │ CiA 301/402 wire codec, master, joint guard
//!  scenes    (data)              │ the 4.2 study's tables, the 3.8 cabinet
//! ```
//!
//! - [`geometry`]: primitives with parameter vector φ and an SE(3) pose, objects (Eq. 3.1),
//!   exact ray casts and surface-to-surface distances;
//! - [`belief`]: the voxel belief x̃ traced from a camera, and its distance field;
//! - [`perception`]: the table, the primitives of one frame, the belief from it, the state
//!   update after an action;
//! - [`task`]: the task abstraction, singulation (3.7) and put-away-groceries (3.8);
//! - [`plan`]: placements by footprint convolution and greedy selection with a fast
//!   incremental prediction tested against a straightforward reference;
//! - [`motion`]: kinematics, grasps, collision, RRT-connect, trajectories, pick-and-place;
//! - [`canopen`]: the drives' protocol, no sockets or clocks;
//! - [`scenes`]: the study's scenes as data.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod belief;
pub mod canopen;
pub mod capacity;
pub mod geometry;
pub mod motion;
pub mod perception;
pub mod plan;
pub mod scenes;
pub mod task;

pub use belief::camera::{Camera, Intrinsics};
pub use belief::grid::GridSpec;
pub use belief::{Belief, Cell};
pub use geometry::math::{Aabb, Point3, Pose, Vec3};
pub use geometry::object::{Object, ObjectSet};
pub use geometry::primitive::{Primitive, Shape};
