//! The simulated world a boat sails in: the seed's 5-DOF vessel, its
//! environment and sensors.
//!
//! - [`hull`]: the vessel model plus plant-only data (motor lag, windage), from TOML.
//! - [`vessel`]: the 5-DOF dynamics and kinematics, RK4.
//! - [`environment`]: current, wind, sea-state process noise.
//! - [`seabed`]: the true bottom (synthetic harbour or a depth grid file).
//! - [`sensors`]: GPS, IMU, echosounder, battery monitor (and the battery).
//! - [`boat`]: one simulated boat, stepped on its own clock.
//! - [`model_cmd`]: `sitl model`, open-loop runs and the model report.

pub mod boat;
pub mod environment;
pub mod hull;
pub mod model_cmd;
pub mod seabed;
pub mod sensors;
pub mod vessel;
pub mod nav_report;
pub mod fleet;
pub mod run;
pub mod track_report;
