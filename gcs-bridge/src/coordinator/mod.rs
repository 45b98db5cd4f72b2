//! The swarm coordinator: the virtual leader of the seed's algorithm 2 as a
//! MAVLink vehicle of its own, run inside the bridge
//! (`gcs-bridge --coordinator SYSID ...`).
//!
//! [`Fleet`] is a [`VehicleBackend`] (and the mission server's
//! [`MissionHost`]): the vehicle services a boat uses (identity, streams,
//! commands, parameters, the mission protocol) speak for it unchanged, and
//! [`coordinator_vehicle`] builds that vehicle. Sans-IO like a boat: it is
//! fed every message the bridge routes (with the host's time, for the
//! services), keeps the fleet's own clock from the boats' time stamps
//! ([`clock`]), and what it has to say to the boats leaves as
//! [`BackendEvent::Send`].
//!
//! What it does, on the fleet's clock:
//! - AUTO (armed, a plan of two or more waypoints): the fleet is the boats
//!   of FORM_FLEET, or every boat heard; each gets a slot of FORM_SHAPE at
//!   FORM_SPACING (FLEET_FORMATION_SLOT, 1 Hz), is armed and put in FOLLOW
//!   (commands repeated every [`COMMAND_RETRY_S`] until its HEARTBEAT shows
//!   it); the virtual leader starts at the fleet's centre, waits there
//!   until every boat is in place, then sails the plan's legs joined by
//!   tangent arcs without stopping (turning no faster than FORM_TURN_RATE,
//!   slowing for a boat that lags), and is broadcast at
//!   [`LEADER_HZ`] (FLEET_VIRTUAL_LEADER). Slots are fixed in the plane
//!   across the plan's first leg, or turn with the leader (FORM_OFS_TYPE).
//!   MISSION_CURRENT, MISSION_ITEM_REACHED and "Reached waypoint #N" follow
//!   the leader; at the end "Mission complete" and the fleet goes to HOLD.
//!   A boat seen in HOLD after that is released: no command goes to it
//!   until the next AUTO, RTL or disarm, so that it can sail passes of its
//!   own (a survey's perimeter) in AUTO with a plan of its own.
//! - HOLD, RTL: the leader stops where it is, every boat of the fleet is
//!   put in that mode; AUTO again resumes (the leader waits for the
//!   formation first). Disarm disarms every boat of the fleet.
//! - A boat silent for FORM_BOAT_TOUT loses its slot: STATUSTEXT and the
//!   log name the slot and the swath left unsounded; with FORM_RESPACE 1
//!   the others close the gap. Heard again, it gets a slot back (and is
//!   armed and put in FOLLOW again).
//!
//! - After the plan, with a geofence (the survey area) and SURV_RESAIL 1:
//!   gap re-sailing ([`resail`], from the coverage [`coverage`] keeps of
//!   the WATER_DEPTH heard) until the survey is complete
//!   ([`Fleet::survey_complete`]).
//! - GUIDED: the leader stops; a "go to" (DO_REPOSITION, a guided target)
//!   sends it, with the formation around it (every boat in FOLLOW), in a
//!   straight line to the target, where it stops. AUTO afterwards starts
//!   the plan again from the item it was at.

pub mod clock;
pub mod coverage;
pub mod resail;
pub mod slots;

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use autopilot::formation::{
    messages::LeaderPhase, PeerReport, SlotAssignment, VirtualLeader, VlConfig,
};
use autopilot::params::{ParamDef, ParamError, ParamStore};
use autopilot::vehicle::backend::*;
use autopilot::vehicle::formation_wire::{self, FormationMessage};
use autopilot::vehicle::identity::Identity;
use autopilot::vehicle::{modes, streams, Vehicle};
use fleet_link::dialect::{MavCmd, MavMessage, MavModeFlag, MavType, COMMAND_LONG_DATA};
use fleet_link::Addr;
use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{cmd, MissionPlan, MissionType};
use mission::protocol::{first_item_is_home, MissionServer, ServerConfig};
use nalgebra::Vector2;

use clock::FleetClock;
use slots::{Shape, SlotFrame};

/// The coordinator's parameters (beside the telemetry rates SR0_*).
pub const PARAMS: &[ParamDef] = &[
    ParamDef::int(
        "FORM_SHAPE",
        0.0,
        3.0,
        3.0,
        "Formation: 0 line abreast, 1 echelon, 2 duckling, 3 potential field around the leader (applies at the next AUTO)",
    ),
    ParamDef::real(
        "FORM_SPACING",
        "m",
        2.0,
        100.0,
        8.0,
        "Distance between neighbouring slots (applies at the next AUTO)",
    ),
    ParamDef::int(
        "FORM_FLEET",
        0.0,
        16_777_215.0,
        0.0,
        "Boats of the fleet, bit k-1 for system id k (ids 1-24); 0: every boat heard",
    ),
    ParamDef::real(
        "FORM_BOAT_TOUT",
        "s",
        1.0,
        120.0,
        5.0,
        "A boat not heard for this long (fleet time) loses its slot",
    ),
    ParamDef::int(
        "FORM_RESPACE",
        0.0,
        1.0,
        0.0,
        "A slot lost: 0 left empty (its swath is reported missing), 1 the others close the gap",
    ),
    ParamDef::int(
        "FORM_OFS_TYPE",
        0.0,
        1.0,
        0.0,
        "Slots: 0 fixed north/east across the plan's first leg (each boat sails the leader's path translated), 1 turning with the leader (applies at the next AUTO)",
    ),
    ParamDef::real(
        "FORM_TURN_RATE",
        "deg/s",
        1.0,
        60.0,
        10.0,
        "The leader's fastest turn: on an arc it sails no faster than this turn rate allows (keep it under the boats' ATC_STR_RAT_MAX); applies at once",
    ),
    ParamDef::real(
        "WP_SPEED",
        "m/s",
        0.2,
        1.7,
        1.0,
        "Speed of the virtual leader on straight legs (a plan's DO_CHANGE_SPEED overrides it from that item on)",
    ),
];

/// Every parameter group of the coordinator.
pub fn param_defs() -> Vec<&'static [ParamDef]> {
    vec![PARAMS, resail::PARAMS, streams::PARAMS]
}

/// The leader's state goes out at this rate (fleet time), Hz.
pub const LEADER_HZ: f64 = 10.0;
/// A command to a boat is repeated after this long without effect, s.
pub const COMMAND_RETRY_S: f64 = 2.0;
/// A boat heard within this is "heard" for FORM_FLEET 0 at AUTO, s.
const HEARD_S: f64 = 5.0;

/// The coordinator's vehicle: `Fleet` behind the MAVLink services, with the
/// mission server embedded, holding `params` (the groups of
/// [`param_defs`]) and `plans` (e.g. reloaded from its state directory).
pub fn coordinator_vehicle(
    system_id: u8,
    params: ParamStore,
    plans: Vec<(MissionType, MissionPlan)>,
    now: f64,
) -> Vehicle<Fleet> {
    let identity = Identity {
        uid: 0x5342_0000_0000_0100 | u64::from(system_id),
        ..Identity::survey_boat(system_id)
    };
    let mut fleet = Fleet::new(system_id);
    fleet.params = params;
    let mut server = MissionServer::new(ServerConfig::new(system_id, 1));
    for (t, plan) in plans {
        match t {
            MissionType::Mission => fleet.set_mission(plan.clone()),
            MissionType::Fence => fleet.set_fence(plan.clone()),
            MissionType::Rally => {}
        }
        server.restore(t, plan);
    }
    let mut v = Vehicle::new(identity, fleet, now);
    v.set_mission_endpoint(Box::new(resail::Endpoint(server)));
    v.notice(
        Severity::Info,
        "Swarm coordinator: the virtual leader of the fleet",
    );
    v
}

/// One boat as the coordinator hears it.
#[derive(Debug, Clone)]
struct Boat {
    component: u8,
    /// Fleet time it was last heard (any message).
    heard_t: f64,
    armed: bool,
    mode: u32,
    pos: Option<PeerReport>,
    /// Fleet time of the last command sent to it.
    commanded_t: f64,
}

/// The fleet as a vehicle. See the module documentation.
pub struct Fleet {
    system_id: u8,
    params: ParamStore,
    clock: FleetClock,
    boats: BTreeMap<u8, Boat>,
    mode: u32,
    armed: bool,
    plan: MissionPlan,
    leader: Option<VirtualLeader>,
    /// The mission item of each of the leader's waypoints (`None`: the
    /// start at the fleet's centre).
    seqs: Vec<Option<u16>>,
    /// The speed each leg asks for (DO_CHANGE_SPEED), by leader waypoint.
    speeds: Vec<Option<f64>>,
    /// The fleet in slot order, as formed at AUTO.
    roster: Vec<u8>,
    lost: BTreeSet<u8>,
    /// Boats seen in HOLD after the end of the plan: left to the operator.
    released: BTreeSet<u8>,
    assignments: Vec<SlotAssignment>,
    /// The bearing fixed slots lie across (the plan's first leg), rad.
    slot_bearing: f64,
    formation_id: u8,
    /// The boats must be disarmed (the operator disarmed the coordinator).
    disarm_fleet: bool,
    /// The leader sails a GUIDED "go to", not the plan.
    guided: bool,
    current_seq: u16,
    finished: bool,
    last_segment: usize,
    next_leader_t: f64,
    next_round_t: f64,
    events: VecDeque<BackendEvent>,
    home: Option<Geo>,
    /// Gap re-sailing after the plan ([`resail`]).
    resail: resail::Resail,
}

/// The bearing of the first leg of `points` (the first two more than a
/// millimetre apart), rad from north.
fn first_bearing(mut points: impl Iterator<Item = Vector2<f64>>) -> Option<f64> {
    let a = points.next()?;
    let b = points.find(|p| (p - a).norm() > 1e-3)?;
    let d = b - a;
    Some(d.y.atan2(d.x))
}

impl Fleet {
    pub fn new(system_id: u8) -> Self {
        Self {
            system_id,
            params: ParamStore::new(param_defs()),
            clock: FleetClock::default(),
            boats: BTreeMap::new(),
            mode: modes::HOLD,
            armed: false,
            plan: MissionPlan::default(),
            leader: None,
            seqs: Vec::new(),
            speeds: Vec::new(),
            roster: Vec::new(),
            lost: BTreeSet::new(),
            released: BTreeSet::new(),
            assignments: Vec::new(),
            slot_bearing: 0.0,
            formation_id: 0,
            disarm_fleet: false,
            guided: false,
            current_seq: 0,
            finished: false,
            last_segment: 1,
            next_leader_t: 0.0,
            next_round_t: 0.0,
            events: VecDeque::new(),
            home: None,
            resail: resail::Resail::new(),
        }
    }

    /// Fleet time, s (0 until a boat is heard).
    pub fn fleet_time(&self) -> f64 {
        self.clock.now().unwrap_or(0.0)
    }

    /// The boats holding a slot now, by system id, with their slot.
    pub fn slots(&self) -> &[SlotAssignment] {
        &self.assignments
    }

    pub fn leader(&self) -> Option<&VirtualLeader> {
        self.leader.as_ref()
    }

    /// The leader reached the end of the plan ("Mission complete"; until
    /// the next AUTO).
    pub fn plan_finished(&self) -> bool {
        self.finished
    }

    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// The coordinator's mode (Rover's numbers).
    pub fn mode(&self) -> u32 {
        self.mode
    }

    /// The mission item the leader sails to.
    pub fn current_seq(&self) -> u16 {
        self.current_seq
    }

    fn text(&mut self, severity: Severity, text: impl Into<String>) {
        let text = text.into();
        tracing::info!("coordinator: {text}");
        self.events
            .push_back(BackendEvent::StatusText { severity, text });
    }

    fn send(&mut self, m: MavMessage) {
        self.events.push_back(BackendEvent::Send(Box::new(m)));
    }

    fn command(&mut self, boat: u8, command: MavCmd, p1: f32, p2: f32) {
        let component = self.boats.get(&boat).map_or(1, |b| b.component);
        self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command,
            target_system: boat,
            target_component: component,
            ..COMMAND_LONG_DATA::DEFAULT
        }));
    }

    /// The boats FORM_FLEET names, or every boat heard lately.
    fn fleet_members(&self, now: f64) -> Vec<u8> {
        let mask = self.params.get("FORM_FLEET") as u32;
        self.boats
            .iter()
            .filter(|(id, b)| {
                if mask != 0 {
                    (1..=24).contains(*id) && mask & (1 << (**id - 1)) != 0
                } else {
                    now - b.heard_t <= HEARD_S
                }
            })
            .map(|(id, _)| *id)
            .collect()
    }

    /// The fleet's centre, from the boats' last positions.
    fn centre(&self, ids: &[u8]) -> Option<Geo> {
        let ps: Vec<Geo> = ids
            .iter()
            .filter_map(|id| self.boats.get(id)?.pos.map(|p| p.geo))
            .collect();
        let n = ps.len() as f64;
        (n > 0.0).then(|| {
            Geo::new(
                ps.iter().map(|g| g.lat_deg).sum::<f64>() / n,
                ps.iter().map(|g| g.lon_deg).sum::<f64>() / n,
                0.0,
            )
        })
    }

    /// The plan's waypoints with their mission items (home left out), and
    /// the speed a DO_CHANGE_SPEED before each asked for (m/s, within
    /// WP_SPEED's range). Other items are not sailed by the leader.
    fn waypoints(&self) -> Vec<(u16, Geo, Option<f64>)> {
        let skip = usize::from(first_item_is_home(&self.plan));
        let mut speed = None;
        let mut out = Vec::new();
        for i in self.plan.items.iter().skip(skip) {
            match i.command {
                cmd::NAV_WAYPOINT => {
                    if let Some(g) = i.global_position() {
                        out.push((i.seq, g, speed));
                    }
                }
                cmd::DO_CHANGE_SPEED if i.param2 > 0.0 => {
                    speed = Some(f64::from(i.param2.clamp(0.2, 1.7)));
                }
                _ => {}
            }
        }
        out
    }

    /// Forms the fleet and places the leader for the plan, from item
    /// `first` on.
    fn start(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal> {
        let mut wps = self.waypoints();
        if let Some(f) = first {
            wps.retain(|(s, _, _)| *s >= f);
        }
        if wps.len() < 2 {
            return Err(Refusal::failed("AUTO: the plan needs two waypoints"));
        }
        let members = self.fleet_members(now);
        if members.is_empty() {
            return Err(Refusal::failed("AUTO: no boat of the fleet heard"));
        }
        let start = self.centre(&members).unwrap_or(wps[0].1);
        let frame = LocalFrame::new(wps[0].1);
        let local = |g: Geo| {
            let n = frame.to_ned(g);
            Vector2::new(n.north, n.east)
        };
        let mut path = vec![(None, local(start))];
        let mut speeds = vec![wps[0].2];
        for (seq, g, v) in &wps {
            let p = local(*g);
            if path.last().is_some_and(|(_, l)| (p - l).norm() <= 1e-3) {
                // The leader merges it: this item is reached with the last.
                continue;
            }
            path.push((Some(*seq), p));
            speeds.push(*v);
        }
        self.roster = members;
        self.lost.clear();
        self.released.clear();
        self.formation_id = self.formation_id.wrapping_add(1).max(1);
        // Fixed slots lie across the plan's first leg (a survey's first
        // run line), not the way from the fleet to its start.
        let first = wps.iter().map(|(_, g, _)| local(*g));
        self.slot_bearing = first_bearing(first).unwrap_or(0.0);
        self.replan_slots();
        let spd = speeds
            .get(1)
            .copied()
            .flatten()
            .unwrap_or_else(|| f64::from(self.params.get("WP_SPEED")));
        let cfg = self.leader_config(spd);
        let points = path.iter().map(|(_, p)| *p).collect();
        let leader = VirtualLeader::new(cfg, frame, points, now)
            .map_err(|e| Refusal::failed(format!("AUTO: {e}")))?;
        self.seqs = path.iter().map(|(s, _)| *s).collect();
        self.speeds = speeds;
        self.current_seq = self.seqs.get(1).copied().flatten().unwrap_or(0);
        self.last_segment = 1;
        self.leader = Some(leader);
        self.guided = false;
        self.finished = false;
        self.disarm_fleet = false;
        self.next_round_t = now;
        let ids: Vec<String> = self.roster.iter().map(|b| b.to_string()).collect();
        self.text(
            Severity::Info,
            format!("Fleet of {}: boats {}", self.roster.len(), ids.join(", ")),
        );
        Ok(())
    }

    /// Slots for the roster less the lost boats (closing the gap with
    /// FORM_RESPACE 1, else leaving it empty).
    fn replan_slots(&mut self) {
        let respace = self.params.get("FORM_RESPACE") >= 1.0;
        let order: Vec<Option<u8>> = if respace {
            self.roster
                .iter()
                .filter(|b| !self.lost.contains(b))
                .map(|b| Some(*b))
                .collect()
        } else {
            self.roster
                .iter()
                .map(|b| (!self.lost.contains(b)).then_some(*b))
                .collect()
        };
        let shape = Shape::from_param(self.params.get("FORM_SHAPE"));
        let spacing = f64::from(self.params.get("FORM_SPACING"));
        let frame = SlotFrame::from_param(self.params.get("FORM_OFS_TYPE"), self.slot_bearing);
        self.assignments = slots::assign(
            shape,
            spacing,
            frame,
            self.formation_id,
            self.system_id,
            &order,
        );
        if let Some(l) = self.leader.as_mut() {
            l.cfg.formation_id = self.formation_id;
            l.cfg.slots = slots::offsets(&self.assignments);
        }
    }

    /// The virtual leader's configuration for the slots now, at `spd` m/s.
    fn leader_config(&self, spd: f64) -> VlConfig {
        let mut cfg = VlConfig::new(self.formation_id, spd, slots::offsets(&self.assignments));
        cfg.status_timeout_s = f64::from(self.params.get("FORM_BOAT_TOUT"));
        cfg.turn_rate_max_rad_s = f64::from(self.params.get("FORM_TURN_RATE")).to_radians();
        cfg
    }

    fn running(&self) -> bool {
        self.leader.is_some() && !self.finished
    }

    /// Boats silent for FORM_BOAT_TOUT lose their slot; boats heard again
    /// get one back.
    fn check_boats(&mut self, now: f64) {
        let timeout = f64::from(self.params.get("FORM_BOAT_TOUT"));
        let mut changed = false;
        for id in self.roster.clone() {
            let silent = self
                .boats
                .get(&id)
                .is_none_or(|b| now - b.heard_t > timeout);
            if silent && !self.lost.contains(&id) {
                let slot = self
                    .assignments
                    .iter()
                    .find(|a| a.target_system == id)
                    .copied();
                let n = self.roster.len();
                let spacing = f64::from(self.params.get("FORM_SPACING"));
                let k = self.roster.iter().position(|b| *b == id).unwrap_or(0);
                let y = slots::lateral(k, n, spacing);
                let respace = self.params.get("FORM_RESPACE") >= 1.0;
                let msg = match (slot, respace) {
                    (Some(a), false) => format!(
                        "Boat {id} silent: slot {} lost, {:+.1} m unsounded",
                        a.slot, a.offset_y
                    ),
                    (Some(a), true) => format!(
                        "Boat {id} silent: slot {} lost, the others re-spaced",
                        a.slot
                    ),
                    (None, _) => format!("Boat {id} silent: slot lost ({y:+.1} m)"),
                };
                tracing::warn!("coordinator: {msg}");
                self.lost.insert(id);
                self.text(Severity::Warning, msg);
                changed = true;
            } else if !silent && self.lost.remove(&id) {
                self.text(Severity::Info, format!("Boat {id} heard again: slot back"));
                changed = true;
            }
        }
        if changed {
            if self.params.get("FORM_RESPACE") >= 1.0 {
                self.formation_id = self.formation_id.wrapping_add(1).max(1);
            }
            self.replan_slots();
        }
    }

    /// The mode and arming each boat of the fleet should be in.
    fn wanted(&self) -> Option<(bool, u32)> {
        if self.disarm_fleet {
            return Some((false, 0));
        }
        self.leader.as_ref()?;
        Some(match self.mode {
            modes::AUTO if self.armed && !self.finished => (true, modes::FOLLOW),
            modes::GUIDED if self.armed => (true, modes::FOLLOW),
            modes::RTL => (true, modes::RTL),
            _ => (true, modes::HOLD),
        })
    }

    /// Once a second: timeouts, slots, and commands to boats not yet in the
    /// wanted state.
    fn round(&mut self, now: f64) {
        if self.leader.is_some() {
            self.check_boats(now);
            for a in self.assignments.clone() {
                let c = self.boats.get(&a.target_system).map_or(1, |b| b.component);
                let n = self.roster.len().min(255) as u8;
                self.send(formation_wire::slot_message(&a, n, c));
            }
        }
        let Some((arm, mode)) = self.wanted() else {
            return;
        };
        let mut all_disarmed = true;
        // At the end of the plan each boat is put in HOLD once, then left
        // alone (until the next AUTO, RTL or disarm).
        let releasing = self.finished && mode == modes::HOLD && arm;
        for a in self.assignments.clone() {
            let id = a.target_system;
            let Some(b) = self.boats.get(&id).cloned() else {
                continue;
            };
            all_disarmed &= !b.armed;
            if releasing && self.released.contains(&id) {
                continue;
            }
            let due = now - b.commanded_t >= COMMAND_RETRY_S;
            let sent = match (arm, mode) {
                (false, _) if b.armed && due => {
                    self.command(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0);
                    true
                }
                (true, modes::FOLLOW) if (!b.armed || b.mode != mode) && due => {
                    // Arming first, then the mode: the boat takes them in
                    // order from one link.
                    if !b.armed {
                        self.command(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
                    }
                    self.command(id, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, mode as f32);
                    true
                }
                // HOLD and RTL: a boat that is not armed is not moving and
                // is not armed for it.
                (true, m) if m != modes::FOLLOW && b.mode != m && due => {
                    self.command(id, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, m as f32);
                    true
                }
                _ => false,
            };
            if sent {
                if let Some(b) = self.boats.get_mut(&id) {
                    b.commanded_t = now;
                }
            }
        }
        if !arm && all_disarmed {
            self.disarm_fleet = false;
        }
    }

    /// Steps the leader to fleet time `now` and broadcasts it.
    fn step_leader(&mut self, now: f64) {
        let moving = self.armed
            && ((self.mode == modes::AUTO && !self.finished && !self.guided)
                || (self.mode == modes::GUIDED && self.guided));
        let Some(l) = self.leader.as_mut() else {
            return;
        };
        let s = if moving { l.step(now) } else { l.state(now) };
        let seg = l.segment();
        let done = l.phase() == LeaderPhase::Done;
        let hold = !moving;
        self.send(formation_wire::leader_message(&s, (now * 1e6) as u64, hold));
        if !moving || self.guided {
            return;
        }
        while self.last_segment < seg {
            if let Some(Some(seq)) = self.seqs.get(self.last_segment).copied() {
                self.reached(seq);
            }
            self.last_segment += 1;
            if let (Some(Some(v)), Some(l)) = (
                self.speeds.get(self.last_segment).copied(),
                self.leader.as_mut(),
            ) {
                l.cfg.cruise_m_s = v;
            }
        }
        if let Some(Some(seq)) = self.seqs.get(seg).copied() {
            self.current_seq = seq;
        }
        if done && !self.finished {
            if let Some(Some(seq)) = self.seqs.last().copied() {
                self.reached(seq);
            }
            self.finished = true;
            self.text(Severity::Info, "Mission complete");
            self.mode = modes::HOLD;
            self.events.push_back(BackendEvent::StatusText {
                severity: Severity::Info,
                text: "Fleet: HOLD at the end of the plan".into(),
            });
        }
    }

    fn reached(&mut self, seq: u16) {
        self.events
            .push_back(BackendEvent::MissionItemReached { seq });
        // One per waypoint (hundreds in a survey): told to the ground
        // station, logged at debug only, so that a log shows the progress
        // and the outcome (RUST_LOG=debug for every waypoint).
        let text = format!("Reached waypoint #{seq}");
        tracing::debug!("coordinator: {text}");
        self.events.push_back(BackendEvent::StatusText {
            severity: Severity::Info,
            text,
        });
    }

    /// Fleet time advanced to `now`: the leader and the 1 Hz round.
    fn tick(&mut self, now: f64) {
        if now >= self.next_leader_t {
            self.next_leader_t = now + 1.0 / LEADER_HZ;
            self.step_leader(now);
        }
        if now >= self.next_round_t {
            self.next_round_t = now + 1.0;
            self.round(now);
            self.resail_round(now);
        }
    }

    fn boat_time(msg: &MavMessage) -> Option<u32> {
        Some(match msg {
            MavMessage::GLOBAL_POSITION_INT(m) => m.time_boot_ms,
            MavMessage::ATTITUDE(m) => m.time_boot_ms,
            MavMessage::SYSTEM_TIME(m) => m.time_boot_ms,
            MavMessage::FLEET_FORMATION_STATUS(m) => m.time_boot_ms,
            _ => return None,
        })
    }

    fn engage(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal> {
        let resume = self.running() && first.is_none() && !self.guided;
        let first = match (self.guided, first) {
            (true, None) => Some(self.current_seq),
            (_, f) => f,
        };
        if !resume && first.is_none() && self.waypoints().is_empty() && self.resail_ready() {
            // No plan of its own (every boat sails its own part): AUTO's
            // work is the gaps of the fence's area, once the boats are idle.
            self.leader = None;
            self.roster.clear();
            self.finished = true;
            self.guided = false;
            self.disarm_fleet = false;
            self.mode = modes::HOLD;
            self.text(
                Severity::Info,
                "AUTO: no plan of its own: re-sails the fence's gaps",
            );
            return Ok(());
        }
        if !resume {
            self.start(self.fleet_time(), first)?;
        }
        if let Some(l) = self.leader.as_mut() {
            // Resumed or started: the leader waits for the formation.
            l.stop_here();
        }
        self.mode = modes::AUTO;
        let _ = now;
        Ok(())
    }
}

impl VehicleBackend for Fleet {
    fn snapshot(&self, now: f64) -> VehicleSnapshot {
        let mut s = VehicleSnapshot::empty(self.mode);
        s.armed = self.armed;
        s.underway =
            self.armed && matches!(self.mode, modes::AUTO | modes::GUIDED) && self.running();
        let ids: Vec<u8> = self.boats.keys().copied().collect();
        let (geo, vel, course) = match &self.leader {
            Some(l) => {
                let m = l.motion();
                let g = l.frame().to_geo(Ned {
                    north: m.pos.x,
                    east: m.pos.y,
                    down: 0.0,
                });
                (Some(g), [m.vel.x, m.vel.y, 0.0], m.course)
            }
            None => (self.centre(&ids), [0.0; 3], 0.0),
        };
        if let Some(geo) = geo {
            s.position = Some(PositionEstimate { geo, vel_ned: vel });
            s.attitude = Some(Attitude {
                yaw: course,
                ..Attitude::default()
            });
        }
        s.home = self
            .home
            .or_else(|| self.plan.items.first()?.global_position())
            .or(geo);
        let count = self.plan.len().min(u16::MAX as usize) as u16;
        s.mission = MissionStatus {
            current: self.current_seq,
            count,
            state: self.mission_run_state(),
            ..MissionStatus::default()
        };
        // The leader's position is computed, not measured: its "GPS" is
        // healthy whenever it has a position (MAVSDK waits on the bit).
        let located = s.position.is_some();
        s.health = Health {
            gps: Subsystem::fitted(located),
            ahrs: Subsystem::fitted(located),
            prearm: Subsystem::fitted(true),
            motors: Subsystem {
                present: true,
                enabled: self.armed,
                healthy: true,
            },
            ..Health::default()
        };
        let _ = now;
        s
    }

    fn arm(&mut self, _now: f64, _force: bool) -> Result<(), Refusal> {
        self.armed = true;
        self.disarm_fleet = false;
        Ok(())
    }

    fn disarm(&mut self, _now: f64, _force: bool) -> Result<(), Refusal> {
        self.armed = false;
        if self.leader.is_some() {
            if let Some(l) = self.leader.as_mut() {
                l.stop_here();
            }
            self.disarm_fleet = true;
            self.next_round_t = self.fleet_time();
            self.text(Severity::Info, "Fleet: disarming every boat");
        }
        Ok(())
    }

    fn set_mode(&mut self, now: f64, custom_mode: u32) -> Result<(), Refusal> {
        match custom_mode {
            modes::AUTO => self.engage(now, None),
            modes::HOLD | modes::RTL | modes::GUIDED => {
                if let Some(l) = self.leader.as_mut() {
                    l.stop_here();
                }
                self.mode = custom_mode;
                self.next_round_t = self.fleet_time();
                // The operator's mode: every boat of the fleet again.
                self.released.clear();
                Ok(())
            }
            _ => Err(Refusal::new(
                RefusalKind::Unsupported,
                format!(
                    "{} is not available on the coordinator",
                    modes::name(custom_mode).unwrap_or("this mode")
                ),
            )),
        }
    }

    fn start_mission(&mut self, now: f64, first: Option<u16>) -> Result<(), Refusal> {
        self.engage(now, first)
    }

    fn set_mission_current(&mut self, now: f64, seq: u16) -> Result<(), Refusal> {
        MissionHost::set_mission_current(self, seq).map_err(Refusal::failed)?;
        if self.mode == modes::AUTO {
            self.start(self.fleet_time(), Some(seq))?;
        }
        let _ = now;
        Ok(())
    }

    fn set_speed(&mut self, _now: f64, speed_m_s: f64) -> Result<(), Refusal> {
        let v = self
            .params
            .set("WP_SPEED", speed_m_s as f32)
            .map_err(|e| Refusal::denied(e.to_string()))?;
        if let Some(l) = self.leader.as_mut() {
            l.cfg.cruise_m_s = f64::from(v);
        }
        Ok(())
    }

    fn set_home(&mut self, _now: f64, home: Option<Geo>) -> Result<(), Refusal> {
        let ids: Vec<u8> = self.boats.keys().copied().collect();
        self.home = home.or_else(|| self.centre(&ids));
        Ok(())
    }

    fn guided_goto(&mut self, _now: f64, target: Geo, speed: Option<f64>) -> Result<(), Refusal> {
        let now = self.fleet_time();
        if self.roster.is_empty() {
            self.roster = self.fleet_members(now);
            if self.roster.is_empty() {
                return Err(Refusal::failed("GUIDED: no boat of the fleet heard"));
            }
            self.formation_id = self.formation_id.wrapping_add(1).max(1);
            self.lost.clear();
            // Fixed slots across the way to the target.
            if let Some(c) = self.centre(&self.roster) {
                let f = LocalFrame::new(c);
                let t = f.to_ned(target);
                let line = [Vector2::zeros(), Vector2::new(t.north, t.east)];
                self.slot_bearing = first_bearing(line.into_iter()).unwrap_or(0.0);
            }
            self.replan_slots();
        }
        let from = match &self.leader {
            Some(l) => {
                let m = l.motion();
                l.frame().to_geo(Ned {
                    north: m.pos.x,
                    east: m.pos.y,
                    down: 0.0,
                })
            }
            None => self.centre(&self.roster).unwrap_or(target),
        };
        let frame = LocalFrame::new(from);
        let t = frame.to_ned(target);
        let spd = speed.unwrap_or_else(|| f64::from(self.params.get("WP_SPEED")));
        let cfg = self.leader_config(spd);
        let path = vec![Vector2::zeros(), Vector2::new(t.north, t.east)];
        let leader = VirtualLeader::new(cfg, frame, path, now)
            .map_err(|_| Refusal::failed("GUIDED: the target is where the fleet is"))?;
        self.leader = Some(leader);
        self.guided = true;
        self.mode = modes::GUIDED;
        self.disarm_fleet = false;
        self.next_round_t = now;
        Ok(())
    }

    fn params(&self) -> &ParamStore {
        &self.params
    }

    fn set_param(&mut self, _now: f64, name: &str, value: f32) -> Result<f32, ParamError> {
        let v = self.params.set(name, value)?;
        match name {
            "WP_SPEED" => {
                if let Some(l) = self.leader.as_mut() {
                    l.cfg.cruise_m_s = f64::from(v);
                }
            }
            "FORM_BOAT_TOUT" => {
                if let Some(l) = self.leader.as_mut() {
                    l.cfg.status_timeout_s = f64::from(v);
                }
            }
            "FORM_TURN_RATE" => {
                if let Some(l) = self.leader.as_mut() {
                    l.cfg.turn_rate_max_rad_s = f64::from(v).to_radians();
                }
            }
            _ => {}
        }
        Ok(v)
    }

    fn poll_event(&mut self) -> Option<BackendEvent> {
        self.events.pop_front()
    }

    fn heard_peer(&mut self, _now: f64, r: &PeerReport) {
        if let Some(b) = self.boats.get_mut(&r.system_id) {
            b.pos = Some(*r);
        }
    }

    fn heard_message(&mut self, _now: f64, from: Addr, _to_me: bool, msg: &MavMessage) {
        let id = from.system_id;
        if id == self.system_id || id == 0 {
            return;
        }
        if let MavMessage::HEARTBEAT(h) = msg {
            if h.mavtype != MavType::MAV_TYPE_SURFACE_BOAT || from.component_id != 1 {
                return;
            }
            let t = self.fleet_time();
            let b = self.boats.entry(id).or_insert(Boat {
                component: from.component_id,
                heard_t: t,
                armed: false,
                mode: h.custom_mode,
                pos: None,
                commanded_t: f64::NEG_INFINITY,
            });
            b.armed = h
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            b.mode = h.custom_mode;
            let (armed, mode) = (b.armed, b.mode);
            if self.finished && self.mode == modes::HOLD && (mode == modes::HOLD || !armed) {
                self.released.insert(id);
            }
        }
        if !self.boats.contains_key(&id) {
            return;
        }
        let before = self.clock.now();
        let now = match Self::boat_time(msg) {
            Some(ms) => self.clock.observe(id, f64::from(ms) / 1000.0),
            None => self.fleet_time(),
        };
        if let Some(b) = self.boats.get_mut(&id) {
            b.heard_t = b.heard_t.max(now);
        }
        self.resail_heard(now, from, msg);
        if let Some(FormationMessage::Status(s)) = formation_wire::decode(msg) {
            if let Some(l) = self.leader.as_mut() {
                l.handle_status(now, id, &s);
            }
        }
        if before != Some(now) {
            self.tick(now);
        }
    }
}

impl MissionHost for Fleet {
    fn set_mission(&mut self, plan: MissionPlan) {
        self.plan = plan;
        self.current_seq = 0;
        self.finished = false;
    }

    fn set_fence(&mut self, plan: MissionPlan) {
        let swath = f64::from(self.params.get("SURV_SWATH"));
        self.resail.set_fence(plan, swath);
    }

    fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
        if usize::from(seq) >= self.plan.len() {
            return Err(format!(
                "Mission has no item {seq} (it has {})",
                self.plan.len()
            ));
        }
        self.current_seq = seq;
        Ok(())
    }

    fn mission_current(&self) -> u16 {
        self.current_seq
    }

    fn mission_run_state(&self) -> MissionRunState {
        if self.plan.is_empty() {
            MissionRunState::NoMission
        } else if self.finished && self.resail.working() {
            // Re-sailing the gaps: the survey goes on.
            MissionRunState::Active
        } else if self.finished {
            MissionRunState::Complete
        } else if self.mode == modes::AUTO && self.running() && !self.guided {
            MissionRunState::Active
        } else if self.running() {
            MissionRunState::Paused
        } else {
            MissionRunState::NotStarted
        }
    }

    fn in_auto(&self) -> bool {
        self.mode == modes::AUTO
    }
}

#[cfg(test)]
mod tests;
