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
//! Its shape is quinn's: what the endpoint knows and decides (peers and
//! their ageing, queues, sequence numbers and versions, signing, routes,
//! counters) is a sans-IO state (`state.rs`) with the time as an argument,
//! and tokio tasks, a file per transport (`udp.rs`, `tcp.rs`, `serial.rs`;
//! `stream.rs` for TCP and serial alike), only move bytes between the
//! sockets and it. The [`Endpoint`] holds the state and drives it: the
//! owner calls `send` and `try_recv` from its own loop, without locks, and
//! the endpoint hands the state what the tasks read, reads the clocks,
//! sends what the state has for UDP and writes the tlog. A stream link's
//! writer empties that link's queue in the state on its own. Dropping the
//! endpoint stops its tasks and closes its sockets.
//!
//! UDP moves in batches ([`crate::udp_batch`]): a receive task reads what
//! its socket holds, many datagrams per system call, and passes them to
//! the endpoint as one event; sends go out at once, unless the owner holds
//! them ([`Endpoint::hold_sends`]) while it routes a burst: then each
//! socket's datagrams leave a batch per call at [`Endpoint::flush_sends`],
//! when a batch is full, or before the endpoint waits.

mod config;
mod serial;
mod state;
mod stream;
mod tcp;
mod udp;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::{mpsc, oneshot, Notify};
use tokio::task::JoinHandle;

pub use config::{EndpointConfig, LinkError, PeerAddr, SerialConfig, Transport};

use crate::dialect::MavMessage;
use crate::frame::RawFrame;
use crate::signing::{self, Signing};
use crate::stats::LinkCounts;
use crate::tlog::{TlogWriter, Written};
use crate::udp_batch;
use crate::{Addr, AnyMessage, LinkId};
use state::{SharedQueue, Source, State};
use udp::Datagrams;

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

/// What the tasks tell the endpoint.
enum Event {
    /// The datagrams one UDP read brought, with their senders.
    Datagrams {
        transport: usize,
        at: Instant,
        datagrams: Datagrams,
    },
    /// A stream link connected; its task waits for its id and queue.
    StreamOpened {
        transport: usize,
        addr: PeerAddr,
        reply: oneshot::Sender<(LinkId, SharedQueue)>,
    },
    /// What one read of a stream link brought.
    StreamBytes {
        link: LinkId,
        at: Instant,
        bytes: Vec<u8>,
    },
    StreamClosed {
        link: LinkId,
        at: Instant,
    },
}

/// SETUP_SIGNING's message id.
const SETUP_SIGNING_ID: u32 = 256;

/// Events waiting for the endpoint's owner: a stream read each, a UDP read
/// (up to [`udp::UDP_RECV_BATCH`] datagrams) each. Behind a full queue the
/// tasks wait and the kernel's buffers fill.
const EVENT_QUEUE: usize = 256;

/// See the module documentation.
pub struct Endpoint {
    state: State,
    transports: Vec<Transport>,
    events: mpsc::Receiver<Event>,
    /// The sending handle of each UDP transport, by transport index.
    udp: Vec<Option<std::net::UdpSocket>>,
    /// A UDP batch on its way out (the buffer is reused).
    batch: Vec<(SocketAddr, RawFrame)>,
    tlog: Option<TlogWriter>,
    tlog_seq: u8,
    local_udp: Vec<SocketAddr>,
    local_tcp: Vec<SocketAddr>,
    tasks: Vec<JoinHandle<()>>,
    /// UDP datagrams wait in the state until [`Endpoint::flush_sends`].
    holding: bool,
    /// While holding: the time the burst is routed at.
    held_at: Option<Instant>,
    /// The rest of the last UDP read taken from `events`: its transport,
    /// its time and its datagrams.
    inbox: Option<(usize, Instant, Datagrams)>,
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

/// The signing clock, read only while signing is on (it is the wall
/// clock, UTC).
fn signing_clock(state: &State) -> u64 {
    if state.signing().is_some() {
        signing::wall_clock_timestamp()
    } else {
        0
    }
}

/// What every task needs.
#[derive(Clone)]
struct TaskContext {
    transport: usize,
    events: mpsc::Sender<Event>,
    wake: Option<Arc<Notify>>,
}

impl TaskContext {
    /// Hands the endpoint `event`; false once the endpoint is gone.
    async fn send(&self, event: Event) -> bool {
        let ok = self.events.send(event).await.is_ok();
        if let Some(w) = &self.wake {
            w.notify_one();
        }
        ok
    }
}

impl Endpoint {
    /// Binds every configured socket and starts the tasks on the current
    /// tokio runtime.
    pub async fn open(config: EndpointConfig) -> Result<Self, LinkError> {
        tokio::runtime::Handle::try_current().map_err(|_| LinkError::NoRuntime)?;
        let state = State::new(&config);
        let (events_tx, events) = mpsc::channel(EVENT_QUEUE);
        let mut tasks = Vec::new();
        let mut udp = Vec::new();
        let mut local_udp = Vec::new();
        let mut local_tcp = Vec::new();
        for (index, transport) in config.transports.iter().enumerate() {
            let cx = TaskContext {
                transport: index,
                events: events_tx.clone(),
                wake: config.wake.clone(),
            };
            let mut socket = None;
            match transport {
                Transport::Udp { bind, .. } => {
                    let (sending, local, task) = udp::open(*bind, cx)?;
                    socket = Some(sending);
                    local_udp.extend(local);
                    tasks.push(task);
                }
                Transport::TcpIn { listen } => {
                    let (local, task) = tcp::listen(*listen, cx).await?;
                    local_tcp.extend(local);
                    tasks.push(task);
                }
                Transport::TcpOut { connect } => tasks.push(tcp::connect(*connect, cx)),
                Transport::Serial(port) => tasks.push(serial::open(port.clone(), cx)),
            }
            udp.push(socket);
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
        Ok(Self {
            state,
            transports: config.transports,
            events,
            udp,
            batch: Vec::with_capacity(udp_batch::MAX_BATCH),
            tlog,
            tlog_seq: 0,
            local_udp,
            local_tcp,
            tasks,
            holding: false,
            held_at: None,
            inbox: None,
        })
    }

    /// Turns signing on with `signing`'s key and timestamp, or off (`None`,
    /// or the all-zero key). From now on what we send is signed, and links
    /// that are not trusted take only frames signed with this key.
    pub fn set_signing(&mut self, signing: Option<Signing>) {
        self.state.set_signing(signing);
    }

    /// The signing state, when signing is on (its timestamp is what to store).
    pub fn signing(&self) -> Option<&Signing> {
        self.state.signing()
    }

    /// True when transport `index` is trusted ([`EndpointConfig::trusted`]).
    pub fn is_trusted(&self, index: usize) -> bool {
        self.state.is_trusted(index)
    }

    /// Our system and component id.
    pub fn me(&self) -> Addr {
        self.state.me()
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
        self.state
            .counts()
            .iter()
            .fold(LinkCounts::default(), |acc, c| acc + *c)
    }

    /// The counters of each transport, in transport order.
    pub fn transport_counts(&self) -> Vec<LinkCounts> {
        self.state.counts().to_vec()
    }

    /// Counts a frame that arrived whole but that its user could not decode.
    pub fn count_undecodable(&mut self, transport: usize) {
        self.state.count_undecodable(transport);
    }

    /// True while a client is attached: a TCP connection is up, or a UDP
    /// peer (configured or not) has sent us a valid frame lately.
    pub fn has_clients(&self) -> bool {
        self.state.has_clients(Instant::now())
    }

    /// The links we send to: UDP destinations, UDP peers heard lately, and
    /// connected streams.
    pub fn links(&self) -> Vec<(LinkId, PeerAddr)> {
        self.state.links(Instant::now())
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
        if self
            .state
            .poll_timeout()
            .is_some_and(|at| at <= Instant::now())
        {
            self.state
                .handle_timeout(Instant::now(), signing_clock(&self.state));
        }
        loop {
            if let Some(e) = self.poll_state() {
                return Some(e);
            }
            let event = self.events.try_recv().ok()?;
            self.take(event);
        }
    }

    /// Waits for the next frame or link change. Held sends go out first.
    pub async fn event(&mut self) -> Option<LinkEvent> {
        self.flush_sends();
        loop {
            if let Some(e) = self.poll_state() {
                return Some(e);
            }
            let event = match self.state.poll_timeout() {
                None => self.events.recv().await?,
                Some(at) => tokio::select! {
                    event = self.events.recv() => event?,
                    () = tokio::time::sleep_until(at.into()) => {
                        self.state
                            .handle_timeout(Instant::now(), signing_clock(&self.state));
                        continue;
                    }
                },
            };
            self.take(event);
        }
    }

    /// The state's next event, its frame logged; else the next datagram of
    /// the UDP read at hand handed to the state, until one makes an event
    /// or none is left.
    fn poll_state(&mut self) -> Option<LinkEvent> {
        loop {
            if let Some(e) = self.state.poll_event() {
                if let LinkEvent::Frame(inbound) = &e {
                    // SETUP_SIGNING carries the secret key in clear: it
                    // stays out of the tlog, which others may read.
                    if inbound.frame.message_id() != SETUP_SIGNING_ID {
                        self.log(&inbound.frame);
                    }
                }
                return Some(e);
            }
            let utc = signing_clock(&self.state);
            let (transport, at, datagrams) = self.inbox.as_mut()?;
            match datagrams.next() {
                Some((addr, bytes)) => {
                    let from = Source::Udp {
                        transport: *transport,
                        addr,
                    };
                    self.state.handle(*at, utc, from, bytes);
                }
                None => self.inbox = None,
            }
        }
    }

    /// Hands the state what a task tells.
    fn take(&mut self, event: Event) {
        let utc = signing_clock(&self.state);
        match event {
            Event::Datagrams {
                transport,
                at,
                datagrams,
            } => self.inbox = Some((transport, at, datagrams)),
            Event::StreamOpened {
                transport,
                addr,
                reply,
            } => {
                let (link, queue) = self.state.stream_opened(transport, addr);
                if reply.send((link, queue)).is_err() {
                    self.state.stream_closed(Instant::now(), utc, link);
                }
            }
            Event::StreamBytes { link, at, bytes } => {
                self.state.handle(at, utc, Source::Stream(link), &bytes)
            }
            Event::StreamClosed { link, at } => self.state.stream_closed(at, utc, link),
        }
    }

    /// Sends `msg` from us to every link.
    pub fn send(&mut self, msg: &MavMessage) {
        let frame = RawFrame::encode(self.me(), 0, msg);
        self.send_own(&frame, |_| true);
    }

    /// Sends `msg` (typed or raw) from us to every link.
    pub fn send_any(&mut self, msg: &AnyMessage) {
        let frame = msg.encode(self.me(), 0);
        self.send_own(&frame, |_| true);
    }

    /// Sends `msg` from us on one link only (an answer to what came in on it).
    pub fn send_to(&mut self, link: LinkId, msg: &AnyMessage) {
        let frame = msg.encode(self.me(), 0);
        self.send_own(&frame, |l| l == link);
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
        self.state.route(Instant::now(), target)
    }

    /// Sends a frame this program built under another address of its own
    /// (a coordinator's vehicle inside a router) to every link for which
    /// `to` is true, as its own frames go: sequenced per link and, with a
    /// signing key, signed.
    pub fn send_own(&mut self, frame: &RawFrame, to: impl Fn(LinkId) -> bool) {
        let now = self.now();
        self.state
            .send_own(now, signing_clock(&self.state), frame, to);
        self.transmit();
        // Our own frames are logged once, with a sequence of their own.
        if self.tlog.is_some() {
            let mut frame = frame.clone();
            frame.set_sequence(self.tlog_seq);
            self.tlog_seq = self.tlog_seq.wrapping_add(1);
            self.log(&frame);
        }
    }

    /// Sends a frame exactly as received (sequence, CRC and signature kept)
    /// to every link for which `to` is true: a router's forwarding. (The
    /// tlog has the frame already, from its arrival.)
    pub fn forward(&mut self, frame: &RawFrame, to: impl Fn(LinkId) -> bool) {
        let now = self.now();
        self.state.forward(now, frame, to);
        self.transmit();
    }

    /// The time of a send: routing a burst, one reading of the clock
    /// serves it all.
    fn now(&self) -> Instant {
        self.held_at.unwrap_or_else(Instant::now)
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
        self.transmit();
    }

    /// Sends the UDP datagrams the state has: all of them, or while
    /// holding, the sockets' full batches.
    fn transmit(&mut self) {
        let min = if self.holding {
            udp_batch::MAX_BATCH
        } else {
            1
        };
        while let Some(t) = self.state.poll_transmit(min, &mut self.batch) {
            if let Some(socket) = self.udp.get(t).and_then(Option::as_ref) {
                udp_batch::send(socket, &self.batch, |_, result| self.state.sent(t, result));
            }
            self.batch.clear();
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
                tracing::warn!(me = ?self.state.me(), "tlog reached its size cap; logging stops");
            }
            Err(e) => {
                tracing::warn!(me = ?self.state.me(), "tlog write failed, log closed: {e}");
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
}

#[cfg(test)]
mod tests;
