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
//!  motion      grasps, kinematics, collision, RRT-connect, trajectories, pick-and-place (3.5)
//!    │
//!  plan        supports, placements (3.5.2), enumeration and greedy selection (3.4, Alg. 1)
//!    │
//!  task        the Task trait, singulation (3.7), groceries (3.8)
//!    │
//!  perception  the table, primitives (3.3, Alg. 2), belief from depth, state update (Alg. 3)
//!    │
//!  belief      voxel grid, pinhole camera, sensor model, the belief x̃ (3.2), distance field
//!    │
//!  geometry    poses, primitives, objects (Eq. 3.1), rays, GJK distance (Eq. 3.15)
//!
//!  canopen     beside them: CiA 301/402 wire codec, master, joint guard
//!  scenes      data: the 4.2 study's tables, the 3.8 cabinet
//!  capacity, sampling   the build's capacities; uniform draws from the caller's generator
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
pub mod sampling;
pub mod scenes;
pub mod task;

pub use belief::camera::{Camera, Intrinsics};
pub use belief::grid::GridSpec;
pub use belief::{Belief, Cell};
pub use geometry::math::{Aabb, Point3, Pose, Vec3};
pub use geometry::object::{Object, ObjectSet};
pub use geometry::primitive::{Primitive, Shape};
