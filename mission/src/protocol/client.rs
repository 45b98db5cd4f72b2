//! The ground side of the mission protocol: upload, download and clear a plan
//! of any type on one vehicle, one operation at a time.
//!
//! Driven like the server: start an operation with [`MissionClient::upload`],
//! [`MissionClient::download`] or [`MissionClient::clear`], feed received
//! messages to [`MissionClient::handle`], call
//! [`MissionClient::handle_timeout`] at [`MissionClient::poll_timeout`], drain
//! [`MissionClient::poll_transmit`] and [`MissionClient::poll_event`].
//!
//! Retries follow [`Timing`]: COUNT and REQUEST_LIST are re-sent every
//! 250 ms until the vehicle answers; during an upload the vehicle drives the
//! re-requests, and the client re-sends its last item only when the vehicle
//! falls silent (which recovers a lost final `MISSION_ACK`); during a download
//! the client re-requests items every 250 ms; any transfer is abandoned after
//! 7.5 s without progress. `MISSION_CLEAR_ALL` is re-sent every 1.5 s, at most
//! 5 times.

use std::collections::VecDeque;

use fleet_link::dialect::{
    MavMessage, MavMissionResult as R, MavMissionType, MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA,
    MISSION_COUNT_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};

use super::wire::{
    check_encodable, from_wire_type, int_msg, item_from_float, item_from_int, wire_type,
    EncodeError,
};
use super::Timing;
use crate::item::{MissionItem, MissionPlan, MissionType};
use fleet_link::Addr;

/// Why an operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransferError {
    #[error("the vehicle refused: {0:?}")]
    Rejected(R),
    #[error("the vehicle stopped answering")]
    TimedOut,
    #[error("another operation is in progress")]
    Busy,
    #[error("{0}")]
    Encode(#[from] EncodeError),
    #[error("{0} items do not fit in one plan (at most 65535)")]
    TooManyItems(usize),
    #[error("a downloaded item could not be stored: {0:?}")]
    BadItem(R),
}

/// What the client reports.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    /// `done` of `total` items transferred.
    Progress {
        mission_type: MissionType,
        done: usize,
        total: usize,
    },
    /// The vehicle accepted the uploaded plan.
    Uploaded {
        mission_type: MissionType,
        opaque_id: u32,
    },
    /// The vehicle's plan, exactly as stored there.
    Downloaded {
        mission_type: MissionType,
        plan: MissionPlan,
        opaque_id: u32,
    },
    Cleared {
        mission_type: MissionType,
    },
    Failed {
        mission_type: MissionType,
        error: TransferError,
    },
}

#[derive(Debug)]
struct Upload {
    items: Vec<MissionItem>,
    /// The vehicle has asked for an item (stop re-sending COUNT).
    requested: bool,
    /// The last item sent.
    last_sent: Option<u16>,
}

#[derive(Debug)]
struct Download {
    /// `(count, opaque_id)` once MISSION_COUNT arrived.
    count: Option<(u16, u32)>,
    items: Vec<MissionItem>,
}

#[derive(Debug)]
enum Kind {
    Upload(Upload),
    Download(Download),
    Clear { sent: u32 },
}

#[derive(Debug)]
struct Op {
    t: MissionType,
    kind: Kind,
    resend_at: f64,
    give_up_at: f64,
}

/// The ground side of the mission protocol (see the module docs).
#[derive(Debug)]
pub struct MissionClient {
    me: Addr,
    target: Addr,
    timing: Timing,
    op: Option<Op>,
    out: VecDeque<MavMessage>,
    events: VecDeque<ClientEvent>,
}

impl MissionClient {
    /// A client with address `me` talking to the vehicle at `target`.
    pub fn new(me: Addr, target: Addr, timing: Timing) -> Self {
        Self {
            me,
            target,
            timing,
            op: None,
            out: VecDeque::new(),
            events: VecDeque::new(),
        }
    }

    pub fn address(&self) -> Addr {
        self.me
    }

    /// Whether no operation is in progress.
    pub fn is_idle(&self) -> bool {
        self.op.is_none()
    }

    /// Upload `plan` as the vehicle's plan of type `t`. Items are numbered
    /// 0..n and tagged with `t` on the way; every frame and command must be
    /// one the dialect knows.
    pub fn upload(
        &mut self,
        now: f64,
        t: MissionType,
        plan: &MissionPlan,
    ) -> Result<(), TransferError> {
        if self.op.is_some() {
            return Err(TransferError::Busy);
        }
        if plan.len() > u16::MAX as usize {
            return Err(TransferError::TooManyItems(plan.len()));
        }
        let mut items = plan.items.clone();
        for (i, it) in items.iter_mut().enumerate() {
            it.seq = i as u16;
            it.mission_type = t;
            check_encodable(it)?;
        }
        let count = items.len() as u16;
        self.op = Some(Op {
            t,
            kind: Kind::Upload(Upload {
                items,
                requested: false,
                last_sent: None,
            }),
            resend_at: now + self.timing.item_timeout_s,
            give_up_at: now + self.timing.give_up_s(),
        });
        self.send_count(t, count);
        Ok(())
    }

    /// Download the vehicle's plan of type `t`.
    pub fn download(&mut self, now: f64, t: MissionType) -> Result<(), TransferError> {
        if self.op.is_some() {
            return Err(TransferError::Busy);
        }
        self.op = Some(Op {
            t,
            kind: Kind::Download(Download {
                count: None,
                items: Vec::new(),
            }),
            resend_at: now + self.timing.item_timeout_s,
            give_up_at: now + self.timing.give_up_s(),
        });
        self.send_request_list(t);
        Ok(())
    }

    /// Clear the vehicle's plan of type `t`.
    pub fn clear(&mut self, now: f64, t: MissionType) -> Result<(), TransferError> {
        if self.op.is_some() {
            return Err(TransferError::Busy);
        }
        self.op = Some(Op {
            t,
            kind: Kind::Clear { sent: 1 },
            resend_at: now + self.timing.timeout_s,
            give_up_at: f64::INFINITY,
        });
        self.send_clear(t);
        Ok(())
    }

    pub fn poll_transmit(&mut self, _now: f64) -> Option<MavMessage> {
        self.out.pop_front()
    }

    pub fn poll_event(&mut self) -> Option<ClientEvent> {
        self.events.pop_front()
    }

    pub fn poll_timeout(&self) -> Option<f64> {
        self.op.as_ref().map(|o| o.resend_at.min(o.give_up_at))
    }

    pub fn handle_timeout(&mut self, now: f64) {
        let Some(op) = self.op.as_mut() else {
            return;
        };
        let t = op.t;
        if now >= op.give_up_at {
            return self.finish(ClientEvent::Failed {
                mission_type: t,
                error: TransferError::TimedOut,
            });
        }
        if now < op.resend_at {
            return;
        }
        match &mut op.kind {
            Kind::Upload(u) => {
                op.resend_at = now + self.timing.item_timeout_s;
                match u.last_sent {
                    None => {
                        let count = u.items.len() as u16;
                        self.send_count(t, count);
                    }
                    Some(seq) => {
                        let it = u.items[seq as usize];
                        self.send_item(&it);
                    }
                }
            }
            Kind::Download(d) => {
                op.resend_at = now + self.timing.item_timeout_s;
                match d.count {
                    None => self.send_request_list(t),
                    Some(_) => {
                        let seq = d.items.len() as u16;
                        self.send_request(t, seq);
                    }
                }
            }
            Kind::Clear { sent } => {
                if *sent > self.timing.retries {
                    return self.finish(ClientEvent::Failed {
                        mission_type: t,
                        error: TransferError::TimedOut,
                    });
                }
                *sent += 1;
                op.resend_at = now + self.timing.timeout_s;
                self.send_clear(t);
            }
        }
    }

    /// Handle a received message; returns whether it belonged to this client.
    pub fn handle(&mut self, now: f64, from: Addr, msg: &MavMessage) -> bool {
        use MavMessage as M;
        if from.system_id != self.target.system_id {
            return false;
        }
        match msg {
            M::MISSION_REQUEST_INT(d) if self.for_me(d.target_system, d.target_component) => self
                .on_request(
                    now,
                    d.mission_type,
                    d.seq,
                    Addr::new(d.target_system, d.target_component),
                ),
            M::MISSION_REQUEST(d) if self.for_me(d.target_system, d.target_component) => self
                .on_request(
                    now,
                    d.mission_type,
                    d.seq,
                    Addr::new(d.target_system, d.target_component),
                ),
            M::MISSION_ACK(d) if self.for_me(d.target_system, d.target_component) => {
                self.on_ack(d.mission_type, d.mavtype, d.opaque_id)
            }
            M::MISSION_COUNT(d) if self.for_me(d.target_system, d.target_component) => {
                self.on_count(now, d.mission_type, d.count, d.opaque_id)
            }
            M::MISSION_ITEM_INT(d) if self.for_me(d.target_system, d.target_component) => {
                if let Some(t) = from_wire_type(d.mission_type) {
                    self.on_item(now, t, Ok(item_from_int(d, t)));
                }
            }
            M::MISSION_ITEM(d) if self.for_me(d.target_system, d.target_component) => {
                if let Some(t) = from_wire_type(d.mission_type) {
                    let item = item_from_float(d, t).map_err(|e| (d.seq, e.result()));
                    self.on_item(now, t, item);
                }
            }
            _ => return false,
        }
        true
    }

    fn for_me(&self, sys: u8, comp: u8) -> bool {
        Addr::new(sys, comp).includes(self.me)
    }

    fn finish(&mut self, ev: ClientEvent) {
        self.op = None;
        self.events.push_back(ev);
    }

    fn progress(&mut self, t: MissionType, done: usize, total: usize) {
        self.events.push_back(ClientEvent::Progress {
            mission_type: t,
            done,
            total,
        });
    }

    fn send_count(&mut self, t: MissionType, count: u16) {
        self.out
            .push_back(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: self.target.system_id,
                target_component: self.target.component_id,
                mission_type: wire_type(t),
                opaque_id: 0,
            }));
    }

    fn send_request_list(&mut self, t: MissionType) {
        self.out.push_back(MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: self.target.system_id,
                target_component: self.target.component_id,
                mission_type: wire_type(t),
            },
        ));
    }

    fn send_request(&mut self, t: MissionType, seq: u16) {
        self.out
            .push_back(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: self.target.system_id,
                target_component: self.target.component_id,
                mission_type: wire_type(t),
            }));
    }

    fn send_clear(&mut self, t: MissionType) {
        self.out
            .push_back(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: self.target.system_id,
                target_component: self.target.component_id,
                mission_type: wire_type(t),
            }));
    }

    fn send_ack(&mut self, wt: MavMissionType, result: R) {
        self.out
            .push_back(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: self.target.system_id,
                target_component: self.target.component_id,
                mavtype: result,
                mission_type: wt,
                opaque_id: 0,
            }));
    }

    /// Items always travel as `MISSION_ITEM_INT`, also after a plain
    /// `MISSION_REQUEST` (as the dialect asks): the float `MISSION_ITEM` would
    /// round latitude and longitude.
    fn send_item(&mut self, it: &MissionItem) {
        // Items were checked encodable when the upload started.
        if let Ok(m) = int_msg(it, self.target) {
            self.out.push_back(MavMessage::MISSION_ITEM_INT(m));
        }
    }

    fn on_request(&mut self, now: f64, wt: MavMissionType, seq: u16, to: Addr) {
        let t = from_wire_type(wt);
        let give_up = self.timing.give_up_s();
        let item_timeout = self.timing.item_timeout_s;
        let ours = self
            .op
            .as_ref()
            .is_some_and(|op| Some(op.t) == t && matches!(op.kind, Kind::Upload(_)));
        if !ours {
            // A request for a transfer this client is not doing (a stale or
            // duplicated COUNT reached the vehicle): end it at once.
            if to == self.me {
                self.send_ack(wt, R::MAV_MISSION_OPERATION_CANCELLED);
            }
            return;
        }
        let Some(op) = self.op.as_mut() else {
            return;
        };
        let Kind::Upload(u) = &mut op.kind else {
            return;
        };
        let Some(it) = u.items.get(seq as usize).copied() else {
            return;
        };
        let total = u.items.len();
        let first = !u.requested || u.last_sent.is_none_or(|s| seq > s);
        u.requested = true;
        u.last_sent = Some(seq);
        op.resend_at = now + item_timeout;
        op.give_up_at = now + give_up;
        let t = op.t;
        self.send_item(&it);
        if first {
            self.progress(t, seq as usize, total);
        }
    }

    fn on_ack(&mut self, wt: MavMissionType, result: R, opaque_id: u32) {
        let Some(op) = self.op.as_ref() else {
            return;
        };
        let t = op.t;
        if wt != wire_type(t) && wt != MavMissionType::MAV_MISSION_TYPE_ALL {
            return;
        }
        if result != R::MAV_MISSION_ACCEPTED {
            // An error ends any operation and leaves the vehicle's plan as it was.
            return self.finish(ClientEvent::Failed {
                mission_type: t,
                error: TransferError::Rejected(result),
            });
        }
        match &op.kind {
            Kind::Upload(u) => {
                let n = u.items.len();
                let complete = n == 0 || u.last_sent.is_some_and(|s| s as usize + 1 == n);
                if !complete {
                    return; // stale: acknowledges an earlier operation
                }
                self.progress(t, n, n);
                self.finish(ClientEvent::Uploaded {
                    mission_type: t,
                    opaque_id,
                });
            }
            Kind::Clear { .. } => self.finish(ClientEvent::Cleared { mission_type: t }),
            Kind::Download(_) => {} // the vehicle does not acknowledge downloads
        }
    }

    fn on_count(&mut self, now: f64, wt: MavMissionType, count: u16, opaque_id: u32) {
        let give_up = self.timing.give_up_s();
        let item_timeout = self.timing.item_timeout_s;
        let Some(op) = self.op.as_mut() else {
            return;
        };
        let t = op.t;
        let Kind::Download(d) = &mut op.kind else {
            return;
        };
        if wt != wire_type(t) || d.count.is_some() {
            return;
        }
        if count == 0 {
            self.send_ack(wt, R::MAV_MISSION_ACCEPTED);
            return self.finish(ClientEvent::Downloaded {
                mission_type: t,
                plan: MissionPlan::default(),
                opaque_id,
            });
        }
        d.count = Some((count, opaque_id));
        d.items.reserve(count as usize);
        op.resend_at = now + item_timeout;
        op.give_up_at = now + give_up;
        self.send_request(t, 0);
        self.progress(t, 0, count as usize);
    }

    fn on_item(&mut self, now: f64, t: MissionType, item: Result<MissionItem, (u16, R)>) {
        let give_up = self.timing.give_up_s();
        let item_timeout = self.timing.item_timeout_s;
        let Some(op) = self.op.as_mut() else {
            return;
        };
        if op.t != t {
            return;
        }
        let Kind::Download(d) = &mut op.kind else {
            return;
        };
        let Some((count, opaque_id)) = d.count else {
            return;
        };
        let next = d.items.len() as u16;
        let seq = match &item {
            Ok(it) => it.seq,
            Err((seq, _)) => *seq,
        };
        if seq < next || seq >= count {
            return; // a duplicate, or not part of this plan
        }
        if seq > next {
            op.resend_at = now + item_timeout;
            return self.send_request(t, next);
        }
        let item = match item {
            Ok(it) => it,
            Err((_, result)) => {
                self.send_ack(wire_type(t), R::MAV_MISSION_ERROR);
                return self.finish(ClientEvent::Failed {
                    mission_type: t,
                    error: TransferError::BadItem(result),
                });
            }
        };
        d.items.push(item);
        op.resend_at = now + item_timeout;
        op.give_up_at = now + give_up;
        let done = d.items.len();
        if done < count as usize {
            self.send_request(t, done as u16);
            return self.progress(t, done, count as usize);
        }
        let Some(Op {
            kind: Kind::Download(d),
            ..
        }) = self.op.take()
        else {
            unreachable!("download in progress");
        };
        self.send_ack(wire_type(t), R::MAV_MISSION_ACCEPTED);
        self.progress(t, done, count as usize);
        self.events.push_back(ClientEvent::Downloaded {
            mission_type: t,
            plan: MissionPlan::new(d.items),
            opaque_id,
        });
    }
}
