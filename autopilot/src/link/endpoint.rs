//! One MAVLink endpoint serving many peers at once over UDP, TCP and serial.
//!
//! A vehicle has one [`Endpoint`]. Everything it sends goes to every live
//! peer: the configured UDP destinations (a GCS on 14550, MAVSDK on 14540),
//! every UDP peer heard from lately (its reply address, forgotten after
//! [`EndpointConfig::udp_peer_timeout`] of silence), every TCP client and
//! every serial port. Each peer is its own link with its own sequence
//! counter, so a client counts no false losses. Everything received arrives
//! in order through [`Endpoint::try_recv`] / [`Endpoint::recv`], tagged with
//! the peer it came from.
//!
//! The receive work runs in tokio tasks (one per socket or client, none per
//! vehicle beyond that); the owner of the endpoint calls `send` and
//! `try_recv` from its own loop, without locks. Dropping the endpoint stops
//! its tasks and closes its sockets.

use std::collections::HashMap;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::ardupilotmega::MavMessage;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, BufWriter};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tokio::task::{JoinHandle, JoinSet};

use super::frame::{Frame, FrameDecoder, RawFrame, Sender};
use super::stats::{LinkCounts, LinkStats};
use super::tlog::TlogWriter;

/// Identifies one peer of an endpoint for as long as the endpoint lives.
pub type PeerId = u32;

/// Where a peer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PeerAddr {
    Udp(SocketAddr),
    Tcp(SocketAddr),
    /// Index into [`EndpointConfig::serial`].
    Serial(usize),
}

/// A serial port (a telemetry radio).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialConfig {
    pub path: String,
    pub baud: u32,
}

/// What an endpoint opens.
#[derive(Debug, Clone)]
pub struct EndpointConfig {
    /// Our system and component id, written into every frame we build.
    pub sender: Sender,
    /// The UDP socket's local address (port 0: any free port); `None`: no UDP.
    pub udp_bind: Option<SocketAddr>,
    /// UDP destinations we send to whether or not they ever answer.
    pub udp_destinations: Vec<SocketAddr>,
    /// TCP server address; `None`: no TCP.
    pub tcp_listen: Option<SocketAddr>,
    pub serial: Vec<SerialConfig>,
    /// Where to write every frame in and out; `None`: no log.
    pub tlog: Option<PathBuf>,
    /// A UDP peer that stays silent this long is forgotten.
    pub udp_peer_timeout: Duration,
    /// Frames queued per TCP/serial peer before further frames are dropped
    /// for it (a slow client must not stall the vehicle).
    pub stream_queue: usize,
    /// A partial frame on a stream is given up after this much silence.
    pub stream_idle: Duration,
}

impl EndpointConfig {
    /// No transports yet: add them field by field.
    pub fn new(sender: Sender) -> Self {
        Self {
            sender,
            udp_bind: None,
            udp_destinations: Vec::new(),
            tcp_listen: None,
            serial: Vec::new(),
            tlog: None,
            udp_peer_timeout: Duration::from_secs(10),
            stream_queue: 512,
            stream_idle: Duration::from_millis(100),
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

/// A frame received from a peer.
#[derive(Debug, Clone)]
pub struct Inbound {
    pub peer: PeerId,
    pub from: PeerAddr,
    pub frame: Frame,
}

/// What the receive tasks tell the endpoint. Frames are by far the most
/// common event, so they travel unboxed (no allocation per frame).
#[allow(clippy::large_enum_variant)]
enum Event {
    Frame {
        from: Source,
        frame: Frame,
    },
    StreamOpened {
        id: PeerId,
        addr: PeerAddr,
        tx: mpsc::Sender<RawFrame>,
    },
    StreamClosed {
        id: PeerId,
    },
}

/// The origin of a frame as the receive task knows it: UDP peers get their
/// id from the endpoint on first contact, stream peers have one already.
#[derive(Debug, Clone, Copy)]
enum Source {
    Udp(SocketAddr),
    Stream(PeerId),
}

#[derive(Debug)]
struct UdpPeer {
    id: PeerId,
    addr: SocketAddr,
    configured: bool,
    last_heard: Option<Instant>,
    seq: u8,
}

/// The UDP peers of an endpoint: configured destinations (kept forever)
/// and reply addresses learned from received frames (kept while they speak).
/// Time is passed in, so expiry is tested without waiting.
#[derive(Debug)]
struct UdpPeers {
    peers: Vec<UdpPeer>,
    timeout: Duration,
}

impl UdpPeers {
    fn new(timeout: Duration) -> Self {
        Self {
            peers: Vec::new(),
            timeout,
        }
    }

    fn add_configured(&mut self, id: PeerId, addr: SocketAddr) {
        self.peers.push(UdpPeer {
            id,
            addr,
            configured: true,
            last_heard: None,
            seq: 0,
        });
    }

    /// Records a valid frame from `addr`; `new_id` names a peer not seen before.
    /// Returns the peer's id and whether it is new.
    fn heard(
        &mut self,
        addr: SocketAddr,
        now: Instant,
        new_id: impl FnOnce() -> PeerId,
    ) -> (PeerId, bool) {
        if let Some(p) = self.peers.iter_mut().find(|p| p.addr == addr) {
            p.last_heard = Some(now);
            return (p.id, false);
        }
        let id = new_id();
        self.peers.push(UdpPeer {
            id,
            addr,
            configured: false,
            last_heard: Some(now),
            seq: 0,
        });
        (id, true)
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

    /// The peers frames go to (call [`UdpPeers::expire`] first).
    fn iter_mut(&mut self) -> impl Iterator<Item = &mut UdpPeer> {
        self.peers.iter_mut()
    }

    fn iter(&self) -> impl Iterator<Item = &UdpPeer> {
        self.peers.iter()
    }
}

#[derive(Debug)]
struct StreamPeer {
    id: PeerId,
    addr: PeerAddr,
    tx: mpsc::Sender<RawFrame>,
    seq: u8,
}

/// See the module documentation.
pub struct Endpoint {
    sender: Sender,
    stats: Arc<LinkStats>,
    events: mpsc::Receiver<Event>,
    next_peer: Arc<AtomicU32>,
    /// The UDP socket's sending handle (the receive task owns the other).
    udp: Option<std::net::UdpSocket>,
    udp_peers: UdpPeers,
    streams: Vec<StreamPeer>,
    tlog: Option<TlogWriter>,
    tlog_seq: u8,
    /// The peer each MAVLink sender was last heard from, for replies.
    routes: HashMap<Sender, PeerId>,
    local_udp: Option<SocketAddr>,
    local_tcp: Option<SocketAddr>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for Endpoint {
    fn drop(&mut self) {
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

impl Endpoint {
    /// Binds every configured socket and starts the receive tasks on the
    /// current tokio runtime.
    pub async fn open(config: EndpointConfig) -> Result<Self, LinkError> {
        tokio::runtime::Handle::try_current().map_err(|_| LinkError::NoRuntime)?;
        let stats = Arc::new(LinkStats::default());
        let next_peer = Arc::new(AtomicU32::new(1));
        let (events_tx, events) = mpsc::channel(1024);
        let mut tasks = Vec::new();

        let mut udp = None;
        let mut local_udp = None;
        let mut udp_peers = UdpPeers::new(config.udp_peer_timeout);
        if let Some(addr) = config.udp_bind {
            // Sending goes through a non-blocking std handle of the same
            // socket: tokio's `try_send_to` answers WouldBlock until its
            // reactor has seen the socket writable once, which would drop
            // the first frames; the kernel's answer is the one that counts.
            let bound = std::net::UdpSocket::bind(addr)
                .and_then(|s| s.set_nonblocking(true).map(|()| s))
                .map_err(|source| LinkError::UdpBind { addr, source })?;
            let sending = bound
                .try_clone()
                .map_err(|source| LinkError::UdpBind { addr, source })?;
            let socket =
                UdpSocket::from_std(bound).map_err(|source| LinkError::UdpBind { addr, source })?;
            local_udp = socket.local_addr().ok();
            let socket = Arc::new(socket);
            tasks.push(tokio::spawn(udp_receive(
                socket.clone(),
                events_tx.clone(),
                stats.clone(),
            )));
            for &dest in &config.udp_destinations {
                udp_peers.add_configured(next_peer.fetch_add(1, Ordering::Relaxed), dest);
            }
            udp = Some(sending);
        }

        let mut local_tcp = None;
        if let Some(addr) = config.tcp_listen {
            let listener = TcpListener::bind(addr)
                .await
                .map_err(|source| LinkError::TcpListen { addr, source })?;
            local_tcp = listener.local_addr().ok();
            tasks.push(tokio::spawn(tcp_accept(
                listener,
                events_tx.clone(),
                stats.clone(),
                next_peer.clone(),
                config.stream_queue,
                config.stream_idle,
            )));
        }

        for (index, port) in config.serial.iter().enumerate() {
            tasks.push(tokio::spawn(serial_keep_open(
                index,
                port.clone(),
                events_tx.clone(),
                stats.clone(),
                next_peer.clone(),
                config.stream_queue,
                config.stream_idle,
            )));
        }

        let tlog = match &config.tlog {
            Some(path) => Some(TlogWriter::create(path).map_err(|source| LinkError::Tlog {
                path: path.clone(),
                source,
            })?),
            None => None,
        };

        Ok(Self {
            sender: config.sender,
            stats,
            events,
            next_peer,
            udp,
            udp_peers,
            streams: Vec::new(),
            tlog,
            tlog_seq: 0,
            routes: HashMap::new(),
            local_udp,
            local_tcp,
            tasks,
        })
    }

    /// Our system and component id.
    pub fn sender(&self) -> Sender {
        self.sender
    }

    /// The bound UDP address (useful when the configured port was 0).
    pub fn local_udp_addr(&self) -> Option<SocketAddr> {
        self.local_udp
    }

    /// The TCP server address (useful when the configured port was 0).
    pub fn local_tcp_addr(&self) -> Option<SocketAddr> {
        self.local_tcp
    }

    pub fn counts(&self) -> LinkCounts {
        self.stats.snapshot()
    }

    /// True while a client is attached: a TCP client is connected, or a UDP
    /// peer (configured or not) has sent us a valid frame lately.
    pub fn has_clients(&self) -> bool {
        self.streams
            .iter()
            .any(|s| matches!(s.addr, PeerAddr::Tcp(_)))
            || self.udp_peers.any_fresh(Instant::now())
    }

    /// The peers we send to: UDP destinations, UDP peers heard lately, and
    /// connected streams.
    pub fn peers(&self) -> Vec<(PeerId, PeerAddr)> {
        let now = Instant::now();
        let udp = self
            .udp_peers
            .iter()
            .filter(|p| p.configured || self.udp_peers.is_fresh(p, now))
            .map(|p| (p.id, PeerAddr::Udp(p.addr)));
        udp.chain(self.streams.iter().map(|s| (s.id, s.addr)))
            .collect()
    }

    /// The next received frame, if one is waiting.
    pub fn try_recv(&mut self) -> Option<Inbound> {
        loop {
            let event = self.events.try_recv().ok()?;
            if let Some(inbound) = self.handle(event) {
                return Some(inbound);
            }
        }
    }

    /// Waits for the next received frame. `None` only if every receive task
    /// has ended (no transport left).
    pub async fn recv(&mut self) -> Option<Inbound> {
        loop {
            let event = self.events.recv().await?;
            if let Some(inbound) = self.handle(event) {
                return Some(inbound);
            }
        }
    }

    fn handle(&mut self, event: Event) -> Option<Inbound> {
        match event {
            Event::StreamOpened { id, addr, tx } => {
                tracing::info!(sysid = self.sender.system_id, ?addr, "link: peer connected");
                self.streams.push(StreamPeer {
                    id,
                    addr,
                    tx,
                    seq: 0,
                });
                None
            }
            Event::StreamClosed { id } => {
                if let Some(i) = self.streams.iter().position(|s| s.id == id) {
                    let s = self.streams.swap_remove(i);
                    tracing::info!(sysid = self.sender.system_id, addr = ?s.addr, "link: peer closed");
                }
                None
            }
            Event::Frame { from, frame } => {
                let (peer, from) = match from {
                    Source::Udp(addr) => (self.touch_udp_peer(addr), PeerAddr::Udp(addr)),
                    Source::Stream(id) => {
                        let addr = self.streams.iter().find(|s| s.id == id)?.addr;
                        (id, addr)
                    }
                };
                self.routes.insert(frame.raw.sender(), peer);
                if let Some(log) = &mut self.tlog {
                    if let Err(e) = log.write(wall_clock_us(), &frame.raw) {
                        tracing::warn!("tlog write failed, log closed: {e}");
                        self.tlog = None;
                    }
                }
                Some(Inbound { peer, from, frame })
            }
        }
    }

    fn touch_udp_peer(&mut self, addr: SocketAddr) -> PeerId {
        let next = &self.next_peer;
        let (id, new) = self.udp_peers.heard(addr, Instant::now(), || {
            next.fetch_add(1, Ordering::Relaxed)
        });
        if new {
            tracing::info!(sysid = self.sender.system_id, %addr, "link: new UDP peer");
        }
        id
    }

    /// Sends `msg` from us to every peer.
    pub fn send(&mut self, msg: &MavMessage) {
        let frame = RawFrame::encode(self.sender, 0, msg);
        self.dispatch(frame, Target::All, true);
    }

    /// Sends `msg` from us to one peer only.
    pub fn send_to(&mut self, peer: PeerId, msg: &MavMessage) {
        let frame = RawFrame::encode(self.sender, 0, msg);
        self.dispatch(frame, Target::Only(peer), true);
    }

    /// Sends `msg` to where `target` (a MAVLink system and component) was
    /// last heard from; component 0 means any component of that system. A
    /// target never heard from, or whose peer is gone, gets it everywhere.
    pub fn send_to_sender(&mut self, target: Sender, msg: &MavMessage) {
        match self.route(target) {
            Some(peer) => self.send_to(peer, msg),
            None => self.send(msg),
        }
    }

    /// The live peer `target` was last heard from.
    pub fn route(&self, target: Sender) -> Option<PeerId> {
        let peer = if target.component_id == 0 {
            self.routes
                .iter()
                .find(|(s, _)| s.system_id == target.system_id)
                .map(|(_, p)| *p)
        } else {
            self.routes.get(&target).copied()
        }?;
        let now = Instant::now();
        let alive = self.streams.iter().any(|s| s.id == peer)
            || self
                .udp_peers
                .iter()
                .any(|p| p.id == peer && (p.configured || self.udp_peers.is_fresh(p, now)));
        alive.then_some(peer)
    }

    /// Sends a frame exactly as received (sequence, CRC and signature kept)
    /// to every peer except `except`: a router's forwarding.
    pub fn forward(&mut self, frame: &RawFrame, except: Option<PeerId>) {
        self.dispatch(frame.clone(), Target::AllBut(except), false);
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

    fn dispatch(&mut self, mut frame: RawFrame, target: Target, resequence: bool) {
        self.udp_peers.expire(Instant::now());
        if let Some(socket) = &self.udp {
            for p in self.udp_peers.iter_mut().filter(|p| target.includes(p.id)) {
                if resequence {
                    frame.set_sequence(p.seq);
                    p.seq = p.seq.wrapping_add(1);
                }
                match socket.send_to(frame.bytes(), p.addr) {
                    Ok(n) => self.stats.frame_out(n),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => self.stats.send_dropped(),
                    Err(_) => self.stats.send_error(),
                }
            }
        }
        let stats = &self.stats;
        self.streams.retain_mut(|s| {
            if !target.includes(s.id) {
                return true;
            }
            if resequence {
                frame.set_sequence(s.seq);
                s.seq = s.seq.wrapping_add(1);
            }
            match s.tx.try_send(frame.clone()) {
                Ok(()) => {
                    stats.frame_out(frame.bytes().len());
                    true
                }
                Err(mpsc::error::TrySendError::Full(_)) => {
                    stats.send_dropped();
                    true
                }
                Err(mpsc::error::TrySendError::Closed(_)) => false,
            }
        });
        if let Some(log) = &mut self.tlog {
            if resequence {
                frame.set_sequence(self.tlog_seq);
                self.tlog_seq = self.tlog_seq.wrapping_add(1);
            }
            if let Err(e) = log.write(wall_clock_us(), &frame) {
                tracing::warn!("tlog write failed, log closed: {e}");
                self.tlog = None;
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Target {
    All,
    Only(PeerId),
    AllBut(Option<PeerId>),
}

impl Target {
    fn includes(self, id: PeerId) -> bool {
        match self {
            Target::All => true,
            Target::Only(p) => p == id,
            Target::AllBut(p) => p != Some(id),
        }
    }
}

/// Moves decoder output to the endpoint; false once the endpoint is gone.
async fn drain(
    decoder: &mut FrameDecoder,
    from: Source,
    events: &mpsc::Sender<Event>,
    stats: &LinkStats,
) -> bool {
    let skipped_before = decoder.skipped_bytes();
    while let Some(result) = decoder.next_frame() {
        match result {
            Ok(frame) => {
                stats.frame_in();
                if events.send(Event::Frame { from, frame }).await.is_err() {
                    return false;
                }
            }
            Err(rejected) => {
                stats.rejected(rejected.reason);
                tracing::debug!(?rejected, ?from, "link: frame rejected");
            }
        }
    }
    stats.noise(decoder.skipped_bytes() - skipped_before);
    true
}

/// One datagram is one unit: a frame never spans two datagrams.
async fn udp_receive(socket: Arc<UdpSocket>, events: mpsc::Sender<Event>, stats: Arc<LinkStats>) {
    let mut buf = vec![0u8; 65536];
    let mut decoder = FrameDecoder::new();
    loop {
        match socket.recv_from(&mut buf).await {
            Ok((n, addr)) => {
                stats.bytes_in(n);
                decoder.push(&buf[..n]);
                decoder.finish();
                if !drain(&mut decoder, Source::Udp(addr), &events, &stats).await {
                    return;
                }
            }
            // ICMP "port unreachable" from a destination nobody listens on
            // comes back as an error on some systems: not ours to stop for.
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

async fn tcp_accept(
    listener: TcpListener,
    events: mpsc::Sender<Event>,
    stats: Arc<LinkStats>,
    next_peer: Arc<AtomicU32>,
    queue: usize,
    idle: Duration,
) {
    // Client tasks live in this set, so aborting this task ends them all.
    let mut clients = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, addr)) => {
                    let _ = stream.set_nodelay(true);
                    let id = next_peer.fetch_add(1, Ordering::Relaxed);
                    let (rd, wr) = stream.into_split();
                    let (tx, rx) = mpsc::channel(queue);
                    if events
                        .send(Event::StreamOpened { id, addr: PeerAddr::Tcp(addr), tx })
                        .await
                        .is_err()
                    {
                        return;
                    }
                    clients.spawn(serve_stream(rd, wr, rx, id, events.clone(), stats.clone(), idle));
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

/// Reads and writes one stream peer until either side ends, then reports
/// it closed.
async fn serve_stream<R, W>(
    rd: R,
    wr: W,
    rx: mpsc::Receiver<RawFrame>,
    id: PeerId,
    events: mpsc::Sender<Event>,
    stats: Arc<LinkStats>,
    idle: Duration,
) where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    tokio::select! {
        _ = stream_reader(rd, id, &events, &stats, idle) => {}
        _ = stream_writer(wr, rx) => {}
    }
    let _ = events.send(Event::StreamClosed { id }).await;
}

async fn stream_reader<R: AsyncRead + Unpin>(
    mut rd: R,
    id: PeerId,
    events: &mpsc::Sender<Event>,
    stats: &LinkStats,
    idle: Duration,
) {
    let mut buf = vec![0u8; 4096];
    let mut decoder = FrameDecoder::new();
    loop {
        let read = if decoder.pending_len() > 0 {
            match tokio::time::timeout(idle, rd.read(&mut buf)).await {
                Ok(r) => r,
                Err(_) => {
                    // Silence with a partial frame pending: give it up.
                    decoder.finish();
                    if !drain(&mut decoder, Source::Stream(id), events, stats).await {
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
                drain(&mut decoder, Source::Stream(id), events, stats).await;
                return;
            }
            Ok(n) => {
                stats.bytes_in(n);
                decoder.push(&buf[..n]);
                if !drain(&mut decoder, Source::Stream(id), events, stats).await {
                    return;
                }
            }
        }
    }
}

/// Writes queued frames, batching whatever is queued into one flush.
async fn stream_writer<W: AsyncWrite + Unpin>(wr: W, mut rx: mpsc::Receiver<RawFrame>) {
    let mut out = BufWriter::new(wr);
    while let Some(frame) = rx.recv().await {
        if out.write_all(frame.bytes()).await.is_err() {
            return;
        }
        while let Ok(frame) = rx.try_recv() {
            if out.write_all(frame.bytes()).await.is_err() {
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
async fn serial_keep_open(
    index: usize,
    port: SerialConfig,
    events: mpsc::Sender<Event>,
    stats: Arc<LinkStats>,
    next_peer: Arc<AtomicU32>,
    queue: usize,
    idle: Duration,
) {
    use tokio_serial::SerialPortBuilderExt;
    let mut warned = false;
    loop {
        match tokio_serial::new(&port.path, port.baud).open_native_async() {
            Ok(stream) => {
                warned = false;
                let id = next_peer.fetch_add(1, Ordering::Relaxed);
                let (tx, rx) = mpsc::channel(queue);
                if events
                    .send(Event::StreamOpened {
                        id,
                        addr: PeerAddr::Serial(index),
                        tx,
                    })
                    .await
                    .is_err()
                {
                    return;
                }
                let (rd, wr) = tokio::io::split(stream);
                serve_stream(rd, wr, rx, id, events.clone(), stats.clone(), idle).await;
                if events.is_closed() {
                    return;
                }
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
