//! The link layer: MAVLink 2 bytes in and out.
//!
//! - [`frame`]: sans-IO framing (find, check, decode, keep the raw bytes).
//! - [`endpoint`]: one endpoint, many peers: UDP (destinations and learned
//!   reply addresses), a TCP server, serial ports; tokio tasks per socket.
//! - [`tlog`]: the `.tlog` format, written for every frame in and out.
//! - [`stats`]: counters per reason, and when to tell the operator.
//!
//! This module is the only place in the autopilot that opens sockets or
//! reads the wall clock; everything above it takes messages and time as
//! arguments.

pub mod endpoint;
pub mod frame;
pub mod stats;
pub mod tlog;

pub use endpoint::{Endpoint, EndpointConfig, Inbound, LinkError, PeerAddr, PeerId, SerialConfig};
pub use frame::{Frame, FrameDecoder, RawFrame, Reject, Rejected, Sender};
pub use stats::{LinkCounts, RejectReporter};
