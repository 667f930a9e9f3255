//! The capacities gpmp's programs build the core's fixed-size types with. The core itself is
//! generic over them; these are the values the adapter, the simulated world, the tests and the
//! benchmarks share, so that all of them plan on the same storage.

/// Cells a belief holds: the study's large task space at 2 cm is 50 × 25 × 25 = 31 250 cells,
/// the groceries scene 50 × 20 × 30 = 30 000.
pub const CELLS: usize = 32_768;

/// Camera rays the planner's scratch holds: the planner's camera has at most 160 × 120 pixels.
pub const RAYS: usize = 160 * 120;
