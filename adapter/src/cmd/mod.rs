//! The adapter's commands that do more than parse and print: [`run`], the task on the robot,
//! and [`segment`], Algorithm 2 and the belief of one recorded frame.

pub mod run;
pub mod segment;
