//! Gap re-sailing: the coordinator sounds every cell before the fleet goes
//! home.
//!
//! The coordinator keeps a [`CoverageGrid`] of its geofence (the survey
//! area) live from every healthy WATER_DEPTH it hears. When its own plan
//! is finished (it is armed, in HOLD at the end of the plan; with no plan
//! of its own, as when every boat sails its own part of a split, AUTO
//! finishes at once: "AUTO: no plan of its own: re-sails the fence's
//! gaps") and every boat
//! it hears has been idle for [`IDLE_S`] (disarmed, in HOLD, or in AUTO
//! with its mission finished: the boats' own passes come first, and those
//! of a boat sailing beside the formation), it looks
//! at the coverage:
//! - at least SURV_COVER percent, or no gap left that can be reached:
//!   "Coverage 99.93 %: survey complete", and [`Resail::complete`] holds
//!   (the job waiting for the survey reads it);
//! - else each gap (connected unsounded cells, more than one; single cells
//!   only when no larger gap is left and they alone keep the coverage under
//!   SURV_COVER, as in a small area) gets the
//!   nearest free boat (of its formation's roster, or any other boat it
//!   hears that is armed: a boat that sailed beside the formation), with a
//!   short plan: one line through the gap along its long axis (two when
//!   the gap is wider than three quarters of a swath), clipped to the area
//!   shrunk by SURV_MARGIN, its ends [`END_ROOM_M`] further in where that
//!   is an acute corner (the boat stops and turns there), the way to it from the boat and from line to
//!   line bent round the shore and the holes ([`Transits`], as the
//!   planner's own transits: no leg crosses land), uploaded with the
//!   mission protocol ([`MissionClient`]) and started with
//!   MAV_CMD_MISSION_START: "Coverage 99.62 %: 7 gaps, boat 2 to gap at
//!   57.01234 N 9.98765 E". A boat done with its gap takes the next one
//!   (not one another boat is sailing) at once; when every boat is done,
//!   it looks again.
//!
//! A gap is unreachable when no line in the shrunk area passes within
//! [`REACH`] of a half swath of any of its cells, or when each of its cells
//! has been re-sailed [`MAX_TRIES`] times without being sounded: "Gap at
//! ... unreachable" (once), and it is left out from then on.
//!
//! The coordinator's mission server would take the boats' answers to these
//! uploads (MISSION_REQUEST_INT, MISSION_ACK addressed to the coordinator)
//! for requests of its own: [`Endpoint`] keeps them from it.

use std::collections::{BTreeMap, VecDeque};

use autopilot::params::{ParamDef, ParamStore};
use autopilot::vehicle::backend::Severity;
use autopilot::vehicle::modes;
use autopilot::vehicle::{MissionEndpoint, MissionNote};
use fleet_link::dialect::{MavCmd, MavMessage, MavModeFlag, MissionState, COMMAND_LONG_DATA};
use fleet_link::{Addr, Origin, Outgoing, RawMessage};
use mission::geo::Geo;
use mission::item::{MissionItem, MissionPlan, MissionType};
use mission::protocol::client::{ClientEvent, MissionClient};
use mission::protocol::{MissionServer, Timing};
use mission::survey::transit::Transits;
use nalgebra::Vector2;

use super::coverage::{CoverageGrid, FenceArea, Gap};
use super::Fleet;

/// The re-sailing parameters.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "SURV_SWATH",
        "m",
        1.0,
        100.0,
        8.0,
        "Footprint of one ping on the bottom: a WATER_DEPTH heard sounds the coverage grid's cells (a quarter of it wide) within half of it",
    ),
    ParamDef::int(
        "SURV_RESAIL",
        0.0,
        1.0,
        1.0,
        "After the plan: 1 sends boats to re-sail the gaps of the fence's area until SURV_COVER, 0 ends the survey with the plan",
    ),
    ParamDef::real(
        "SURV_COVER",
        "%",
        50.0,
        100.0,
        99.9,
        "Coverage of the fence's area at which the survey is complete (re-sailing stops)",
    ),
    ParamDef::real(
        "SURV_MARGIN",
        "m",
        0.0,
        50.0,
        2.0,
        "A re-sail line keeps this far from the fence's edges and holes (at least the boats' FENCE_MARGIN, within which they refuse a plan)",
    ),
];

/// Every boat of the fleet idle this long (fleet time) before the coverage
/// is looked at, s.
pub const IDLE_S: f64 = 5.0;
/// A command to a boat not yet in effect is sent again after this, s.
const RETRY_S: f64 = 2.0;
/// A boat that has not started its re-sail plan after this is given up, s.
const START_TIMEOUT_S: f64 = 60.0;
/// Uploads failed this often: the boat is given up for this round.
const MAX_UPLOAD_FAILURES: u32 = 3;
/// A cell re-sailed this often and still unsounded is unreachable.
pub const MAX_TRIES: u8 = 2;
/// A line reaches a cell within this share of half a swath.
pub const REACH: f64 = 0.9;
/// Step of the clipping along a line, m.
const CLIP_STEP_M: f64 = 0.25;
/// A re-sail line's ends in an acute corner of the area keep this much
/// more than SURV_MARGIN from the shore, m: the boat stops there and turns
/// round with a wall at each side.
const END_ROOM_M: f64 = 1.5;
/// A corner of the water narrower than this is acute, rad (75 degrees).
const ACUTE_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;
/// Ways to a gap bend round the shore this far outside SURV_MARGIN, m:
/// the planner's turn radius (5 m) and half a metre, as its own transits.
const TRANSIT_CLEARANCE_M: f64 = 5.5;

/// The parameters as read at one round.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    pub swath: f64,
    pub enabled: bool,
    pub cover: f64,
    pub margin: f64,
}

impl Settings {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            swath: f64::from(p.get("SURV_SWATH")),
            enabled: p.get("SURV_RESAIL") >= 1.0,
            cover: f64::from(p.get("SURV_COVER")),
            margin: f64::from(p.get("SURV_MARGIN")),
        }
    }
}

/// One boat as re-sailing hears it.
#[derive(Debug, Clone, Default)]
struct BoatView {
    armed: bool,
    mode: u32,
    /// Its MISSION_CURRENT says: finished, active.
    mission_complete: bool,
    mission_active: bool,
    pos: Option<Geo>,
    home: Option<Geo>,
    /// When it was last heard, fleet time.
    heard_t: f64,
}

/// A boat not heard for this long no longer counts as busy (it is lost,
/// or has left the network), s.
const HEARD_S: f64 = 10.0;

impl BoatView {
    /// Not sailing survey work: disarmed, in HOLD, done with its mission,
    /// or going home (RTL: a failsafe, a fence breach), which the survey
    /// does not wait for.
    fn idle(&self) -> bool {
        !self.armed
            || self.mode == modes::HOLD
            || self.mode == modes::RTL
            || (self.mode == modes::AUTO && self.mission_complete)
    }

    /// Free to be sent to a gap: idle, and not going home (a failsafe's
    /// RTL is not undone by re-sailing).
    fn free(&self) -> bool {
        self.idle() && self.mode != modes::RTL
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Upload,
    Start,
    Sail,
}

/// A boat sent to a gap.
struct Job {
    client: MissionClient,
    plan: MissionPlan,
    stage: Stage,
    next_command_t: f64,
    since: f64,
    failures: u32,
    /// The gap's cells.
    cells: Vec<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// The plan is not finished.
    Idle,
    /// Re-sailing (or waiting for the boats to be idle).
    Working,
    /// The survey is complete.
    Complete,
}

/// What the fleet does while re-sailing: see the module documentation.
pub struct Resail {
    fence: MissionPlan,
    soundings: Vec<Geo>,
    grid: Option<CoverageGrid>,
    grid_error: Option<String>,
    boats: BTreeMap<u8, BoatView>,
    jobs: BTreeMap<u8, Job>,
    /// Per cell of the grid: how often a boat was sent to it.
    tries: Vec<u8>,
    /// Per cell: in a gap found unreachable.
    given_up: Vec<bool>,
    unreachable: usize,
    idle_since: Option<f64>,
    state: State,
    out: VecDeque<Action>,
    /// The ways through the water of the grid's area for one SURV_MARGIN
    /// (`None` inside: the area has no polygon form, legs go straight).
    transits: Option<(f64, Option<Transits>)>,
}

/// What re-sailing asks of the coordinator.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Send(Box<MavMessage>),
    Text(Severity, String),
}

/// What the coordinator tells re-sailing at a round.
#[derive(Debug, Clone, PartialEq)]
pub struct Ctx {
    /// The coordinator's address (its mission client's).
    pub me: Addr,
    /// The plan is finished and the coordinator armed, in HOLD.
    pub finished: bool,
    /// The boats of the fleet holding a slot (system ids).
    pub fleet: Vec<u8>,
}

impl Default for Resail {
    fn default() -> Self {
        Self::new()
    }
}

impl Resail {
    pub fn new() -> Self {
        Self {
            fence: MissionPlan::default(),
            soundings: Vec::new(),
            grid: None,
            grid_error: None,
            boats: BTreeMap::new(),
            jobs: BTreeMap::new(),
            tries: Vec::new(),
            given_up: Vec::new(),
            unreachable: 0,
            idle_since: None,
            state: State::Idle,
            out: VecDeque::new(),
            transits: None,
        }
    }

    /// The survey is complete (announced; until the plan starts again).
    pub fn complete(&self) -> bool {
        self.state == State::Complete
    }

    /// Re-sailing is under way, or waits for the boats.
    pub fn working(&self) -> bool {
        self.state == State::Working
    }

    pub fn grid(&self) -> Option<&CoverageGrid> {
        self.grid.as_ref()
    }

    /// The boats sailing a re-sail plan now.
    pub fn busy_boats(&self) -> Vec<u8> {
        self.jobs.keys().copied().collect()
    }

    pub fn poll_action(&mut self) -> Option<Action> {
        self.out.pop_front()
    }

    fn text(&mut self, severity: Severity, text: String) {
        tracing::info!("coordinator: {text}");
        self.out.push_back(Action::Text(severity, text));
    }

    /// The coordinator's fence plan changed: the area, rebuilt from every
    /// sounding heard.
    pub fn set_fence(&mut self, plan: MissionPlan, swath: f64) {
        self.fence = plan;
        self.grid = None;
        self.grid_error = None;
        self.transits = None;
        self.ensure_grid(swath);
    }

    /// (Re)builds the grid for the fence and `swath` when either changed.
    fn ensure_grid(&mut self, swath: f64) {
        if self.grid.as_ref().is_some_and(|g| g.swath() == swath) || self.grid_error.is_some() {
            return;
        }
        let Some(area) = FenceArea::from_fence(&self.fence) else {
            self.grid = None;
            return;
        };
        match CoverageGrid::new(area, swath) {
            Ok(mut g) => {
                for s in &self.soundings {
                    g.mark(*s);
                }
                self.tries = vec![0; g.len()];
                self.given_up = vec![false; g.len()];
                self.unreachable = 0;
                self.grid = Some(g);
            }
            Err(e) => {
                self.grid = None;
                self.grid_error = Some(e.clone());
                self.text(Severity::Warning, format!("No coverage grid: {e}"));
            }
        }
    }

    /// A message from fleet boat `from` heard at fleet time `now`.
    pub fn heard(&mut self, now: f64, me: Addr, from: Addr, msg: &MavMessage) {
        let id = from.system_id;
        let b = self.boats.entry(id).or_default();
        b.heard_t = now;
        match msg {
            MavMessage::HEARTBEAT(h) if from.component_id == 1 => {
                b.armed = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                b.mode = h.custom_mode;
            }
            MavMessage::MISSION_CURRENT(m) => {
                b.mission_complete = m.mission_state == MissionState::MISSION_STATE_COMPLETE;
                b.mission_active = m.mission_state == MissionState::MISSION_STATE_ACTIVE;
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                b.pos = Some(Geo::from_e7(p.lat, p.lon, 0.0));
            }
            MavMessage::HOME_POSITION(h) => {
                b.home = Some(Geo::from_e7(h.latitude, h.longitude, 0.0));
            }
            MavMessage::WATER_DEPTH(d) if d.healthy != 0 => {
                let g = Geo::from_e7(d.lat, d.lng, 0.0);
                self.soundings.push(g);
                if let Some(grid) = self.grid.as_mut() {
                    grid.mark(g);
                }
            }
            m if is_mission_reply(me, m) => {
                if let Some(j) = self.jobs.get_mut(&id) {
                    j.client.handle(now, from, m);
                    while let Some(t) = j.client.poll_transmit(now) {
                        self.out.push_back(Action::Send(Box::new(t)));
                    }
                }
            }
            _ => {}
        }
    }

    /// A mission-protocol answer from a boat to the coordinator: this
    /// module's, not the coordinator's mission server's.
    pub fn owns(&self, me: Addr, from: Addr, msg: &MavMessage) -> bool {
        self.boats.contains_key(&from.system_id) && is_mission_reply(me, msg)
    }

    /// Once a second, at fleet time `now`.
    pub fn round(&mut self, now: f64, params: &ParamStore, ctx: &Ctx) {
        let s = Settings::from_params(params);
        self.ensure_grid(s.swath);
        if !ctx.finished {
            if self.state != State::Idle {
                self.jobs.clear();
                self.idle_since = None;
                self.state = State::Idle;
            }
            return;
        }
        match self.state {
            State::Complete => return,
            State::Idle => {
                self.state = State::Working;
                self.idle_since = None;
            }
            State::Working => {}
        }
        if !s.enabled || self.grid.is_none() {
            if let (false, Some(g)) = (s.enabled, self.grid.as_ref()) {
                let cov = g.coverage_percent();
                self.text(
                    Severity::Notice,
                    format!("Coverage {cov:.2} %: survey complete (re-sailing off)"),
                );
            }
            self.state = State::Complete;
            return;
        }
        let crew = self.crew(now, &ctx.fleet);
        self.drive_jobs(now, &crew);
        // Every boat heard and not re-sailing is idle: the formation's
        // boats have sailed their own passes, and a boat outside the
        // formation (a survey's perimeter, sailed beside it) its plan.
        let idle = self
            .boats
            .iter()
            .filter(|(id, b)| !self.jobs.contains_key(id) && now - b.heard_t <= HEARD_S)
            .all(|(_, b)| b.idle());
        if !idle {
            self.idle_since = None;
            return;
        }
        if !self.jobs.is_empty() {
            // Some boats still re-sail: a boat done with its gap takes the
            // next one at once (a gap being re-sailed is left out).
            let free = crew.iter().any(|id| !self.jobs.contains_key(id));
            if free {
                self.plan_round(now, &s, ctx);
            }
            return;
        }
        let since = *self.idle_since.get_or_insert(now);
        if now - since >= IDLE_S {
            self.idle_since = None;
            self.plan_round(now, &s, ctx);
        }
    }

    /// Every boat idle: complete, or boats sent to the gaps.
    fn plan_round(&mut self, now: f64, s: &Settings, ctx: &Ctx) {
        if let Some(grid) = self.grid.take() {
            if self.transits.as_ref().is_none_or(|(m, _)| *m != s.margin) {
                let t = grid
                    .area()
                    .water()
                    .map(|w| Transits::new(w.clone(), s.margin, TRANSIT_CLEARANCE_M));
                self.transits = Some((s.margin, t));
            }
            self.plan_round_on(&grid, now, s, ctx);
            self.grid = Some(grid);
        }
    }

    fn plan_round_on(&mut self, grid: &CoverageGrid, now: f64, s: &Settings, ctx: &Ctx) {
        let cov = grid.coverage_percent();
        // While boats re-sail, the survey is not complete yet, and the
        // cells of their gaps are theirs.
        let sailing = !self.jobs.is_empty();
        let taken: std::collections::BTreeSet<usize> = self
            .jobs
            .values()
            .flat_map(|j| j.cells.iter().copied())
            .collect();
        if sailing && cov >= s.cover {
            return;
        }
        if cov >= s.cover {
            self.finish(format!("Coverage {cov:.2} %: survey complete"));
            return;
        }
        let mut gaps = grid.gaps(|k| !self.given_up[k]);
        if gaps.is_empty() {
            // Only single cells keep the coverage under SURV_COVER (a small
            // area): they are re-sailed too.
            gaps = grid.gaps_of(1, |k| !self.given_up[k]);
        }
        gaps.retain(|g| !g.cells.iter().any(|k| taken.contains(k)));
        let mut reachable: Vec<(Gap, Vec<[Vector2<f64>; 2]>)> = Vec::new();
        let mut lost: Vec<Gap> = Vec::new();
        for gap in gaps {
            let tried_out = gap.cells.iter().all(|k| self.tries[*k] >= MAX_TRIES);
            match (tried_out, plan_lines(grid, &gap, s.margin)) {
                (false, Some(lines)) => reachable.push((gap, lines)),
                _ => lost.push(gap),
            }
        }
        for gap in lost {
            let place = place(grid.area().to_geo(gap.centroid));
            let m2 = gap.cells.len() as f64 * grid.cell_area();
            for k in &gap.cells {
                self.given_up[*k] = true;
            }
            self.unreachable += 1;
            self.text(
                Severity::Warning,
                format!("Gap at {place} unreachable ({m2:.0} m2)"),
            );
        }
        if reachable.is_empty() && sailing {
            return;
        }
        if reachable.is_empty() {
            let n = self.unreachable;
            let text = format!("Coverage {cov:.2} %: survey complete, {n} gaps unreachable");
            self.finish(text);
            return;
        }
        let n = reachable.len();
        let mut free: Vec<(u8, Geo)> = self
            .crew(now, &ctx.fleet)
            .iter()
            .filter(|id| !self.jobs.contains_key(id))
            .filter_map(|id| {
                let b = self.boats.get(id).filter(|b| b.free())?;
                Some((*id, b.pos?))
            })
            .collect();
        let mut sent = Vec::new();
        let transits = self.transits.as_ref().and_then(|(_, t)| t.as_ref());
        for (gap, lines) in reachable {
            if free.is_empty() {
                break;
            }
            for k in &gap.cells {
                self.tries[*k] = self.tries[*k].saturating_add(1);
            }
            // The nearest free boat with a way there through the water.
            let found =
                by_distance(grid, &free, gap.centroid)
                    .into_iter()
                    .find_map(|(boat, from)| {
                        let home = self.boats.get(&boat).and_then(|b| b.home).unwrap_or(from);
                        boat_plan(grid, home, from, &lines, transits, s.margin).map(|p| (boat, p))
                    });
            let Some((boat, plan)) = found else {
                continue;
            };
            free.retain(|(id, _)| *id != boat);
            sent.push((
                boat,
                place(grid.area().to_geo(gap.centroid)),
                plan,
                gap.cells,
            ));
        }
        for (boat, place, plan, cells) in sent {
            self.text(
                Severity::Notice,
                format!("Coverage {cov:.2} %: {n} gaps, boat {boat} to gap at {place}"),
            );
            self.jobs.insert(
                boat,
                Job {
                    client: MissionClient::new(ctx.me, Addr::new(boat, 1), Timing::default()),
                    plan,
                    stage: Stage::Upload,
                    next_command_t: now,
                    since: now,
                    failures: 0,
                    cells,
                },
            );
        }
        let crew = self.crew(now, &ctx.fleet);
        self.drive_jobs(now, &crew);
    }

    fn finish(&mut self, text: String) {
        self.text(Severity::Notice, text);
        self.state = State::Complete;
    }

    /// The boats re-sailing may send: the formation's (`fleet`, its
    /// roster less the lost), and every other boat heard in the last
    /// [`HEARD_S`] that is armed (a boat of the survey sailing beside the
    /// formation; one its operator disarmed is left alone).
    fn crew(&self, now: f64, fleet: &[u8]) -> Vec<u8> {
        let mut crew = fleet.to_vec();
        for (id, b) in &self.boats {
            if b.armed && now - b.heard_t <= HEARD_S && !crew.contains(id) {
                crew.push(*id);
            }
        }
        crew.sort_unstable();
        crew
    }

    /// Uploads, starts and watches the boats sent to gaps.
    fn drive_jobs(&mut self, now: f64, fleet: &[u8]) {
        let ids: Vec<u8> = self.jobs.keys().copied().collect();
        for id in ids {
            if !fleet.contains(&id) {
                // Silent: it lost its slot. Its gap waits for the next look.
                self.jobs.remove(&id);
                self.text(
                    Severity::Warning,
                    format!("Boat {id} lost while re-sailing: its gap is looked at again"),
                );
                continue;
            }
            let view = self.boats.get(&id).cloned().unwrap_or_default();
            let Some(j) = self.jobs.get_mut(&id) else {
                continue;
            };
            j.client.handle_timeout(now);
            let mut failed = None;
            while let Some(e) = j.client.poll_event() {
                match e {
                    ClientEvent::Uploaded { .. } => {
                        j.stage = Stage::Start;
                        j.next_command_t = now;
                        j.since = now;
                    }
                    ClientEvent::Failed { error, .. } => {
                        j.failures += 1;
                        failed = Some(error.to_string());
                    }
                    _ => {}
                }
            }
            let mut out = Vec::new();
            let mut done = None;
            match j.stage {
                Stage::Upload if j.failures >= MAX_UPLOAD_FAILURES => {
                    done = Some(format!(
                        "Boat {id}: re-sail plan not accepted ({})",
                        failed.unwrap_or_default()
                    ));
                }
                Stage::Upload if j.client.is_idle() => {
                    if let Err(e) = j.client.upload(now, MissionType::Mission, &j.plan) {
                        done = Some(format!("Boat {id}: re-sail plan refused: {e}"));
                    }
                }
                Stage::Upload => {}
                Stage::Start if view.armed && view.mode == modes::AUTO && view.mission_active => {
                    j.stage = Stage::Sail;
                }
                Stage::Start if now - j.since > START_TIMEOUT_S => {
                    done = Some(format!("Boat {id} did not start its re-sail plan"));
                }
                Stage::Start => {
                    if now >= j.next_command_t {
                        j.next_command_t = now + RETRY_S;
                        if !view.armed {
                            out.push(command(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0));
                        }
                        out.push(command(id, MavCmd::MAV_CMD_MISSION_START, 0.0));
                    }
                }
                Stage::Sail if view.mode == modes::AUTO && !view.mission_complete => {}
                Stage::Sail => done = Some(String::new()),
            }
            while let Some(t) = j.client.poll_transmit(now) {
                out.push(t);
            }
            self.out
                .extend(out.into_iter().map(|m| Action::Send(Box::new(m))));
            if let Some(why) = done {
                self.jobs.remove(&id);
                if !why.is_empty() {
                    self.text(Severity::Warning, why);
                }
            }
        }
    }
}

/// MISSION_REQUEST(_INT) and MISSION_ACK addressed to `me`.
#[allow(deprecated)] // MISSION_REQUEST: old boats still send it
fn is_mission_reply(me: Addr, msg: &MavMessage) -> bool {
    let (sys, comp) = match msg {
        MavMessage::MISSION_REQUEST_INT(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_REQUEST(m) => (m.target_system, m.target_component),
        MavMessage::MISSION_ACK(m) => (m.target_system, m.target_component),
        _ => return false,
    };
    sys == me.system_id && (comp == me.component_id || comp == 0)
}

fn command(target: u8, command: MavCmd, p1: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        command,
        target_system: target,
        target_component: 1,
        ..COMMAND_LONG_DATA::DEFAULT
    })
}

/// "57.01234 N 9.98765 E".
pub fn place(g: Geo) -> String {
    format!(
        "{:.5} {} {:.5} {}",
        g.lat_deg.abs(),
        if g.lat_deg >= 0.0 { 'N' } else { 'S' },
        g.lon_deg.abs(),
        if g.lon_deg >= 0.0 { 'E' } else { 'W' }
    )
}

/// The free boat nearest to `p` (local), and where it is.
/// The free boats, nearest to `p` first (ties by system id).
fn by_distance(grid: &CoverageGrid, free: &[(u8, Geo)], p: Vector2<f64>) -> Vec<(u8, Geo)> {
    let mut v: Vec<(f64, u8, Geo)> = free
        .iter()
        .map(|(id, g)| ((grid.area().to_local(*g) - p).norm(), *id, *g))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v.into_iter().map(|(_, id, g)| (id, g)).collect()
}

fn segment_distance(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

/// The lines (local, in sailing order not yet decided) that re-sail `gap`:
/// one or two along its long axis, each clipped to the area shrunk by
/// `margin` and moved across by up to three quarters of a half swath to
/// reach the most cells; `None` when no cell of the gap can be reached.
pub fn plan_lines(grid: &CoverageGrid, gap: &Gap, margin: f64) -> Option<Vec<[Vector2<f64>; 2]>> {
    let half = grid.swath() / 2.0;
    let reach = REACH * half;
    let cell = grid.cell_size();
    let pts: Vec<Vector2<f64>> = gap.cells.iter().map(|k| grid.centre(*k)).collect();
    let m = gap.centroid;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &pts {
        let d = p - m;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let th = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let u = Vector2::new(th.cos(), th.sin());
    let v = Vector2::new(-th.sin(), th.cos());
    let along: Vec<f64> = pts.iter().map(|p| (p - m).dot(&u)).collect();
    let across: Vec<f64> = pts.iter().map(|p| (p - m).dot(&v)).collect();
    let fold = |xs: &[f64]| {
        xs.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(*x), hi.max(*x))
            })
    };
    let (amin, amax) = fold(&along);
    let (bmin, bmax) = fold(&across);
    let width = bmax - bmin + cell;
    let n = if width <= 0.75 * grid.swath() { 1 } else { 2 };
    let area = grid.area();
    let reached = |a: Vector2<f64>, b: Vector2<f64>| {
        pts.iter()
            .filter(|p| segment_distance(**p, a, b) <= reach)
            .count()
    };
    let mut lines = Vec::new();
    for k in 0..n {
        let b0 = bmin - cell / 2.0 + width * (2 * k + 1) as f64 / (2 * n) as f64;
        let mut best: Option<(usize, f64, [Vector2<f64>; 2])> = None;
        let steps = (0.75 * half / 0.5).floor() as i32;
        for s in 0..=2 * steps {
            // 0, +0.5, -0.5, +1, -1, ...
            let shift = if s % 2 == 1 { 1.0 } else { -1.0 } * f64::from((s + 1) / 2) * 0.5;
            let b = b0 + shift;
            let from = m + u * (amin - half) + v * b;
            let len = amax - amin + 2.0 * half;
            let count = (len / CLIP_STEP_M).ceil() as usize;
            // Runs of the line inside the shrunk area.
            let mut run: Option<(Vector2<f64>, Vector2<f64>)> = None;
            let mut consider = |a: Vector2<f64>, z: Vector2<f64>| {
                // The boat stops and turns at a line's ends: in an acute
                // corner they keep END_ROOM_M more from the shore.
                let room = |p: Vector2<f64>| {
                    let near = margin + END_ROOM_M + grid.swath() / 2.0;
                    if area.acute_corner_near(p, near / (ACUTE_RAD / 2.0).sin(), ACUTE_RAD) {
                        margin + END_ROOM_M
                    } else {
                        margin
                    }
                };
                let Some((a, z)) = trim_ends(area, a, z, room) else {
                    return;
                };
                if (z - a).norm() < 1.0 {
                    return;
                }
                let r = reached(a, z);
                let better = match &best {
                    None => r > 0,
                    Some((br, bs, _)) => r > *br || (r == *br && shift.abs() < bs.abs()),
                };
                if better {
                    best = Some((r, shift, [a, z]));
                }
            };
            for i in 0..=count {
                let p = from + u * (i as f64 * CLIP_STEP_M).min(len);
                if area.clearance(p) >= margin {
                    run = Some(match run {
                        Some((a, _)) => (a, p),
                        None => (p, p),
                    });
                } else if let Some((a, z)) = run.take() {
                    consider(a, z);
                }
            }
            if let Some((a, z)) = run {
                consider(a, z);
            }
        }
        if let Some((_, _, seg)) = best {
            lines.push(seg);
        }
    }
    (!lines.is_empty()).then_some(lines)
}

/// The part of the line `a`-`z` between its first and last points (in
/// [`CLIP_STEP_M`] steps) at least `room` of them inside `area`, if any.
fn trim_ends(
    area: &FenceArea,
    a: Vector2<f64>,
    z: Vector2<f64>,
    room: impl Fn(Vector2<f64>) -> f64,
) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let len = (z - a).norm();
    if len < 1e-9 {
        return (area.clearance(a) >= room(a)).then_some((a, z));
    }
    let u = (z - a) / len;
    let steps = (len / CLIP_STEP_M).ceil() as usize;
    let at = |i: usize| a + u * (i as f64 * CLIP_STEP_M).min(len);
    let ok = |i: &usize| area.clearance(at(*i)) >= room(at(*i));
    let first = (0..=steps).find(ok)?;
    let last = (first..=steps).rev().find(ok)?;
    Some((at(first), at(last)))
}

/// A boat's re-sail plan: home, then the lines, the first sailed from the
/// end nearest the boat, each next from the end nearest the last. With
/// `transits` (the area's ways through the water, for SURV_MARGIN
/// `margin`), the way from the boat to the first line and from line to
/// line bends round the shore and the holes instead of crossing them
/// (from a boat outside the area, the way in is straight); `None` when
/// there is no such way.
pub fn boat_plan(
    grid: &CoverageGrid,
    home: Geo,
    boat: Geo,
    lines: &[[Vector2<f64>; 2]],
    transits: Option<&Transits>,
    margin: f64,
) -> Option<MissionPlan> {
    let area = grid.area();
    let p2 = |v: Vector2<f64>| [v.y, v.x];
    let mut at = area.to_local(boat);
    let mut items = vec![MissionItem::waypoint(0, home)];
    for [a, b] in lines {
        let (s, e) = if (a - at).norm() <= (b - at).norm() {
            (*a, *b)
        } else {
            (*b, *a)
        };
        // From outside the area (a plan that turned beyond its edge, in
        // open water) there is no way through it to find: straight on.
        if let Some(t) = transits.filter(|_| area.clearance(at) >= 0.0) {
            for c in t.corners(p2(at), p2(s), margin)? {
                items.push(MissionItem::waypoint(
                    0,
                    area.to_geo(Vector2::new(c[1], c[0])),
                ));
            }
        }
        items.push(MissionItem::waypoint(0, area.to_geo(s)));
        items.push(MissionItem::waypoint(0, area.to_geo(e)));
        at = e;
    }
    let mut p = MissionPlan::new(items);
    p.renumber();
    Some(p)
}

/// The coordinator's mission endpoint: its mission server, less the boats'
/// answers to re-sail uploads (see the module documentation).
pub struct Endpoint(pub MissionServer);

impl MissionEndpoint<Fleet> for Endpoint {
    fn handle(&mut self, now: f64, from: Origin, msg: &MavMessage, backend: &Fleet) -> bool {
        let me = Addr::new(backend.system_id, 1);
        if backend.resail.owns(me, from.addr, msg) {
            return true;
        }
        MissionEndpoint::<Fleet>::handle(&mut self.0, now, from, msg, backend)
    }

    fn handle_raw(&mut self, now: f64, from: Origin, msg: &RawMessage) -> bool {
        MissionEndpoint::<Fleet>::handle_raw(&mut self.0, now, from, msg)
    }

    fn poll_transmit(&mut self, now: f64) -> Option<Outgoing> {
        MissionEndpoint::<Fleet>::poll_transmit(&mut self.0, now)
    }

    fn save_failed(&mut self, mission_type: MissionType) -> bool {
        MissionEndpoint::<Fleet>::save_failed(&mut self.0, mission_type)
    }

    fn handle_timeout(&mut self, now: f64) {
        MissionEndpoint::<Fleet>::handle_timeout(&mut self.0, now)
    }

    fn poll_timeout(&self) -> Option<f64> {
        MissionEndpoint::<Fleet>::poll_timeout(&self.0)
    }

    fn sync(&mut self, now: f64, backend: &mut Fleet, notes: &mut Vec<MissionNote>) {
        MissionEndpoint::<Fleet>::sync(&mut self.0, now, backend, notes)
    }

    fn mission_current(&self) -> Option<MavMessage> {
        MissionEndpoint::<Fleet>::mission_current(&self.0)
    }
}

/// The hooks of the coordinator's round and message handling.
impl Fleet {
    /// Re-sailing's round (after the coordinator's own, once a second).
    pub(super) fn resail_round(&mut self, now: f64) {
        let ctx = Ctx {
            me: Addr::new(self.system_id, 1),
            finished: self.finished
                && self.armed
                && self.mode == modes::HOLD
                && !self.guided
                && !self.disarm_fleet,
            fleet: self
                .roster
                .iter()
                .filter(|b| !self.lost.contains(b))
                .copied()
                .collect(),
        };
        self.resail.round(now, &self.params, &ctx);
        self.drain_resail();
    }

    /// A message from a boat of the fleet, at fleet time `now`.
    pub(super) fn resail_heard(&mut self, now: f64, from: Addr, msg: &MavMessage) {
        let me = Addr::new(self.system_id, 1);
        self.resail.heard(now, me, from, msg);
        self.drain_resail();
    }

    fn drain_resail(&mut self) {
        while let Some(a) = self.resail.poll_action() {
            match a {
                Action::Send(m) => self.send(*m),
                Action::Text(severity, text) => {
                    self.events
                        .push_back(autopilot::vehicle::backend::BackendEvent::StatusText {
                            severity,
                            text,
                        })
                }
            }
        }
    }

    /// The survey is complete: the plan sailed and, with SURV_RESAIL 1 and
    /// a fence, every gap re-sailed (or unreachable). What a job waits for
    /// before it disarms the fleet.
    /// Re-sailing can run: SURV_RESAIL 1 and a coverage grid of the fence.
    pub(super) fn resail_ready(&self) -> bool {
        Settings::from_params(&self.params).enabled && self.resail.grid().is_some()
    }

    pub fn survey_complete(&self) -> bool {
        self.finished && self.resail.complete()
    }

    /// The live coverage of the fence's area, percent (`None` without a
    /// fence).
    pub fn coverage_percent(&self) -> Option<f64> {
        self.resail.grid().map(CoverageGrid::coverage_percent)
    }
}
