//! The adapter's ends of the wires: depth frames over iceoryx2 ([`frame_ipc`]), the CAN bus
//! ([`can_port`]), the cycle that runs the CANopen master on it ([`bus_cycle`]), the
//! real-time setup of that cycle's thread ([`realtime`]) and the operator's control service
//! ([`control_ipc`]).

pub mod bus_cycle;
pub mod can_port;
pub mod control_ipc;
pub mod frame_ipc;
pub mod realtime;
