//! The autopilot on a real boat: `autopilot --config boat.toml`.
//!
//! - [`config`]: the TOML file, checked field by field.
//! - [`run`]: the boat's loop on the host's monotonic clock: the GPS and
//!   echosounder ports (NMEA 0183, [`fleet_link::device::SerialDevice`]),
//!   the autopilot stepped at 20 Hz, its MAVLink vehicle on the links.
//!
//! Not built yet: the LLI link (IMU, battery, propellers), so propeller
//! commands go nowhere, and hardware-in-the-loop.

pub mod config;
pub mod run;
