//! Scenes as data, shared by the experiments (in `gpmp-hil`) and core's benchmarks so that both
//! measure the same problems: [`tabletop`], the two task spaces and random scenes of the
//! simulation study (4.2); [`cabinet`], the put-away-groceries scene (3.8, Fig. 3.7).

pub mod cabinet;
pub mod tabletop;
