//! A flotilla on virtual time: N closed-loop boats (vessel, sensors, the
//! whole autopilot and its MAVLink vehicle services), a coordinator running
//! the virtual leader, and a simulated network between them with seeded
//! loss, latency, range and blackouts. Fast and deterministic: nothing
//! here sleeps, opens a socket or reads a clock, and the same seed gives
//! the same run bit for bit.
//!
//! What a vehicle sends ([`Vehicle::poll_transmit`]) is encoded as a
//! MAVLink 2 frame, carried by the network and decoded by every receiver
//! (CRC checked), so boats hear each other's GLOBAL_POSITION_INT the way
//! they would on the seed's shared Wi-Fi. The formation messages (slot
//! assignment, virtual-leader state, formation status) are carried as
//! their plain values until the fleet dialect has them, through the same
//! network with the same loss and latency.
//!
//! Boat `i` is system `i + 1`; the coordinator is [`COORDINATOR_SYSID`]
//! and a scripted ground station [`GCS_SYSID`].

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use autopilot::autopilot::Autopilot;
use autopilot::formation::{FormationStatus, SlotAssignment, VirtualLeader, VirtualLeaderState};
use autopilot::params::ParamStore;
use autopilot::sensors::{ActuatorCommand, Measurement};
use autopilot::vehicle::boat::{boat_vehicle, param_defs};
use autopilot::vehicle::Vehicle;
use fleet_link::dialect::{MavMessage, MavResult};
use fleet_link::{Addr, FrameDecoder, LinkId, RawFrame};
use mission::geo::Geo;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::boat::{InitialState, SimBoat, SimConfig, SimError, Truth};

/// Simulation step, s (the vessel's 100 Hz).
pub const SIM_DT: f64 = 0.01;
/// The autopilot steps every this many simulation steps (20 Hz).
pub const CONTROL_EVERY: u64 = 5;
/// A boat broadcasts its formation status every this many steps (5 Hz).
pub const STATUS_EVERY: u64 = 20;
/// The coordinator broadcasts the leader's state every this many steps (10 Hz).
pub const LEADER_EVERY: u64 = 10;
/// ... and every slot assignment every this many (1 Hz: the network loses some).
pub const ASSIGN_EVERY: u64 = 100;
/// System id of the coordinator that runs the virtual leader.
pub const COORDINATOR_SYSID: u8 = 250;
/// System id of the scripted ground station.
pub const GCS_SYSID: u8 = 255;

/// The network between the boats and the coordinator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetConfig {
    /// Probability that one delivery is lost, 0..1.
    pub loss: f64,
    /// Latency of a delivery, uniform in `[min, max]`, s.
    pub latency_min_s: f64,
    pub latency_max_s: f64,
    /// Boats farther apart than this do not hear each other, m (`None`:
    /// everyone hears everyone, the seed's assumption). The coordinator is
    /// ashore, in reach of every boat.
    pub range_m: Option<f64>,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self {
            loss: 0.0,
            latency_min_s: 0.01,
            latency_max_s: 0.05,
            range_m: None,
        }
    }
}

/// Something that goes wrong with one boat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Failure {
    /// Its radio is dead in `[start, end)`: it hears nothing and is not
    /// heard (its autopilot runs on).
    Blackout { start: f64, end: f64 },
    /// Its propellers stop from `start` on; it keeps talking.
    StopDead { start: f64 },
}

/// One boat of the flotilla.
#[derive(Debug, Clone)]
pub struct BoatSpec {
    /// Where it starts, m north and east of home, and its heading, rad.
    pub north: f64,
    pub east: f64,
    pub heading: f64,
    /// Parameters set before start, over the defaults.
    pub params: Vec<(&'static str, f32)>,
    pub failures: Vec<Failure>,
    /// The water's current where it sails, m/s north and east.
    pub current_ned: [f64; 2],
}

impl BoatSpec {
    pub fn at(north: f64, east: f64, heading: f64) -> Self {
        Self {
            north,
            east,
            heading,
            params: Vec::new(),
            failures: Vec::new(),
            current_ned: [0.0; 2],
        }
    }
}

/// What a flotilla is built from.
#[derive(Debug, Clone)]
pub struct FlotillaConfig {
    pub home: Geo,
    pub seed: u64,
    pub net: NetConfig,
    pub boats: Vec<BoatSpec>,
}

/// What travels on the network.
#[derive(Debug, Clone)]
enum Payload {
    /// An encoded MAVLink 2 frame.
    Frame(Vec<u8>),
    Assignment(SlotAssignment),
    Leader(VirtualLeaderState),
    Status(FormationStatus),
}

/// Where a delivery goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Node {
    Boat(usize),
    Coordinator,
}

#[derive(Debug, Clone)]
struct Delivery {
    at: f64,
    seq: u64,
    from: u8,
    to: Node,
    payload: Payload,
}

impl PartialEq for Delivery {
    fn eq(&self, o: &Self) -> bool {
        self.seq == o.seq
    }
}
impl Eq for Delivery {}
impl PartialOrd for Delivery {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Delivery {
    /// Earliest first out of the max-heap: reversed.
    fn cmp(&self, o: &Self) -> Ordering {
        o.at.total_cmp(&self.at).then(o.seq.cmp(&self.seq))
    }
}

/// Counts of what the network did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NetStats {
    pub sent: u64,
    pub delivered: u64,
    pub lost: u64,
    pub blacked_out: u64,
    pub out_of_range: u64,
    pub undecodable: u64,
}

/// The link a frame from system `sysid` arrives on: each sender is a link
/// of its own, so a boat's answer goes back to the one that asked.
fn link_of(sysid: u8) -> LinkId {
    LinkId::from(sysid)
}

/// A boat: the simulated vessel and its vehicle.
pub struct FlotillaBoat {
    pub sim: SimBoat,
    pub vehicle: Vehicle<Autopilot>,
    cmd: ActuatorCommand,
    buf: Vec<Measurement>,
    decoder: FrameDecoder,
    sequence: u8,
    failures: Vec<Failure>,
}

impl FlotillaBoat {
    pub fn system_id(&self) -> u8 {
        self.vehicle.identity().system_id
    }

    pub fn autopilot(&self) -> &Autopilot {
        self.vehicle.backend()
    }

    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        self.vehicle.backend_mut()
    }

    pub fn truth(&self) -> &Truth {
        self.sim.truth()
    }

    /// True position north, east of home, m.
    pub fn true_pos(&self) -> Vector2<f64> {
        let e = self.sim.truth().eta;
        Vector2::new(e[0], e[1])
    }

    /// True velocity over ground, m/s.
    pub fn true_vel(&self) -> Vector2<f64> {
        let v = self.sim.truth().v_ground_ned;
        Vector2::new(v[0], v[1])
    }

    /// Adds a failure (from the scenario, while it runs).
    pub fn set_failure(&mut self, f: Failure) {
        self.failures.push(f);
    }

    pub fn blacked_out(&self, t: f64) -> bool {
        self.failures.iter().any(|f| match *f {
            Failure::Blackout { start, end } => t >= start && t < end,
            Failure::StopDead { .. } => false,
        })
    }

    pub fn stopped_dead(&self, t: f64) -> bool {
        self.failures.iter().any(|f| match *f {
            Failure::StopDead { start } => t >= start,
            Failure::Blackout { .. } => false,
        })
    }

    fn encode(&mut self, msg: &fleet_link::AnyMessage) -> Vec<u8> {
        let from = Addr::new(self.system_id(), self.vehicle.identity().component_id);
        let frame = msg.encode(from, self.sequence);
        self.sequence = self.sequence.wrapping_add(1);
        frame.bytes().to_vec()
    }

    /// Feeds received bytes to the vehicle, frame by frame; the frames that
    /// could not be read are counted in `undecodable`.
    fn receive(&mut self, t: f64, bytes: &[u8], undecodable: &mut u64) {
        self.decoder.push(bytes);
        while let Some(r) = self.decoder.next_frame() {
            match r {
                Ok(frame) => {
                    let link = link_of(frame.sender().system_id);
                    if self.vehicle.handle_frame(t, link, &frame).is_err() {
                        *undecodable += 1;
                    }
                }
                Err(_) => *undecodable += 1,
            }
        }
    }
}

/// The coordinator: the virtual leader and the slots it hands out.
pub struct Coordinator {
    pub leader: VirtualLeader,
    pub assignments: Vec<SlotAssignment>,
}

/// The whole flotilla.
pub struct Flotilla {
    pub boats: Vec<FlotillaBoat>,
    pub coordinator: Option<Coordinator>,
    pub net: NetConfig,
    queue: BinaryHeap<Delivery>,
    next_seq: u64,
    rng: ChaCha8Rng,
    steps: u64,
    pub stats: NetStats,
    /// What the boats sent to the scripted ground station (acks, texts).
    pub gcs_inbox: Vec<(u8, MavMessage)>,
    gcs_sequence: u8,
}

/// A per-boat seed from the flotilla's.
pub fn boat_seed(seed: u64, i: usize) -> u64 {
    crate::fleet::boat_seed(seed, i)
}

impl Flotilla {
    pub fn new(cfg: &FlotillaConfig) -> Result<Self, String> {
        let mut boats = Vec::with_capacity(cfg.boats.len());
        for (i, spec) in cfg.boats.iter().enumerate() {
            let sysid = u8::try_from(i + 1)
                .ok()
                .filter(|s| *s < GCS_SYSID)
                .ok_or_else(|| format!("boat {i} would need system id {}, past 254", i + 1))?;
            let mut sc = SimConfig::aauship(cfg.home, boat_seed(cfg.seed, i));
            sc.dt = SIM_DT;
            sc.initial = InitialState {
                x: spec.north,
                y: spec.east,
                psi: spec.heading,
                ..Default::default()
            };
            sc.environment.current.north_mps = spec.current_ned[0];
            sc.environment.current.east_mps = spec.current_ned[1];
            let sim = SimBoat::new(sc).map_err(|e: SimError| format!("boat {sysid}: {e}"))?;
            let mut params = ParamStore::new(param_defs());
            params
                .set("SYSID_THISMAV", f32::from(sysid))
                .map_err(|e| e.to_string())?;
            for (name, v) in &spec.params {
                params
                    .set(name, *v)
                    .map_err(|e| format!("boat {sysid}: {e}"))?;
            }
            boats.push(FlotillaBoat {
                sim,
                vehicle: boat_vehicle(params, Vec::new(), 0.0),
                cmd: ActuatorCommand::default(),
                buf: Vec::with_capacity(16),
                decoder: FrameDecoder::new(),
                sequence: 0,
                failures: spec.failures.clone(),
            });
        }
        Ok(Self {
            boats,
            coordinator: None,
            net: cfg.net,
            queue: BinaryHeap::new(),
            next_seq: 0,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x6E65_7477_6F72_6B00),
            steps: 0,
            stats: NetStats::default(),
            gcs_inbox: Vec::new(),
            gcs_sequence: 0,
        })
    }

    /// Simulation time, s.
    pub fn t(&self) -> f64 {
        self.steps as f64 * SIM_DT
    }

    /// Puts a coordinator with `leader` and `assignments` on the network.
    pub fn set_coordinator(&mut self, leader: VirtualLeader, assignments: Vec<SlotAssignment>) {
        self.coordinator = Some(Coordinator {
            leader,
            assignments,
        });
    }

    fn in_range(&self, from: Option<usize>, to: Option<usize>) -> bool {
        match (self.net.range_m, from, to) {
            (Some(r), Some(a), Some(b)) => {
                (self.boats[a].true_pos() - self.boats[b].true_pos()).norm() <= r
            }
            _ => true,
        }
    }

    fn dead_radio(&self, i: Option<usize>, t: f64) -> bool {
        i.is_some_and(|i| self.boats[i].blacked_out(t))
    }

    /// Sends `payload` from `from` (a boat index, or the coordinator) to `to`.
    fn send(&mut self, from: Option<usize>, from_id: u8, to: Node, payload: Payload) {
        let t = self.t();
        self.stats.sent += 1;
        let to_i = match to {
            Node::Boat(i) => Some(i),
            Node::Coordinator => None,
        };
        if self.dead_radio(from, t) || self.dead_radio(to_i, t) {
            self.stats.blacked_out += 1;
            return;
        }
        if !self.in_range(from, to_i) {
            self.stats.out_of_range += 1;
            return;
        }
        // Drawn for every delivery, lost or not, so that a change of the
        // loss rate does not shift the latencies of the others.
        let lost = self.rng.gen::<f64>() < self.net.loss;
        let lat = self
            .rng
            .gen_range(self.net.latency_min_s..=self.net.latency_max_s.max(self.net.latency_min_s));
        if lost {
            self.stats.lost += 1;
            return;
        }
        self.next_seq += 1;
        self.queue.push(Delivery {
            at: t + lat,
            seq: self.next_seq,
            from: from_id,
            to,
            payload,
        });
    }

    /// Sends to every boat but `from`.
    fn broadcast(&mut self, from: Option<usize>, from_id: u8, payload: Payload) {
        for j in 0..self.boats.len() {
            if Some(j) != from {
                self.send(from, from_id, Node::Boat(j), payload.clone());
            }
        }
    }

    fn deliver_due(&mut self) {
        let t = self.t();
        while self.queue.peek().is_some_and(|d| d.at <= t + 1e-9) {
            let Some(d) = self.queue.pop() else { break };
            let to_i = match d.to {
                Node::Boat(i) => Some(i),
                Node::Coordinator => None,
            };
            // A radio that died while the message was in the air.
            if self.dead_radio(to_i, t) {
                self.stats.blacked_out += 1;
                continue;
            }
            self.stats.delivered += 1;
            match (d.to, d.payload) {
                (Node::Boat(i), Payload::Frame(bytes)) => {
                    self.boats[i].receive(t, &bytes, &mut self.stats.undecodable);
                }
                (Node::Boat(i), Payload::Assignment(a)) => {
                    let b = &mut self.boats[i];
                    let own = a.target_system == b.system_id();
                    b.autopilot_mut().handle_slot_assignment(a, own);
                }
                (Node::Boat(i), Payload::Leader(s)) => {
                    self.boats[i]
                        .autopilot_mut()
                        .handle_leader_state(t, d.from, &s);
                }
                (Node::Coordinator, Payload::Status(s)) => {
                    if let Some(c) = self.coordinator.as_mut() {
                        c.leader.handle_status(t, d.from, &s);
                    }
                }
                _ => {}
            }
        }
    }

    /// A message from the scripted ground station to boat `i`, encoded and
    /// delivered at once (a reliable link); the replies land in
    /// [`Flotilla::gcs_inbox`].
    pub fn gcs_send(&mut self, i: usize, msg: &MavMessage) {
        let frame = RawFrame::encode(Addr::new(GCS_SYSID, 190), self.gcs_sequence, msg);
        self.gcs_sequence = self.gcs_sequence.wrapping_add(1);
        let t = self.t();
        self.boats[i].receive(t, frame.bytes(), &mut self.stats.undecodable);
        self.transmit(i);
    }

    /// Drains boat `i`'s vehicle onto the network.
    fn transmit(&mut self, i: usize) {
        let t = self.t();
        while self.boats[i].vehicle.poll_event().is_some() {}
        while let Some(out) = self.boats[i].vehicle.poll_transmit(t) {
            let from_id = self.boats[i].system_id();
            match out.to {
                Some(to) if to.link == link_of(GCS_SYSID) => {
                    if let Some(m) = out.msg.typed() {
                        self.gcs_inbox.push((from_id, m.clone()));
                    }
                }
                Some(to) => {
                    let to_boat = self
                        .boats
                        .iter()
                        .position(|b| link_of(b.system_id()) == to.link);
                    if let Some(j) = to_boat {
                        let bytes = self.boats[i].encode(&out.msg);
                        self.send(Some(i), from_id, Node::Boat(j), Payload::Frame(bytes));
                    }
                }
                None => {
                    if let Some(m @ (MavMessage::STATUSTEXT(_) | MavMessage::COMMAND_ACK(_))) =
                        out.msg.typed()
                    {
                        self.gcs_inbox.push((from_id, m.clone()));
                    }
                    let bytes = self.boats[i].encode(&out.msg);
                    self.broadcast(Some(i), from_id, Payload::Frame(bytes));
                }
            }
        }
    }

    /// One simulation step of every boat and the coordinator.
    pub fn step(&mut self) {
        self.deliver_due();
        self.steps += 1;
        let t = self.t();
        let control = self.steps.is_multiple_of(CONTROL_EVERY);
        for i in 0..self.boats.len() {
            {
                let b = &mut self.boats[i];
                b.buf.clear();
                let cmd = if b.stopped_dead(t) {
                    ActuatorCommand::default()
                } else {
                    b.cmd
                };
                b.sim.step(&cmd, &mut b.buf);
                for m in &b.buf {
                    b.vehicle.backend_mut().handle_measurement(m);
                }
                if control {
                    b.cmd = b.vehicle.backend_mut().step(t);
                }
            }
            // The vehicle's streams run at 10 Hz at most: serviced with the
            // control step, replies leave within 50 ms.
            if control {
                self.transmit(i);
            }
            if self.steps.is_multiple_of(STATUS_EVERY) && self.coordinator.is_some() {
                let b = &self.boats[i];
                if let Some(s) = b.autopilot().formation_status(t) {
                    let id = b.system_id();
                    self.send(Some(i), id, Node::Coordinator, Payload::Status(s));
                }
            }
        }
        if self.steps.is_multiple_of(LEADER_EVERY) {
            if let Some(c) = self.coordinator.as_mut() {
                let s = c.leader.step(t);
                self.broadcast(None, COORDINATOR_SYSID, Payload::Leader(s));
            }
        }
        if self.steps % ASSIGN_EVERY == 1 {
            let assignments = self
                .coordinator
                .as_ref()
                .map(|c| c.assignments.clone())
                .unwrap_or_default();
            for a in assignments {
                self.broadcast(None, COORDINATOR_SYSID, Payload::Assignment(a));
            }
        }
    }

    /// Steps for `seconds`, calling `each` after every control step.
    pub fn run_for(&mut self, seconds: f64, mut each: impl FnMut(&Flotilla)) {
        let end = self.t() + seconds;
        while self.t() < end - 1e-9 {
            self.step();
            if self.steps.is_multiple_of(CONTROL_EVERY) {
                each(self);
            }
        }
    }

    /// Steps until `done` holds (checked after every control step) or
    /// `max_s` have passed; true if it held.
    pub fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&Flotilla) -> bool) -> bool {
        let end = self.t() + max_s;
        while self.t() < end - 1e-9 {
            self.step();
            if self.steps.is_multiple_of(CONTROL_EVERY) && done(self) {
                return true;
            }
        }
        false
    }

    /// The smallest true distance between any two boats now, m, and the pair.
    pub fn min_separation(&self) -> (f64, usize, usize) {
        let mut best = (f64::INFINITY, 0, 0);
        for a in 0..self.boats.len() {
            for b in (a + 1)..self.boats.len() {
                let d = (self.boats[a].true_pos() - self.boats[b].true_pos()).norm();
                if d < best.0 {
                    best = (d, a, b);
                }
            }
        }
        best
    }

    /// The COMMAND_ACK results boat `sysid` sent the ground station, in order.
    pub fn acks_from(&self, sysid: u8) -> Vec<MavResult> {
        self.gcs_inbox
            .iter()
            .filter(|(id, _)| *id == sysid)
            .filter_map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .collect()
    }
}
