//! What the studies write for a reader: [`stats`] (means, confidence intervals, ANOVA,
//! percentiles), [`plot`]s, [`belief_picture`]s and [`arm_picture`]s.

pub mod arm_picture;
pub mod belief_picture;
pub mod plot;
pub mod stats;
