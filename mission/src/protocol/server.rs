//! The vehicle side of the mission protocol.
//!
//! # Embedding
//! For every received message call [`MissionServer::handle`] (it returns
//! whether the message was a mission-protocol message addressed to this
//! vehicle); call [`MissionServer::handle_timeout`] once `now` reaches
//! [`MissionServer::poll_timeout`]; then drain [`MissionServer::poll_event`]
//! *before* [`MissionServer::poll_transmit`], so that an accepted plan is
//! persisted before the client hears `MISSION_ACK ACCEPTED`; a plan that
//! could not be saved is reported with [`MissionServer::save_failed`] in
//! between, and the client hears `MAV_MISSION_ERROR` with the old plan kept.
//! Send
//! [`MissionServer::mission_current_msg`] at 1 Hz and
//! [`MissionServer::item_reached_msg`] when execution reaches an item.
//!
//! # Upload
//! `MISSION_COUNT` starts an upload into a scratch buffer; the server requests
//! each item in turn and re-requests every 250 ms, abandoning the transfer
//! after 7.5 s without progress ([`Timing`]). The stored plan changes only
//! when every item has arrived and passed validation ([`super::validate`]).
//! Any error ends the transfer with a `MISSION_ACK` carrying the precise
//! result and leaves the stored plan untouched.
//!
//! # `MISSION_REQUEST_INT` and the plain `MISSION_REQUEST`
//! Items are requested with `MISSION_REQUEST_INT` first. Old ArduPilot-style
//! scripts wait for the plain `MISSION_REQUEST` only and ignore the INT one;
//! so when a request goes unanswered, re-requests alternate between the two
//! kinds, and whichever kind was last sent when an item arrives becomes the
//! kind used from then on (a float `MISSION_ITEM` always selects the plain
//! kind). A client that speaks INT is thus never asked with the plain kind
//! unless a request was lost, and a plain-only script costs one 250 ms wait.
//! (MAVSDK refuses a plain request only when the vehicle is not ArduPilot; this
//! vehicle presents the ArduPilot profile. `ServerConfig::plain_request_fallback`
//! turns the alternation off for other profiles.)
//!
//! # Messages the dialect cannot decode
//! A frame, command or mission type number outside the dialect's enums makes
//! the typed decoder fail, so such a message never reaches `handle`. The
//! vehicle passes it, read field by field, to [`MissionServer::handle_raw`],
//! which answers with the protocol's error (`UNSUPPORTED_FRAME`,
//! `UNSUPPORTED`) instead of letting the client time out.

use std::collections::VecDeque;

use fleet_link::dialect::{
    MavMessage, MavMissionResult as R, MavMissionType, MissionState, MISSION_ACK_DATA,
    MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA, MISSION_REQUEST_DATA,
    MISSION_REQUEST_INT_DATA,
};

use super::home::first_item_is_home;
use super::plan_id::plan_id;
use super::validate::{check_item, check_plan};
use super::wire::{
    float_msg, from_wire_type, idx, int_msg, item_from_float, item_from_int, wire_type, ALL_TYPES,
};
use super::Timing;
use crate::item::{MissionItem, MissionPlan, MissionType};
use fleet_link::{AnyMessage, Origin, Outgoing, RawMessage};

/// Default capacities (items) of the mission, fence and rally stores.
pub const DEFAULT_CAPACITY: [u16; 3] = [5000, 500, 100];

/// How a server is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// This vehicle's system and component id (messages to others are ignored).
    pub system_id: u8,
    pub component_id: u8,
    /// Maximum items per mission type, indexed by `MissionType as usize`.
    pub capacity: [u16; 3],
    pub timing: Timing,
    /// Alternate `MISSION_REQUEST_INT` with the plain `MISSION_REQUEST` when a
    /// request goes unanswered (see the module docs).
    pub plain_request_fallback: bool,
}

impl ServerConfig {
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            capacity: DEFAULT_CAPACITY,
            timing: Timing::default(),
            plain_request_fallback: true,
        }
    }

    /// The same with a capacity for one mission type.
    pub fn with_capacity(mut self, t: MissionType, items: u16) -> Self {
        self.capacity[idx(t)] = items;
        self
    }
}

/// Why an upload ended without a new plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UploadFailure {
    /// Item `seq` was refused with `result` (sent to the client).
    InvalidItem { seq: u16, result: R },
    /// The complete plan was refused.
    InvalidPlan(R),
    /// The client stopped answering after `received` of `count` items.
    TimedOut { received: u16, count: u16 },
    /// The client ended the transfer with a `MISSION_ACK` carrying `result`.
    CancelledByClient(R),
}

/// A host's refusal of a complete, valid upload (see
/// [`MissionServer::handle_checked`]): the client hears `result` in its
/// `MISSION_ACK`, the operator reads `reason`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRefusal {
    pub result: R,
    pub reason: String,
}

/// The host's last word on a complete upload: `Ok` lets it replace the
/// stored plan.
pub type PlanCheck<'a> = &'a dyn Fn(MissionType, &MissionPlan) -> Result<(), PlanRefusal>;

/// What the vehicle should act on.
#[derive(Debug, Clone, PartialEq)]
pub enum MissionEvent {
    /// A new plan replaced the stored one (persist it; execution takes it).
    PlanAccepted {
        mission_type: MissionType,
        plan: MissionPlan,
        opaque_id: u32,
    },
    /// The plan of this type was cleared (by `MISSION_CLEAR_ALL` or COUNT 0).
    Cleared { mission_type: MissionType },
    /// A change the host could not save was undone: `plan` is the stored
    /// plan again ([`MissionServer::save_failed`]).
    Reverted {
        mission_type: MissionType,
        plan: MissionPlan,
    },
    /// A client set the current mission item (`MISSION_SET_CURRENT`).
    SetCurrent(u16),
    /// `MISSION_SET_CURRENT` named an item the mission does not have; the
    /// vehicle should say so in a STATUSTEXT, as the protocol asks.
    SetCurrentRejected { seq: u16, count: u16 },
    /// An upload started (for logs and status text).
    UploadStarted {
        mission_type: MissionType,
        count: u16,
        from: Origin,
    },
    /// An upload ended without replacing the stored plan.
    UploadFailed {
        mission_type: MissionType,
        failure: UploadFailure,
    },
    /// A complete, valid upload the host refused ([`PlanRefusal`]): the
    /// stored plan is kept; tell the operator `reason`.
    PlanRefused {
        mission_type: MissionType,
        result: R,
        reason: String,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RequestKind {
    Int,
    Plain,
}

impl RequestKind {
    fn other(self) -> Self {
        match self {
            Self::Int => Self::Plain,
            Self::Plain => Self::Int,
        }
    }
}

/// An upload in progress.
#[derive(Debug)]
struct Upload {
    peer: Origin,
    count: u16,
    items: Vec<MissionItem>,
    /// The request kind the client answers.
    preferred: RequestKind,
    /// The kind of the last request sent.
    last_kind: RequestKind,
    /// Re-requests sent for the current item.
    resends: u32,
    resend_at: f64,
    give_up_at: f64,
}

impl Upload {
    fn next(&self) -> u16 {
        self.items.len() as u16
    }
}

/// The end of the last upload of a type, to answer a client that re-sends
/// its last item because the final `MISSION_ACK` was lost.
#[derive(Debug, Clone, Copy)]
struct Finished {
    peer: Origin,
    last_seq: u16,
    result: R,
    opaque_id: u32,
}

/// The vehicle side of the mission protocol (see the module docs).
#[derive(Debug)]
pub struct MissionServer {
    cfg: ServerConfig,
    plans: [MissionPlan; 3],
    ids: [u32; 3],
    uploads: [Option<Upload>; 3],
    finished: [Option<Finished>; 3],
    current: u16,
    exec_state: MissionState,
    exec_mode: u8,
    out: VecDeque<Outgoing>,
    events: VecDeque<MissionEvent>,
    /// A plan change whose `MISSION_ACK ACCEPTED` waits for the host to save
    /// it (see [`MissionServer::save_failed`]), per mission type.
    held: [Option<Held>; 3],
}

/// A change of a stored plan not yet acknowledged, with what it replaced.
#[derive(Debug)]
struct Held {
    to: Origin,
    opaque_id: u32,
    previous: MissionPlan,
    previous_id: u32,
    previous_current: u16,
}

impl MissionServer {
    pub fn new(cfg: ServerConfig) -> Self {
        Self {
            cfg,
            plans: Default::default(),
            ids: [0; 3],
            uploads: Default::default(),
            finished: [None; 3],
            current: 0,
            exec_state: MissionState::MISSION_STATE_NOT_STARTED,
            exec_mode: 0,
            out: VecDeque::new(),
            events: VecDeque::new(),
            held: Default::default(),
        }
    }

    pub fn config(&self) -> &ServerConfig {
        &self.cfg
    }

    /// Install a plan loaded from storage at start-up (no event, no message).
    pub fn restore(&mut self, t: MissionType, plan: MissionPlan) {
        self.ids[idx(t)] = plan_id(t, &plan);
        self.plans[idx(t)] = plan;
    }

    /// The stored plan of a type.
    pub fn plan(&self, t: MissionType) -> &MissionPlan {
        &self.plans[idx(t)]
    }

    /// The opaque id of the stored plan of a type (0: no plan).
    pub fn opaque_id(&self, t: MissionType) -> u32 {
        self.ids[idx(t)]
    }

    /// `(received, count)` of an upload in progress.
    pub fn upload_progress(&self, t: MissionType) -> Option<(u16, u16)> {
        self.uploads[idx(t)].as_ref().map(|u| (u.next(), u.count))
    }

    /// The current mission item.
    pub fn current(&self) -> u16 {
        self.current
    }

    /// Set the current mission item on a client's request (the
    /// `MISSION_SET_CURRENT` message, or `MAV_CMD_DO_SET_MISSION_CURRENT` via
    /// the command service). Emits [`MissionEvent::SetCurrent`] for execution
    /// and broadcasts `MISSION_CURRENT` at once (MAVSDK waits for it).
    /// Refused with `INVALID_SEQUENCE` when the mission has no such item.
    pub fn set_current(&mut self, seq: u16) -> Result<(), R> {
        if seq as usize >= self.plans[0].len() {
            return Err(R::MAV_MISSION_INVALID_SEQUENCE);
        }
        self.current = seq;
        self.events.push_back(MissionEvent::SetCurrent(seq));
        self.out
            .push_back(Outgoing::broadcast(self.mission_current_msg()));
        Ok(())
    }

    /// Execution moved to item `seq` by itself: record it and broadcast
    /// `MISSION_CURRENT` if it changed (no event).
    pub fn report_current(&mut self, seq: u16) {
        if seq != self.current {
            self.current = seq;
            self.out
                .push_back(Outgoing::broadcast(self.mission_current_msg()));
        }
    }

    /// Execution state for `MISSION_CURRENT` (`mission_mode`: 0 unknown,
    /// 1 in mission mode, 2 suspended).
    pub fn set_execution_state(&mut self, state: MissionState, mission_mode: u8) {
        self.exec_state = state;
        self.exec_mode = mission_mode;
    }

    /// The `MISSION_CURRENT` to broadcast at 1 Hz. `total` excludes a home item
    /// at 0 (as the message defines) and is `u16::MAX` without a mission.
    pub fn mission_current_msg(&self) -> MavMessage {
        let mission = &self.plans[0];
        let (total, state) = if mission.is_empty() {
            (u16::MAX, MissionState::MISSION_STATE_NO_MISSION)
        } else {
            let home = usize::from(first_item_is_home(mission));
            ((mission.len() - home) as u16, self.exec_state)
        };
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current,
            total,
            mission_state: state,
            mission_mode: self.exec_mode,
            mission_id: self.ids[0],
            fence_id: self.ids[1],
            rally_points_id: self.ids[2],
        })
    }

    /// The `MISSION_ITEM_REACHED` to broadcast when item `seq` is reached.
    pub fn item_reached_msg(&self, seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq })
    }

    /// The next message to send (already addressed).
    pub fn poll_transmit(&mut self, _now: f64) -> Option<Outgoing> {
        // The host had its chance to report a failed save: what it did not
        // report is accepted.
        for t in ALL_TYPES {
            if let Some(h) = self.held[idx(t)].take() {
                self.ack(h.to, wire_type(t), R::MAV_MISSION_ACCEPTED, h.opaque_id);
            }
        }
        self.out.pop_front()
    }

    /// The host could not save the plan of type `t` that the last
    /// [`MissionEvent::PlanAccepted`] or [`MissionEvent::Cleared`] handed it:
    /// the change is undone (the old plan is back, and
    /// [`MissionEvent::Reverted`] says so) and the client gets
    /// `MAV_MISSION_ERROR` instead of `ACCEPTED`. Call it before the next
    /// [`Self::poll_transmit`]; returns false when there was no such change.
    pub fn save_failed(&mut self, t: MissionType) -> bool {
        let Some(h) = self.held[idx(t)].take() else {
            return false;
        };
        self.plans[idx(t)] = h.previous.clone();
        self.ids[idx(t)] = h.previous_id;
        if t == MissionType::Mission {
            self.current = h.previous_current;
        }
        if let Some(f) = self.finished[idx(t)].as_mut() {
            f.result = R::MAV_MISSION_ERROR;
            f.opaque_id = 0;
        }
        self.ack(h.to, wire_type(t), R::MAV_MISSION_ERROR, 0);
        self.events.push_back(MissionEvent::Reverted {
            mission_type: t,
            plan: h.previous,
        });
        true
    }

    /// Replaces the plan of type `t` and holds its ACCEPTED until the host
    /// has had the chance to save it.
    fn commit(&mut self, t: MissionType, plan: MissionPlan, to: Origin) -> u32 {
        let previous_current = self.current;
        let previous_id = self.ids[idx(t)];
        let previous = std::mem::take(&mut self.plans[idx(t)]);
        let opaque_id = self.replace(t, plan);
        // Two changes between host turns: the first is answered now.
        if let Some(h) = self.held[idx(t)].take() {
            self.ack(h.to, wire_type(t), R::MAV_MISSION_ACCEPTED, h.opaque_id);
        }
        self.held[idx(t)] = Some(Held {
            to,
            opaque_id,
            previous,
            previous_id,
            previous_current,
        });
        opaque_id
    }

    /// The next event for the vehicle.
    pub fn poll_event(&mut self) -> Option<MissionEvent> {
        self.events.pop_front()
    }

    /// When [`Self::handle_timeout`] should next run.
    pub fn poll_timeout(&self) -> Option<f64> {
        self.uploads
            .iter()
            .flatten()
            .map(|u| u.resend_at.min(u.give_up_at))
            .min_by(f64::total_cmp)
    }

    /// Re-request lost items; abandon uploads that made no progress.
    pub fn handle_timeout(&mut self, now: f64) {
        for t in ALL_TYPES {
            let Some(u) = self.uploads[idx(t)].as_mut() else {
                continue;
            };
            if now >= u.give_up_at {
                let (peer, received, count) = (u.peer, u.next(), u.count);
                self.fail(
                    t,
                    peer,
                    R::MAV_MISSION_OPERATION_CANCELLED,
                    UploadFailure::TimedOut { received, count },
                );
            } else if now >= u.resend_at {
                u.resends += 1;
                let kind = if self.cfg.plain_request_fallback && u.resends % 2 == 1 {
                    u.preferred.other()
                } else {
                    u.preferred
                };
                self.request(t, kind, now);
            }
        }
    }

    /// Handle a received message. Returns whether it was a mission-protocol
    /// message for this vehicle.
    pub fn handle(&mut self, now: f64, from: Origin, msg: &MavMessage) -> bool {
        self.handle_checked(now, from, msg, &|_, _| Ok(()))
    }

    /// [`Self::handle`], with the host's own check of a complete upload
    /// that passed [`super::validate`]: a plan `check` refuses is answered
    /// with its result and leaves the stored plan (a mission that leaves
    /// the boat's geofence, for example).
    pub fn handle_checked(
        &mut self,
        now: f64,
        from: Origin,
        msg: &MavMessage,
        check: PlanCheck<'_>,
    ) -> bool {
        use MavMessage as M;
        match msg {
            M::MISSION_COUNT(d) if self.for_us(d.target_system, d.target_component) => {
                match from_wire_type(d.mission_type) {
                    Some(t) => self.on_count(now, from, t, d.count),
                    None => self.ack(from, d.mission_type, R::MAV_MISSION_UNSUPPORTED, 0),
                }
            }
            M::MISSION_ITEM_INT(d) if self.for_us(d.target_system, d.target_component) => {
                if let Some(t) = from_wire_type(d.mission_type) {
                    self.on_item(now, from, t, item_from_int(d, t), false, check);
                }
            }
            M::MISSION_ITEM(d) if self.for_us(d.target_system, d.target_component) => {
                if let Some(t) = from_wire_type(d.mission_type) {
                    match item_from_float(d, t) {
                        Ok(item) => self.on_item(now, from, t, item, true, check),
                        Err(e) => self.on_bad_item(from, t, d.seq, e.result()),
                    }
                }
            }
            M::MISSION_REQUEST_LIST(d) if self.for_us(d.target_system, d.target_component) => {
                match from_wire_type(d.mission_type) {
                    Some(t) => {
                        let m = MISSION_COUNT_DATA {
                            count: self.plans[idx(t)].len() as u16,
                            target_system: from.addr.system_id,
                            target_component: from.addr.component_id,
                            mission_type: d.mission_type,
                            opaque_id: self.ids[idx(t)],
                        };
                        self.out
                            .push_back(Outgoing::reply(M::MISSION_COUNT(m), from));
                    }
                    None => self.ack(from, d.mission_type, R::MAV_MISSION_UNSUPPORTED, 0),
                }
            }
            M::MISSION_REQUEST_INT(d) if self.for_us(d.target_system, d.target_component) => {
                self.serve(from, d.mission_type, d.seq, RequestKind::Int)
            }
            M::MISSION_REQUEST(d) if self.for_us(d.target_system, d.target_component) => {
                self.serve(from, d.mission_type, d.seq, RequestKind::Plain)
            }
            M::MISSION_CLEAR_ALL(d) if self.for_us(d.target_system, d.target_component) => {
                self.on_clear(from, d.mission_type)
            }
            M::MISSION_ACK(d) if self.for_us(d.target_system, d.target_component) => {
                self.on_client_ack(from, d.mission_type, d.mavtype)
            }
            M::MISSION_SET_CURRENT(d) if self.for_us(d.target_system, d.target_component) => {
                if self.set_current(d.seq).is_err() {
                    let count = self.plans[0].len() as u16;
                    self.events
                        .push_back(MissionEvent::SetCurrentRejected { seq: d.seq, count });
                }
            }
            M::MISSION_WRITE_PARTIAL_LIST(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                self.ack(from, d.mission_type, R::MAV_MISSION_UNSUPPORTED, 0)
            }
            M::MISSION_REQUEST_PARTIAL_LIST(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                self.ack(from, d.mission_type, R::MAV_MISSION_UNSUPPORTED, 0)
            }
            _ => return false,
        }
        true
    }

    /// Answers a mission message whose fields hold a value the dialect's
    /// enums do not define (read field by field, see [`RawMessage`]): an
    /// undefined `mission_type` gets `MISSION_ACK` `UNSUPPORTED` echoing it,
    /// an item with an undefined frame `UNSUPPORTED_FRAME`, one with an
    /// undefined command `UNSUPPORTED` (both end the upload, as ArduPilot
    /// ends it), a client's `MISSION_ACK` with an undefined result ends the
    /// upload it answers. Returns whether it was a mission message for this
    /// vehicle.
    pub fn handle_raw(&mut self, _now: f64, from: Origin, msg: &RawMessage) -> bool {
        let field = |name: &str| msg.int(name).unwrap_or(0);
        let is_mission_message = matches!(
            msg.name(),
            "MISSION_COUNT"
                | "MISSION_ITEM"
                | "MISSION_ITEM_INT"
                | "MISSION_REQUEST_LIST"
                | "MISSION_REQUEST"
                | "MISSION_REQUEST_INT"
                | "MISSION_CLEAR_ALL"
                | "MISSION_ACK"
                | "MISSION_WRITE_PARTIAL_LIST"
                | "MISSION_REQUEST_PARTIAL_LIST"
        );
        if !is_mission_message
            || !self.for_us(
                field("target_system") as u8,
                field("target_component") as u8,
            )
        {
            return false;
        }
        let raw_type = field("mission_type") as u8;
        let mission_type = MissionType::from_u8(raw_type);
        match (msg.name(), mission_type) {
            ("MISSION_ITEM" | "MISSION_ITEM_INT", Some(t)) => {
                let frame_known = num_traits::FromPrimitive::from_i64(field("frame"))
                    .map(|_: fleet_link::dialect::MavFrame| ())
                    .is_some();
                let result = if frame_known {
                    R::MAV_MISSION_UNSUPPORTED
                } else {
                    R::MAV_MISSION_UNSUPPORTED_FRAME
                };
                self.on_bad_item(from, t, field("seq") as u16, result);
            }
            ("MISSION_ACK", Some(t)) => {
                let ours = self.uploads[idx(t)]
                    .as_ref()
                    .is_some_and(|u| u.peer == from);
                if ours {
                    let result = R::MAV_MISSION_ERROR;
                    self.fail(t, from, result, UploadFailure::CancelledByClient(result));
                }
            }
            (_, None) => self.raw_ack(from, raw_type, R::MAV_MISSION_UNSUPPORTED),
            // The other mission messages have no enum field but their
            // mission type: this cannot happen with a known one.
            (_, Some(_)) => self.raw_ack(from, raw_type, R::MAV_MISSION_ERROR),
        }
        true
    }

    /// A `MISSION_ACK` whose mission type may be one the dialect lacks.
    fn raw_ack(&mut self, to: Origin, mission_type: u8, result: R) {
        let mut ack = RawMessage::named("MISSION_ACK").expect("MISSION_ACK is in the dialect");
        for (name, value) in [
            ("target_system", i64::from(to.addr.system_id)),
            ("target_component", i64::from(to.addr.component_id)),
            ("mavtype", result as i64),
            ("mission_type", i64::from(mission_type)),
        ] {
            ack.set_int(name, value)
                .expect("MISSION_ACK has these fields");
        }
        self.out
            .push_back(Outgoing::reply(AnyMessage::Raw(ack), to));
    }

    fn for_us(&self, sys: u8, comp: u8) -> bool {
        (sys == self.cfg.system_id || sys == 0) && (comp == self.cfg.component_id || comp == 0)
    }

    fn ack(&mut self, to: Origin, t: MavMissionType, result: R, opaque_id: u32) {
        self.out.push_back(Outgoing::reply(
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to.addr.system_id,
                target_component: to.addr.component_id,
                mavtype: result,
                mission_type: t,
                opaque_id,
            }),
            to,
        ));
    }

    /// Send the request for the upload's next item, and arm its timer.
    fn request(&mut self, t: MissionType, kind: RequestKind, now: f64) {
        let item_timeout = self.cfg.timing.item_timeout_s;
        let Some(u) = self.uploads[idx(t)].as_mut() else {
            return;
        };
        u.last_kind = kind;
        u.resend_at = now + item_timeout;
        let (seq, peer) = (u.next(), u.peer);
        let msg = match kind {
            RequestKind::Int => MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: peer.addr.system_id,
                target_component: peer.addr.component_id,
                mission_type: wire_type(t),
            }),
            RequestKind::Plain => MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: peer.addr.system_id,
                target_component: peer.addr.component_id,
                mission_type: wire_type(t),
            }),
        };
        self.out.push_back(Outgoing::reply(msg, peer));
    }

    fn fail(&mut self, t: MissionType, peer: Origin, result: R, failure: UploadFailure) {
        let last_seq = self.uploads[idx(t)].take().map_or(0, |u| u.next());
        if !matches!(failure, UploadFailure::CancelledByClient(_)) {
            self.ack(peer, wire_type(t), result, 0);
        }
        self.finished[idx(t)] = Some(Finished {
            peer,
            last_seq,
            result,
            opaque_id: 0,
        });
        self.events.push_back(MissionEvent::UploadFailed {
            mission_type: t,
            failure,
        });
    }

    fn on_count(&mut self, now: f64, from: Origin, t: MissionType, count: u16) {
        if let Some(u) = self.uploads[idx(t)].as_mut() {
            if u.peer != from {
                // One upload per type at a time; the first keeps going.
                return self.ack(from, wire_type(t), R::MAV_MISSION_DENIED, 0);
            }
            if u.count == count {
                // A re-sent COUNT: our request was lost or not understood.
                u.give_up_at = now + self.cfg.timing.give_up_s();
                let kind = if u.items.is_empty() && self.cfg.plain_request_fallback {
                    u.last_kind.other()
                } else {
                    u.preferred
                };
                return self.request(t, kind, now);
            }
            // The same client starts over with another plan.
            self.uploads[idx(t)] = None;
        }
        if count > self.cfg.capacity[idx(t)] {
            return self.ack(from, wire_type(t), R::MAV_MISSION_NO_SPACE, 0);
        }
        if count == 0 {
            self.finished[idx(t)] = None;
            self.commit(t, MissionPlan::default(), from);
            self.events
                .push_back(MissionEvent::Cleared { mission_type: t });
            return;
        }
        self.uploads[idx(t)] = Some(Upload {
            peer: from,
            count,
            items: Vec::with_capacity(count as usize),
            preferred: RequestKind::Int,
            last_kind: RequestKind::Int,
            resends: 0,
            resend_at: now,
            give_up_at: now + self.cfg.timing.give_up_s(),
        });
        self.events.push_back(MissionEvent::UploadStarted {
            mission_type: t,
            count,
            from,
        });
        self.request(t, RequestKind::Int, now);
    }

    /// A float item that cannot be stored, or an undecodable one.
    fn on_bad_item(&mut self, from: Origin, t: MissionType, seq: u16, result: R) {
        if let Some(u) = &self.uploads[idx(t)] {
            if u.peer == from && seq == u.next() {
                self.fail(t, from, result, UploadFailure::InvalidItem { seq, result });
            }
        }
    }

    fn on_item(
        &mut self,
        now: f64,
        from: Origin,
        t: MissionType,
        mut item: MissionItem,
        float: bool,
        check: PlanCheck<'_>,
    ) {
        let Some(u) = self.uploads[idx(t)].as_mut() else {
            // No transfer: a client whose final ACK was lost re-sends its last item.
            if let Some(f) = self.finished[idx(t)] {
                if f.peer == from && f.last_seq == item.seq {
                    self.ack(from, wire_type(t), f.result, f.opaque_id);
                }
            }
            return;
        };
        if u.peer != from {
            return;
        }
        let next = u.next();
        if item.seq >= u.count {
            let seq = item.seq;
            let result = R::MAV_MISSION_INVALID_SEQUENCE;
            return self.fail(t, from, result, UploadFailure::InvalidItem { seq, result });
        }
        if item.seq < next {
            return; // a duplicate of an item we have
        }
        if item.seq > next {
            // Out of sequence: dropped, and the expected item re-requested now.
            let kind = u.preferred;
            return self.request(t, kind, now);
        }
        if let Err(result) = check_item(t, &item, u.count) {
            let seq = item.seq;
            return self.fail(t, from, result, UploadFailure::InvalidItem { seq, result });
        }
        item.mission_type = t;
        u.preferred = if float {
            RequestKind::Plain
        } else {
            u.last_kind
        };
        u.items.push(item);
        u.resends = 0;
        u.give_up_at = now + self.cfg.timing.give_up_s();
        if u.next() < u.count {
            let kind = u.preferred;
            return self.request(t, kind, now);
        }
        // Complete.
        let u = self.uploads[idx(t)].take().expect("upload present");
        let plan = MissionPlan::new(u.items);
        if let Err(result) = check_plan(t, &plan) {
            self.finished[idx(t)] = Some(Finished {
                peer: from,
                last_seq: u.count - 1,
                result,
                opaque_id: 0,
            });
            self.ack(from, wire_type(t), result, 0);
            self.events.push_back(MissionEvent::UploadFailed {
                mission_type: t,
                failure: UploadFailure::InvalidPlan(result),
            });
            return;
        }
        if let Err(refusal) = check(t, &plan) {
            self.finished[idx(t)] = Some(Finished {
                peer: from,
                last_seq: u.count - 1,
                result: refusal.result,
                opaque_id: 0,
            });
            self.ack(from, wire_type(t), refusal.result, 0);
            self.events.push_back(MissionEvent::PlanRefused {
                mission_type: t,
                result: refusal.result,
                reason: refusal.reason,
            });
            return;
        }
        let opaque_id = self.commit(t, plan.clone(), from);
        self.finished[idx(t)] = Some(Finished {
            peer: from,
            last_seq: u.count - 1,
            result: R::MAV_MISSION_ACCEPTED,
            opaque_id,
        });
        self.events.push_back(MissionEvent::PlanAccepted {
            mission_type: t,
            plan,
            opaque_id,
        });
    }

    /// Replace the stored plan of a type; returns its new id.
    fn replace(&mut self, t: MissionType, plan: MissionPlan) -> u32 {
        let id = plan_id(t, &plan);
        self.plans[idx(t)] = plan;
        self.ids[idx(t)] = id;
        if t == MissionType::Mission {
            self.current = 0;
        }
        id
    }

    /// Answer a download request: `MISSION_ITEM_INT` for `MISSION_REQUEST_INT`,
    /// the float `MISSION_ITEM` for a plain `MISSION_REQUEST`, as ArduPilot
    /// does (old scripts wait for `MISSION_ITEM` after a plain request).
    fn serve(&mut self, from: Origin, wt: MavMissionType, seq: u16, kind: RequestKind) {
        let Some(t) = from_wire_type(wt) else {
            return self.ack(from, wt, R::MAV_MISSION_UNSUPPORTED, 0);
        };
        let Some(item) = self.plans[idx(t)].items.get(seq as usize) else {
            return self.ack(from, wt, R::MAV_MISSION_INVALID_SEQUENCE, 0);
        };
        let msg = match kind {
            RequestKind::Int => int_msg(item, from.addr).map(MavMessage::MISSION_ITEM_INT),
            RequestKind::Plain => float_msg(item, from.addr).map(MavMessage::MISSION_ITEM),
        };
        match msg {
            Ok(m) => self.out.push_back(Outgoing::reply(m, from)),
            // Only a hand-edited store can hold numbers the dialect lacks.
            Err(_) => self.ack(from, wt, R::MAV_MISSION_ERROR, 0),
        }
    }

    fn on_clear(&mut self, from: Origin, wt: MavMissionType) {
        let Some(t) = from_wire_type(wt) else {
            // MAV_MISSION_TYPE_ALL: one answer for three plans, given at
            // once (a failed save of one of them is told by the host).
            for t in ALL_TYPES {
                self.replace(t, MissionPlan::default());
                self.finished[idx(t)] = None;
                self.events
                    .push_back(MissionEvent::Cleared { mission_type: t });
            }
            return self.ack(from, wt, R::MAV_MISSION_ACCEPTED, 0);
        };
        self.finished[idx(t)] = None;
        self.commit(t, MissionPlan::default(), from);
        self.events
            .push_back(MissionEvent::Cleared { mission_type: t });
    }

    fn on_client_ack(&mut self, from: Origin, wt: MavMissionType, result: R) {
        let Some(t) = from_wire_type(wt) else {
            return;
        };
        let ours = self.uploads[idx(t)]
            .as_ref()
            .is_some_and(|u| u.peer == from);
        if ours && result != R::MAV_MISSION_ACCEPTED {
            self.fail(t, from, result, UploadFailure::CancelledByClient(result));
        }
        // An ACCEPTED ack ends a download; downloads keep no state here.
    }
}
