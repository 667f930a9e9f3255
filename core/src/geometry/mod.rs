//! Geometry the rest of the crate is built on (world frame: z up, REP-103): scalar and pose
//! types, the geometric primitives with their parameter vector φ (3.1, 3.3), objects as rigid
//! sets of primitives (Eq. 3.1), exact ray–primitive entry, and surface-to-surface distance by
//! GJK (Eq. 3.15).

pub mod distance;
pub mod least_squares;
pub mod math;
pub mod object;
pub mod primitive;
pub mod ray;
