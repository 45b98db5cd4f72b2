//! The MAVLink vehicle: identity, telemetry streams, commands, parameters,
//! and the place where the mission protocol plugs in.
//!
//! Sans-IO, in the shape of quinn-proto: the link layer feeds every decoded
//! message with [`Vehicle::handle`], drains [`Vehicle::poll_transmit`] until
//! it returns `None`, and wakes again at [`Vehicle::poll_timeout`]. Time is an
//! argument (`now`, s on the vehicle's clock); nothing here opens a socket or
//! reads a clock, so the same vehicle runs on the boat, in a fleet simulation
//! far faster than real time and in microsecond unit tests.
//!
//! The vehicle reads and drives whatever it speaks for through
//! [`backend::VehicleBackend`]; a boat's autopilot is one backend, and the
//! swarm coordinator can be another.
//!
//! Call order: `handle` and `poll_transmit` may be interleaved freely;
//! `poll_transmit(now)` is what advances the streams, so call it at least at
//! every `poll_timeout`.

// SET_MODE, REQUEST_DATA_STREAM, MISSION_SET_CURRENT, PING and friends are
// deprecated in the message definitions but still sent by MAVProxy, pymavlink
// and MAVSDK: a vehicle must keep answering them.
#![allow(deprecated)]

pub mod backend;
pub mod boat;
mod commands;
pub mod formation_wire;
pub mod ftp;
pub mod identity;
pub mod modes;
pub mod param_service;
mod signing;
pub mod statustext;
pub mod storage;
pub mod streams;
pub mod systems;
pub mod telemetry;

#[cfg(test)]
mod tests;

use std::collections::VecDeque;

use fleet_link::dialect::{
    MavMessage, MavMissionResult, MavMissionType, Message, MISSION_ACK_DATA, PING_DATA,
    TIMESYNC_DATA,
};
use fleet_link::{
    Addr, AnyMessage, DecodeError, LinkId, Origin, Outgoing, RawFrame, RawMessage, SecretKey,
};

use mission::item::{MissionPlan, MissionType};

use crate::params::ParamDef;

use backend::{BackendEvent, Severity, VehicleBackend};
use identity::Identity;
use param_service::{Lookup, ParamLists};
use streams::Streams;
use systems::Systems;

/// Something the host of the vehicle must act on. Drain these with
/// [`Vehicle::poll_event`] *before* [`Vehicle::poll_transmit`]: an accepted
/// plan is then saved before the client hears its MISSION_ACK (and a plan
/// that could not be saved is reported with [`Vehicle::plan_not_saved`],
/// so that the client hears an error instead).
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleEvent {
    /// A parameter changed (or all were reset, or a client asked for a
    /// write): save the backend's store now, atomically, to the state directory.
    ParamsChanged,
    /// A new plan of this type was accepted (empty: cleared): save it.
    MissionChanged {
        mission_type: MissionType,
        plan: MissionPlan,
    },
    /// SETUP_SIGNING from a trusted link while disarmed: store the key and
    /// a timestamp no earlier than `initial_timestamp`, then turn signing on
    /// every link (off for the all-zero key), and tell the vehicle with
    /// [`Vehicle::signing_applied`].
    SigningKey {
        key: SecretKey,
        initial_timestamp: u64,
    },
}

/// What a mission endpoint's [`MissionEndpoint::sync`] reports.
#[derive(Debug, Clone, PartialEq)]
pub enum MissionNote {
    Text(Severity, String),
    Event(VehicleEvent),
}

/// The vehicle side of the mission protocol, embedded by the vehicle: every
/// message is offered to it first. `B` is the backend it hands plans to.
pub trait MissionEndpoint<B> {
    /// Handles `msg`; false when it is not a mission-protocol message.
    /// `backend` has the last word on a complete upload
    /// ([`backend::MissionHost::check_plan`]).
    fn handle(&mut self, now: f64, from: Origin, msg: &MavMessage, backend: &B) -> bool;
    /// Handles a message whose fields the dialect's enums cannot hold (an
    /// undefined frame or mission type); false when it is not one of the
    /// mission protocol's.
    fn handle_raw(&mut self, now: f64, from: Origin, msg: &RawMessage) -> bool;
    fn poll_transmit(&mut self, now: f64) -> Option<Outgoing>;
    /// The host could not save the plan of this type it was handed last:
    /// undo the change and answer the client with an error. False when
    /// there was no such change to undo.
    fn save_failed(&mut self, mission_type: MissionType) -> bool;
    fn handle_timeout(&mut self, now: f64);
    fn poll_timeout(&self) -> Option<f64>;
    /// Exchanges state with the backend: hands it accepted plans and
    /// set-current requests, and takes its progress (current item, AUTO).
    fn sync(&mut self, now: f64, backend: &mut B, notes: &mut Vec<MissionNote>);
    /// MISSION_CURRENT as the endpoint knows it (plan ids, total without
    /// home); `None` to let telemetry build it from the snapshot.
    fn mission_current(&self) -> Option<MavMessage> {
        None
    }
}

/// Vehicle-level parameters (declared here, read by the vehicle). FOLLOW's
/// FOLL_* belong to `modes::follow`; the failsafes' FS_*, SYSID_MYGCS and
/// BATT_* to `crate::failsafe`, which reads them: a parameter shown to
/// users must do what it says.
pub const PARAMS: &[ParamDef] = &[ParamDef::int(
    "SYSID_THISMAV",
    1.0,
    254.0,
    1.0,
    "MAVLink system id of this vehicle (applies at restart)",
)];

/// Every parameter group the vehicle declares: merge them into the
/// backend's store with the other subsystems' groups.
pub const PARAM_GROUPS: [&[ParamDef]; 2] = [PARAMS, streams::PARAMS];

/// FLEET_FORMATION_STATUS goes out at this rate while the backend keeps a
/// slot (the dialect asks 1-5 Hz; the virtual leader waits on it), Hz.
pub const FORMATION_STATUS_HZ: f64 = 5.0;

/// One MAVLink vehicle over a backend.
pub struct Vehicle<B: VehicleBackend> {
    identity: Identity,
    backend: B,
    boot_t: f64,
    streams: Streams,
    lists: ParamLists,
    commands: commands::RetryCache,
    systems: Systems,
    mission: Option<Box<dyn MissionEndpoint<B> + Send>>,
    outbox: VecDeque<Outgoing>,
    events: VecDeque<VehicleEvent>,
    next_chunk_id: u16,
    due: Vec<u32>,
    /// The latest `now` seen: "at once" for `poll_timeout`.
    last_now: f64,
    /// Problems that stand while the boat runs (a state file that could not
    /// be read, a directory that cannot be written): told at once and again
    /// to every ground station that connects later.
    notices: Vec<(Severity, String)>,
    /// Whether the frame being handled came in on a trusted link (only
    /// there is SETUP_SIGNING taken).
    inbound_trusted: bool,
    /// When the next FLEET_FORMATION_STATUS is due.
    next_status_t: f64,
}

impl<B: VehicleBackend> Vehicle<B> {
    /// A vehicle that started at `now`; its banner is the first message out.
    pub fn new(identity: Identity, backend: B, now: f64) -> Self {
        let mut v = Self {
            identity,
            backend,
            boot_t: now,
            streams: Streams::new(now),
            lists: ParamLists::default(),
            commands: commands::RetryCache::default(),
            systems: Systems::default(),
            mission: None,
            outbox: VecDeque::new(),
            events: VecDeque::new(),
            next_chunk_id: 1,
            due: Vec::new(),
            last_now: now,
            notices: Vec::new(),
            inbound_trusted: false,
            next_status_t: now,
        };
        let banner = v.identity.banner();
        v.text(Severity::Info, &banner);
        v
    }

    /// The host could not save the plan a [`VehicleEvent::MissionChanged`]
    /// handed it: the change is undone (the boat keeps its previous plan)
    /// and the client that uploaded it hears `MAV_MISSION_ERROR` instead of
    /// `ACCEPTED`. Call it before the next [`Self::poll_transmit`].
    pub fn plan_not_saved(&mut self, now: f64, mission_type: MissionType) {
        if let Some(m) = self.mission.as_mut() {
            if m.save_failed(mission_type) {
                self.sync_mission(now);
            }
        }
    }

    /// Embeds the mission protocol's vehicle side.
    pub fn set_mission_endpoint(&mut self, m: Box<dyn MissionEndpoint<B> + Send>) {
        self.mission = Some(m);
    }

    /// Lets the mission endpoint and the backend exchange state.
    pub(crate) fn sync_mission(&mut self, now: f64) {
        let Some(m) = self.mission.as_mut() else {
            return;
        };
        let mut notes = Vec::new();
        m.sync(now, &mut self.backend, &mut notes);
        for n in notes {
            match n {
                MissionNote::Text(severity, text) => self.text(severity, &text),
                MissionNote::Event(e) => self.events.push_back(e),
            }
        }
    }

    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    pub fn backend(&self) -> &B {
        &self.backend
    }

    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// The other systems heard on the link.
    pub fn systems(&self) -> &Systems {
        &self.systems
    }

    /// The next thing the host must do (save parameters).
    pub fn poll_event(&mut self) -> Option<VehicleEvent> {
        self.events.pop_front()
    }

    fn time_boot_ms(&self, now: f64) -> u32 {
        ((now - self.boot_t).max(0.0) * 1000.0) as u32
    }

    fn context(&self, now: f64) -> telemetry::Context<'_> {
        let params = self.backend.params();
        telemetry::Context {
            identity: &self.identity,
            time_boot_ms: self.time_boot_ms(now),
            batt_low_volt: if params.index_of("BATT_LOW_VOLT").is_some() {
                f64::from(params.get("BATT_LOW_VOLT"))
            } else {
                0.0
            },
        }
    }

    fn send(&mut self, msg: impl Into<AnyMessage>, to: Option<Origin>) {
        self.outbox.push_back(Outgoing {
            msg: msg.into(),
            to,
        });
    }

    /// A problem that stands while the boat runs: told now, and again after
    /// the banner to every ground station that connects later.
    pub fn notice(&mut self, severity: Severity, text: &str) {
        self.text(severity, text);
        self.notices.push((severity, text.to_string()));
    }

    /// The standing notices.
    pub fn notices(&self) -> &[(Severity, String)] {
        &self.notices
    }

    /// Queues a STATUSTEXT for everyone.
    pub fn text(&mut self, severity: Severity, text: &str) {
        let id = self.next_chunk_id;
        self.next_chunk_id = self.next_chunk_id.wrapping_add(1).max(1);
        for m in statustext::statustext(severity, text, id) {
            self.send(m, None);
        }
    }

    /// A ground station was heard for the first time: the banner, then the
    /// standing notices.
    fn greet(&mut self) {
        let banner = self.identity.banner();
        self.text(Severity::Info, &banner);
        for (severity, text) in self.notices.clone() {
            self.text(severity, &text);
        }
    }

    fn me(&self) -> Addr {
        Addr::new(self.identity.system_id, self.identity.component_id)
    }

    /// Feeds one received frame from link `link`: decoded and handled, or,
    /// when a field holds a value the dialect's enums do not define, handled
    /// field by field so that the protocol's error answer still goes out.
    /// The error tells the host what it could not use at all (an unknown
    /// message id, a payload that fits nothing).
    pub fn handle_frame(
        &mut self,
        now: f64,
        link: LinkId,
        frame: &RawFrame,
    ) -> Result<(), DecodeError> {
        self.handle_frame_on(now, link, false, frame)
    }

    /// [`Self::handle_frame`] for a frame from a link the host trusts
    /// (`trusted`): SETUP_SIGNING is taken only from such a link.
    pub fn handle_frame_on(
        &mut self,
        now: f64,
        link: LinkId,
        trusted: bool,
        frame: &RawFrame,
    ) -> Result<(), DecodeError> {
        self.inbound_trusted = trusted;
        let result = self.handle_decoded(now, link, frame);
        self.inbound_trusted = false;
        result
    }

    fn handle_decoded(
        &mut self,
        now: f64,
        link: LinkId,
        frame: &RawFrame,
    ) -> Result<(), DecodeError> {
        let from = Origin::new(frame.sender(), link);
        match frame.decode() {
            Ok(msg) => {
                self.handle(now, from, &msg);
                Ok(())
            }
            Err(e @ DecodeError::InvalidEnum { .. }) => {
                if let Some(raw) = frame.raw_message() {
                    self.handle_raw(now, from, &raw);
                }
                Err(e)
            }
            Err(e) => Err(e),
        }
    }

    /// Feeds one decoded message from `from`.
    pub fn handle(&mut self, now: f64, from: Origin, msg: &MavMessage) {
        self.last_now = self.last_now.max(now);
        if from.addr == self.me() {
            return; // our own frame echoed back by a router
        }
        if self.systems.observe(now, from, msg) {
            self.greet();
        }
        if let MavMessage::HEARTBEAT(_) = msg {
            self.backend.heard_heartbeat(now, from.addr.system_id);
        }
        if let Some(r) = systems::peer_report(from.addr, msg) {
            self.backend.heard_peer(now, &r);
        }
        let to_me = msg.target_system_id() == Some(self.identity.system_id);
        self.backend.heard_message(now, from.addr, to_me, msg);
        let target = Addr::new(
            msg.target_system_id().unwrap_or(0),
            msg.target_component_id().unwrap_or(0),
        );
        if !target.includes(self.me()) {
            return;
        }
        if let Some(m) = self.mission.as_mut() {
            if m.handle(now, from, msg, &self.backend) {
                self.sync_mission(now);
                return;
            }
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                let cmd = commands::Cmd::from_long(c);
                self.command(now, from, cmd);
            }
            MavMessage::COMMAND_INT(c) => {
                let cmd = commands::Cmd::from_int(c);
                self.command(now, from, cmd);
            }
            MavMessage::SET_MODE(m) => self.set_mode_message(now, from, m),
            MavMessage::MISSION_SET_CURRENT(m) => self.mission_set_current(now, from, m.seq),
            MavMessage::PARAM_REQUEST_LIST(_) => self.lists.start(now, from),
            MavMessage::PARAM_REQUEST_READ(r) => self.param_read(from, r.param_index, &r.param_id),
            MavMessage::PARAM_SET(p) => self.param_set(now, from, &p.param_id, p.param_value),
            MavMessage::REQUEST_DATA_STREAM(r) => self.streams.request_data_stream(
                now,
                r.req_stream_id as u8,
                r.req_message_rate,
                r.start_stop != 0,
            ),
            MavMessage::PING(p) if p.target_system == 0 && p.target_component == 0 => {
                self.send(
                    MavMessage::PING(PING_DATA {
                        time_usec: p.time_usec,
                        seq: p.seq,
                        target_system: from.addr.system_id,
                        target_component: from.addr.component_id,
                    }),
                    Some(from),
                );
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                self.send(
                    MavMessage::TIMESYNC(TIMESYNC_DATA {
                        tc1: (now * 1e9) as i64,
                        ts1: t.ts1,
                        target_system: from.addr.system_id,
                        target_component: from.addr.component_id,
                    }),
                    Some(from),
                );
            }
            MavMessage::SETUP_SIGNING(s) => self.setup_signing(now, from, s),
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                if let Some(m) = ftp::answer(from.addr, f) {
                    self.send(m, Some(from));
                }
            }
            m if self.mission.is_none() => self.no_mission_protocol(from, m),
            _ => {}
        }
    }

    /// Feeds a message that the typed decoder refused because a field holds
    /// a value its enum does not define: ArduPilot answers these, and so
    /// does this vehicle. A command with an unknown number gets COMMAND_ACK
    /// UNSUPPORTED naming that number; the mission protocol's messages get
    /// its errors; a PARAM_SET with an undefined type sets the value (the
    /// parameter's own type decides, as in ArduPilot); a HEARTBEAT with an
    /// undefined type still makes its sender known.
    pub fn handle_raw(&mut self, now: f64, from: Origin, msg: &RawMessage) {
        self.last_now = self.last_now.max(now);
        if from.addr == self.me() {
            return;
        }
        let field = |name: &str| msg.int(name).unwrap_or(0);
        if msg.name() == "HEARTBEAT" {
            let first_gcs = self.systems.observe_heartbeat(
                now,
                from,
                field("mavtype") as u8,
                field("custom_mode") as u32,
            );
            if first_gcs {
                self.greet();
            }
            self.backend.heard_heartbeat(now, from.addr.system_id);
            return;
        }
        let target = Addr::new(
            field("target_system") as u8,
            field("target_component") as u8,
        );
        if !target.includes(self.me()) {
            return;
        }
        if let Some(m) = self.mission.as_mut() {
            if m.handle_raw(now, from, msg) {
                self.sync_mission(now);
                return;
            }
        }
        match msg.name() {
            "COMMAND_LONG" | "COMMAND_INT" => {
                if let Some(cmd) = commands::Cmd::from_raw(msg) {
                    self.command(now, from, cmd);
                }
            }
            "PARAM_SET" => {
                if let Ok(id) = msg.text("param_id") {
                    let mut raw_id = [0u8; 16];
                    let n = id.len().min(16);
                    raw_id[..n].copy_from_slice(&id.as_bytes()[..n]);
                    let value = msg.float("param_value").unwrap_or(f64::NAN) as f32;
                    self.param_set(now, from, &raw_id, value);
                }
            }
            "MISSION_COUNT" | "MISSION_REQUEST_LIST" | "MISSION_CLEAR_ALL" => {
                self.no_mission_protocol_raw(from, field("mission_type") as u8)
            }
            _ => {}
        }
    }

    fn param_read(&mut self, from: Origin, index: i16, id: &[u8; 16]) {
        let store = self.backend.params();
        match param_service::lookup(store, index, id) {
            Lookup::Found(i) => {
                if let Some(m) = param_service::param_value(store, i) {
                    self.send(m, Some(from));
                }
            }
            Lookup::NotFound(why) => self.text(Severity::Warning, &why),
        }
    }

    /// Without an embedded mission endpoint, mission requests are refused
    /// at once rather than left to time out.
    fn no_mission_protocol(&mut self, from: Origin, msg: &MavMessage) {
        let mission_type = match msg {
            MavMessage::MISSION_COUNT(m) => m.mission_type,
            MavMessage::MISSION_REQUEST_LIST(m) => m.mission_type,
            MavMessage::MISSION_CLEAR_ALL(m) => m.mission_type,
            _ => return,
        };
        self.send(
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: from.addr.system_id,
                target_component: from.addr.component_id,
                mavtype: MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                opaque_id: 0,
            }),
            Some(from),
        );
        let _: MavMissionType = mission_type;
    }

    /// [`Self::no_mission_protocol`] for a mission type the dialect lacks.
    fn no_mission_protocol_raw(&mut self, from: Origin, mission_type: u8) {
        if self.mission.is_some() {
            return;
        }
        let mut ack = RawMessage::named("MISSION_ACK").expect("MISSION_ACK is in the dialect");
        for (name, value) in [
            ("target_system", i64::from(from.addr.system_id)),
            ("target_component", i64::from(from.addr.component_id)),
            ("mavtype", MavMissionResult::MAV_MISSION_UNSUPPORTED as i64),
            ("mission_type", i64::from(mission_type)),
        ] {
            ack.set_int(name, value)
                .expect("MISSION_ACK has these fields");
        }
        self.send(ack, Some(from));
    }

    fn param_set(&mut self, now: f64, from: Origin, id: &[u8; 16], value: f32) {
        let index = match param_service::lookup_name(self.backend.params(), id) {
            Lookup::Found(i) => i,
            Lookup::NotFound(why) => {
                self.text(Severity::Warning, &format!("Param set refused: {why}"));
                return;
            }
        };
        let name = match self.backend.params().def(index) {
            Some(d) => d.name,
            None => return,
        };
        let old = self.backend.params().get(name);
        match self.backend.set_param(now, name, value) {
            Ok(v) => {
                // By bits: -0.0 replacing 0.0 is a change to save too.
                if v.to_bits() != old.to_bits() {
                    self.events.push_back(VehicleEvent::ParamsChanged);
                }
                // Broadcast: every client's copy must follow.
                if let Some(m) = param_service::param_value(self.backend.params(), index) {
                    self.send(m, None);
                }
            }
            Err(e) => {
                // The old value answers the set; the reason follows (kept
                // under 50 bytes so that it is one STATUSTEXT).
                if let Some(m) = param_service::param_value(self.backend.params(), index) {
                    self.send(m, Some(from));
                }
                self.text(Severity::Warning, &format!("Refused: {e}"));
            }
        }
    }

    /// Sends what the backend queued; returns the texts, so that a refusal
    /// the backend already explained is not explained twice.
    fn drain_backend_events(&mut self) -> Vec<String> {
        let mut said = Vec::new();
        while let Some(e) = self.backend.poll_event() {
            match e {
                BackendEvent::StatusText { severity, text } => {
                    self.text(severity, &text);
                    said.push(text);
                }
                BackendEvent::MissionItemReached { seq } => self.send(
                    MavMessage::MISSION_ITEM_REACHED(
                        fleet_link::dialect::MISSION_ITEM_REACHED_DATA { seq },
                    ),
                    None,
                ),
                BackendEvent::Send(m) => self.send(*m, None),
                BackendEvent::SendNow(id) => {
                    let snap = self.backend.snapshot(self.last_now);
                    let msgs = telemetry::build(id, &snap, &self.context(self.last_now));
                    for m in msgs {
                        self.send(m, None);
                    }
                }
            }
        }
        said
    }

    /// Builds the streams due at `now` into the outbox (one snapshot for all).
    fn fill_streams(&mut self, now: f64) {
        self.due.clear();
        let mut due = std::mem::take(&mut self.due);
        self.streams.take_due(now, self.backend.params(), &mut due);
        if !due.is_empty() {
            let snap = self.backend.snapshot(now);
            let cx = self.context(now);
            let from_mission = self.mission.as_ref().and_then(|m| m.mission_current());
            let msgs: Vec<MavMessage> = due
                .iter()
                .flat_map(|&id| match (&from_mission, id) {
                    (Some(m), telemetry::id::MISSION_CURRENT) => vec![m.clone()],
                    _ => telemetry::build(id, &snap, &cx),
                })
                .collect();
            for m in msgs {
                self.send(m, None);
            }
        }
        self.due = due;
    }

    /// The next message to send, or `None` when nothing is due at `now`.
    pub fn poll_transmit(&mut self, now: f64) -> Option<Outgoing> {
        self.last_now = self.last_now.max(now);
        if let Some(o) = self.outbox.pop_front() {
            return Some(o);
        }
        self.drain_backend_events();
        self.sync_mission(now);
        if let Some(m) = self.mission.as_mut() {
            m.handle_timeout(now);
            if let Some(o) = m.poll_transmit(now) {
                return Some(o);
            }
        }
        if !self.lists.is_idle() {
            let mut out = Vec::new();
            self.lists.poll(now, self.backend.params(), &mut out);
            for (m, to) in out {
                self.send(m, Some(to));
            }
        }
        if self.outbox.is_empty() {
            self.fill_streams(now);
        }
        if now >= self.next_status_t {
            self.next_status_t = now + 1.0 / FORMATION_STATUS_HZ;
            if let Some(s) = self.backend.formation_status(now) {
                let m = formation_wire::status_message(&s, self.time_boot_ms(now));
                self.send(m, None);
            }
        }
        self.outbox.pop_front()
    }

    /// When `poll_transmit` next has something to send (absolute time, s).
    pub fn poll_timeout(&self) -> Option<f64> {
        let params = self.backend.params();
        [
            (!self.outbox.is_empty()).then_some(self.last_now),
            self.streams.poll_timeout(params),
            self.lists.poll_timeout(),
            self.mission.as_ref().and_then(|m| m.poll_timeout()),
            self.backend
                .formation_status(self.last_now)
                .map(|_| self.next_status_t),
        ]
        .into_iter()
        .flatten()
        .min_by(f64::total_cmp)
    }
}
