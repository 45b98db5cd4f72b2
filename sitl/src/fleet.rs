//! A fleet of simulated boats, each a full autopilot on its own simulated
//! vessel and its own MAVLink endpoint, advanced in lock-step on one
//! injected simulation clock.
//!
//! [`Fleet::step`] advances every boat by one simulation step (0.01 s): the
//! vessel integrates with the command it holds, the measurements that came
//! due go to the autopilot, the autopilot runs when its period is up, and
//! the boat's messages go out through its endpoint. Wall-clock pacing is the
//! caller's business ([`crate::run`]); nothing here sleeps.
//!
//! Ports: see [`PortPlan`].
//!
//! The boats of one fleet hear each other on a local bus ([`BusConfig`]):
//! what each broadcasts that another boat acts on (HEARTBEAT,
//! GLOBAL_POSITION_INT, FOLLOW_TARGET) reaches the others one step later,
//! with a seeded loss and an optional range, as on the seed's shared Wi-Fi
//! (sec. 8). Boats in other processes are heard through their links.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use autopilot::autopilot::Autopilot;
use autopilot::sensors::{ActuatorCommand, Measurement};
use autopilot::vehicle::backend::Severity;
use autopilot::vehicle::storage::{BoatStorage, StoredSigning};
use autopilot::vehicle::{Vehicle, VehicleEvent};
use fleet_link::dialect::{MavMessage, SIM_STATE_DATA};
use fleet_link::signing::wall_clock_timestamp;
use fleet_link::{
    Addr, DecodeError, Endpoint, EndpointConfig, LinkId, Origin, RejectReporter, SecretKey,
    Signing, Transport,
};
use mission::geo::{Geo, LocalFrame, Ned};
use mission::sounding::{Sounding, SoundingWriter};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tokio::sync::Notify;

use crate::boat::{SimBoat, SimConfig, Truth};
use crate::sim_params::SimFaults;

/// Simulation step, s (the vessel model's 100 Hz).
pub const SIM_DT: f64 = 0.01;
/// Autopilot period, s (the seed's 20 Hz control loop).
pub const CONTROL_DT: f64 = 0.05;
/// How often rejected-frame counts may be reported, s of sim time.
const REJECT_REPORT_DT: f64 = 5.0;
/// Distance between neighbouring boats at the start, m.
pub const SPACING_M: f64 = 5.0;
/// Boats per row of the starting grid.
const ROW: usize = 10;

/// Which system id and ports boat `i` (0-based) of a process uses.
///
/// Boat `i` is system `first_sysid + i`; its ports follow from its slot
/// `s = system id - 1`, so that several processes with distinct first
/// system ids (`sitl run --first-sysid 5`) never share a port:
///
/// - UDP out to `udp_out_base + s` for slots 0-9 (MAVSDK's 14540
///   convention), then `udp_out_base + 20 + (s - 10)`: slots 10 and up skip
///   the ten ports from 14550, so the GCS port is never a boat's.
/// - UDP out to the GCS address, shared by every boat.
/// - The boat's own UDP socket binds `udp_bind_base + s` (0: any free port);
///   clients may also send to it directly.
/// - TCP server on `tcp_base + 10 * s` (ArduPilot SITL's 5760 convention).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortPlan {
    /// System id of boat 0.
    pub first_sysid: u8,
    pub bind_ip: IpAddr,
    pub udp_out_ip: IpAddr,
    pub udp_out_base: Option<u16>,
    pub gcs: Option<SocketAddr>,
    pub udp_bind_base: u16,
    /// 0: any free port.
    pub tcp_base: Option<u16>,
    /// Further UDP destinations every boat sends to (`--udp-out`).
    pub extra_destinations: Vec<SocketAddr>,
}

impl Default for PortPlan {
    fn default() -> Self {
        Self {
            first_sysid: 1,
            // Loopback: a boat's telemetry answers whoever sends it a frame,
            // so reaching it from other hosts is a choice (`--bind 0.0.0.0`).
            bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            udp_out_ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            udp_out_base: Some(14540),
            gcs: Some(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 14550)),
            udp_bind_base: 18570,
            tcp_base: Some(5760),
            extra_destinations: Vec::new(),
        }
    }
}

fn port(base: u16, offset: usize) -> anyhow::Result<u16> {
    u16::try_from(usize::from(base) + offset)
        .ok()
        .filter(|p| *p != 0)
        .with_context(|| format!("port {base} + {offset} is past 65535"))
}

impl PortPlan {
    /// System id of boat `i`: `first_sysid + i`, at most 254 (255 is the
    /// GCS's).
    pub fn system_id(&self, i: usize) -> anyhow::Result<u8> {
        let id = usize::from(self.first_sysid) + i;
        u8::try_from(id)
            .ok()
            .filter(|s| (1..=254).contains(s))
            .with_context(|| format!("boat {i} would need system id {id}, past 254"))
    }

    /// The port slot of boat `i`: its system id less one.
    fn slot(&self, i: usize) -> anyhow::Result<usize> {
        Ok(usize::from(self.system_id(i)?) - 1)
    }

    /// The UDP destination (MAVSDK style) of boat `i`.
    pub fn udp_out_port(&self, i: usize) -> Option<anyhow::Result<u16>> {
        let base = self.udp_out_base?;
        Some(
            self.slot(i)
                .and_then(|s| port(base, if s < 10 { s } else { s + 10 })),
        )
    }

    /// The endpoint configuration of boat `i`: one UDP socket (its own
    /// port, sending to its destinations and answering whoever speaks to
    /// it) and a TCP server.
    pub fn endpoint(&self, i: usize, tlog: Option<PathBuf>) -> anyhow::Result<EndpointConfig> {
        let slot = self.slot(i)?;
        let mut c = EndpointConfig::new(Addr::new(self.system_id(i)?, 1));
        let bind_port = if self.udp_bind_base == 0 {
            0
        } else {
            port(self.udp_bind_base, slot)?
        };
        let mut destinations = Vec::new();
        if let Some(p) = self.udp_out_port(i) {
            destinations.push(SocketAddr::new(self.udp_out_ip, p?));
        }
        if let Some(gcs) = self.gcs {
            destinations.push(gcs);
        }
        destinations.extend(&self.extra_destinations);
        c.transports.push(Transport::Udp {
            bind: SocketAddr::new(self.bind_ip, bind_port),
            destinations,
        });
        if let Some(base) = self.tcp_base {
            let p = if base == 0 { 0 } else { port(base, 10 * slot)? };
            c.transports.push(Transport::TcpIn {
                listen: SocketAddr::new(self.bind_ip, p),
            });
            // The TCP port is trusted, as ArduPilot SITL's first serial
            // port is: SETUP_SIGNING is taken there, and unsigned frames
            // still are while signing is on. UDP is not trusted.
            c.trusted.push(c.transports.len() - 1);
        }
        c.tlog = tlog;
        Ok(c)
    }
}

/// Where boat `i` starts: a grid of rows of ten, [`SPACING_M`] apart,
/// east along the row and south row by row from `home`.
pub fn start_position(home: Geo, i: usize) -> Geo {
    LocalFrame::new(home).to_geo(Ned {
        north: -((i / ROW) as f64) * SPACING_M,
        east: (i % ROW) as f64 * SPACING_M,
        down: 0.0,
    })
}

/// A per-boat seed derived from the fleet's: distinct, reproducible streams.
pub fn boat_seed(seed: u64, i: usize) -> u64 {
    seed ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// What the fleet is built from.
#[derive(Debug, Clone)]
pub struct FleetConfig {
    pub ships: usize,
    /// Where boat 0 starts; the heading applies to every boat (rad from north).
    pub home: Geo,
    pub heading_rad: f64,
    /// Where each boat starts instead, and its heading (rad from north);
    /// boats past its end start on the grid from `home`.
    pub starts: Vec<(Geo, f64)>,
    pub seed: u64,
    pub ports: PortPlan,
    /// One subdirectory per boat (`sys001`, ...), created if missing.
    pub state_dir: PathBuf,
    /// Directory for the boats' `.tlog`s, one new file per boat and start
    /// (`sys001-0001.tlog`, ...); `None`: no tlog.
    pub tlog_dir: Option<PathBuf>,
    /// Each tlog stops at this many bytes.
    pub tlog_max_bytes: u64,
    /// Directory for the boats' sounding logs (every WATER_DEPTH a boat
    /// sends, as CSV: [`mission::sounding`]), one new file per boat and
    /// start (`sys001-0001.soundings.csv`, numbered as its tlog when both
    /// share a directory); `None`: none.
    pub sounding_dir: Option<PathBuf>,
    /// Where the seabed's origin lies (the built-in harbour's centre);
    /// `None`: the fleet's home.
    pub seabed_origin: Option<Geo>,
    /// The true bottom every boat sounds; `None`: the built-in harbour.
    pub seabed: Option<Arc<crate::seabed::Seabed>>,
    /// Notified whenever a frame reaches any boat (the runner waits on it).
    pub wake: Option<Arc<Notify>>,
}

/// The local bus between the boats of one fleet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusConfig {
    pub enabled: bool,
    /// Probability that one delivery is lost, 0..1.
    pub loss: f64,
    /// Boats farther apart than this (true positions) do not hear each
    /// other, m; `None`: everyone hears everyone.
    pub range_m: Option<f64>,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            loss: 0.0,
            range_m: None,
        }
    }
}

/// The link the local bus delivers on: no endpoint link has this id, so
/// nothing is ever answered onto the bus (it carries broadcasts only).
const BUS_LINK: LinkId = LinkId::MAX;

/// Links at and above this id are in-process (a coordinator or a ground
/// station of the same process, [`Boat::deliver_local`]): what a boat
/// answers on them waits in [`Boat::take_local`] instead of a socket.
/// Endpoint links count up from 1 and never reach them.
pub const LOCAL_LINKS: LinkId = LinkId::MAX - 16;

/// Whether another boat acts on `msg`: the bus carries only these.
fn for_the_bus(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::HEARTBEAT(_)
            | MavMessage::GLOBAL_POSITION_INT(_)
            | MavMessage::FOLLOW_TARGET(_)
    )
}

/// One boat: the simulated vessel, its autopilot behind the MAVLink vehicle
/// services, and its link.
pub struct Boat {
    index: usize,
    sim: SimBoat,
    vehicle: Vehicle<Autopilot>,
    endpoint: Endpoint,
    state_dir: PathBuf,
    storage: BoatStorage,
    cmd: ActuatorCommand,
    measurements: Vec<Measurement>,
    next_control_t: f64,
    rejects: RejectReporter,
    next_reject_check_t: f64,
    /// What it broadcast on this step for the other boats of the fleet.
    bus_out: Vec<MavMessage>,
    /// The signing key and last timestamp saved in the state directory
    /// (the key all zeros: signing off).
    signing_stored: Option<StoredSigning>,
    /// A failure to save the signing timestamp was told already.
    signing_save_warned: bool,
    /// Every sounding the boat sends, as CSV.
    soundings: Option<SoundingWriter>,
    tlog_path: Option<PathBuf>,
    /// With a listener in process: every message the boat broadcast, and
    /// its answers on [`LOCAL_LINKS`].
    tap: bool,
    local_out: Vec<(Option<LinkId>, MavMessage)>,
}

impl Boat {
    /// Builds boat `i` of `config` and opens its endpoint (on the current
    /// tokio runtime).
    pub async fn open(config: &FleetConfig, i: usize) -> anyhow::Result<Self> {
        let sysid = config.ports.system_id(i)?;
        let state_dir = config.state_dir.join(format!("sys{sysid:03}"));
        // A boat whose state cannot be kept still sails: the storage says so
        // at start and to every ground station, and refuses what it cannot
        // save.
        if let Err(e) = std::fs::create_dir_all(&state_dir) {
            tracing::warn!(
                sysid,
                "cannot create state directory {}: {e}",
                state_dir.display()
            );
        }
        let stem = format!("sys{sysid:03}");
        let tlog = config
            .tlog_dir
            .as_ref()
            .map(|d| fleet_link::tlog::next_path(d, &stem));
        let soundings = match (&config.sounding_dir, &tlog) {
            (Some(d), Some(t)) if Some(d) == config.tlog_dir.as_ref() => {
                Some(t.with_extension("soundings.csv"))
            }
            (Some(d), _) => Some(fleet_link::tlog::next_numbered(d, &stem, ".soundings.csv")),
            (None, _) => None,
        };
        let soundings = match soundings {
            Some(path) => Some(
                SoundingWriter::create(&path)
                    .with_context(|| format!("boat {sysid}: sounding log {}", path.display()))?,
            ),
            None => None,
        };
        let mut endpoint_config = config.ports.endpoint(i, tlog.clone())?;
        endpoint_config.tlog_max_bytes = config.tlog_max_bytes;
        endpoint_config.wake = config.wake.clone();
        let endpoint = Endpoint::open(endpoint_config)
            .await
            .with_context(|| format!("boat {sysid}"))?;
        // Every boat of the fleet lives in one local frame (the fleet's
        // home), so that they sail over one seabed.
        let frame = LocalFrame::new(config.home);
        let (at, heading) = config
            .starts
            .get(i)
            .copied()
            .unwrap_or((start_position(config.home, i), config.heading_rad));
        let start = frame.to_ned(at);
        let mut sim_config = SimConfig::aauship(config.home, boat_seed(config.seed, i));
        sim_config.dt = SIM_DT;
        sim_config.initial.x = start.north;
        sim_config.initial.y = start.east;
        sim_config.initial.psi = heading;
        if let Some(seabed) = &config.seabed {
            sim_config.environment.seabed = seabed.clone();
        }
        if let Some(origin) = config.seabed_origin {
            let o = frame.to_ned(origin);
            sim_config.environment.seabed_origin_ned = [o.north, o.east];
        }
        let sim = SimBoat::new(sim_config).map_err(|e| anyhow::anyhow!("boat {sysid}: {e}"))?;
        // Parameters and plans of the last run; SYSID_THISMAV is the fleet's.
        let mut storage = BoatStorage::new(&state_dir).with_params([crate::sim_params::PARAMS]);
        let (vehicle, signing_stored, problems) = storage.open_boat_signed(Some(sysid), sim.time());
        for p in problems {
            tracing::warn!(sysid, "{p}");
        }
        let mut endpoint = endpoint;
        if let Some(s) = signing_stored.filter(|s| !s.key.is_zero()) {
            // Signing time is UTC, never the simulation clock (see
            // `fleet_link::signing`): it continues past the stored
            // timestamp, or from the clock if that is later.
            endpoint.set_signing(Some(Signing::restart(
                s.key,
                s.timestamp,
                wall_clock_timestamp(),
            )));
            tracing::info!(sysid, "signing on (key from the state directory)");
        }
        let mut boat = Self {
            index: i,
            sim,
            vehicle,
            endpoint,
            state_dir,
            storage,
            cmd: ActuatorCommand::default(),
            measurements: Vec::with_capacity(16),
            next_control_t: 0.0,
            rejects: RejectReporter::new(REJECT_REPORT_DT),
            next_reject_check_t: 1.0,
            bus_out: Vec::new(),
            signing_stored,
            signing_save_warned: false,
            soundings,
            tlog_path: tlog,
            tap: false,
            local_out: Vec::new(),
        };
        boat.keep_signing_timestamp(false);
        Ok(boat)
    }

    /// SETUP_SIGNING was taken: the key and our timestamp are saved, then
    /// signing is turned on (off for the zero key) on every link. A key
    /// that cannot be saved changes nothing.
    fn set_signing_key(&mut self, key: SecretKey, initial_timestamp: u64) {
        let previous = self
            .endpoint
            .signing()
            .map(|s| s.timestamp())
            .max(self.signing_stored.map(|s| s.timestamp))
            .unwrap_or(0);
        let signing = Signing::set_up(key, previous, initial_timestamp, wall_clock_timestamp());
        let stored = StoredSigning {
            key,
            timestamp: signing.timestamp(),
        };
        match self.storage.save_signing(stored) {
            Ok(()) => {
                self.signing_stored = Some(stored);
                let on = !key.is_zero();
                self.endpoint.set_signing(on.then_some(signing));
                tracing::info!(sysid = self.system_id(), on, "signing set by SETUP_SIGNING");
                self.vehicle.signing_applied(Ok(on));
            }
            Err(e) => self.vehicle.signing_applied(Err(e.to_string())),
        }
    }

    /// Saves the signing timestamp when it has moved
    /// [`fleet_link::signing::SAVE_EVERY`] past the stored one, and at
    /// `stop` whenever it has moved at all, so that a restart continues
    /// from it (see [`fleet_link::signing`]).
    fn keep_signing_timestamp(&mut self, stop: bool) {
        let (Some(signing), Some(stored)) = (self.endpoint.signing(), self.signing_stored) else {
            return;
        };
        let timestamp = if stop && signing.timestamp() > stored.timestamp {
            signing.timestamp()
        } else {
            let Some(t) = signing.to_store(stored.timestamp) else {
                return;
            };
            t
        };
        let next = StoredSigning {
            key: stored.key,
            timestamp,
        };
        match self.storage.save_signing(next) {
            Ok(()) => {
                self.signing_stored = Some(next);
                self.signing_save_warned = false;
            }
            Err(e) if !self.signing_save_warned => {
                self.signing_save_warned = true;
                tracing::error!(sysid = self.system_id(), "signing timestamp not saved: {e}");
                self.vehicle
                    .text(Severity::Error, "Signing timestamp not saved");
            }
            Err(_) => {}
        }
    }

    /// At a clean stop: what is buffered goes to disk and the signing
    /// timestamp is saved.
    pub fn close(&mut self) {
        self.keep_signing_timestamp(true);
        self.flush();
    }

    pub fn system_id(&self) -> u8 {
        self.endpoint.me().system_id
    }

    pub fn index(&self) -> usize {
        self.index
    }

    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    pub fn truth(&self) -> &Truth {
        self.sim.truth()
    }

    pub fn autopilot(&self) -> &Autopilot {
        self.vehicle.backend()
    }

    pub fn vehicle(&self) -> &Vehicle<Autopilot> {
        &self.vehicle
    }

    pub fn state_dir(&self) -> &Path {
        &self.state_dir
    }

    /// Answers what the link brought since the last step, at the current sim
    /// time and without advancing it: the runner calls this while it waits
    /// for the wall clock, so that a request is answered in about a
    /// millisecond rather than at the next step.
    pub fn service_link(&mut self) {
        let now = self.sim.time();
        self.receive(now);
        self.transmit(now);
    }

    fn receive(&mut self, now: f64) {
        while let Some(inbound) = self.endpoint.try_recv() {
            let handled =
                self.vehicle
                    .handle_frame_on(now, inbound.link, inbound.trusted, &inbound.frame);
            match handled {
                // Answered field by field: nothing lost.
                Ok(()) | Err(DecodeError::InvalidEnum { .. }) => {}
                Err(e) => {
                    tracing::debug!(sysid = self.system_id(), "frame not decoded: {e}");
                    self.endpoint.count_undecodable(inbound.transport);
                }
            }
        }
    }

    /// Saves what the vehicle asks to keep, then sends what it has to send
    /// (in that order, so a plan is on disk before its MISSION_ACK leaves).
    fn transmit(&mut self, t: f64) {
        while let Some(event) = self.vehicle.poll_event() {
            match event {
                VehicleEvent::SigningKey {
                    key,
                    initial_timestamp,
                } => self.set_signing_key(key, initial_timestamp),
                e => self.persist(&e),
            }
        }
        self.keep_signing_timestamp(false);
        while let Some(out) = self.vehicle.poll_transmit(t) {
            if let Some(MavMessage::STATUSTEXT(st)) = out.msg.typed() {
                log_statustext(self.system_id(), t, st);
            }
            match out.to {
                None => {
                    let typed = out.msg.typed();
                    if let Some(MavMessage::WATER_DEPTH(w)) = typed {
                        self.log_sounding(w);
                    }
                    if let (true, Some(m)) = (self.tap, typed) {
                        self.local_out.push((None, m.clone()));
                    }
                    if let Some(m) = typed.filter(|m| for_the_bus(m)) {
                        self.bus_out.push(m.clone());
                    }
                    self.endpoint.send_any(&out.msg);
                    // The truth at the instant of the estimate: a client
                    // pairs SIM_STATE with the GLOBAL_POSITION_INT before
                    // it, and so with its `time_boot_ms`.
                    if matches!(typed, Some(MavMessage::GLOBAL_POSITION_INT(_))) {
                        self.endpoint.send(&sim_state(self.sim.truth()));
                    }
                }
                Some(to) if to.link >= LOCAL_LINKS && to.link != BUS_LINK => {
                    if let Some(m) = out.msg.typed() {
                        self.local_out.push((Some(to.link), m.clone()));
                    }
                }
                Some(to) => self.endpoint.send_to(to.link, &out.msg),
            }
        }
    }

    /// Advances this boat by one simulation step, to `self.sim.time() + SIM_DT`.
    pub fn step(&mut self) {
        let now = self.sim.time();
        self.receive(now);
        self.sim.step(&self.cmd, &mut self.measurements);
        let faults = SimFaults::from_params(self.vehicle.backend().params());
        for mut m in self.measurements.drain(..) {
            if faults.apply(&mut m) {
                self.vehicle.backend_mut().handle_measurement(&m);
            }
        }
        let t = self.sim.time();
        // Half a step of slack: times are multiples of SIM_DT up to rounding.
        let due = |next: f64| t + 0.5 * SIM_DT >= next;
        if due(self.next_control_t) {
            self.cmd = self.vehicle.backend_mut().step(t);
            self.next_control_t += CONTROL_DT;
        }
        if due(self.next_reject_check_t) {
            self.next_reject_check_t += 1.0;
            self.report_rejects(t);
        }
        self.transmit(t);
    }

    /// Saves what the vehicle asks to keep. A failure is told to the
    /// operator and the log; the boat sails on with its state in memory.
    fn persist(&mut self, event: &VehicleEvent) {
        if let Err(e) = self.storage.persist(&self.vehicle, event) {
            tracing::error!(sysid = self.system_id(), "state not saved: {e}");
            self.vehicle
                .text(Severity::Error, &format!("State not saved: {e}"));
            if let VehicleEvent::MissionChanged { mission_type, .. } = event {
                self.vehicle.plan_not_saved(self.sim.time(), *mission_type);
            }
        } else if let VehicleEvent::MissionChanged { mission_type, plan } = event {
            tracing::info!(
                sysid = self.system_id(),
                ?mission_type,
                items = plan.items.len(),
                "plan accepted and saved"
            );
        }
    }

    /// Tells the operator (STATUSTEXT) and the log about rejected frames.
    fn report_rejects(&mut self, t: f64) {
        let counts = self.endpoint.counts();
        if let Some(text) = self.rejects.poll(t, &counts) {
            tracing::warn!(sysid = self.system_id(), "{text} ({counts})");
            self.vehicle.text(Severity::Warning, &text);
        }
    }

    /// Keeps what the boat broadcasts and answers on [`LOCAL_LINKS`] for
    /// [`Boat::take_local`] (a listener in the same process).
    pub fn set_tap(&mut self, on: bool) {
        self.tap = on;
        self.local_out.clear();
    }

    /// A message from a listener in process, as if it came on `from.link`
    /// (one of [`LOCAL_LINKS`]), at the boat's current time.
    pub fn deliver_local(&mut self, from: Origin, msg: &MavMessage) {
        let now = self.sim.time();
        self.vehicle.handle(now, from, msg);
    }

    /// What the boat sent since the last call: broadcasts (`None`) and
    /// answers on a local link.
    pub fn take_local(&mut self, out: &mut Vec<(Option<LinkId>, MavMessage)>) {
        out.append(&mut self.local_out);
    }

    /// Writes a sounding the boat sent to its log; a log that fails is
    /// closed and told once.
    fn log_sounding(&mut self, w: &fleet_link::dialect::WATER_DEPTH_DATA) {
        let Some(log) = self.soundings.as_mut() else {
            return;
        };
        let s = Sounding::from_water_depth(self.endpoint.me().system_id, w);
        if let Err(e) = log.write(&s) {
            tracing::error!(
                sysid = s.system_id,
                "sounding log {} closed: {e}",
                log.path().display()
            );
            self.vehicle
                .text(Severity::Error, "Sounding log failed: soundings not logged");
            self.soundings = None;
        }
    }

    /// This start's tlog.
    pub fn tlog_path(&self) -> Option<&Path> {
        self.tlog_path.as_deref()
    }

    /// Soundings logged so far.
    pub fn soundings_logged(&self) -> u64 {
        self.soundings.as_ref().map_or(0, SoundingWriter::count)
    }

    /// The sounding log's path.
    pub fn sounding_log(&self) -> Option<&Path> {
        self.soundings.as_ref().map(SoundingWriter::path)
    }

    /// Pushes buffered log records to disk.
    pub fn flush(&mut self) {
        self.endpoint.flush();
        if let Some(log) = self.soundings.as_mut() {
            if let Err(e) = log.flush() {
                tracing::error!(sysid = self.system_id(), "sounding log closed: {e}");
                self.soundings = None;
            }
        }
    }
}

/// Failsafes, fence breaches, pre-arm refusals and other warnings the boat
/// tells its ground stations go to the log too (severity NOTICE and worse:
/// ArduPilot says "Fence Breached" at NOTICE).
fn log_statustext(sysid: u8, t: f64, st: &fleet_link::dialect::STATUSTEXT_DATA) {
    use fleet_link::dialect::MavSeverity;
    if (st.severity as u8) > MavSeverity::MAV_SEVERITY_NOTICE as u8 {
        return;
    }
    let text = st.text.to_str().unwrap_or("(not UTF-8)");
    match st.severity {
        MavSeverity::MAV_SEVERITY_NOTICE => tracing::info!(sysid, t, "{text}"),
        MavSeverity::MAV_SEVERITY_WARNING => tracing::warn!(sysid, t, "{text}"),
        _ => tracing::error!(sysid, t, severity = ?st.severity, "{text}"),
    }
}

/// SIM_STATE: the vessel's truth. Attitude and rates from the model,
/// velocity over ground in NED, and the accelerometer's view (specific force
/// in the body frame: at rest it reads -9.81 m/s^2 on z).
pub fn sim_state(truth: &Truth) -> MavMessage {
    let [_, _, roll, pitch, yaw] = truth.eta;
    let [_, _, p, q, r] = truth.nu;
    let [u_dot, v_dot, ..] = truth.nu_dot;
    let (sr, cr) = (roll * 0.5).sin_cos();
    let (sp, cp) = (pitch * 0.5).sin_cos();
    let (sy, cy) = (yaw * 0.5).sin_cos();
    let yaw_wrapped = yaw.sin().atan2(yaw.cos());
    let g = 9.80665;
    let (lat_e7, lon_e7) = truth.geo.to_e7();
    MavMessage::SIM_STATE(SIM_STATE_DATA {
        q1: (cr * cp * cy + sr * sp * sy) as f32,
        q2: (sr * cp * cy - cr * sp * sy) as f32,
        q3: (cr * sp * cy + sr * cp * sy) as f32,
        q4: (cr * cp * sy - sr * sp * cy) as f32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw_wrapped as f32,
        xacc: (u_dot + g * pitch.sin()) as f32,
        yacc: (v_dot - g * pitch.cos() * roll.sin()) as f32,
        zacc: (-g * pitch.cos() * roll.cos()) as f32,
        xgyro: p as f32,
        ygyro: q as f32,
        zgyro: r as f32,
        lat: truth.geo.lat_deg as f32,
        lon: truth.geo.lon_deg as f32,
        alt: truth.geo.alt_m as f32,
        std_dev_horz: 0.0,
        std_dev_vert: 0.0,
        vn: truth.v_ground_ned[0] as f32,
        ve: truth.v_ground_ned[1] as f32,
        vd: 0.0,
        lat_int: lat_e7,
        lon_int: lon_e7,
    })
}

/// Every boat of a run.
pub struct Fleet {
    boats: Vec<Boat>,
    steps: u64,
    bus: BusConfig,
    bus_rng: ChaCha8Rng,
}

impl Fleet {
    /// Opens every boat; the first failure (a port taken, a directory that
    /// cannot be made) stops it with the boat named.
    pub async fn open(config: &FleetConfig) -> anyhow::Result<Self> {
        anyhow::ensure!(
            (1..=254).contains(&config.ships),
            "--ships must be 1..=254 (system ids 1..=254), got {}",
            config.ships
        );
        if let Some(dir) = &config.tlog_dir {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create tlog directory {}", dir.display()))?;
        }
        if let Some(dir) = &config.sounding_dir {
            std::fs::create_dir_all(dir).with_context(|| {
                format!("cannot create sounding log directory {}", dir.display())
            })?;
        }
        config.ports.system_id(config.ships - 1)?;
        let mut boats = Vec::with_capacity(config.ships);
        for i in 0..config.ships {
            boats.push(Boat::open(config, i).await?);
        }
        Ok(Self {
            boats,
            steps: 0,
            bus: BusConfig::default(),
            bus_rng: ChaCha8Rng::seed_from_u64(config.seed ^ 0x6275_7300),
        })
    }

    /// Sets the local bus between the boats (on, lossless, unlimited range
    /// by default).
    pub fn set_bus(&mut self, bus: BusConfig) {
        self.bus = bus;
    }

    /// Advances every boat by one [`SIM_DT`], then carries what they
    /// broadcast to each other.
    pub fn step(&mut self) {
        for b in &mut self.boats {
            b.step();
        }
        self.steps += 1;
        self.deliver_bus();
    }

    fn deliver_bus(&mut self) {
        if !self.bus.enabled {
            for b in &mut self.boats {
                b.bus_out.clear();
            }
            return;
        }
        let t = self.time();
        for i in 0..self.boats.len() {
            if self.boats[i].bus_out.is_empty() {
                continue;
            }
            let out = std::mem::take(&mut self.boats[i].bus_out);
            let from = Origin::new(Addr::new(self.boats[i].system_id(), 1), BUS_LINK);
            let p = self.boats[i].truth().geo;
            for j in 0..self.boats.len() {
                if j == i {
                    continue;
                }
                let q = self.boats[j].truth().geo;
                if self
                    .bus
                    .range_m
                    .is_some_and(|r| mission::geo::haversine_m(p, q) > r)
                {
                    continue;
                }
                for msg in &out {
                    if self.bus.loss > 0.0 && self.bus_rng.gen::<f64>() < self.bus.loss {
                        continue;
                    }
                    self.boats[j].vehicle.handle(t, from, msg);
                }
            }
            let mut out = out;
            out.clear();
            self.boats[i].bus_out = out;
        }
    }

    /// Answers every boat's link without advancing time ([`Boat::service_link`]).
    pub fn service_link(&mut self) {
        for b in &mut self.boats {
            b.service_link();
        }
    }

    /// Sim time, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * SIM_DT
    }

    pub fn boats(&self) -> &[Boat] {
        &self.boats
    }

    pub fn boats_mut(&mut self) -> &mut [Boat] {
        &mut self.boats
    }

    /// True while any boat has a client attached.
    pub fn has_clients(&self) -> bool {
        self.boats.iter().any(|b| b.endpoint.has_clients())
    }

    pub fn flush(&mut self) {
        for b in &mut self.boats {
            b.flush();
        }
    }

    /// At a clean stop: every boat's logs flushed and signing timestamp
    /// saved.
    pub fn close(&mut self) {
        for b in &mut self.boats {
            b.close();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_follow_the_px4_and_ardupilot_conventions_and_skip_the_gcs_port() {
        let p = PortPlan::default();
        let out: Vec<u16> = (0..13)
            .map(|i| p.udp_out_port(i).unwrap().unwrap())
            .collect();
        assert_eq!(
            out,
            vec![
                14540, 14541, 14542, 14543, 14544, 14545, 14546, 14547, 14548, 14549, 14560, 14561,
                14562
            ]
        );
        let c = p.endpoint(2, None).unwrap();
        assert_eq!(c.me.system_id, 3);
        let Transport::Udp { bind, destinations } = &c.transports[0] else {
            panic!("UDP first")
        };
        assert_eq!(bind.port(), 18572);
        assert!(
            bind.ip().is_loopback(),
            "loopback unless --bind says otherwise"
        );
        let dests: Vec<u16> = destinations.iter().map(|a| a.port()).collect();
        assert_eq!(dests, vec![14542, 14550]);
        assert_eq!(
            c.transports[1],
            Transport::TcpIn {
                listen: "127.0.0.1:5780".parse().unwrap()
            }
        );
    }

    #[test]
    fn a_second_process_with_first_sysid_5_takes_the_next_slots() {
        let p = PortPlan {
            first_sysid: 5,
            ..PortPlan::default()
        };
        assert_eq!(p.system_id(0).unwrap(), 5);
        assert_eq!(p.udp_out_port(0).unwrap().unwrap(), 14544);
        let c = p.endpoint(1, None).unwrap();
        assert_eq!(c.me.system_id, 6);
        assert_eq!(
            c.transports[1],
            Transport::TcpIn {
                listen: "127.0.0.1:5810".parse().unwrap()
            }
        );
    }

    #[test]
    fn system_ids_stop_at_254() {
        let p = PortPlan::default();
        assert_eq!(p.system_id(0).unwrap(), 1);
        assert_eq!(p.system_id(253).unwrap(), 254);
        assert!(p.system_id(254).is_err());
        let late = PortPlan {
            first_sysid: 250,
            ..PortPlan::default()
        };
        assert!(late.system_id(4).is_ok());
        assert!(late.system_id(5).is_err());
    }

    #[test]
    fn a_port_past_65535_is_an_error_not_a_wrap() {
        let p = PortPlan {
            tcp_base: Some(65000),
            ..PortPlan::default()
        };
        let err = p.endpoint(100, None).unwrap_err();
        assert!(err.to_string().contains("past 65535"), "{err}");
    }

    #[test]
    fn boats_start_on_a_grid_spacing_apart() {
        let home = Geo {
            lat_deg: 57.05,
            lon_deg: 9.92,
            alt_m: 0.0,
        };
        let frame = LocalFrame::new(home);
        let at = |i| frame.to_ned(start_position(home, i));
        assert!(at(0).north.abs() < 1e-6 && at(0).east.abs() < 1e-6);
        assert!((at(1).east - SPACING_M).abs() < 1e-6, "{:?}", at(1));
        assert!(at(1).north.abs() < 1e-6);
        assert!((at(10).north + SPACING_M).abs() < 1e-6, "{:?}", at(10));
        assert!((at(13).east - 3.0 * SPACING_M).abs() < 1e-6);
        assert_ne!(boat_seed(1, 0), boat_seed(1, 1));
    }

    #[test]
    fn sim_state_carries_the_truth() {
        let home = Geo {
            lat_deg: 57.05,
            lon_deg: 9.92,
            alt_m: 0.0,
        };
        let mut cfg = SimConfig::aauship(home, 3);
        cfg.initial.psi = 0.5 + 2.0 * std::f64::consts::TAU;
        let mut sim = SimBoat::new(cfg).unwrap();
        let mut out = Vec::new();
        sim.step(&ActuatorCommand::mains(200.0, 200.0), &mut out);
        let truth = *sim.truth();
        let MavMessage::SIM_STATE(s) = sim_state(&truth) else {
            panic!("SIM_STATE expected")
        };
        assert!((s.yaw - 0.5).abs() < 1e-3, "yaw wrapped: {}", s.yaw);
        assert!((f64::from(s.lat) - 57.05).abs() < 1e-4);
        assert_eq!(s.lat_int, truth.geo.to_e7().0);
        assert!((s.lat_int as f64 * 1e-7 - 57.05).abs() < 1e-6);
        let norm = s.q1 * s.q1 + s.q2 * s.q2 + s.q3 * s.q3 + s.q4 * s.q4;
        assert!((norm - 1.0).abs() < 1e-5);
        // Quaternion yaw matches the Euler yaw.
        let yaw_q =
            (2.0 * (s.q1 * s.q4 + s.q2 * s.q3)).atan2(1.0 - 2.0 * (s.q3 * s.q3 + s.q4 * s.q4));
        assert!((yaw_q - s.yaw).abs() < 1e-4);
        assert!(
            (s.zacc + 9.80665).abs() < 0.2,
            "level boat: zacc {}",
            s.zacc
        );
        assert_eq!(s.vn, truth.v_ground_ned[0] as f32);
    }
}
