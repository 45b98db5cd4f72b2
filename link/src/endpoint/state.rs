//! The sans-IO parts of an endpoint.

mod peers;

pub(crate) use peers::{Heard, UdpPeers};
