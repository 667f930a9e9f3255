//! The simulated world: [`scene`]s (the study's generator and TOML scene files), the true
//! objects and one episode of Algorithm 1 among them ([`sim`]), the depth camera that renders
//! them ([`render`]), the jaws and a held object ([`physics`]), the world as the camera sees it
//! ([`perceived`]), the arm moving in it ([`motion`]), and why an episode ended unsolved
//! ([`cause`]).

pub mod cause;
pub mod motion;
pub mod perceived;
pub mod physics;
pub mod render;
pub mod scene;
pub mod sim;
pub mod tabletop;
