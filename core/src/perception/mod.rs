//! Perception (3.3, Algorithm 2): geometric primitives fitted to one depth frame.
//!
//! Data flow, all in caller-provided buffers of one element per pixel:
//! depth (u16 mm) → [`cloud::backproject`] world points → [`cloud::estimate_normals`] →
//! [`plane::fit_table`] and [`plane::filter_cloud`] → [`segment::segment`] (RANSAC per
//! primitive type from [`sac`], [`component::largest_component`], refinement, Algorithm 2's
//! loop; a fit the frame's free space contradicts, [`seen_through`], is refused) →
//! primitives; [`free_space::belief_from_depth`] turns the frame and the primitives
//! into the belief x̃. [`self_filter::clear_robot_pixels`] takes the arm out of a frame first
//! when it may be in view. A frame without a camera pose gets one from the plane it was
//! taken of ([`world_frame`]).

pub mod change;
pub mod cloud;
pub mod component;
pub mod free_space;
pub mod plane;
pub mod sac;
pub mod seen_through;
pub mod segment;
pub mod self_filter;
pub mod unexplained;
pub mod update;
pub mod world_frame;

use crate::belief::camera::CameraError;

/// Why a frame could not be processed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PerceptionError {
    /// The depth image does not have width × height pixels.
    WrongSize {
        /// Pixels the intrinsics call for.
        expected: usize,
        /// Pixels given.
        got: usize,
    },
    /// The camera is unusable.
    Camera(CameraError),
    /// A work buffer is shorter than the frame needs.
    BufferTooSmall {
        /// Which buffer.
        buffer: &'static str,
        /// Elements needed.
        need: usize,
    },
    /// The depth scale is not a finite positive number of metres per unit.
    BadScale,
    /// Two frames to compare come from different cameras (intrinsics or pose).
    FramesDiffer,
}

impl core::fmt::Display for PerceptionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PerceptionError::WrongSize { expected, got } => {
                write!(
                    f,
                    "the depth image has {got} pixels but the intrinsics describe {expected}"
                )
            }
            PerceptionError::Camera(e) => write!(f, "camera: {e}"),
            PerceptionError::BufferTooSmall { buffer, need } => {
                write!(f, "work buffer `{buffer}` needs {need} elements")
            }
            PerceptionError::BadScale => write!(
                f,
                "the depth scale must be a finite positive number of metres per unit"
            ),
            PerceptionError::FramesDiffer => write!(
                f,
                "the two frames come from different cameras (intrinsics or pose differ)"
            ),
        }
    }
}

impl core::error::Error for PerceptionError {}

pub(crate) fn need<T>(buf: &[T], n: usize, name: &'static str) -> Result<(), PerceptionError> {
    if buf.len() < n {
        Err(PerceptionError::BufferTooSmall {
            buffer: name,
            need: n,
        })
    } else {
        Ok(())
    }
}
