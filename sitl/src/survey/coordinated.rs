//! A fleet and its swarm coordinator in one process, on one clock.
//!
//! The coordinator is `gcs-bridge`'s own ([`gcs_bridge::coordinator`]), the
//! same sans-IO vehicle the bridge runs; here it hears the boats and they
//! hear it at every step of the simulation instead of over sockets, so the
//! survey runs as fast as the machine allows and is the same run every
//! time. A ground station in the same process (the survey job, on
//! [`GCS_LINK`]) talks to the coordinator and the boats as QGroundControl
//! would, with MAVLink messages. The coordinator also has an endpoint of
//! its own (UDP to the ground station's port, like a boat's), so that a
//! QGroundControl watching a paced survey sees it beside the boats.

use autopilot::vehicle::backend::Severity;
use autopilot::vehicle::storage::BoatStorage;
use autopilot::vehicle::{Vehicle, VehicleEvent};
use fleet_link::dialect::{MavMessage, Message};
use fleet_link::{Addr, DecodeError, Endpoint, EndpointConfig, LinkId, Origin, Transport};
use gcs_bridge::coordinator::{coordinator_vehicle, param_defs, Fleet as Coordinator};
use mission::item::{MissionPlan, MissionType};

use crate::fleet::{Fleet, LOCAL_LINKS};
use crate::run::Paced;

/// The link the boats hear the coordinator on.
pub const COORDINATOR_LINK: LinkId = LOCAL_LINKS;
/// The link the in-process ground station talks on (to the coordinator
/// and to every boat).
pub const GCS_LINK: LinkId = LOCAL_LINKS + 1;
/// The link the coordinator hears the boats on.
const BOATS_LINK: LinkId = LOCAL_LINKS + 2;
/// The in-process ground station's address (a mission planner's).
pub const GCS: Addr = Addr::new(255, 190);

/// What the coordinator starts with.
pub struct CoordinatorSetup {
    pub system_id: u8,
    /// Its state directory (parameters, plans).
    pub state_dir: std::path::PathBuf,
    /// The formation's plan, given as its stored mission.
    pub plan: MissionPlan,
    /// The survey's area, given as its stored fence: the coverage grid it
    /// keeps and re-sails the gaps of.
    pub fence: MissionPlan,
    /// Parameters set at start (e.g. FORM_SPACING to the survey's).
    pub params: Vec<(&'static str, f32)>,
    /// Its UDP endpoint for ground stations (`None`: none).
    pub endpoint: Option<EndpointConfig>,
}

/// The fleet and its coordinator, stepped together.
pub struct Coordinated {
    pub fleet: Fleet,
    coordinator: Vehicle<Coordinator>,
    storage: BoatStorage,
    endpoint: Option<Endpoint>,
    /// What reached the in-process ground station: (sender, message).
    gcs_inbox: Vec<(Addr, MavMessage)>,
    buf: Vec<(Option<LinkId>, MavMessage)>,
}

impl Coordinated {
    pub async fn open(mut fleet: Fleet, setup: CoordinatorSetup) -> anyhow::Result<Self> {
        std::fs::create_dir_all(&setup.state_dir)?;
        let mut storage = BoatStorage::new(&setup.state_dir);
        let mut o = storage.open_with(None, param_defs());
        for (name, value) in &setup.params {
            o.params
                .set(name, *value)
                .map_err(|e| anyhow::anyhow!("coordinator parameter {name}: {e}"))?;
        }
        let plans = vec![
            (MissionType::Mission, setup.plan),
            (MissionType::Fence, setup.fence),
        ];
        let now = fleet.time();
        let mut coordinator = coordinator_vehicle(setup.system_id, o.params, plans, now);
        for p in &o.problems {
            coordinator.notice(Severity::Warning, p);
        }
        let endpoint = match setup.endpoint {
            Some(c) => Some(Endpoint::open(c).await?),
            None => None,
        };
        for b in fleet.boats_mut() {
            b.set_tap(true);
        }
        Ok(Self {
            fleet,
            coordinator,
            storage,
            endpoint,
            gcs_inbox: Vec::new(),
            buf: Vec::new(),
        })
    }

    /// The coordinator's endpoint configuration for a survey: UDP from
    /// `bind` to the ground station at `gcs`, if any.
    pub fn endpoint_config(
        system_id: u8,
        bind: std::net::SocketAddr,
        gcs: Option<std::net::SocketAddr>,
    ) -> EndpointConfig {
        let mut c = EndpointConfig::new(Addr::new(system_id, 1));
        c.transports = vec![Transport::Udp {
            bind,
            destinations: gcs.into_iter().collect(),
        }];
        c
    }

    pub fn coordinator(&self) -> &Coordinator {
        self.coordinator.backend()
    }

    pub fn coordinator_id(&self) -> u8 {
        self.coordinator.identity().system_id
    }

    pub fn time(&self) -> f64 {
        self.fleet.time()
    }

    /// One step of the fleet, then every message between the boats, the
    /// coordinator and the in-process ground station.
    pub fn step(&mut self) {
        self.fleet.step();
        self.exchange();
    }

    /// A message from the in-process ground station to system `to` (the
    /// coordinator or a boat), delivered now.
    pub fn send_from_gcs(&mut self, to: u8, msg: &MavMessage) {
        let from = Origin::new(GCS, GCS_LINK);
        let t = self.fleet.time();
        if to == self.coordinator_id() {
            self.coordinator.handle(t, from, msg);
        } else if let Some(b) = self
            .fleet
            .boats_mut()
            .iter_mut()
            .find(|b| b.system_id() == to)
        {
            b.deliver_local(from, msg);
        }
        self.exchange();
    }

    /// What reached the in-process ground station since the last call.
    pub fn take_gcs_inbox(&mut self) -> Vec<(Addr, MavMessage)> {
        std::mem::take(&mut self.gcs_inbox)
    }

    fn exchange(&mut self) {
        let t = self.fleet.time();
        let coordinator_addr = Addr::new(self.coordinator_id(), 1);
        // The boats' messages: to the coordinator and the ground station.
        for i in 0..self.fleet.boats().len() {
            let addr = Addr::new(self.fleet.boats()[i].system_id(), 1);
            self.fleet.boats_mut()[i].take_local(&mut self.buf);
            for (to, msg) in self.buf.drain(..) {
                match to {
                    None => {
                        self.coordinator
                            .handle(t, Origin::new(addr, BOATS_LINK), &msg);
                        self.gcs_inbox.push((addr, msg));
                    }
                    Some(GCS_LINK) => self.gcs_inbox.push((addr, msg)),
                    Some(_) => self
                        .coordinator
                        .handle(t, Origin::new(addr, BOATS_LINK), &msg),
                }
            }
        }
        // Ground stations on the coordinator's own endpoint.
        if let Some(e) = self.endpoint.as_mut() {
            while let Some(inbound) = e.try_recv() {
                match self
                    .coordinator
                    .handle_frame(t, inbound.link, &inbound.frame)
                {
                    Ok(()) | Err(DecodeError::InvalidEnum { .. }) => {}
                    Err(_) => e.count_undecodable(inbound.transport),
                }
            }
        }
        self.poll_coordinator(t, coordinator_addr);
    }

    fn poll_coordinator(&mut self, t: f64, me: Addr) {
        while let Some(e) = self.coordinator.poll_event() {
            if let Err(err) = self.storage.persist(&self.coordinator, &e) {
                tracing::warn!("coordinator: {err}");
                self.coordinator.text(Severity::Error, &err.to_string());
                if let VehicleEvent::MissionChanged { mission_type, .. } = e {
                    self.coordinator.plan_not_saved(t, mission_type);
                }
            }
        }
        let from = Origin::new(me, COORDINATOR_LINK);
        while let Some(out) = self.coordinator.poll_transmit(t) {
            let typed = out.msg.typed().cloned();
            match out.to.map(|o| o.link) {
                None => {
                    if let Some(msg) = typed {
                        for b in self.fleet.boats_mut() {
                            b.deliver_local(from, &msg);
                        }
                        self.gcs_inbox.push((me, msg));
                    }
                    if let Some(e) = self.endpoint.as_mut() {
                        e.send_any(&out.msg);
                    }
                }
                Some(GCS_LINK) => self.gcs_inbox.extend(typed.map(|m| (me, m))),
                Some(BOATS_LINK) => {
                    let Some(msg) = typed else { continue };
                    let target = msg.target_system_id();
                    for b in self.fleet.boats_mut() {
                        if target.is_none_or(|id| id == 0 || id == b.system_id()) {
                            b.deliver_local(from, &msg);
                        }
                    }
                }
                Some(link) => {
                    if let Some(e) = self.endpoint.as_mut() {
                        e.send_to(link, &out.msg);
                    }
                }
            }
        }
    }

    pub fn flush(&mut self) {
        self.fleet.flush();
        if let Some(e) = self.endpoint.as_mut() {
            e.flush();
        }
    }

    /// At the survey's end: [`Self::flush`], and every boat's signing
    /// timestamp saved (as `sitl run` does at its stop).
    pub fn close(&mut self) {
        self.fleet.close();
        if let Some(e) = self.endpoint.as_mut() {
            e.flush();
        }
    }
}

impl Paced for Coordinated {
    fn has_clients(&self) -> bool {
        self.fleet.has_clients() || self.endpoint.as_ref().is_some_and(|e| e.has_clients())
    }

    fn service_link(&mut self) {
        self.fleet.service_link();
        self.exchange();
    }
}
