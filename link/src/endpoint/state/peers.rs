//! The UDP peers of one socket.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use super::Framing;
use crate::LinkId;

/// How long a learned UDP peer must have been silent before a newcomer may
/// take its place in a full table.
pub(crate) const UDP_EVICT_SILENCE: Duration = Duration::from_secs(2);

#[derive(Debug)]
pub(crate) struct UdpPeer {
    pub(crate) id: LinkId,
    pub(crate) addr: SocketAddr,
    pub(crate) configured: bool,
    last_heard: Option<Instant>,
    pub(crate) framing: Framing,
}

/// The UDP peers of one socket: configured destinations (kept forever) and
/// reply addresses learned from received frames (kept while they speak, at
/// most `max_learned`). Time is passed in, so expiry is tested without
/// waiting.
#[derive(Debug)]
pub(crate) struct UdpPeers {
    pub(crate) peers: Vec<UdpPeer>,
    timeout: Duration,
    pub(crate) max_learned: usize,
}

/// What became of a sender heard by a UDP socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Heard {
    Known(LinkId),
    New(LinkId),
    /// The table is full of peers that speak: this sender is not a link.
    Refused,
}

impl UdpPeers {
    pub(crate) fn new(timeout: Duration, max_learned: usize) -> Self {
        Self {
            peers: Vec::new(),
            timeout,
            max_learned,
        }
    }

    pub(crate) fn add_configured(&mut self, id: LinkId, addr: SocketAddr) {
        self.peers.push(UdpPeer {
            id,
            addr,
            configured: true,
            last_heard: None,
            framing: Framing::default(),
        });
    }

    /// The link of `addr`, if it is a peer, left as it is.
    pub(crate) fn find(&self, addr: SocketAddr) -> Option<LinkId> {
        self.peers.iter().find(|p| p.addr == addr).map(|p| p.id)
    }

    /// Records a valid frame from `addr`; `new_id` names a peer not seen before.
    pub(crate) fn heard(
        &mut self,
        addr: SocketAddr,
        now: Instant,
        v1: bool,
        new_id: impl FnOnce() -> LinkId,
    ) -> Heard {
        if let Some(p) = self.peers.iter_mut().find(|p| p.addr == addr) {
            p.last_heard = Some(now);
            p.framing.v1 = v1;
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
            framing: Framing::new(v1),
        });
        Heard::New(id)
    }

    pub(crate) fn is_fresh(&self, p: &UdpPeer, now: Instant) -> bool {
        p.last_heard
            .is_some_and(|t| now.saturating_duration_since(t) < self.timeout)
    }

    /// True when some peer has spoken within the timeout.
    pub(crate) fn any_fresh(&self, now: Instant) -> bool {
        self.peers.iter().any(|p| self.is_fresh(p, now))
    }

    /// The peers we send to: configured ones, and learned ones heard
    /// within the timeout.
    pub(crate) fn live(&self, now: Instant) -> impl Iterator<Item = &UdpPeer> {
        self.peers
            .iter()
            .filter(move |p| p.configured || self.is_fresh(p, now))
    }

    /// Forgets learned peers silent for longer than the timeout.
    pub(crate) fn expire(&mut self, now: Instant) {
        let timeout = self.timeout;
        self.peers.retain(|p| {
            p.configured
                || p.last_heard
                    .is_some_and(|t| now.saturating_duration_since(t) < timeout)
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::endpoint::tests::local;

    #[test]
    fn learned_udp_peers_expire_configured_ones_stay() {
        let t0 = Instant::now();
        let mut peers = UdpPeers::new(Duration::from_secs(10), 8);
        peers.add_configured(1, local(14550));
        assert_eq!(peers.heard(local(40000), t0, false, || 2), Heard::New(2));
        assert_eq!(peers.heard(local(40000), t0, false, || 99), Heard::Known(2));
        assert!(peers.any_fresh(t0 + Duration::from_secs(9)));
        peers.expire(t0 + Duration::from_secs(9));
        assert_eq!(peers.peers.len(), 2);
        assert!(!peers.any_fresh(t0 + Duration::from_secs(11)));
        peers.expire(t0 + Duration::from_secs(11));
        let left: Vec<_> = peers.peers.iter().map(|p| p.addr).collect();
        assert_eq!(left, vec![local(14550)]);
        // Hearing a configured destination makes it a client while it speaks.
        peers.heard(local(14550), t0 + Duration::from_secs(12), false, || 3);
        assert!(peers.any_fresh(t0 + Duration::from_secs(13)));
    }

    #[test]
    fn a_full_peer_table_refuses_newcomers_while_its_peers_speak() {
        let t0 = Instant::now();
        let mut peers = UdpPeers::new(Duration::from_secs(10), 2);
        let mut next = 10;
        let mut id = || {
            next += 1;
            next
        };
        assert!(matches!(
            peers.heard(local(1), t0, false, &mut id),
            Heard::New(_)
        ));
        assert!(matches!(
            peers.heard(local(2), t0, false, &mut id),
            Heard::New(_)
        ));
        assert_eq!(peers.heard(local(3), t0, false, &mut id), Heard::Refused);
        // One keeps speaking, the other falls silent: after two seconds a
        // newcomer takes the silent one's place, never the speaking one's.
        let t1 = t0 + Duration::from_millis(2500);
        peers.heard(local(1), t1, false, &mut id);
        assert!(matches!(
            peers.heard(local(3), t1, false, &mut id),
            Heard::New(_)
        ));
        let addrs: Vec<u16> = peers.peers.iter().map(|p| p.addr.port()).collect();
        assert!(
            addrs.contains(&1) && addrs.contains(&3) && !addrs.contains(&2),
            "{addrs:?}"
        );
    }
}
