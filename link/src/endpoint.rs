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

mod config;
mod serial;
mod state;
mod stream;
mod tcp;
mod udp;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::{mpsc, Notify};
use tokio::task::JoinHandle;

pub use config::{EndpointConfig, LinkError, PeerAddr, SerialConfig, Transport};

use crate::dialect::{MavMessage, MavlinkVersion};
use crate::frame::{FrameDecoder, RawFrame, UnknownIds};
use crate::signing::{self, Signing};
use crate::stats::{LinkCounts, LinkStats};
use crate::tlog::{TlogWriter, Written};
use crate::udp_batch;
use crate::{Addr, AnyMessage, LinkId};
use state::{lock, Heard, SharedQueue, UdpPeers};
use udp::{flush_outbox, UdpTransport};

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
        queue: SharedQueue,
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

/// Events waiting for the endpoint's owner: a stream frame each, a UDP read
/// (up to [`udp::UDP_RECV_BATCH`] datagrams' frames) each. Behind a full queue
/// the receive tasks wait and the kernel's buffers fill.
const EVENT_QUEUE: usize = 256;

#[derive(Debug)]
struct StreamLink {
    id: LinkId,
    transport: usize,
    addr: PeerAddr,
    queue: SharedQueue,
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
                    let (socket, local, task) = udp::open(*bind, cx)?;
                    local_udp.extend(local);
                    let mut peers = UdpPeers::new(config.udp_peer_timeout, config.max_udp_peers);
                    for &dest in destinations {
                        peers.add_configured(next_link.fetch_add(1, Ordering::Relaxed), dest);
                    }
                    udp.push(UdpTransport {
                        index,
                        socket,
                        peers,
                        outbox: Vec::with_capacity(udp_batch::MAX_BATCH),
                    });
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
        let udp = self
            .udp
            .iter()
            .flat_map(|u| u.peers.live(now).map(|p| (p.id, PeerAddr::Udp(p.addr))));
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
                queue,
            } => {
                tracing::info!(me = ?self.me, %addr, "link: peer connected");
                self.streams.push(StreamLink {
                    id,
                    transport,
                    addr,
                    queue,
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
            || self
                .udp
                .iter()
                .any(|u| u.peers.live(now).any(|p| p.id == link))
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
        for s in self.streams.iter_mut().filter(|s| to(s.id)) {
            let Some(mut out) = for_peer(frame, s.v1) else {
                continue;
            };
            if resequence {
                out.set_sequence(s.seq);
                s.seq = s.seq.wrapping_add(1);
            }
            if let Some(sg) = signing.as_deref_mut() {
                sg.sign(&mut out, stream_link_id(s.id, heartbeat), sign_now);
            }
            let len = out.bytes().len();
            if lock(&s.queue).push(out, heartbeat) {
                self.stats[s.transport].frame_out(len);
            } else {
                self.stats[s.transport].send_dropped();
            }
        }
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

#[cfg(test)]
mod tests;
