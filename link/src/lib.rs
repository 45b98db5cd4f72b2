//! The MAVLink layer of every program of the workspace: the boats, `sitl`,
//! the `mission` tool and `gcs-bridge`.
//!
//! - [`dialect`]: the fleet dialect (ardupilotmega plus our messages), one
//!   `MavMessage` type for everyone.
//! - [`frame`]: sans-IO framing of MAVLink 1 and 2 (find, check, keep the raw
//!   bytes); decoding is a separate step, and a frame the dialect's enums
//!   cannot hold is still readable field by field.
//! - [`endpoint`]: one endpoint, many links: UDP (listening, replying to each
//!   sender; sending to fixed destinations), TCP server and client, serial
//!   ports; a sans-IO state driven by tokio tasks per socket.
//! - [`router`]: the sans-IO routing table of the MAVLink routing rules.
//! - [`signing`]: MAVLink 2 signing, sans-IO (key, timestamps, streams);
//!   endpoints check and sign with it.
//! - [`tlog`]: the `.tlog` format, written for every frame in and out.
//! - [`stats`]: counters per reason, and when to tell the operator.
//! - [`url`]: endpoints written as MAVSDK writes them (`udpin://`, ...).
//! - [`udp_batch`]: many UDP datagrams per system call (`recvmmsg`,
//!   `sendmmsg` on Linux), for the endpoint and for load generators.
//!
//! This crate is the only place that opens sockets or serial ports and the
//! only one that reads the wall clock for link purposes (tlog timestamps,
//! UDP peer ageing); everything above it takes messages and time as
//! arguments. It knows nothing of boats.

pub mod device;
pub mod endpoint;
pub mod frame;
pub mod fuzzing;
pub mod logging;
pub mod router;
pub mod signing;
pub mod stats;
pub mod tlog;
pub mod udp_batch;
pub mod url;

pub use fleet_dialect as dialect;
pub use fleet_dialect::raw::RawMessage;

pub use endpoint::{
    Endpoint, EndpointConfig, Inbound, LinkError, LinkEvent, PeerAddr, SerialConfig, Transport,
};
pub use frame::{DecodeError, FrameDecoder, RawFrame, Reject, Rejected, UnknownIds};
pub use signing::{SecretKey, Signing, SigningReject};
pub use stats::{LinkCounts, RejectReporter};

use dialect::{MavMessage, Message};

/// A MAVLink address: the system and component id of a sender or a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Addr {
    pub system_id: u8,
    pub component_id: u8,
}

impl Addr {
    /// Target 0/0: every system, every component.
    pub const BROADCAST: Addr = Addr::new(0, 0);

    pub const fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
        }
    }

    /// True when a message addressed to `self` (0 meaning "any") is for `me`.
    pub fn includes(self, me: Addr) -> bool {
        (self.system_id == 0 || self.system_id == me.system_id)
            && (self.component_id == 0 || self.component_id == me.component_id)
    }
}

/// One link of an endpoint (a UDP peer, a TCP connection, a serial port) for
/// as long as the endpoint lives. 0 is no link (a message made in-process).
pub type LinkId = u32;

/// Who sent a message and over which link: where its answer goes. Two
/// clients with the same system and component id (two pymavlink scripts
/// are both 255/0) are told apart by their link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Origin {
    pub addr: Addr,
    pub link: LinkId,
}

impl Origin {
    pub const fn new(addr: Addr, link: LinkId) -> Self {
        Self { addr, link }
    }

    /// An origin in-process (tests, a host that has one link).
    pub const fn local(system_id: u8, component_id: u8) -> Self {
        Self::new(Addr::new(system_id, component_id), 0)
    }
}

/// A message to send: typed, or field by field when a field must hold a
/// value the dialect's enums do not define (the command number of an
/// unknown command in its COMMAND_ACK).
#[derive(Debug, Clone, PartialEq)]
pub enum AnyMessage {
    Typed(MavMessage),
    Raw(RawMessage),
}

impl AnyMessage {
    /// The typed message, if this is one.
    pub fn typed(&self) -> Option<&MavMessage> {
        match self {
            AnyMessage::Typed(m) => Some(m),
            AnyMessage::Raw(_) => None,
        }
    }

    pub fn message_id(&self) -> u32 {
        match self {
            AnyMessage::Typed(m) => m.message_id(),
            AnyMessage::Raw(r) => r.id(),
        }
    }

    /// The message as a frame from `from`.
    pub fn encode(&self, from: Addr, sequence: u8) -> RawFrame {
        match self {
            AnyMessage::Typed(m) => RawFrame::encode(from, sequence, m),
            AnyMessage::Raw(r) => RawFrame::encode_raw(from, sequence, r),
        }
    }

    /// The message read field by field (a typed one is encoded first).
    pub fn to_raw(&self) -> RawMessage {
        match self {
            AnyMessage::Raw(r) => r.clone(),
            AnyMessage::Typed(_) => self
                .encode(Addr::default(), 0)
                .raw_message()
                .expect("a typed message is in the dialect"),
        }
    }
}

impl From<MavMessage> for AnyMessage {
    fn from(m: MavMessage) -> Self {
        AnyMessage::Typed(m)
    }
}

impl From<RawMessage> for AnyMessage {
    fn from(m: RawMessage) -> Self {
        AnyMessage::Raw(m)
    }
}

impl PartialEq<MavMessage> for AnyMessage {
    fn eq(&self, other: &MavMessage) -> bool {
        self.typed() == Some(other)
    }
}

/// A message a sans-IO service wants sent: to everyone (`to: None`:
/// telemetry, STATUSTEXT) or as an answer on the link it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    pub msg: AnyMessage,
    pub to: Option<Origin>,
}

impl Outgoing {
    pub fn broadcast(msg: impl Into<AnyMessage>) -> Self {
        Self {
            msg: msg.into(),
            to: None,
        }
    }

    pub fn reply(msg: impl Into<AnyMessage>, to: Origin) -> Self {
        Self {
            msg: msg.into(),
            to: Some(to),
        }
    }
}
