//! What a mission is and how it travels and is planned.
//!
//! - [`geo`]: WGS84 geodesy, latitude/longitude/altitude to a local NED frame and back.
//! - [`item`]: mission items exactly as they travel in `MISSION_ITEM_INT`, and plans.
//! - [`protocol`]: the MAVLink mission protocol, vehicle and client sides, sans-IO.
//! - [`atomic`]: files written whole or not at all; unreadable ones kept aside.
//! - [`store`]: atomic, content-checked persistence of accepted plans.
//! - [`sounding`]: echosounder readings with position and attitude, their CSV log.
//! - [`format`]: `.plan`, `.waypoints`, GeoJSON, KML and SVG files.
//! - [`survey`]: from an area to a lawnmower path with feasible turns, for one
//!   boat or a formation.
//! - [`report`]: the survey report: depth grid, coverage and gaps, pictures, HTML.
//! - [`cli`]: the `mission` tool's subcommands.
//!
//! Nothing but [`cli`] opens a socket or reads a clock: the protocol state
//! machines take time and messages as arguments.

pub mod atomic;
pub mod cli;
pub mod format;
pub mod fuzzing;
pub mod geo;
pub mod item;
pub mod protocol;
pub mod report;
pub mod sounding;
pub mod store;
pub mod survey;
