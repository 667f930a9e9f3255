//! CANopen (CiA 301) on classic CAN frames, and the CiA 402 drive profile the arm's joints and
//! gripper speak — the wire codec only, no sockets or clocks (those are the adapter's), so
//! drive firmware could share it. Laid out as smoltcp's `wire`: a checked [`wire::CanFrame`],
//! one [`wire::Message`] per kind of CiA 301 frame with `parse` and `emit`, and the CiA 402
//! state machine in [`cia402`]. The [`master`] drives them cycle by cycle; the
//! [`joint_guard`] is the last check a joint target passes before it leaves for a drive.

pub mod cia402;
pub mod joint_guard;
pub mod master;
pub mod wire;
