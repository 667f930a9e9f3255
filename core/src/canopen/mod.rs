//! CANopen (CiA 301) on classic CAN frames, and the CiA 402 drive profile the arm's joints and
//! gripper speak — the wire codec only, no sockets or clocks (those are the adapter's), so
//! drive firmware could share it. Laid out as smoltcp's `wire`: a checked [`wire::CanFrame`],
//! one [`wire::Message`] per kind of CiA 301 frame with `parse` and `emit`, and the CiA 402
//! state machine in [`cia402`].

pub mod cia402;
pub mod master;
pub mod wire;
