//! The survey's ground station: what an operator with QGroundControl does
//! to sail a survey with the fleet, done by the program in the same
//! process, with the same MAVLink messages.
//!
//! 1. Wait until every boat has a position and the coordinator has heard
//!    them all.
//! 2. Give every boat the area as its geofence (mission type 1, then
//!    FENCE_TYPE 4 and FENCE_ENABLE 1 by PARAM_SET: [`super::fence`]).
//! 3. Arm the coordinator and put it in AUTO (COMMAND_LONG, repeated every
//!    [`RETRY_S`] until its state shows it): it forms the fleet of the
//!    boats in formation (its FORM_FLEET), arms them, puts them in FOLLOW
//!    and sails the formation's plan. Each boat outside the formation (a
//!    mix's perimeter boats, every boat of a split) gets its own plan at
//!    once, uploaded with the mission protocol, and is armed and put in
//!    AUTO.
//! 4. At "Mission complete" the coordinator puts every boat in HOLD and
//!    releases it. Each boat of the formation with passes of its own
//!    (perimeter passes, pieces of run line the formation could not reach)
//!    gets them as its plan and is put in AUTO.
//! 5. When every boat has finished, the coordinator re-sails the gaps its
//!    coverage grid shows (with no formation, every boat on its own, it is
//!    armed and put in AUTO now: with no plan of its own it re-sails) (it waits for every boat to be idle first); once
//!    it says the survey is complete, it is disarmed, which disarms the
//!    fleet.

use std::collections::BTreeMap;

use autopilot::vehicle::modes;
use fleet_link::dialect::{MavCmd, MavMessage, COMMAND_LONG_DATA};
use fleet_link::Addr;
use mission::item::{MissionPlan, MissionType};
use mission::protocol::client::{ClientEvent, MissionClient, TransferError};
use mission::protocol::Timing;

use super::coordinated::{Coordinated, GCS};
use super::fence::{Breaches, FenceSetup};

/// A command not yet in effect is sent again after this long (sim time), s.
pub const RETRY_S: f64 = 2.0;
/// Every boat must have a position this long before the coordinator is
/// armed (the coordinator forms the fleet of the boats it heard), s.
const SETTLE_S: f64 = 5.0;

/// Where the survey is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Waiting for every boat's position.
    Starting,
    /// Giving every boat the area as its fence.
    Fencing,
    /// Arming the coordinator and starting its plan.
    Engaging,
    /// The fleet sails the formation's plan.
    Formation,
    /// Boats sail their own passes (some may be done).
    OwnPasses,
    /// Every boat sailed its own part (no formation): arming the
    /// coordinator and putting it in AUTO, where with no plan of its own it
    /// re-sails the gaps.
    Resailing,
    /// Everything sailed; the fleet is being disarmed.
    Finishing,
    /// Done: every boat disarmed.
    Done,
    /// Given up, with the reason.
    Failed(String),
}

/// One boat's own passes.
struct OwnPasses {
    plan: MissionPlan,
    client: MissionClient,
    uploaded: bool,
    started: bool,
    finished: bool,
    /// Left AUTO before its end (a failsafe: a fence breach's RTL), with
    /// the reason; the survey ends without it.
    stopped: Option<String>,
    next_command_t: f64,
    /// Not in the formation: it sails its plan from the start, while the
    /// formation sails.
    solo: bool,
}

/// The job.
pub struct Job {
    phase: Phase,
    /// The coordinator sails a formation's plan (else every boat sails its
    /// own plan from the start: one boat, or a split survey).
    formation: bool,
    /// Per boat (system id): its own passes, if it has any.
    own: BTreeMap<u8, OwnPasses>,
    position_since: Option<f64>,
    next_command_t: f64,
    /// Give up at this sim time.
    deadline_s: f64,
    fence: FenceSetup,
    /// The fence breaches the boats reported.
    pub breaches: Breaches,
    /// Texts the fleet told the ground station (severity NOTICE or worse
    /// are logged by the boats; these are for the report).
    pub texts: Vec<(f64, u8, String)>,
}

impl Job {
    /// `in_formation`: the first so many of `boats` sail the coordinator's
    /// formation (none: every boat sails its own plan from the start);
    /// `own`: per boat, in fleet order, its own plan (if any), sailed after
    /// the formation by a boat in it and from the start by the others;
    /// `fence`: every boat's fence plan (the area's).
    pub fn new(
        boats: &[u8],
        in_formation: usize,
        own: Vec<Option<MissionPlan>>,
        fence: MissionPlan,
        deadline_s: f64,
    ) -> Self {
        let formation = in_formation > 0;
        let own = boats
            .iter()
            .zip(own)
            .enumerate()
            .filter_map(|(k, (id, plan))| {
                let plan = plan?;
                Some((
                    *id,
                    OwnPasses {
                        plan,
                        client: MissionClient::new(GCS, Addr::new(*id, 1), Timing::default()),
                        uploaded: false,
                        started: false,
                        finished: false,
                        stopped: None,
                        next_command_t: 0.0,
                        solo: k >= in_formation,
                    },
                ))
            })
            .collect();
        Self {
            phase: Phase::Starting,
            formation,
            own,
            position_since: None,
            next_command_t: 0.0,
            deadline_s,
            fence: FenceSetup::new(boats, fence),
            breaches: Breaches::default(),
            texts: Vec::new(),
        }
    }

    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// Waypoints of the boats' own plans reached so far and in all.
    pub fn own_progress(&self, c: &Coordinated) -> (usize, usize) {
        let mut done = 0;
        let mut total = 0;
        for b in c.fleet.boats() {
            let Some(o) = self.own.get(&b.system_id()) else {
                continue;
            };
            let n = o.plan.items.len().saturating_sub(1);
            total += n;
            done += if o.finished {
                n
            } else if o.started {
                usize::from(b.autopilot().mission_current()).min(n)
            } else {
                0
            };
        }
        (done, total)
    }

    /// Advances the job at the fleet's current time; `inbox`: what reached
    /// the ground station since the last step.
    pub fn step(&mut self, c: &mut Coordinated, inbox: &[(Addr, MavMessage)]) {
        let t = c.time();
        self.read_inbox(inbox, t);
        if t > self.deadline_s && !matches!(self.phase, Phase::Done | Phase::Failed(_)) {
            self.phase = Phase::Failed(format!(
                "not finished after {t:.0} s of fleet time (phase {:?})",
                self.phase
            ));
            return;
        }
        let coordinator = c.coordinator_id();
        match self.phase.clone() {
            Phase::Starting => {
                let all = c
                    .fleet
                    .boats()
                    .iter()
                    .all(|b| b.autopilot().nav_state().is_some());
                match (all, self.position_since) {
                    (false, _) => self.position_since = None,
                    (true, None) => self.position_since = Some(t),
                    (true, Some(since)) if t - since >= SETTLE_S => {
                        self.phase = Phase::Fencing;
                    }
                    _ => {}
                }
            }
            Phase::Fencing => {
                if let Err(why) = self.fence.step(c, t) {
                    self.phase = Phase::Failed(why);
                } else if self.fence.done() {
                    tracing::info!(t, "survey: every boat has the area as its fence, enabled");
                    self.phase = if self.formation {
                        Phase::Engaging
                    } else {
                        Phase::OwnPasses
                    };
                    self.next_command_t = t;
                }
            }
            Phase::Engaging => {
                self.own_passes(c, t, true);
                let f = c.coordinator();
                if f.is_armed() && f.mode() == modes::AUTO {
                    tracing::info!(t, "survey: the coordinator sails the formation's plan");
                    self.phase = Phase::Formation;
                } else {
                    self.arm_coordinator_in_auto(c, t);
                }
            }
            Phase::Formation => {
                self.own_passes(c, t, true);
                if c.coordinator().plan_finished() {
                    tracing::info!(t, "survey: the formation's plan is sailed; own passes next");
                    self.phase = Phase::OwnPasses;
                }
            }
            Phase::OwnPasses => {
                self.own_passes(c, t, false);
                if self.own.values().all(|o| o.finished || o.stopped.is_some()) {
                    self.phase = if self.formation {
                        Phase::Finishing
                    } else {
                        Phase::Resailing
                    };
                    self.next_command_t = t;
                }
            }
            Phase::Resailing => {
                let f = c.coordinator();
                if f.is_armed() && f.plan_finished() {
                    tracing::info!(t, "survey: the coordinator re-sails the gaps");
                    self.phase = Phase::Finishing;
                } else {
                    self.arm_coordinator_in_auto(c, t);
                }
            }
            Phase::Finishing => {
                let armed: Vec<u8> = c
                    .fleet
                    .boats()
                    .iter()
                    .filter(|b| b.autopilot().armed())
                    .map(|b| b.system_id())
                    .collect();
                // The coordinator re-sails the gaps before the survey is
                // complete (`survey_complete`); then the fleet is disarmed.
                if !c.coordinator().survey_complete() && c.coordinator().is_armed() {
                    return;
                }
                if armed.is_empty() && !c.coordinator().is_armed() {
                    let stopped: Vec<&str> = self
                        .own
                        .values()
                        .filter_map(|o| o.stopped.as_deref())
                        .collect();
                    self.phase = if stopped.is_empty() {
                        Phase::Done
                    } else {
                        Phase::Failed(stopped.join("; "))
                    };
                } else if t >= self.next_command_t {
                    self.next_command_t = t + RETRY_S;
                    // The coordinator disarms its fleet; a boat that sailed
                    // on its own only is disarmed directly.
                    if c.coordinator().is_armed() {
                        c.send_from_gcs(coordinator, &command(coordinator, arm_cmd(false)));
                    } else {
                        for id in armed {
                            c.send_from_gcs(id, &command(id, arm_cmd(false)));
                        }
                    }
                }
            }
            Phase::Done | Phase::Failed(_) => {}
        }
    }

    /// Arms the coordinator and puts it in AUTO, as a station does: the
    /// commands again every [`RETRY_S`] until its state shows them.
    fn arm_coordinator_in_auto(&mut self, c: &mut Coordinated, t: f64) {
        if t < self.next_command_t {
            return;
        }
        self.next_command_t = t + RETRY_S;
        let coordinator = c.coordinator_id();
        if !c.coordinator().is_armed() {
            c.send_from_gcs(coordinator, &command(coordinator, arm_cmd(true)));
        }
        c.send_from_gcs(coordinator, &command(coordinator, mode_cmd(modes::AUTO)));
    }

    /// The boats' own plans: uploaded once a boat is free (in HOLD), then
    /// started in AUTO, until sailed; `solo_only`: of the boats outside the
    /// formation only (the others are the coordinator's).
    fn own_passes(&mut self, c: &mut Coordinated, t: f64, solo_only: bool) {
        let ids: Vec<u8> = self
            .own
            .iter()
            .filter(|(_, o)| o.solo || !solo_only)
            .map(|(id, _)| *id)
            .collect();
        for id in ids {
            let Some(boat) = c.fleet.boats().iter().find(|b| b.system_id() == id) else {
                continue;
            };
            let ap = boat.autopilot();
            let (mode, armed, finished) = (ap.mode().number(), ap.armed(), ap.mission_finished());
            let o = self.own.get_mut(&id).expect("listed");
            if o.finished || o.stopped.is_some() {
                continue;
            }
            o.client.handle_timeout(t);
            let mut out = Vec::new();
            while let Some(e) = o.client.poll_event() {
                match e {
                    ClientEvent::Uploaded { .. } => {
                        o.uploaded = true;
                        o.next_command_t = t;
                    }
                    ClientEvent::Failed {
                        error: TransferError::Rejected(r),
                        ..
                    } => {
                        let why = self
                            .texts
                            .iter()
                            .rev()
                            .find(|(_, from, x)| *from == id && x.starts_with("Mission refused"))
                            .map_or(format!("{r:?}"), |(_, _, x)| x.clone());
                        self.phase = Phase::Failed(format!("boat {id}: own plan refused: {why}"));
                        return;
                    }
                    ClientEvent::Failed { error, .. } => {
                        tracing::warn!(boat = id, "own plan upload failed: {error}; again");
                    }
                    _ => {}
                }
            }
            // Released by the coordinator (in HOLD) before its plan
            // changes under it.
            if !o.uploaded && o.client.is_idle() && mode == modes::HOLD {
                if let Err(e) = o.client.upload(t, MissionType::Mission, &o.plan) {
                    self.phase = Phase::Failed(format!("boat {id}: own plan refused: {e}"));
                    return;
                }
            }
            while let Some(m) = o.client.poll_transmit(t) {
                out.push(m);
            }
            if o.uploaded && !o.started {
                if mode == modes::AUTO && armed {
                    o.started = true;
                    tracing::info!(t, boat = id, "survey: sails its own passes");
                } else if t >= o.next_command_t {
                    o.next_command_t = t + RETRY_S;
                    if !armed {
                        out.push(command(id, arm_cmd(true)));
                    }
                    out.push(command(id, mode_cmd(modes::AUTO)));
                }
            }
            if o.started && finished {
                o.finished = true;
                tracing::info!(t, boat = id, "survey: own passes sailed");
            } else if o.started && !(mode == modes::AUTO && armed) {
                let why = format!(
                    "boat {id} left its own passes unfinished at {t:.0} s of fleet time ({}{})",
                    if armed { "in " } else { "disarmed" },
                    if armed {
                        modes::name(mode).unwrap_or("another mode")
                    } else {
                        ""
                    }
                );
                tracing::warn!("survey: {why}; the others sail on");
                o.stopped = Some(why);
            }
            for m in out {
                c.send_from_gcs(id, &m);
            }
        }
    }

    fn read_inbox(&mut self, inbox: &[(Addr, MavMessage)], t: f64) {
        for (from, msg) in inbox {
            self.breaches.heard(t, *from, msg);
            if self.phase == Phase::Fencing {
                if let Err(why) = self.fence.handle(t, *from, msg) {
                    self.phase = Phase::Failed(why);
                }
            }
            if let MavMessage::STATUSTEXT(s) = msg {
                let text = s.text.to_str().unwrap_or("").to_string();
                if (s.severity as u8) <= 5 {
                    self.texts.push((t, from.system_id, text));
                }
            }
            if let Some(o) = self.own.get_mut(&from.system_id) {
                o.client.handle(t, *from, msg);
            }
        }
    }
}

fn command(target: u8, (command, p1, p2): (MavCmd, f32, f32)) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target,
        target_component: 1,
        command,
        param1: p1,
        param2: p2,
        ..COMMAND_LONG_DATA::DEFAULT
    })
}

fn arm_cmd(arm: bool) -> (MavCmd, f32, f32) {
    (
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        if arm { 1.0 } else { 0.0 },
        0.0,
    )
}

fn mode_cmd(mode: u32) -> (MavCmd, f32, f32) {
    (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, mode as f32)
}
