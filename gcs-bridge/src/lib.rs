//! `gcs-bridge`: the links between boats and the shore.
//!
//! - [`config`]: the command line and the TOML file, merged into one
//!   [`config::BridgeConfig`], every field checked with an error naming it.
//! - [`bridge`]: the router: one `fleet-link` endpoint holding every
//!   transport, and the sans-IO routing table of `fleet_link::router`
//!   deciding where each frame goes. Frames are forwarded byte for byte
//!   (sequence numbers and signatures intact), unknown message ids included.
//!
//! - [`coordinator`]: the swarm coordinator (`--coordinator SYSID`), the
//!   fleet's virtual leader as a MAVLink vehicle of its own, sans-IO; the
//!   bridge hands it every frame routed to its system id (and every
//!   broadcast) and sends what it says as a link of its own.

pub mod bridge;
pub mod config;
pub mod coordinator;
