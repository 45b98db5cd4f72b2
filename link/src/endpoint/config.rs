//! What an endpoint opens: its transports and their bounds.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::Notify;

use crate::frame::UnknownIds;
use crate::signing::Signing;
use crate::Addr;

/// Where a link's peer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PeerAddr {
    Udp(SocketAddr),
    Tcp(SocketAddr),
    /// Index of the transport in [`EndpointConfig::transports`].
    Serial(usize),
}

impl fmt::Display for PeerAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PeerAddr::Udp(a) => write!(f, "udp {a}"),
            PeerAddr::Tcp(a) => write!(f, "tcp {a}"),
            PeerAddr::Serial(i) => write!(f, "serial #{i}"),
        }
    }
}

/// A serial port (a telemetry radio).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialConfig {
    pub path: String,
    pub baud: u32,
}

/// One transport of an endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transport {
    /// A UDP socket bound at `bind` (port 0: any free port). It sends to
    /// every address of `destinations` whether or not it ever answers, and
    /// takes every other sender as a link of its own while it speaks
    /// (answers go to its source address). `udpin://` is a socket with no
    /// destinations; `udpout://` one on an ephemeral port with one.
    Udp {
        bind: SocketAddr,
        destinations: Vec<SocketAddr>,
    },
    /// A TCP server; every client is a link.
    TcpIn { listen: SocketAddr },
    /// A TCP client; it reconnects every second while the server is away.
    TcpOut { connect: SocketAddr },
    /// A serial port, reopened every second while it is missing.
    Serial(SerialConfig),
}

impl fmt::Display for Transport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Transport::Udp { bind, destinations } if destinations.is_empty() => {
                write!(f, "udpin://{bind}")
            }
            Transport::Udp { destinations, .. } => {
                let d: Vec<String> = destinations.iter().map(|d| d.to_string()).collect();
                write!(f, "udpout://{}", d.join(","))
            }
            Transport::TcpIn { listen } => write!(f, "tcpin://{listen}"),
            Transport::TcpOut { connect } => write!(f, "tcpout://{connect}"),
            Transport::Serial(s) => write!(f, "serial://{}:{}", s.path, s.baud),
        }
    }
}

/// What an endpoint opens.
#[derive(Debug, Clone)]
pub struct EndpointConfig {
    /// Our system and component id, written into every frame we build.
    pub me: Addr,
    pub transports: Vec<Transport>,
    /// Where to write every frame in and out (a new file); `None`: no log.
    pub tlog: Option<PathBuf>,
    /// The log stops (with a warning) at this many bytes.
    pub tlog_max_bytes: u64,
    /// A UDP peer that stays silent this long is forgotten.
    pub udp_peer_timeout: Duration,
    /// Learned UDP peers kept per socket (configured destinations aside).
    pub max_udp_peers: usize,
    /// Frames queued per TCP/serial link before further frames are dropped
    /// for it (a slow client must not stall the vehicle).
    pub stream_queue: usize,
    /// A partial frame on a stream is given up after this much silence.
    pub stream_idle: Duration,
    /// Keep frames of message ids the dialect lacks (a router) or count
    /// them as rejected (a vehicle).
    pub unknown_ids: UnknownIds,
    /// Notified whenever something arrives, so that a host serving many
    /// endpoints can wait for all of them at once.
    pub wake: Option<Arc<Notify>>,
    /// Signing from the start (a stored key); `None`: off until
    /// [`Endpoint::set_signing`](super::Endpoint::set_signing).
    pub signing: Option<Signing>,
    /// Indices into `transports` of the trusted ones: while signing is on,
    /// their links still take unsigned frames (ArduPilot's first serial
    /// port; `sitl run`'s TCP ports). Every other link takes only frames
    /// signed with the key.
    pub trusted: Vec<usize>,
}

impl EndpointConfig {
    /// No transports yet: push them onto `transports`.
    pub fn new(me: Addr) -> Self {
        Self {
            me,
            transports: Vec::new(),
            tlog: None,
            tlog_max_bytes: 512 << 20,
            udp_peer_timeout: Duration::from_secs(10),
            max_udp_peers: 32,
            stream_queue: 512,
            stream_idle: Duration::from_millis(100),
            unknown_ids: UnknownIds::Reject,
            wake: None,
            signing: None,
            trusted: Vec::new(),
        }
    }
}

/// A failure to open an endpoint. Failures after opening are counted and
/// logged, never fatal.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot bind UDP {addr}: {source}")]
    UdpBind { addr: SocketAddr, source: io::Error },
    #[error("cannot listen on TCP {addr}: {source}")]
    TcpListen { addr: SocketAddr, source: io::Error },
    #[error("cannot create tlog {path}: {source}")]
    Tlog { path: PathBuf, source: io::Error },
    #[error("endpoint must be opened inside a tokio runtime")]
    NoRuntime,
}
