//! The sans-IO parts of an endpoint.

mod peers;
mod queue;

pub(crate) use peers::{Heard, UdpPeers};
pub(crate) use queue::{lock, SharedQueue, StreamQueue};
