//! Choosing the next action (3.4, Algorithm 1): every pick-and-place of a known object onto a
//! placement location, its predicted outcome x̃′, the task's reward, and the greedy argmax.
//!
//! - [`support`]: the surfaces an object may be set down on (the table; 3.8's shelves);
//! - [`placement`]: placement locations on a surface by footprint convolution (3.5.2);
//! - [`rank`]: scored actions best first;
//! - [`select`]: enumeration, the fast incremental prediction of x̃′, greedy and random
//!   selection;
//! - [`reference`](mod@reference): the straightforward prediction the fast one is tested against.

pub mod placement;
pub mod rank;
pub mod reference;
pub mod select;
pub mod support;
