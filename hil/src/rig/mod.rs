//! The hardware stand-ins and the hardware-in-the-loop rig: simulated CiA 402 [`drive`]s, the
//! `gpmp-hil drives` and `gpmp-hil camera` processes and the [`world_link`] between them, a
//! whole cell in one process for the adapter's tests ([`sim_cell`]), the cell as processes on a
//! CAN interface ([`process_cell`]) with the adapter's link to the bus that can be cut
//! ([`can_gateway`]), and the recorded bus checked against CiA 402 ([`bus_log`]).

pub mod bus_log;
pub mod camera_process;
pub mod can_gateway;
pub mod drive;
pub mod drives_process;
pub mod process_cell;
pub mod sim_cell;
pub mod world_link;
