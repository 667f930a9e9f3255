//! The experiments: the full-factorial [`singulation`] study of 4.2, the [`groceries`] study
//! (3.8), the [`perception_report`] (rendered frames), the [`osd_report`] (real labelled
//! frames) and the [`motion_report`]; [`pool`] spreads their runs over threads with results in
//! job order.

pub mod groceries;
pub mod motion_report;
pub mod osd_report;
pub mod perception_report;
pub mod pool;
pub mod singulation;
