//! A simulated radio link between two sans-IO protocol endpoints, on virtual
//! time, after quinn-proto's `Pair::step`: messages are delayed by a latency
//! plus a random jitter (which reorders them), dropped and duplicated at
//! seeded rates, so a lossy-link transfer runs in microseconds and the same
//! seed gives the same run.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use fleet_link::dialect::MavMessage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::client::MissionClient;
use super::server::MissionServer;
use fleet_link::{Addr, Origin};

/// A sans-IO endpoint that [`Pair`] can drive.
pub trait Node {
    fn address(&self) -> Addr;
    fn handle(&mut self, now: f64, from: Addr, msg: &MavMessage) -> bool;
    fn poll_transmit(&mut self, now: f64) -> Option<MavMessage>;
    fn poll_timeout(&self) -> Option<f64>;
    fn handle_timeout(&mut self, now: f64);
}

impl Node for MissionServer {
    fn address(&self) -> Addr {
        Addr::new(self.config().system_id, self.config().component_id)
    }
    fn handle(&mut self, now: f64, from: Addr, msg: &MavMessage) -> bool {
        MissionServer::handle(self, now, Origin::new(from, 0), msg)
    }
    fn poll_transmit(&mut self, now: f64) -> Option<MavMessage> {
        // One link here: every message goes to the other side. Only
        // answers to undecodable messages are raw, and the pair sends none.
        loop {
            let out = MissionServer::poll_transmit(self, now)?;
            if let Some(m) = out.msg.typed() {
                return Some(m.clone());
            }
        }
    }
    fn poll_timeout(&self) -> Option<f64> {
        MissionServer::poll_timeout(self)
    }
    fn handle_timeout(&mut self, now: f64) {
        MissionServer::handle_timeout(self, now)
    }
}

impl Node for MissionClient {
    fn address(&self) -> Addr {
        MissionClient::address(self)
    }
    fn handle(&mut self, now: f64, from: Addr, msg: &MavMessage) -> bool {
        MissionClient::handle(self, now, from, msg)
    }
    fn poll_transmit(&mut self, now: f64) -> Option<MavMessage> {
        MissionClient::poll_transmit(self, now)
    }
    fn poll_timeout(&self) -> Option<f64> {
        MissionClient::poll_timeout(self)
    }
    fn handle_timeout(&mut self, now: f64) {
        MissionClient::handle_timeout(self, now)
    }
}

/// How one direction of a link misbehaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Probability that a message is lost.
    pub loss: f64,
    /// Probability that a message arrives twice.
    pub duplicate: f64,
    /// Fixed delay, seconds.
    pub latency_s: f64,
    /// Extra delay drawn uniformly from `0..jitter_s`; larger than the gap
    /// between messages, it reorders them.
    pub jitter_s: f64,
}

impl LinkConfig {
    /// 10 ms, no loss, no duplicates, no reordering.
    pub fn perfect() -> Self {
        Self {
            loss: 0.0,
            duplicate: 0.0,
            latency_s: 0.010,
            jitter_s: 0.0,
        }
    }

    /// A link that loses a fraction `loss` of the messages.
    pub fn lossy(loss: f64) -> Self {
        Self {
            loss,
            ..Self::perfect()
        }
    }
}

struct InFlight {
    at: f64,
    order: u64,
    msg: MavMessage,
}

impl PartialEq for InFlight {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for InFlight {}
impl PartialOrd for InFlight {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for InFlight {
    /// Reversed, so that the max-heap pops the earliest arrival first.
    fn cmp(&self, o: &Self) -> Ordering {
        o.at.total_cmp(&self.at).then(o.order.cmp(&self.order))
    }
}

/// One direction of a simulated link.
pub struct Link {
    cfg: LinkConfig,
    rng: ChaCha8Rng,
    queue: BinaryHeap<InFlight>,
    order: u64,
    /// Messages offered, lost and duplicated so far.
    pub sent: u64,
    pub lost: u64,
    pub duplicated: u64,
}

impl Link {
    pub fn new(cfg: LinkConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: ChaCha8Rng::seed_from_u64(seed),
            queue: BinaryHeap::new(),
            order: 0,
            sent: 0,
            lost: 0,
            duplicated: 0,
        }
    }

    fn delay(&mut self) -> f64 {
        let j = if self.cfg.jitter_s > 0.0 {
            self.rng.gen_range(0.0..self.cfg.jitter_s)
        } else {
            0.0
        };
        self.cfg.latency_s + j
    }

    fn push(&mut self, at: f64, msg: MavMessage) {
        self.order += 1;
        self.queue.push(InFlight {
            at,
            order: self.order,
            msg,
        });
    }

    /// Offer a message at time `now`.
    pub fn send(&mut self, now: f64, msg: MavMessage) {
        self.sent += 1;
        if self.rng.gen_bool(self.cfg.loss) {
            self.lost += 1;
            return;
        }
        if self.rng.gen_bool(self.cfg.duplicate) {
            self.duplicated += 1;
            let at = now + self.delay();
            self.push(at, msg.clone());
        }
        let at = now + self.delay();
        self.push(at, msg);
    }

    /// Change how the link behaves from now on (messages in flight keep
    /// their arrival times).
    pub fn set_config(&mut self, cfg: LinkConfig) {
        self.cfg = cfg;
    }

    pub fn next_arrival(&self) -> Option<f64> {
        self.queue.peek().map(|m| m.at)
    }

    fn pop_due(&mut self, now: f64) -> Option<MavMessage> {
        if self.next_arrival()? <= now {
            self.queue.pop().map(|m| m.msg)
        } else {
            None
        }
    }
}

/// Two endpoints joined by a link each way.
pub struct Pair<A: Node, B: Node> {
    pub now: f64,
    pub a: A,
    pub b: B,
    pub a_to_b: Link,
    pub b_to_a: Link,
}

impl<A: Node, B: Node> Pair<A, B> {
    /// `seed` seeds both directions (differently).
    pub fn new(a: A, b: B, a_to_b: LinkConfig, b_to_a: LinkConfig, seed: u64) -> Self {
        Self {
            now: 0.0,
            a,
            b,
            a_to_b: Link::new(a_to_b, seed),
            b_to_a: Link::new(b_to_a, seed ^ 0x9E37_79B9_7F4A_7C15),
        }
    }

    fn flush(&mut self) {
        while let Some(m) = self.a.poll_transmit(self.now) {
            self.a_to_b.send(self.now, m);
        }
        while let Some(m) = self.b.poll_transmit(self.now) {
            self.b_to_a.send(self.now, m);
        }
    }

    /// Send what is queued, advance to the next arrival or timer and process
    /// it. Returns false when nothing is pending.
    pub fn step(&mut self) -> bool {
        self.flush();
        let next = [
            self.a_to_b.next_arrival(),
            self.b_to_a.next_arrival(),
            self.a.poll_timeout(),
            self.b.poll_timeout(),
        ]
        .into_iter()
        .flatten()
        .min_by(f64::total_cmp);
        let Some(t) = next else {
            return false;
        };
        self.now = self.now.max(t);
        let (aa, ba) = (self.a.address(), self.b.address());
        while let Some(m) = self.a_to_b.pop_due(self.now) {
            self.b.handle(self.now, aa, &m);
        }
        while let Some(m) = self.b_to_a.pop_due(self.now) {
            self.a.handle(self.now, ba, &m);
        }
        if self.a.poll_timeout().is_some_and(|t| t <= self.now) {
            self.a.handle_timeout(self.now);
        }
        if self.b.poll_timeout().is_some_and(|t| t <= self.now) {
            self.b.handle_timeout(self.now);
        }
        self.flush();
        true
    }

    /// Step until nothing is pending or virtual time passes `until_s`.
    /// Returns whether the pair went idle.
    pub fn run(&mut self, until_s: f64) -> bool {
        while self.now <= until_s {
            if !self.step() {
                return true;
            }
        }
        false
    }
}
