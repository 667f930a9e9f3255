//! The planner on the robot without I/O: [`pipeline`] runs Algorithm 1 one step at a time on
//! core (first view, next action, update after it); [`arm_plan`] turns ranked actions into the
//! first the arm can carry out and samples its trajectory at the drive cycle; [`release`] opens
//! the jaws past an object wider than it was seen; [`fault_policy`] says whether a halt ends
//! by itself or waits for the operator.

pub mod arm_plan;
pub mod fault_policy;
pub mod pipeline;
pub mod release;
