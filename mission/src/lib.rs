//! What a mission is and how it travels and is planned.
//!
//! - [`geo`]: WGS84 geodesy, latitude/longitude/altitude to a local NED frame and back.
//! - [`item`]: mission items exactly as they travel in `MISSION_ITEM_INT`, and plans.
//!
//! Nothing here opens a socket or reads a clock: protocol state machines take
//! time and messages as arguments.

pub mod geo;
pub mod item;
pub mod format;
pub mod survey;
pub mod protocol;
pub mod store;
pub mod cli;
