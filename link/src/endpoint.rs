//! One MAVLink endpoint serving many links at once over UDP, TCP and serial.
//!
//! An [`Endpoint`] owns a list of [`Transport`]s. Each peer it talks to is a
//! link of its own with a [`LinkId`], its own sequence counter and its own
//! MAVLink version: a UDP destination (a GCS on 14550), every UDP sender
//! heard from lately (its reply address, forgotten after
//! [`EndpointConfig::udp_peer_timeout`] of silence), every TCP client or
//! server connection, every serial port. Everything received arrives in
//! order through [`Endpoint::try_recv`] / [`Endpoint::recv`], tagged with
//! its link, so that an answer goes back on the link that asked.
//!
//! Bounds, so that a flood or a forged crowd of senders cannot take the
//! endpoint over: learned UDP peers are capped per socket
//! ([`EndpointConfig::max_udp_peers`]; when full, a newcomer replaces the
//! peer silent longest if that one has been quiet for two seconds, and is
//! refused otherwise); each stream link has a bounded queue, and a full
//! queue drops frames for that link only, never a HEARTBEAT, which travels
//! in a small queue of its own ahead of the rest.
//!
//! A peer whose last frame was MAVLink 1 is answered in MAVLink 1 (messages
//! with ids past 255, which MAVLink 1 cannot carry, are not sent to it), as
//! ArduPilot does; everyone else gets MAVLink 2.
//!
//! The receive work runs in tokio tasks (one per socket or client); the owner
//! of the endpoint calls `send` and `try_recv` from its own loop, without
//! locks. Dropping the endpoint stops its tasks and closes its sockets.
//!
//! UDP moves in batches ([`crate::udp_batch`]): a receive task reads what
//! its socket holds, many datagrams per system call, and passes their
//! frames to the endpoint as one event (counted once); sends go out at once,
//! unless the owner holds them ([`Endpoint::hold_sends`]) while it routes a
//! burst: then each socket's datagrams leave a batch per call at
//! [`Endpoint::flush_sends`], when a batch is full, or before the endpoint
//! waits.

use std::collections::HashMap;
use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, BufWriter, Interest};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, Notify};
use tokio::task::{JoinHandle, JoinSet};

use crate::dialect::{MavMessage, MavlinkVersion};
use crate::frame::{FrameDecoder, RawFrame, UnknownIds};
use crate::signing::{self, Signing};
use crate::stats::{LinkCounts, LinkStats};
use crate::tlog::{TlogWriter, Written};
use crate::udp_batch;
use crate::{Addr, AnyMessage, LinkId};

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
    /// [`Endpoint::set_signing`].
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

/// A frame received on a link.
#[derive(Debug, Clone)]
pub struct Inbound {
    pub link: LinkId,
    pub from: PeerAddr,
    /// Index of the transport in [`EndpointConfig::transports`].
    pub transport: usize,
    /// The transport is trusted ([`EndpointConfig::trusted`]): a
    /// SETUP_SIGNING may be taken from it.
    pub trusted: bool,
    pub frame: RawFrame,
}

/// What happened on an endpoint.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum LinkEvent {
    Frame(Inbound),
    /// A stream link connected (a TCP client, a TCP server we reached, a
    /// serial port that opened). UDP peers need no announcement: their
    /// first frame is their arrival.
    Up {
        link: LinkId,
        addr: PeerAddr,
    },
    /// A stream link closed.
    Down {
        link: LinkId,
        addr: PeerAddr,
    },
}

/// What the receive tasks tell the endpoint. Frames are by far the most
/// common event: a stream's travel unboxed (no allocation per frame), a UDP
/// socket's a batch at a time (one allocation per system call's worth).
#[allow(clippy::large_enum_variant)]
enum Event {
    /// The frames of the datagrams one UDP read brought, each with its
    /// sender.
    UdpFrames {
        transport: usize,
        at: Instant,
        frames: Vec<(SocketAddr, RawFrame)>,
    },
    Frame {
        from: Source,
        frame: RawFrame,
        /// When its datagram or read arrived (one clock reading a batch).
        at: Instant,
    },
    StreamOpened {
        id: LinkId,
        transport: usize,
        addr: PeerAddr,
        queues: Queues,
    },
    StreamClosed {
        id: LinkId,
    },
}

/// The origin of a frame as the receive task knows it: UDP peers get their
/// link id from the endpoint on first contact, stream links have one already.
#[derive(Debug, Clone, Copy)]
enum Source {
    Udp { transport: usize, addr: SocketAddr },
    Stream(LinkId),
}

/// SETUP_SIGNING's message id.
const SETUP_SIGNING_ID: u32 = 256;

/// How long a learned UDP peer must have been silent before a newcomer may
/// take its place in a full table.
const UDP_EVICT_SILENCE: Duration = Duration::from_secs(2);

#[derive(Debug)]
struct UdpPeer {
    id: LinkId,
    addr: SocketAddr,
    configured: bool,
    last_heard: Option<Instant>,
    seq: u8,
    v1: bool,
}

/// The UDP peers of one socket: configured destinations (kept forever) and
/// reply addresses learned from received frames (kept while they speak, at
/// most `max_learned`). Time is passed in, so expiry is tested without
/// waiting.
#[derive(Debug)]
struct UdpPeers {
    peers: Vec<UdpPeer>,
    timeout: Duration,
    max_learned: usize,
}

/// What became of a sender heard by a UDP socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Heard {
    Known(LinkId),
    New(LinkId),
    /// The table is full of peers that speak: this sender is not a link.
    Refused,
}

impl UdpPeers {
    fn new(timeout: Duration, max_learned: usize) -> Self {
        Self {
            peers: Vec::new(),
            timeout,
            max_learned,
        }
    }

    fn add_configured(&mut self, id: LinkId, addr: SocketAddr) {
        self.peers.push(UdpPeer {
            id,
            addr,
            configured: true,
            last_heard: None,
            seq: 0,
            v1: false,
        });
    }

    /// Records a valid frame from `addr`; `new_id` names a peer not seen before.
    fn heard(
        &mut self,
        addr: SocketAddr,
        now: Instant,
        v1: bool,
        new_id: impl FnOnce() -> LinkId,
    ) -> Heard {
        if let Some(p) = self.peers.iter_mut().find(|p| p.addr == addr) {
            p.last_heard = Some(now);
            p.v1 = v1;
            return Heard::Known(p.id);
        }
        self.expire(now);
        let learned = self.peers.iter().filter(|p| !p.configured).count();
        if learned >= self.max_learned {
            let quietest = self
                .peers
                .iter()
                .enumerate()
                .filter(|(_, p)| !p.configured)
                .min_by_key(|(_, p)| p.last_heard)
                .filter(|(_, p)| {
                    p.last_heard
                        .is_some_and(|t| now.saturating_duration_since(t) >= UDP_EVICT_SILENCE)
                })
                .map(|(i, _)| i);
            match quietest {
                Some(i) => {
                    self.peers.swap_remove(i);
                }
                None => return Heard::Refused,
            }
        }
        let id = new_id();
        self.peers.push(UdpPeer {
            id,
            addr,
            configured: false,
            last_heard: Some(now),
            seq: 0,
            v1,
        });
        Heard::New(id)
    }

    fn is_fresh(&self, p: &UdpPeer, now: Instant) -> bool {
        p.last_heard
            .is_some_and(|t| now.saturating_duration_since(t) < self.timeout)
    }

    /// True when some peer has spoken within the timeout.
    fn any_fresh(&self, now: Instant) -> bool {
        self.peers.iter().any(|p| self.is_fresh(p, now))
    }

    /// Forgets learned peers silent for longer than the timeout.
    fn expire(&mut self, now: Instant) {
        let timeout = self.timeout;
        self.peers.retain(|p| {
            p.configured
                || p.last_heard
                    .is_some_and(|t| now.saturating_duration_since(t) < timeout)
        });
    }
}

/// A UDP transport: the socket's sending handle, its peers, and the
/// datagrams waiting to go out in one batch.
struct UdpTransport {
    index: usize,
    socket: std::net::UdpSocket,
    peers: UdpPeers,
    outbox: Vec<(SocketAddr, RawFrame)>,
}

/// Sends what waits in a UDP transport's outbox, a batch per system call,
/// counting each datagram as the single sends would.
fn flush_outbox(
    socket: &std::net::UdpSocket,
    outbox: &mut Vec<(SocketAddr, RawFrame)>,
    stats: &LinkStats,
) {
    if outbox.is_empty() {
        return;
    }
    let (mut frames, mut bytes) = (0, 0);
    udp_batch::send(socket, outbox, |_, result| match result {
        Ok(n) => {
            frames += 1;
            bytes += n;
        }
        Err(e) if e.kind() == io::ErrorKind::WouldBlock => stats.send_dropped(),
        Err(_) => stats.send_error(),
    });
    stats.frames_out(frames, bytes);
    outbox.clear();
}

/// The two queues of a stream link: HEARTBEATs ahead of everything else.
#[derive(Debug, Clone)]
struct Queues {
    bulk: mpsc::Sender<RawFrame>,
    priority: mpsc::Sender<RawFrame>,
}

/// Room for HEARTBEATs queued ahead of a stream link's other frames.
const PRIORITY_QUEUE: usize = 16;

/// Kernel receive buffer asked for each UDP socket (a cap, not an
/// allocation: the kernel charges only the datagrams waiting). A router
/// forwarding 200 000 small datagrams a second fills 1 MiB in a few
/// milliseconds of being scheduled out; 4 MiB (Linux doubles it, as far as
/// `net.core.rmem_max` allows) rides out a busy machine's longer gaps.
const UDP_RECV_BUFFER: usize = 4 << 20;

/// Datagrams read per system call.
const UDP_RECV_BATCH: usize = 32;

/// Events waiting for the endpoint's owner: a stream frame each, a UDP read
/// (up to [`UDP_RECV_BATCH`] datagrams' frames) each. Behind a full queue
/// the receive tasks wait and the kernel's buffers fill.
const EVENT_QUEUE: usize = 256;

/// Kernel send buffer of a TCP link (Linux doubles it). The default grows
/// to megabytes, behind which a slow client would see our HEARTBEATs only
/// after minutes; with a small one the backlog waits in our own queue,
/// where HEARTBEATs overtake and the rest is dropped when it is full.
const TCP_SEND_BUFFER: usize = 32 * 1024;

fn tune_tcp(stream: &TcpStream) {
    let _ = stream.set_nodelay(true);
    let _ = socket2::SockRef::from(stream).set_send_buffer_size(TCP_SEND_BUFFER);
}

#[derive(Debug)]
struct StreamLink {
    id: LinkId,
    transport: usize,
    addr: PeerAddr,
    queues: Queues,
    seq: u8,
    v1: bool,
}

/// See the module documentation.
pub struct Endpoint {
    me: Addr,
    transports: Vec<Transport>,
    stats: Vec<Arc<LinkStats>>,
    events: mpsc::Receiver<Event>,
    next_link: Arc<AtomicU32>,
    udp: Vec<UdpTransport>,
    streams: Vec<StreamLink>,
    tlog: Option<TlogWriter>,
    tlog_seq: u8,
    /// The link each MAVLink sender was last heard on, for routed sends.
    routes: HashMap<Addr, LinkId>,
    local_udp: Vec<SocketAddr>,
    local_tcp: Vec<SocketAddr>,
    tasks: Vec<JoinHandle<()>>,
    signing: Option<Signing>,
    trusted: Vec<bool>,
    /// UDP datagrams wait in their outboxes until [`Endpoint::flush_sends`].
    holding: bool,
    /// While holding: the time the burst is routed at.
    held_at: Option<Instant>,
    /// The rest of the last UDP batch taken from `events`.
    inbox: std::vec::IntoIter<(SocketAddr, RawFrame)>,
    inbox_transport: usize,
    inbox_at: Instant,
}

impl Drop for Endpoint {
    fn drop(&mut self) {
        self.flush_sends();
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// Microseconds since the Unix epoch, for tlog records.
fn wall_clock_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// What every receive task needs.
#[derive(Clone)]
struct TaskContext {
    transport: usize,
    events: mpsc::Sender<Event>,
    stats: Arc<LinkStats>,
    next_link: Arc<AtomicU32>,
    queue: usize,
    idle: Duration,
    unknown_ids: UnknownIds,
    wake: Option<Arc<Notify>>,
}

impl TaskContext {
    async fn send(&self, event: Event) -> bool {
        let ok = self.events.send(event).await.is_ok();
        if let Some(w) = &self.wake {
            w.notify_one();
        }
        ok
    }

    fn decoder(&self) -> FrameDecoder {
        FrameDecoder::with_unknown_ids(self.unknown_ids)
    }
}

impl Endpoint {
    /// Binds every configured socket and starts the receive tasks on the
    /// current tokio runtime.
    pub async fn open(config: EndpointConfig) -> Result<Self, LinkError> {
        tokio::runtime::Handle::try_current().map_err(|_| LinkError::NoRuntime)?;
        let next_link = Arc::new(AtomicU32::new(1));
        let (events_tx, events) = mpsc::channel(EVENT_QUEUE);
        let mut tasks = Vec::new();
        let mut stats = Vec::new();
        let mut udp = Vec::new();
        let mut local_udp = Vec::new();
        let mut local_tcp = Vec::new();

        for (index, transport) in config.transports.iter().enumerate() {
            let cx = TaskContext {
                transport: index,
                events: events_tx.clone(),
                stats: Arc::new(LinkStats::default()),
                next_link: next_link.clone(),
                queue: config.stream_queue,
                idle: config.stream_idle,
                unknown_ids: config.unknown_ids,
                wake: config.wake.clone(),
            };
            stats.push(cx.stats.clone());
            match transport {
                Transport::Udp { bind, destinations } => {
                    let addr = *bind;
                    // Sending goes through a non-blocking std handle of the
                    // same socket: tokio's `try_send_to` answers WouldBlock
                    // until its reactor has seen the socket writable once,
                    // which would drop the first frames.
                    let bound = std::net::UdpSocket::bind(addr)
                        .and_then(|s| s.set_nonblocking(true).map(|()| s))
                        .map_err(|source| LinkError::UdpBind { addr, source })?;
                    // Room for a burst (a router under load, a fleet's
                    // telemetry arriving at once); the system may cap it.
                    let _ = socket2::SockRef::from(&bound).set_recv_buffer_size(UDP_RECV_BUFFER);
                    let sending = bound
                        .try_clone()
                        .map_err(|source| LinkError::UdpBind { addr, source })?;
                    // Batched reads go through a handle of their own too;
                    // the reactor watches the socket's readiness.
                    let reading = bound
                        .try_clone()
                        .map_err(|source| LinkError::UdpBind { addr, source })?;
                    let socket = UdpSocket::from_std(bound)
                        .map_err(|source| LinkError::UdpBind { addr, source })?;
                    if let Ok(a) = socket.local_addr() {
                        local_udp.push(a);
                    }
                    let mut peers = UdpPeers::new(config.udp_peer_timeout, config.max_udp_peers);
                    for &dest in destinations {
                        peers.add_configured(next_link.fetch_add(1, Ordering::Relaxed), dest);
                    }
                    udp.push(UdpTransport {
                        index,
                        socket: sending,
                        peers,
                        outbox: Vec::with_capacity(udp_batch::MAX_BATCH),
                    });
                    tasks.push(tokio::spawn(udp_receive(socket, reading, cx)));
                }
                Transport::TcpIn { listen } => {
                    let addr = *listen;
                    let listener = TcpListener::bind(addr)
                        .await
                        .map_err(|source| LinkError::TcpListen { addr, source })?;
                    if let Ok(a) = listener.local_addr() {
                        local_tcp.push(a);
                    }
                    tasks.push(tokio::spawn(tcp_accept(listener, cx)));
                }
                Transport::TcpOut { connect } => {
                    tasks.push(tokio::spawn(tcp_keep_connected(*connect, cx)));
                }
                Transport::Serial(port) => {
                    tasks.push(tokio::spawn(serial_keep_open(port.clone(), cx)));
                }
            }
        }

        let tlog = match &config.tlog {
            Some(path) => Some(TlogWriter::create(path, config.tlog_max_bytes).map_err(
                |source| LinkError::Tlog {
                    path: path.clone(),
                    source,
                },
            )?),
            None => None,
        };

        let trusted = (0..config.transports.len())
            .map(|i| config.trusted.contains(&i))
            .collect();
        Ok(Self {
            me: config.me,
            transports: config.transports,
            stats,
            events,
            next_link,
            udp,
            streams: Vec::new(),
            tlog,
            tlog_seq: 0,
            routes: HashMap::new(),
            local_udp,
            local_tcp,
            tasks,
            signing: config.signing.filter(|s| !s.key().is_zero()),
            trusted,
            holding: false,
            held_at: None,
            inbox: Vec::new().into_iter(),
            inbox_transport: 0,
            inbox_at: Instant::now(),
        })
    }

    /// Turns signing on with `signing`'s key and timestamp, or off (`None`,
    /// or the all-zero key). From now on what we send is signed, and links
    /// that are not trusted take only frames signed with this key.
    pub fn set_signing(&mut self, signing: Option<Signing>) {
        self.signing = signing.filter(|s| !s.key().is_zero());
    }

    /// The signing state, when signing is on (its timestamp is what to store).
    pub fn signing(&self) -> Option<&Signing> {
        self.signing.as_ref()
    }

    /// True when transport `index` is trusted ([`EndpointConfig::trusted`]).
    pub fn is_trusted(&self, index: usize) -> bool {
        self.trusted.get(index).copied().unwrap_or(false)
    }

    /// Our system and component id.
    pub fn me(&self) -> Addr {
        self.me
    }

    /// The bound UDP addresses, in transport order (useful with port 0).
    pub fn local_udp_addrs(&self) -> &[SocketAddr] {
        &self.local_udp
    }

    /// The first bound UDP address.
    pub fn local_udp_addr(&self) -> Option<SocketAddr> {
        self.local_udp.first().copied()
    }

    /// The first TCP server address (useful when the configured port was 0).
    pub fn local_tcp_addr(&self) -> Option<SocketAddr> {
        self.local_tcp.first().copied()
    }

    /// The transports, in the order of their counters.
    pub fn transports(&self) -> &[Transport] {
        &self.transports
    }

    /// The counters of every transport together.
    pub fn counts(&self) -> LinkCounts {
        self.stats
            .iter()
            .fold(LinkCounts::default(), |acc, s| acc + s.snapshot())
    }

    /// The counters of each transport, in transport order.
    pub fn transport_counts(&self) -> Vec<LinkCounts> {
        self.stats.iter().map(|s| s.snapshot()).collect()
    }

    /// Counts a frame that arrived whole but that its user could not decode.
    pub fn count_undecodable(&self, transport: usize) {
        if let Some(s) = self.stats.get(transport) {
            s.rejected(crate::frame::Reject::InvalidPayload);
        }
    }

    /// True while a client is attached: a TCP connection is up, or a UDP
    /// peer (configured or not) has sent us a valid frame lately.
    pub fn has_clients(&self) -> bool {
        let now = Instant::now();
        self.streams
            .iter()
            .any(|s| matches!(s.addr, PeerAddr::Tcp(_)))
            || self.udp.iter().any(|u| u.peers.any_fresh(now))
    }

    /// The links we send to: UDP destinations, UDP peers heard lately, and
    /// connected streams.
    pub fn links(&self) -> Vec<(LinkId, PeerAddr)> {
        let now = Instant::now();
        let udp = self.udp.iter().flat_map(|u| {
            u.peers
                .peers
                .iter()
                .filter(move |p| p.configured || u.peers.is_fresh(p, now))
                .map(|p| (p.id, PeerAddr::Udp(p.addr)))
        });
        udp.chain(self.streams.iter().map(|s| (s.id, s.addr)))
            .collect()
    }

    /// The next received frame, if one is waiting.
    pub fn try_recv(&mut self) -> Option<Inbound> {
        loop {
            if let LinkEvent::Frame(inbound) = self.try_event()? {
                return Some(inbound);
            }
        }
    }

    /// Waits for the next received frame. `None` only if every receive task
    /// has ended (no transport left). Held sends go out first.
    pub async fn recv(&mut self) -> Option<Inbound> {
        self.flush_sends();
        loop {
            if let LinkEvent::Frame(inbound) = self.event().await? {
                return Some(inbound);
            }
        }
    }

    /// The next frame or link change, if one is waiting.
    pub fn try_event(&mut self) -> Option<LinkEvent> {
        loop {
            if let Some(e) = self.next_in_inbox() {
                return Some(e);
            }
            let event = self.events.try_recv().ok()?;
            if let Some(e) = self.handle(event) {
                return Some(e);
            }
        }
    }

    /// Waits for the next frame or link change. Held sends go out first.
    pub async fn event(&mut self) -> Option<LinkEvent> {
        self.flush_sends();
        loop {
            if let Some(e) = self.next_in_inbox() {
                return Some(e);
            }
            let event = self.events.recv().await?;
            if let Some(e) = self.handle(event) {
                return Some(e);
            }
        }
    }

    /// The next frame of the UDP batch at hand that is taken.
    fn next_in_inbox(&mut self) -> Option<LinkEvent> {
        while let Some((addr, frame)) = self.inbox.next() {
            let from = Source::Udp {
                transport: self.inbox_transport,
                addr,
            };
            if let Some(e) = self.arrived(from, frame, self.inbox_at) {
                return Some(e);
            }
        }
        None
    }

    fn handle(&mut self, event: Event) -> Option<LinkEvent> {
        match event {
            Event::UdpFrames {
                transport,
                at,
                frames,
            } => {
                self.inbox = frames.into_iter();
                self.inbox_transport = transport;
                self.inbox_at = at;
                self.next_in_inbox()
            }
            Event::StreamOpened {
                id,
                transport,
                addr,
                queues,
            } => {
                tracing::info!(me = ?self.me, %addr, "link: peer connected");
                self.streams.push(StreamLink {
                    id,
                    transport,
                    addr,
                    queues,
                    seq: 0,
                    v1: false,
                });
                Some(LinkEvent::Up { link: id, addr })
            }
            Event::StreamClosed { id } => {
                let i = self.streams.iter().position(|s| s.id == id)?;
                let s = self.streams.swap_remove(i);
                tracing::info!(me = ?self.me, addr = %s.addr, "link: peer closed");
                self.routes.retain(|_, l| *l != id);
                Some(LinkEvent::Down {
                    link: id,
                    addr: s.addr,
                })
            }
            Event::Frame { from, frame, at } => self.arrived(from, frame, at),
        }
    }

    /// A frame that arrived: its link learned, its signature checked, its
    /// sender's route noted, logged; `None` when it is refused.
    fn arrived(&mut self, from: Source, frame: RawFrame, at: Instant) -> Option<LinkEvent> {
        let v1 = frame.version() == MavlinkVersion::V1;
        let (link, transport, from) = match from {
            Source::Udp { transport, addr } => {
                let link = self.touch_udp_peer(transport, addr, v1, at)?;
                (link, transport, PeerAddr::Udp(addr))
            }
            Source::Stream(id) => {
                let s = self.streams.iter_mut().find(|s| s.id == id)?;
                s.v1 = v1;
                (id, s.transport, s.addr)
            }
        };
        let trusted = self.is_trusted(transport);
        if let Some(signing) = &mut self.signing {
            let now = signing::wall_clock_timestamp();
            let checked = if trusted {
                // Trusted: taken either way; a valid signature
                // still counts for its stream.
                if frame.is_signed() {
                    let _ = signing.check(&frame, now);
                }
                Ok(())
            } else {
                signing.accept_untrusted(&frame, now)
            };
            if let Err(why) = checked {
                self.stats[transport].rejected(why.into());
                tracing::debug!(me = ?self.me, %from, "link: frame refused: {why}");
                return None;
            }
        }
        self.routes.insert(frame.sender(), link);
        // SETUP_SIGNING carries the secret key in clear: it stays
        // out of the tlog, which others may read.
        if frame.message_id() != SETUP_SIGNING_ID {
            self.log(&frame);
        }
        Some(LinkEvent::Frame(Inbound {
            link,
            from,
            transport,
            trusted,
            frame,
        }))
    }

    fn touch_udp_peer(
        &mut self,
        transport: usize,
        addr: SocketAddr,
        v1: bool,
        at: Instant,
    ) -> Option<LinkId> {
        let next = &self.next_link;
        let udp = self.udp.iter_mut().find(|u| u.index == transport)?;
        match udp
            .peers
            .heard(addr, at, v1, || next.fetch_add(1, Ordering::Relaxed))
        {
            Heard::Known(id) => Some(id),
            Heard::New(id) => {
                tracing::info!(me = ?self.me, %addr, "link: new UDP peer");
                Some(id)
            }
            Heard::Refused => {
                let stats = &self.stats[transport];
                if stats.peer_refused() {
                    tracing::warn!(
                        me = ?self.me,
                        %addr,
                        "link: UDP peer refused: {} peers speak on this socket already",
                        udp.peers.max_learned
                    );
                }
                None
            }
        }
    }

    /// Sends `msg` from us to every link.
    pub fn send(&mut self, msg: &MavMessage) {
        let frame = RawFrame::encode(self.me, 0, msg);
        self.dispatch(&frame, |_| true, true);
    }

    /// Sends `msg` (typed or raw) from us to every link.
    pub fn send_any(&mut self, msg: &AnyMessage) {
        let frame = msg.encode(self.me, 0);
        self.dispatch(&frame, |_| true, true);
    }

    /// Sends `msg` from us on one link only (an answer to what came in on it).
    pub fn send_to(&mut self, link: LinkId, msg: &AnyMessage) {
        let frame = msg.encode(self.me, 0);
        self.dispatch(&frame, |l| l == link, true);
    }

    /// Sends `msg` to the link `target` (a MAVLink system and component) was
    /// last heard on; component 0 means any component of that system. A
    /// target never heard, or whose link is gone, gets it on every link.
    pub fn send_routed(&mut self, target: Addr, msg: &AnyMessage) {
        match self.route(target) {
            Some(link) => self.send_to(link, msg),
            None => self.send_any(msg),
        }
    }

    /// The live link `target` was last heard on.
    pub fn route(&self, target: Addr) -> Option<LinkId> {
        let link = if target.component_id == 0 {
            self.routes
                .iter()
                .filter(|(s, _)| s.system_id == target.system_id)
                .map(|(_, l)| *l)
                .min()
        } else {
            self.routes.get(&target).copied()
        }?;
        self.is_live(link).then_some(link)
    }

    fn is_live(&self, link: LinkId) -> bool {
        let now = Instant::now();
        self.streams.iter().any(|s| s.id == link)
            || self.udp.iter().any(|u| {
                u.peers
                    .peers
                    .iter()
                    .any(|p| p.id == link && (p.configured || u.peers.is_fresh(p, now)))
            })
    }

    /// Sends a frame this program built under another address of its own
    /// (a coordinator's vehicle inside a router) to every link for which
    /// `to` is true, as its own frames go: sequenced per link and, with a
    /// signing key, signed.
    pub fn send_own(&mut self, frame: &RawFrame, to: impl Fn(LinkId) -> bool) {
        self.dispatch(frame, to, true);
    }

    /// Sends a frame exactly as received (sequence, CRC and signature kept)
    /// to every link for which `to` is true: a router's forwarding. (The
    /// tlog has the frame already, from its arrival.)
    pub fn forward(&mut self, frame: &RawFrame, to: impl Fn(LinkId) -> bool) {
        self.dispatch(frame, to, false);
    }

    /// Holds UDP datagrams from now on, to go out in batches (many per
    /// system call) at [`Endpoint::flush_sends`], or when a socket has a
    /// full batch, or before [`Endpoint::event`] / [`Endpoint::recv`]
    /// wait: a router holds its sends while it routes what one wake-up
    /// brought. Stream links are queued as ever.
    pub fn hold_sends(&mut self) {
        self.holding = true;
        self.held_at = Some(Instant::now());
    }

    /// Sends every held datagram and stops holding.
    pub fn flush_sends(&mut self) {
        self.holding = false;
        self.held_at = None;
        for u in &mut self.udp {
            flush_outbox(&u.socket, &mut u.outbox, &self.stats[u.index]);
        }
    }

    /// Appends a record to the tlog; a failure closes it, the cap stops it,
    /// each said once.
    fn log(&mut self, frame: &RawFrame) {
        let Some(log) = &mut self.tlog else {
            return;
        };
        match log.write(wall_clock_us(), frame) {
            Ok(Written::Yes | Written::Full) => {}
            Ok(Written::CapReached) => {
                tracing::warn!(me = ?self.me, "tlog reached its size cap; logging stops");
            }
            Err(e) => {
                tracing::warn!(me = ?self.me, "tlog write failed, log closed: {e}");
                self.tlog = None;
            }
        }
    }

    /// Writes buffered tlog records out (call it now and then; dropping the
    /// endpoint flushes too).
    pub fn flush(&mut self) {
        if let Some(log) = &mut self.tlog {
            if let Err(e) = log.flush() {
                tracing::warn!("tlog flush failed, log closed: {e}");
                self.tlog = None;
            }
        }
    }

    fn dispatch(&mut self, frame: &RawFrame, to: impl Fn(LinkId) -> bool, resequence: bool) {
        // Routing a burst, one reading of the clock serves it all.
        let now = self.held_at.unwrap_or_else(Instant::now);
        let heartbeat = frame.message_id() == 0;
        // Our own frames are signed per link (the signature covers the
        // sequence number and the link id); forwarded ones never.
        let mut signing = if resequence {
            self.signing.as_mut()
        } else {
            None
        };
        let sign_now = if signing.is_some() {
            signing::wall_clock_timestamp()
        } else {
            0
        };
        for u in &mut self.udp {
            u.peers.expire(now);
            let stats = &self.stats[u.index];
            for p in u.peers.peers.iter_mut().filter(|p| to(p.id)) {
                let Some(mut out) = for_peer(frame, p.v1) else {
                    continue;
                };
                if resequence {
                    out.set_sequence(p.seq);
                    p.seq = p.seq.wrapping_add(1);
                }
                if let Some(s) = signing.as_deref_mut() {
                    s.sign(&mut out, p.id as u8, sign_now);
                }
                u.outbox.push((p.addr, out));
                if u.outbox.len() >= udp_batch::MAX_BATCH {
                    flush_outbox(&u.socket, &mut u.outbox, stats);
                }
            }
            if !self.holding {
                flush_outbox(&u.socket, &mut u.outbox, stats);
            }
        }
        let stats = &self.stats;
        self.streams.retain_mut(|s| {
            if !to(s.id) {
                return true;
            }
            let Some(mut out) = for_peer(frame, s.v1) else {
                return true;
            };
            if resequence {
                out.set_sequence(s.seq);
                s.seq = s.seq.wrapping_add(1);
            }
            if let Some(sg) = signing.as_deref_mut() {
                sg.sign(&mut out, stream_link_id(s.id, heartbeat), sign_now);
            }
            let len = out.bytes().len();
            let queue = if heartbeat {
                &s.queues.priority
            } else {
                &s.queues.bulk
            };
            match queue.try_send(out) {
                Ok(()) => {
                    stats[s.transport].frame_out(len);
                    true
                }
                Err(mpsc::error::TrySendError::Full(_)) => {
                    stats[s.transport].send_dropped();
                    true
                }
                Err(mpsc::error::TrySendError::Closed(_)) => false,
            }
        });
        // A forwarded frame was logged when it arrived; our own frames are
        // logged once, with a sequence of their own.
        if resequence && self.tlog.is_some() {
            let mut frame = frame.clone();
            frame.set_sequence(self.tlog_seq);
            self.tlog_seq = self.tlog_seq.wrapping_add(1);
            self.log(&frame);
        }
    }
}

/// The link id a signed frame on stream link `link` carries. HEARTBEATs
/// overtake the other frames of a stream link in a queue of their own, so
/// they are a signing stream of their own (a receiver checks timestamps per
/// link id): otherwise a HEARTBEAT stamped later but written earlier would
/// make the frames queued before it look like replays.
fn stream_link_id(link: LinkId, heartbeat: bool) -> u8 {
    ((link as u8) << 1) | u8::from(heartbeat)
}

/// The frame as a peer gets it: MAVLink 1 for a MAVLink 1 peer (nothing
/// when MAVLink 1 cannot carry it).
fn for_peer(frame: &RawFrame, v1: bool) -> Option<RawFrame> {
    if v1 {
        frame.to_v1()
    } else {
        Some(frame.clone())
    }
}

/// Moves decoder output to the endpoint; false once the endpoint is gone.
async fn drain(decoder: &mut FrameDecoder, from: Source, at: Instant, cx: &TaskContext) -> bool {
    let skipped_before = decoder.skipped_bytes();
    while let Some(result) = decoder.next_frame() {
        match result {
            Ok(frame) => {
                cx.stats.frame_in(frame.version() == MavlinkVersion::V1);
                if !cx.send(Event::Frame { from, frame, at }).await {
                    return false;
                }
            }
            Err(rejected) => {
                cx.stats.rejected(rejected.reason);
                tracing::debug!(?rejected, ?from, "link: frame rejected");
            }
        }
    }
    cx.stats.noise(decoder.skipped_bytes() - skipped_before);
    true
}

/// One datagram is one unit: a frame never spans two datagrams. A wake-up
/// reads what the kernel holds, a batch of datagrams per system call (a
/// router under load then pays one reactor round and a few calls per
/// burst, not a call per datagram). `reading` is a handle of the same
/// socket as `socket`, whose readiness the reactor tracks.
async fn udp_receive(socket: UdpSocket, reading: std::net::UdpSocket, cx: TaskContext) {
    let mut batch = udp_batch::RecvBatch::new(UDP_RECV_BATCH);
    let mut decoder = cx.decoder();
    loop {
        let read = match socket.readable().await {
            Ok(()) => socket.try_io(Interest::READABLE, || udp_batch::recv(&reading, &mut batch)),
            Err(e) => Err(e),
        };
        match read {
            Ok(_) => {
                let at = Instant::now();
                let mut frames = Vec::with_capacity(batch.len());
                let (mut bytes_in, mut v1_in) = (0, 0);
                let skipped_before = decoder.skipped_bytes();
                for (bytes, addr) in batch.iter() {
                    bytes_in += bytes.len();
                    let Some(addr) = addr else { continue };
                    decoder.push(bytes);
                    decoder.finish();
                    while let Some(result) = decoder.next_frame() {
                        match result {
                            Ok(frame) => {
                                v1_in += u64::from(frame.version() == MavlinkVersion::V1);
                                frames.push((addr, frame));
                            }
                            Err(rejected) => {
                                cx.stats.rejected(rejected.reason);
                                tracing::debug!(?rejected, %addr, "link: frame rejected");
                            }
                        }
                    }
                }
                cx.stats.bytes_in(bytes_in);
                cx.stats.frames_in(frames.len() as u64, v1_in);
                cx.stats.noise(decoder.skipped_bytes() - skipped_before);
                if !frames.is_empty() {
                    let event = Event::UdpFrames {
                        transport: cx.transport,
                        at,
                        frames,
                    };
                    if !cx.send(event).await {
                        return;
                    }
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            // ICMP "port unreachable" from a destination nobody listens
            // on comes back as an error on some systems: not ours to
            // stop for.
            Err(e) => {
                tracing::trace!("link: UDP receive error: {e}");
                if !matches!(
                    e.kind(),
                    io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
                ) {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
        }
    }
}

/// Announces a new stream link; its queues' receiving ends come back.
async fn open_stream(
    cx: &TaskContext,
    addr: PeerAddr,
) -> Option<(LinkId, mpsc::Receiver<RawFrame>, mpsc::Receiver<RawFrame>)> {
    let id = cx.next_link.fetch_add(1, Ordering::Relaxed);
    let (bulk, bulk_rx) = mpsc::channel(cx.queue.max(1));
    let (priority, priority_rx) = mpsc::channel(PRIORITY_QUEUE);
    let opened = Event::StreamOpened {
        id,
        transport: cx.transport,
        addr,
        queues: Queues { bulk, priority },
    };
    cx.send(opened).await.then_some((id, bulk_rx, priority_rx))
}

async fn tcp_accept(listener: TcpListener, cx: TaskContext) {
    // Client tasks live in this set, so aborting this task ends them all.
    let mut clients = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, addr)) => {
                    tune_tcp(&stream);
                    let Some((id, bulk, priority)) = open_stream(&cx, PeerAddr::Tcp(addr)).await else {
                        return;
                    };
                    let (rd, wr) = stream.into_split();
                    clients.spawn(serve_stream(rd, wr, bulk, priority, id, cx.clone()));
                }
                Err(e) => {
                    // Out of file descriptors, mostly: wait and go on.
                    tracing::warn!("link: TCP accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            Some(_) = clients.join_next(), if !clients.is_empty() => {}
        }
    }
}

/// Connects to a TCP server and keeps reconnecting, every second, while it
/// is away.
async fn tcp_keep_connected(addr: SocketAddr, cx: TaskContext) {
    let mut warned = false;
    loop {
        match TcpStream::connect(addr).await {
            Ok(stream) => {
                warned = false;
                tune_tcp(&stream);
                let Some((id, bulk, priority)) = open_stream(&cx, PeerAddr::Tcp(addr)).await else {
                    return;
                };
                let (rd, wr) = stream.into_split();
                serve_stream(rd, wr, bulk, priority, id, cx.clone()).await;
                if cx.events.is_closed() {
                    return;
                }
            }
            Err(e) => {
                if !warned {
                    tracing::warn!(%addr, "link: cannot connect: {e}; retrying every second");
                    warned = true;
                }
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

/// Reads and writes one stream link until either side ends, then reports
/// it closed.
async fn serve_stream<R, W>(
    rd: R,
    wr: W,
    bulk: mpsc::Receiver<RawFrame>,
    priority: mpsc::Receiver<RawFrame>,
    id: LinkId,
    cx: TaskContext,
) where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    tokio::select! {
        _ = stream_reader(rd, id, &cx) => {}
        _ = stream_writer(wr, bulk, priority) => {}
    }
    let _ = cx.send(Event::StreamClosed { id }).await;
}

async fn stream_reader<R: AsyncRead + Unpin>(mut rd: R, id: LinkId, cx: &TaskContext) {
    let mut buf = vec![0u8; 4096];
    let mut decoder = cx.decoder();
    let from = Source::Stream(id);
    loop {
        let read = if decoder.pending_len() > 0 {
            match tokio::time::timeout(cx.idle, rd.read(&mut buf)).await {
                Ok(r) => r,
                Err(_) => {
                    // Silence with a partial frame pending: give it up.
                    decoder.finish();
                    if !drain(&mut decoder, from, Instant::now(), cx).await {
                        return;
                    }
                    continue;
                }
            }
        } else {
            rd.read(&mut buf).await
        };
        match read {
            Ok(0) | Err(_) => {
                decoder.finish();
                drain(&mut decoder, from, Instant::now(), cx).await;
                return;
            }
            Ok(n) => {
                cx.stats.bytes_in(n);
                decoder.push(&buf[..n]);
                if !drain(&mut decoder, from, Instant::now(), cx).await {
                    return;
                }
            }
        }
    }
}

/// Writes queued frames, HEARTBEATs first, batching whatever is queued into
/// one flush.
async fn stream_writer<W: AsyncWrite + Unpin>(
    wr: W,
    mut bulk: mpsc::Receiver<RawFrame>,
    mut priority: mpsc::Receiver<RawFrame>,
) {
    let mut out = BufWriter::new(wr);
    loop {
        let frame = tokio::select! {
            biased;
            f = priority.recv() => f,
            f = bulk.recv() => f,
        };
        let Some(frame) = frame else { return };
        if out.write_all(frame.bytes()).await.is_err() {
            return;
        }
        loop {
            let next = match priority.try_recv() {
                Ok(f) => f,
                Err(_) => match bulk.try_recv() {
                    Ok(f) => f,
                    Err(_) => break,
                },
            };
            if out.write_all(next.bytes()).await.is_err() {
                return;
            }
        }
        if out.flush().await.is_err() {
            return;
        }
    }
}

/// Keeps a serial port open: a radio that is unplugged is retried every
/// second, and its frames resume when it is back.
async fn serial_keep_open(port: SerialConfig, cx: TaskContext) {
    use tokio_serial::SerialPortBuilderExt;
    let mut warned = false;
    loop {
        match tokio_serial::new(&port.path, port.baud).open_native_async() {
            Ok(stream) => {
                warned = false;
                let Some((id, bulk, priority)) =
                    open_stream(&cx, PeerAddr::Serial(cx.transport)).await
                else {
                    return;
                };
                let (rd, wr) = tokio::io::split(stream);
                serve_stream(rd, wr, bulk, priority, id, cx.clone()).await;
                if cx.events.is_closed() {
                    return;
                }
                tracing::warn!(path = %port.path, "link: serial port closed; reopening");
            }
            Err(e) => {
                if !warned {
                    tracing::warn!(path = %port.path, "link: cannot open serial port: {e}; retrying");
                    warned = true;
                }
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

#[cfg(test)]
mod tests;
