//! The router: every endpoint in one `fleet-link` [`Endpoint`], and the
//! routing table of [`fleet_link::router`] deciding where each frame goes.
//!
//! What it does with a frame from link L, following the MAVLink routing
//! rules as mavlink-router does:
//! - learns that the frame's sender is behind L;
//! - a broadcast (no target, or target system 0) goes to every link but L;
//! - a targeted frame goes only to the links its target was heard on, never
//!   back to L and never twice; a target heard nowhere is dropped and
//!   counted (`no route`);
//! - the bytes go out as they came: sequence numbers, CRC and signature
//!   intact; message ids the dialect does not know are forwarded too (as
//!   broadcasts: their target cannot be read).
//!
//! With a signing key ([`BridgeConfig::signing_key`]) the endpoint takes
//! only frames signed with it on endpoints that are not trusted (counted
//! as rejects otherwise), and SETUP_SIGNING is forwarded only when it came
//! in on a trusted endpoint. Signed frames go out as they came: the bridge
//! never signs or re-signs.
//!
//! Without `--coordinator` the bridge sends nothing of its own. With it,
//! the coordinator ([`crate::coordinator`]) sits behind a link of its own
//! ([`COORDINATOR_LINK`], no socket): the router learns its address there
//! like any other's, frames routed to it (and broadcasts) are handed to
//! its vehicle, and what the vehicle sends is framed with its own address
//! and sequence and goes out on every link (a broadcast, as a boat's
//! telemetry does) or on the link that asked (an answer). The vehicle's
//! services run on the host's monotonic clock (they serve ground stations
//! that wait in wall time); the fleet's motion runs on the boats' clock.
//! Its frames are not in the tlog (which holds what was received).
//!
//! Its counters, per endpoint, go to the log every `stats_every` seconds
//! and at exit.

use std::future::Future;
use std::time::{Duration, Instant};

use autopilot::vehicle::Vehicle;
use fleet_link::router::{Route, Router};
use fleet_link::signing::wall_clock_timestamp;
use fleet_link::UnknownIds;
use fleet_link::{
    Addr, Endpoint, EndpointConfig, LinkCounts, LinkEvent, LinkId, RawFrame, Signing,
};

use crate::config::BridgeConfig;
use crate::coordinator::{coordinator_vehicle, param_defs, Fleet};
use autopilot::vehicle::backend::Severity;
use autopilot::vehicle::storage::BoatStorage;
use autopilot::vehicle::VehicleEvent;

/// The link the coordinator is behind (no transport has it: endpoint links
/// count up from 1).
pub const COORDINATOR_LINK: LinkId = LinkId::MAX;

/// The coordinator's vehicle and its state directory.
struct Coordinator {
    vehicle: Vehicle<Fleet>,
    storage: BoatStorage,
}

impl Coordinator {
    /// The coordinator from its saved state; what could not be used is a
    /// standing notice of its vehicle and in the log.
    fn open(system_id: u8, dir: &std::path::Path) -> Self {
        let mut storage = BoatStorage::new(dir);
        let o = storage.open_with(None, param_defs());
        let mut vehicle = coordinator_vehicle(system_id, o.params, o.plans, 0.0);
        for p in &o.problems {
            tracing::warn!("coordinator: {p}");
            vehicle.notice(Severity::Warning, p);
        }
        Self { vehicle, storage }
    }
}

/// SETUP_SIGNING's message id.
const SETUP_SIGNING_ID: u32 = 256;

/// Frames routed per wake-up before the other duties (counters, the
/// coordinator, stopping) get a turn.
const ROUTE_PER_WAKEUP: usize = 256;

/// Per-endpoint figures: the link layer's counters and the router's.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EndpointStats {
    /// The endpoint as its URL.
    pub name: String,
    pub link: LinkCounts,
    /// Frames that arrived here whose target was heard on no other link.
    pub no_route: u64,
}

/// The router, opened.
pub struct Bridge {
    endpoint: Endpoint,
    router: Router,
    no_route: Vec<u64>,
    started: Instant,
    stats_every: Option<Duration>,
    coordinator: Option<Coordinator>,
}

impl Bridge {
    /// Opens every endpoint (a port that cannot be bound is an error here;
    /// a TCP server or serial port that is away is retried while running).
    pub async fn open(config: &BridgeConfig) -> anyhow::Result<Self> {
        // The bridge builds no frames; its own address is never used.
        let mut ec = EndpointConfig::new(Addr::BROADCAST);
        ec.transports = config.endpoints.clone();
        ec.tlog = config.tlog.clone();
        ec.tlog_max_bytes = config.tlog_max_bytes;
        ec.max_udp_peers = config.max_udp_peers;
        ec.unknown_ids = UnknownIds::Forward;
        ec.signing = config
            .signing_key
            .map(|k| Signing::new(k, wall_clock_timestamp()));
        ec.trusted = config.trusted.clone();
        let endpoint = Endpoint::open(ec).await?;
        let mut bridge = Self {
            no_route: vec![0; config.endpoints.len()],
            endpoint,
            router: Router::new(config.forget_after_s),
            started: Instant::now(),
            stats_every: (config.stats_every_s > 0.0)
                .then(|| Duration::from_secs_f64(config.stats_every_s)),
            coordinator: config
                .coordinator
                .map(|id| Coordinator::open(id, &config.coordinator_state)),
        };
        // The coordinator is behind its link from the start: a request that
        // comes before its first HEARTBEAT has somewhere to go.
        if let Some(c) = &bridge.coordinator {
            let me = c.vehicle.identity();
            let me = Addr::new(me.system_id, me.component_id);
            bridge.router.heard(0.0, COORDINATOR_LINK, me);
        }
        Ok(bridge)
    }

    /// The endpoint, for its bound addresses.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// The counters of every endpoint, in the order they were given.
    pub fn stats(&self) -> Vec<EndpointStats> {
        self.endpoint
            .transports()
            .iter()
            .zip(self.endpoint.transport_counts())
            .zip(&self.no_route)
            .map(|((t, link), no_route)| EndpointStats {
                name: t.to_string(),
                link,
                no_route: *no_route,
            })
            .collect()
    }

    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// The coordinator's vehicle, when it runs.
    pub fn coordinator(&self) -> Option<&Vehicle<Fleet>> {
        self.coordinator.as_ref().map(|c| &c.vehicle)
    }

    /// Hands a frame to the coordinator and sends what it answers.
    fn hand_to_coordinator(&mut self, now: f64, link: LinkId, frame: &RawFrame) {
        if let Some(c) = self.coordinator.as_mut() {
            // A frame it cannot use (an unknown id) needs no answer.
            let _ = c.vehicle.handle_frame(now, link, frame);
        }
        self.poll_coordinator(now);
    }

    /// Sends what the coordinator has to send at `now`.
    fn poll_coordinator(&mut self, now: f64) {
        let Some(c) = self.coordinator.as_mut() else {
            return;
        };
        // Saved before the client hears its ACK (a plan that could not be
        // saved is answered with an error instead).
        while let Some(e) = c.vehicle.poll_event() {
            if let Err(err) = c.storage.persist(&c.vehicle, &e) {
                tracing::warn!("coordinator: {err}");
                c.vehicle.text(Severity::Error, &err.to_string());
                if let VehicleEvent::MissionChanged { mission_type, .. } = e {
                    c.vehicle.plan_not_saved(now, mission_type);
                }
            }
        }
        let me = c.vehicle.identity();
        let me = Addr::new(me.system_id, me.component_id);
        let mut heard = false;
        while let Some(out) = c.vehicle.poll_transmit(now) {
            // Sequenced per link and, with the fleet's key, signed by the
            // endpoint, as a boat's own frames are.
            let frame = out.msg.encode(me, 0);
            heard = true;
            match out.to {
                Some(to) => self.endpoint.send_own(&frame, |l| l == to.link),
                None => self.endpoint.send_own(&frame, |_| true),
            }
        }
        if heard {
            self.router.heard(now, COORDINATOR_LINK, me);
        }
    }

    /// Routes one event at `now` (the time of its wake-up).
    fn handle(&mut self, event: LinkEvent, now: f64) {
        match event {
            LinkEvent::Frame(inbound) => {
                let frame = &inbound.frame;
                if frame.message_id() == SETUP_SIGNING_ID
                    && self.endpoint.signing().is_some()
                    && !inbound.trusted
                {
                    tracing::warn!(from = %inbound.from, "SETUP_SIGNING from an untrusted endpoint: not forwarded");
                    self.no_route[inbound.transport] += 1;
                    return;
                }
                self.router.heard(now, inbound.link, frame.sender());
                let to_coordinator = match self.router.route(now, inbound.link, frame.target()) {
                    Route::AllBut(source) => {
                        self.endpoint.forward(frame, |l| l != source);
                        true
                    }
                    Route::Links(links) => {
                        self.endpoint.forward(frame, |l| links.contains(&l));
                        links.contains(&COORDINATOR_LINK)
                    }
                    Route::Nowhere => {
                        self.no_route[inbound.transport] += 1;
                        false
                    }
                };
                if to_coordinator && self.coordinator.is_some() {
                    self.hand_to_coordinator(now, inbound.link, &inbound.frame);
                }
            }
            LinkEvent::Up { link, addr } => tracing::info!(link, %addr, "link up"),
            LinkEvent::Down { link, addr } => {
                tracing::info!(link, %addr, "link down");
                self.router.link_closed(link);
            }
        }
    }

    /// Routes until `stop` completes; logs the counters at the end.
    pub async fn run(mut self, stop: impl Future<Output = ()>) -> Vec<EndpointStats> {
        tokio::pin!(stop);
        let period = self.stats_every.unwrap_or(Duration::from_secs(3600));
        let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
        // The coordinator's services (heartbeat, parameter lists, mission
        // retries) are polled at 20 Hz besides every frame it is handed.
        let mut services = tokio::time::interval(Duration::from_millis(50));
        services.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let coordinating = self.coordinator.is_some();
        loop {
            tokio::select! {
                _ = services.tick(), if coordinating => {
                    let now = self.now();
                    self.poll_coordinator(now);
                }
                event = self.endpoint.event() => match event {
                    Some(e) => {
                        // Route what else has arrived before waiting
                        // again, and send it all in batches (many UDP
                        // datagrams per system call).
                        let now = self.now();
                        self.endpoint.hold_sends();
                        self.handle(e, now);
                        for _ in 0..ROUTE_PER_WAKEUP {
                            match self.endpoint.try_event() {
                                Some(e) => self.handle(e, now),
                                None => break,
                            }
                        }
                        self.endpoint.flush_sends();
                    }
                    None => break,
                },
                _ = tick.tick(), if self.stats_every.is_some() => {
                    self.endpoint.flush();
                    self.log_stats("counters");
                }
                _ = &mut stop => break,
            }
        }
        self.endpoint.flush();
        self.log_stats("final counters");
        self.stats()
    }

    fn log_stats(&self, what: &str) {
        for s in self.stats() {
            tracing::info!(
                endpoint = %s.name,
                "{what}: {}, no route {}",
                s.link,
                s.no_route
            );
        }
        let table = self.router.table(self.now());
        let systems: Vec<String> = table
            .iter()
            .map(|(a, links)| format!("{}/{} via {:?}", a.system_id, a.component_id, links))
            .collect();
        tracing::info!("systems heard: {}", systems.join(", "));
    }
}
