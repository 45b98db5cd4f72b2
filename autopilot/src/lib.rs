//! One survey boat's autopilot.
//!
//! - [`sensors`]: the narrow interface through which measurements reach the
//!   autopilot and commands leave it; the simulator and real drivers both
//!   implement it.
//! - [`model`]: the seed's 5-DOF vessel model, thruster geometry and bollard map.
//! - [`params`]: parameter declarations (name, unit, range, default), the store
//!   and its atomic persistence.
//! - [`nav`]: Mahony AHRS, the seed's EKF (15 states, plus 2 for the water
//!   current), health flags.
//! - [`guidance`]: LOS and integral LOS on lines, point targets, waypoint switching.
//! - [`control`]: heading autopilot, speed controller, thrust allocation.
//! - [`modes`]: one file per mode, numbered as ArduPilot Rover numbers them.
//! - [`exec`]: mission execution (storage and transfer live in `mission`).
//! - [`failsafe`]: GCS loss and the other failsafes, with Rover's parameters.
//! - [`formation`]: the formation layer: the seed's potential field,
//!   duckling and echelon, heard neighbours, the virtual leader.
//! - [`autopilot`]: the [`autopilot::Autopilot`] facade that ties them together.
//! - [`vehicle`]: the boat's MAVLink services (identity, telemetry, commands,
//!   parameters, the mission protocol), sans-IO.
//! - [`drivers`]: the sans-IO halves of the real boat's sensor drivers
//!   (NMEA 0183 GNSS and echosounder), bytes in, [`sensors`] samples out.
//!
//! Everything here takes time and inputs as arguments and never touches a
//! socket or the wall clock; bytes reach the vehicle through the
//! `fleet-link` crate.

pub mod autopilot;
pub mod control;
pub mod drivers;
pub mod exec;
pub mod failsafe;
pub mod formation;
pub mod fuzzing;
pub mod guidance;
pub mod model;
pub mod modes;
pub mod nav;
pub mod params;
pub mod sensors;
pub mod vehicle;
