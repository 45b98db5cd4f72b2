//! The fleet's MAVLink dialect: every message of ArduPilot's
//! `ardupilotmega` (and so of `common`), plus this project's formation
//! messages, as one [`MavMessage`] type.
//!
//! The types are generated at build time from `message_definitions/fleet.xml`
//! by the `mavlink` crate's own generator, so they are exactly what the
//! `mavlink` crate's dialects are, and every program of the workspace
//! speaks the same set. Adding a message is a change to the XML alone.
//!
//! Beside the types, the build writes every message's wire layout
//! ([`layout`]), which [`raw::RawMessage`] uses to read and write fields of
//! a payload that the typed decoder refuses (a command number or frame that
//! the enums do not know): a vehicle must still answer such a request with
//! the protocol's error, and a router must still find its target.

include!(concat!(env!("OUT_DIR"), "/dialect.rs"));

pub mod layout;
pub mod raw;

pub use fleet::*;
/// The codec's traits and types, as the generated code uses them.
pub use mavlink_core::{self as core, MavHeader, MavlinkVersion, Message, MessageData};
