//! `gpmp-core`: the Geometric Primitive Manipulation Planner without an operating system.
//!
//! Everything here is `no_std`, allocation-free and deterministic: storage has fixed capacity
//! (const generics, `heapless`, caller-provided scratch), maths is `f32` through `nalgebra` and
//! `libm`, and randomness comes only from a caller's [`rand_core::RngCore`].
//!
//! The pieces follow the thesis (`shared/seed/thesis.txt`):
//! - [`primitive`], [`object`]: geometric primitives with parameter vector φ and an SE(3) pose,
//!   objects as rigid sets of primitives (Eq. 3.1);
//! - [`ray`], [`distance`]: exact ray casts and surface-to-surface distances (GJK);
//! - [`grid`], [`camera`], [`belief`]: the voxel belief x̃ of 3.2, traced from a pinhole camera;
//! - [`placement`], [`support`]: placement locations by footprint convolution (3.5.2) on
//!   each supporting surface (the table, 3.8's shelves);
//! - [`task`], [`singulation`], [`groceries`]: the task abstraction, the singulation task
//!   (3.7) and the put-away-groceries task (3.8);
//! - [`planner`], [`reference`]: greedy action selection (3.4, Algorithm 1) with a fast
//!   incremental path and a straightforward reference it is tested against;
//! - [`study`]: the simulation study of 4.2 as data (task spaces, objects, camera, scenes).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod belief;
pub mod camera;
pub mod canopen;
pub mod clearance;
pub mod collision;
pub mod distance;
pub mod grasp;
pub mod grid;
pub mod groceries;
pub mod grocery_scene;
pub mod joint_guard;
pub mod kinematics;
pub mod math;
pub mod object;
pub mod perception;
pub mod pickplace;
pub mod placement;
pub mod planner;
pub mod primitive;
pub mod ray;
pub mod reference;
pub mod rrt;
pub mod sensor;
pub mod singulation;
pub mod study;
pub mod support;
pub mod task;
pub mod trajectory;
pub mod update;
pub mod ur_ik;

pub use belief::{Belief, Cell};
pub use camera::{Camera, Intrinsics};
pub use grid::GridSpec;
pub use math::{Aabb, Point3, Pose, Vec3};
pub use object::{Object, ObjectSet};
pub use primitive::{Primitive, Shape};
