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
//! - [`nav_report`]: `sitl nav-report`, closed-loop estimation scenarios.
//! - [`path_report`]: `sitl path-report`, curves and corners in AUTO, seeded batches.
//! - [`track_report`]: `sitl track-report`, closed-loop path-following scenarios.
//! - [`flotilla`]: N closed-loop boats with their MAVLink vehicles and a
//!   coordinator, joined by a simulated lossy network, on virtual time.
//! - [`formation_report`]: `sitl formation-report`, the formation scenarios.
//! - [`turn_report`]: `sitl turn-report`, seeded runs of the formation's
//!   band-to-band turn against the basin's walls.
//! - [`survey`]: `sitl survey`, the main job: a survey sailed by a fleet and
//!   its coordinator in one process, and the bathymetry report.
//! - [`fleet`], [`run`]: `sitl run`, N boats with their MAVLink vehicles on one
//!   clock; [`run`] paces sim time to the wall clock (and [`hil`], in
//!   real time only).
//! - [`hil`]: `sitl hil`, one boat as a real autopilot's hardware: GPS,
//!   echosounder and LLI board on pseudo-terminals.

pub mod boat;
pub mod environment;
pub mod fleet;
pub mod flotilla;
pub mod formation_report;
pub mod hil;
pub mod hull;
pub mod model_cmd;
pub mod nav_report;
pub mod path_report;
pub mod run;
pub mod seabed;
pub mod sensors;
pub mod sim_params;
pub mod survey;
pub mod track_report;
pub mod turn_report;
pub mod vessel;
