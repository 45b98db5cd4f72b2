//! The sans-IO state of an endpoint: what it knows of its links and what
//! it decides about every frame, with no socket and no clock. The drivers
//! (a file per transport beside this one) move bytes between the sockets
//! and it, and read the clocks.
//!
//! In, each call with the time as an argument:
//! - [`State::handle`]: bytes a driver read (one UDP datagram, or what one
//!   read of a stream link brought): framed, counted, the signature
//!   checked, and only then the UDP sender learned as a link (a refused
//!   frame changes nothing of its link);
//! - [`State::stream_opened`], [`State::stream_closed`]: a stream link's
//!   life (a TCP connection, a serial port);
//! - [`State::handle_timeout`]: a stream's partial frame given up after
//!   [`EndpointConfig::stream_idle`] of silence ([`State::poll_timeout`]
//!   says when);
//! - [`State::send_own`], [`State::forward`]: what the owner sends, to the
//!   links it picks: its own frames sequenced per link, in the link's
//!   MAVLink version and signed; forwarded ones as they came.
//!
//! Out: [`State::poll_event`] (frames taken, links up and down, in the order
//! they happened), [`State::poll_transmit`] (a UDP socket's datagrams, a
//! batch at a time), and each stream link's [`StreamQueue`], which its
//! writer empties. Calls may come in any order; what one leaves to poll
//! waits until it is polled.
//!
//! Two clocks come in as values: `now`, monotonic (peer ageing, a stream's
//! silence), and `utc`, the signing timestamp of the wall clock
//! ([`crate::signing::timestamp_from_unix`]; only read while signing is on).

mod peers;
mod queue;

use std::collections::{HashMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use super::{EndpointConfig, Inbound, LinkEvent, PeerAddr, Transport};
use crate::dialect::MavlinkVersion;
use crate::frame::{FrameDecoder, RawFrame, Reject, UnknownIds};
use crate::signing::{Signing, SigningReject};
use crate::stats::LinkCounts;
use crate::udp_batch;
use crate::{Addr, LinkId};
use peers::{Heard, UdpPeers};
pub(crate) use queue::{lock, SharedQueue, StreamQueue};

/// Where bytes come from, as a driver knows it: a datagram's sender on a
/// UDP transport (which link that is, the state decides), or a stream
/// link the state opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Source {
    Udp { transport: usize, addr: SocketAddr },
    Stream(LinkId),
}

/// A UDP transport: its peers, its framing, and the datagrams waiting to
/// go out.
#[derive(Debug)]
struct UdpLinks {
    transport: usize,
    peers: UdpPeers,
    decoder: FrameDecoder,
    outbox: Vec<(SocketAddr, RawFrame)>,
}

#[derive(Debug)]
struct StreamLink {
    id: LinkId,
    transport: usize,
    addr: PeerAddr,
    framing: Framing,
    decoder: FrameDecoder,
    /// When bytes last came.
    last_read: Option<Instant>,
    queue: SharedQueue,
}

/// See the module documentation.
#[derive(Debug)]
pub(crate) struct State {
    me: Addr,
    counts: Vec<LinkCounts>,
    trusted: Vec<bool>,
    unknown_ids: UnknownIds,
    stream_queue: usize,
    stream_idle: Duration,
    next_link: LinkId,
    udp: Vec<UdpLinks>,
    streams: Vec<StreamLink>,
    /// The link each MAVLink sender was last heard on, for routed sends.
    routes: HashMap<Addr, LinkId>,
    signing: Option<Signing>,
    events: VecDeque<LinkEvent>,
}

impl State {
    /// The state of an endpoint with `config`'s transports, before any of
    /// them has heard anything: its UDP destinations are links already
    /// (numbered from 1, in order), the rest come as they connect.
    pub(crate) fn new(config: &EndpointConfig) -> Self {
        let mut next_link = 1;
        let mut udp = Vec::new();
        for (transport, t) in config.transports.iter().enumerate() {
            if let Transport::Udp { destinations, .. } = t {
                let mut peers = UdpPeers::new(config.udp_peer_timeout, config.max_udp_peers);
                for &dest in destinations {
                    peers.add_configured(next_link, dest);
                    next_link += 1;
                }
                udp.push(UdpLinks {
                    transport,
                    peers,
                    decoder: FrameDecoder::with_unknown_ids(config.unknown_ids),
                    outbox: Vec::with_capacity(udp_batch::MAX_BATCH),
                });
            }
        }
        let n = config.transports.len();
        Self {
            me: config.me,
            counts: vec![LinkCounts::default(); n],
            trusted: (0..n).map(|i| config.trusted.contains(&i)).collect(),
            unknown_ids: config.unknown_ids,
            stream_queue: config.stream_queue,
            stream_idle: config.stream_idle,
            next_link,
            udp,
            streams: Vec::new(),
            routes: HashMap::new(),
            signing: config.signing.clone().filter(|s| !s.key().is_zero()),
            events: VecDeque::new(),
        }
    }

    pub(crate) fn me(&self) -> Addr {
        self.me
    }

    /// Signing on with `signing`'s key and timestamp, or off (`None`, or the
    /// all-zero key).
    ///
    /// Turned on, the links that are not trusted are answered in MAVLink 2
    /// (MAVLink 1 cannot be signed), until a signed frame says otherwise.
    pub(crate) fn set_signing(&mut self, signing: Option<Signing>) {
        self.signing = signing.filter(|s| !s.key().is_zero());
        if self.signing.is_none() {
            return;
        }
        let trusted = &self.trusted;
        let untrusted = |t: usize| !trusted.get(t).copied().unwrap_or(false);
        for u in self.udp.iter_mut().filter(|u| untrusted(u.transport)) {
            for p in &mut u.peers.peers {
                p.framing.v1 = false;
            }
        }
        for s in self.streams.iter_mut().filter(|s| untrusted(s.transport)) {
            s.framing.v1 = false;
        }
    }

    pub(crate) fn signing(&self) -> Option<&Signing> {
        self.signing.as_ref()
    }

    pub(crate) fn is_trusted(&self, transport: usize) -> bool {
        self.trusted.get(transport).copied().unwrap_or(false)
    }

    /// The counters of each transport, in transport order.
    pub(crate) fn counts(&self) -> &[LinkCounts] {
        &self.counts
    }

    /// Counts a frame that arrived whole but that its user could not decode.
    pub(crate) fn count_undecodable(&mut self, transport: usize) {
        if let Some(c) = self.counts.get_mut(transport) {
            c.rejected[Reject::InvalidPayload.index()] += 1;
        }
    }

    /// Counts what became of one datagram sent on UDP transport `transport`.
    pub(crate) fn sent(&mut self, transport: usize, result: io::Result<usize>) {
        let Some(c) = self.counts.get_mut(transport) else {
            return;
        };
        match result {
            Ok(n) => {
                c.frames_out += 1;
                c.bytes_out += n as u64;
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => c.send_dropped += 1,
            Err(_) => c.send_errors += 1,
        }
    }

    /// Bytes read from `from` at `now`.
    pub(crate) fn handle(&mut self, now: Instant, utc: u64, from: Source, bytes: &[u8]) {
        match from {
            Source::Udp { transport, .. } => {
                let Some(i) = self.udp.iter().position(|u| u.transport == transport) else {
                    return;
                };
                self.counts[transport].bytes_in += bytes.len() as u64;
                // One datagram is one unit: a frame never spans two.
                let mut decoder = std::mem::take(&mut self.udp[i].decoder);
                decoder.push(bytes);
                decoder.finish();
                self.drain(now, utc, from, transport, &mut decoder);
                self.udp[i].decoder = decoder;
            }
            Source::Stream(link) => {
                let Some(i) = self.streams.iter().position(|s| s.id == link) else {
                    return;
                };
                let s = &mut self.streams[i];
                let transport = s.transport;
                s.last_read = Some(now);
                let mut decoder = std::mem::take(&mut s.decoder);
                self.counts[transport].bytes_in += bytes.len() as u64;
                decoder.push(bytes);
                self.drain(now, utc, from, transport, &mut decoder);
                self.streams[i].decoder = decoder;
            }
        }
    }

    /// When a stream's partial frame is due to be given up, if one waits.
    pub(crate) fn poll_timeout(&self) -> Option<Instant> {
        self.streams
            .iter()
            .filter(|s| s.decoder.pending_len() > 0)
            .filter_map(|s| s.last_read)
            .min()
            .map(|t| t + self.stream_idle)
    }

    /// Gives up the partial frames of streams silent for
    /// [`EndpointConfig::stream_idle`] at `now`, so that the frames behind
    /// a false start byte are not held back.
    pub(crate) fn handle_timeout(&mut self, now: Instant, utc: u64) {
        for i in 0..self.streams.len() {
            let s = &mut self.streams[i];
            let silent = s
                .last_read
                .is_some_and(|t| now.saturating_duration_since(t) >= self.stream_idle);
            if s.decoder.pending_len() == 0 || !silent {
                continue;
            }
            let (link, transport) = (s.id, s.transport);
            let mut decoder = std::mem::take(&mut s.decoder);
            decoder.finish();
            self.drain(now, utc, Source::Stream(link), transport, &mut decoder);
            self.streams[i].decoder = decoder;
        }
    }

    /// A stream link connected on `transport`: its id, and the queue its
    /// writer is to empty.
    pub(crate) fn stream_opened(
        &mut self,
        transport: usize,
        addr: PeerAddr,
    ) -> (LinkId, SharedQueue) {
        let id = self.next_link;
        self.next_link += 1;
        let queue = StreamQueue::shared(self.stream_queue);
        tracing::info!(me = ?self.me, %addr, "link: peer connected");
        self.streams.push(StreamLink {
            id,
            transport,
            addr,
            framing: Framing::default(),
            decoder: FrameDecoder::with_unknown_ids(self.unknown_ids),
            last_read: None,
            queue: queue.clone(),
        });
        self.events.push_back(LinkEvent::Up { link: id, addr });
        (id, queue)
    }

    /// Stream link `link` closed at `now`: a partial frame it left is given
    /// up, and it goes down after the frames it brought.
    pub(crate) fn stream_closed(&mut self, now: Instant, utc: u64, link: LinkId) {
        let Some(i) = self.streams.iter().position(|s| s.id == link) else {
            return;
        };
        let transport = self.streams[i].transport;
        let mut decoder = std::mem::take(&mut self.streams[i].decoder);
        decoder.finish();
        self.drain(now, utc, Source::Stream(link), transport, &mut decoder);
        let s = self.streams.swap_remove(i);
        tracing::info!(me = ?self.me, addr = %s.addr, "link: peer closed");
        self.routes.retain(|_, l| *l != link);
        self.events
            .push_back(LinkEvent::Down { link, addr: s.addr });
    }

    /// The next thing that happened: a frame taken, a link up or down.
    pub(crate) fn poll_event(&mut self) -> Option<LinkEvent> {
        self.events.pop_front()
    }

    /// Takes what `decoder` holds: frames to [`State::arrived`], the rest
    /// counted.
    fn drain(
        &mut self,
        now: Instant,
        utc: u64,
        from: Source,
        transport: usize,
        decoder: &mut FrameDecoder,
    ) {
        let skipped_before = decoder.skipped_bytes();
        while let Some(result) = decoder.next_frame() {
            match result {
                Ok(frame) => {
                    let c = &mut self.counts[transport];
                    c.frames_in += 1;
                    c.frames_in_v1 += u64::from(frame.version() == MavlinkVersion::V1);
                    self.arrived(now, utc, from, frame);
                }
                Err(rejected) => {
                    self.counts[transport].rejected[rejected.reason.index()] += 1;
                    tracing::debug!(?rejected, ?from, "link: frame rejected");
                }
            }
        }
        self.counts[transport].noise_bytes += decoder.skipped_bytes() - skipped_before;
    }

    /// A frame that arrived whole: its signature checked, then its link
    /// learned and its sender's route noted; an event unless it is
    /// refused. A frame that signing refuses changes nothing of the link
    /// it came on: its UDP sender is not learned nor kept fresh, and the
    /// MAVLink version we answer in stays (so one spoofed MAVLink 1 frame
    /// cannot downgrade a signed link: CVE-2020-10283). Nor does an
    /// unsigned frame signing lets through on a link that is not trusted
    /// (RADIO_STATUS): it is taken from a UDP peer already known, never
    /// from a new one, and its sender's route is not noted.
    fn arrived(&mut self, now: Instant, utc: u64, from: Source, frame: RawFrame) {
        let v1 = frame.version() == MavlinkVersion::V1;
        let transport = match from {
            Source::Udp { transport, .. } => transport,
            Source::Stream(id) => match self.streams.iter().find(|s| s.id == id) {
                Some(s) => s.transport,
                None => return,
            },
        };
        let trusted = self.is_trusted(transport);
        // Whether the frame may speak for its link: always without
        // signing, and with it, when trusted or signed.
        let mut vouched = true;
        if let Some(signing) = &mut self.signing {
            let checked = if trusted {
                // Trusted: taken either way; a valid signature still
                // counts for its stream.
                if frame.is_signed() {
                    let _ = signing.check(&frame, utc);
                }
                Ok(())
            } else {
                vouched = frame.is_signed();
                signing.accept_untrusted(&frame, utc)
            };
            if let Err(why) = checked {
                self.refuse(transport, from, why);
                return;
            }
        }
        let (link, peer) = match from {
            Source::Udp { addr, .. } if !vouched => {
                let known = self
                    .udp
                    .iter()
                    .find(|u| u.transport == transport)
                    .and_then(|u| u.peers.find(addr));
                let Some(link) = known else {
                    self.refuse(transport, from, SigningReject::Unsigned);
                    return;
                };
                (link, PeerAddr::Udp(addr))
            }
            Source::Udp { addr, .. } => {
                let Some(link) = self.touch_udp_peer(transport, addr, v1, now) else {
                    return;
                };
                (link, PeerAddr::Udp(addr))
            }
            Source::Stream(id) => {
                let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else {
                    return;
                };
                if vouched {
                    s.framing.v1 = v1;
                }
                (id, s.addr)
            }
        };
        if vouched {
            self.routes.insert(frame.sender(), link);
        }
        self.events.push_back(LinkEvent::Frame(Inbound {
            link,
            from: peer,
            transport,
            trusted,
            frame,
        }));
    }

    /// Counts a frame that signing refused.
    fn refuse(&mut self, transport: usize, from: Source, why: SigningReject) {
        self.counts[transport].rejected[Reject::from(why).index()] += 1;
        tracing::debug!(me = ?self.me, ?from, "link: frame refused: {why}");
    }

    fn touch_udp_peer(
        &mut self,
        transport: usize,
        addr: SocketAddr,
        v1: bool,
        now: Instant,
    ) -> Option<LinkId> {
        let next = &mut self.next_link;
        let udp = self.udp.iter_mut().find(|u| u.transport == transport)?;
        let new_id = || {
            let id = *next;
            *next += 1;
            id
        };
        match udp.peers.heard(addr, now, v1, new_id) {
            Heard::Known(id) => Some(id),
            Heard::New(id) => {
                tracing::info!(me = ?self.me, %addr, "link: new UDP peer");
                Some(id)
            }
            Heard::Refused => {
                let c = &mut self.counts[transport];
                c.peers_refused += 1;
                if c.peers_refused == 1 {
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

    /// True while a client is attached at `now`: a TCP connection is up,
    /// or a UDP peer (configured or not) has sent a valid frame lately.
    pub(crate) fn has_clients(&self, now: Instant) -> bool {
        self.streams
            .iter()
            .any(|s| matches!(s.addr, PeerAddr::Tcp(_)))
            || self.udp.iter().any(|u| u.peers.any_fresh(now))
    }

    /// The links we send to at `now`: UDP destinations, UDP peers heard
    /// lately, and connected streams.
    pub(crate) fn links(&self, now: Instant) -> Vec<(LinkId, PeerAddr)> {
        let udp = self
            .udp
            .iter()
            .flat_map(|u| u.peers.live(now).map(|p| (p.id, PeerAddr::Udp(p.addr))));
        udp.chain(self.streams.iter().map(|s| (s.id, s.addr)))
            .collect()
    }

    /// The live link `target` was last heard on; component 0 means any
    /// component of that system.
    pub(crate) fn route(&self, now: Instant, target: Addr) -> Option<LinkId> {
        let link = if target.component_id == 0 {
            self.routes
                .iter()
                .filter(|(s, _)| s.system_id == target.system_id)
                .map(|(_, l)| *l)
                .min()
        } else {
            self.routes.get(&target).copied()
        }?;
        self.is_live(now, link).then_some(link)
    }

    fn is_live(&self, now: Instant, link: LinkId) -> bool {
        self.streams.iter().any(|s| s.id == link)
            || self
                .udp
                .iter()
                .any(|u| u.peers.live(now).any(|p| p.id == link))
    }

    /// Sends a frame of ours (built under any of our addresses) to every
    /// link for which `to` is true: sequenced per link, in the link's
    /// MAVLink version, and signed at `utc` when signing is on.
    pub(crate) fn send_own(
        &mut self,
        now: Instant,
        utc: u64,
        frame: &RawFrame,
        to: impl Fn(LinkId) -> bool,
    ) {
        self.dispatch(now, utc, frame, to, true);
    }

    /// Sends a frame exactly as received (sequence, CRC and signature kept)
    /// to every link for which `to` is true.
    pub(crate) fn forward(&mut self, now: Instant, frame: &RawFrame, to: impl Fn(LinkId) -> bool) {
        self.dispatch(now, 0, frame, to, false);
    }

    fn dispatch(
        &mut self,
        now: Instant,
        utc: u64,
        frame: &RawFrame,
        to: impl Fn(LinkId) -> bool,
        own: bool,
    ) {
        let heartbeat = frame.message_id() == 0;
        // Our own frames are signed per link (the signature covers the
        // sequence number and the link id); forwarded ones never.
        let mut signing = if own { self.signing.as_mut() } else { None };
        for u in &mut self.udp {
            u.peers.expire(now);
            for p in u.peers.peers.iter_mut().filter(|p| to(p.id)) {
                let sign = signing.as_deref_mut().map(|s| (s, p.id as u8, utc));
                if let Some(out) = p.framing.frame(frame, own, sign) {
                    u.outbox.push((p.addr, out));
                }
            }
        }
        for s in self.streams.iter_mut().filter(|s| to(s.id)) {
            let link_id = stream_link_id(s.id, heartbeat);
            let sign = signing.as_deref_mut().map(|sg| (sg, link_id, utc));
            let Some(out) = s.framing.frame(frame, own, sign) else {
                continue;
            };
            let len = out.bytes().len() as u64;
            let c = &mut self.counts[s.transport];
            if lock(&s.queue).push(out, heartbeat) {
                c.frames_out += 1;
                c.bytes_out += len;
            } else {
                c.send_dropped += 1;
            }
        }
    }

    /// The datagrams waiting on a UDP transport that has at least `min` of
    /// them (at least one), swapped into `out` (which must be empty); that
    /// transport's index comes back. Report each datagram's fate to
    /// [`State::sent`].
    pub(crate) fn poll_transmit(
        &mut self,
        min: usize,
        out: &mut Vec<(SocketAddr, RawFrame)>,
    ) -> Option<usize> {
        debug_assert!(out.is_empty());
        let min = min.max(1);
        let u = self.udp.iter_mut().find(|u| u.outbox.len() >= min)?;
        std::mem::swap(&mut u.outbox, out);
        Some(u.transport)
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

/// What is a link's own in what we send it: the MAVLink version its peer
/// speaks (that of its last frame: a MAVLink 1 peer is answered in
/// MAVLink 1, as ArduPilot does) and the sequence number of our next
/// frame.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Framing {
    pub(crate) v1: bool,
    seq: u8,
}

impl Framing {
    pub(crate) fn new(v1: bool) -> Self {
        Self { v1, seq: 0 }
    }

    /// `frame` as the link gets it: in its version (nothing when MAVLink 1
    /// cannot carry it) and, when it is our `own`, with the link's next
    /// sequence number and signed as `sign` says (our signing, the link id
    /// to sign as, the time).
    fn frame(
        &mut self,
        frame: &RawFrame,
        own: bool,
        sign: Option<(&mut Signing, u8, u64)>,
    ) -> Option<RawFrame> {
        let mut out = if self.v1 {
            frame.to_v1()?
        } else {
            frame.clone()
        };
        if own {
            out.set_sequence(self.seq);
            self.seq = self.seq.wrapping_add(1);
        }
        if let Some((signing, link_id, utc)) = sign {
            signing.sign(&mut out, link_id, utc);
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests;
