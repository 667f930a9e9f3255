//! The arm (3.5): kinematics from a URDF-like chain and closed-form UR inverse kinematics,
//! grasp candidates from a primitive's shape (3.5.1), the arm against the belief as capsules,
//! RRT-connect in joint space, time parameterisation at the drive cycle, and one whole
//! pick-and-place built from them.
//!
//! Laid out as OMPL separates its concepts: the state space is the joint vector of
//! [`kinematics::Chain`]; a state's validity and clearance come from the checker in
//! [`collision`] behind the [`rrt::Validity`] trait, which is all the planner in [`rrt`] asks;
//! [`trajectory`] times the path it returns.

pub mod collision;
pub mod first_feasible;
pub mod grasp;
pub mod kinematics;
pub mod pickplace;
pub mod rrt;
pub mod straight;
pub mod trajectory;
pub mod ur_ik;
