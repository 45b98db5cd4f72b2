//! One survey boat's autopilot.
//!
//! - [`sensors`]: the narrow interface through which measurements reach the
//!   autopilot and commands leave it; the simulator and real drivers both
//!   implement it.
//!
//! - [`model`]: the seed's 5-DOF vessel model, thruster geometry and bollard map.
//!
//! - [`params`]: parameter declarations (name, unit, range, default) and the store.
//!
//! Estimation, guidance and control take time and inputs as arguments and
//! never touch a socket or the wall clock.

pub mod model;
pub mod nav;
pub mod params;
pub mod sensors;
pub mod control;
pub mod guidance;
pub mod exec;
pub mod vehicle;
pub mod link;
pub mod modes;
pub mod autopilot;
