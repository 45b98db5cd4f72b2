//! FOLLOW (6): keep a place relative to another system, with ArduPilot's
//! Follow parameters doing what ArduPilot's do (`AP_Follow`, Rover
//! `mode_follow.cpp`):
//!
//! - FOLL_ENABLE 0 refuses the mode; FOLL_SYSID picks the leader (0: the
//!   first system heard, forgotten after [`SYSID_FORGET_S`] of silence);
//! - FOLL_OFS_X/Y/Z is the offset, in NED or relative to the leader's
//!   heading by FOLL_OFS_TYPE; all three zero: the offset is the separation
//!   at the moment the leader is first seen in this mode;
//! - the leader's state is its GLOBAL_POSITION_INT, or FOLLOW_TARGET once
//!   one has been heard from it, carried forward by its age with its
//!   velocity; not heard for FOLL_TIMEOUT it is lost, farther than
//!   FOLL_DIST_MAX it is out of reach: either way the boat keeps station
//!   (ArduPilot stops the vehicle; a boat that stops drifts);
//! - the desired velocity is the leader's (its slot's) plus FOLL_POS_P
//!   times the offset error.
//!
//! A coordinator's slot assignment, when there is one, replaces FOLL_SYSID
//! and the offsets, and brings the strategy (echelon, duckling, potential
//! field): [`crate::formation`]. A coordinator's virtual leader silent for
//! FOLL_TIMEOUT (followed by extrapolation until then) means the
//! coordinator is lost: the boat goes to HOLD. When the leader stops and the boat is in
//! its slot it keeps station there instead of circling it (ArduPilot issue
//! 29786).

use mission::geo::LocalFrame;
use nalgebra::Vector2;

use super::loiter::StationKeeper;
use super::{Demand, EntryContext, Mode, ModeBehaviour, ModeContext, ModeDef, Refusal};
use crate::autopilot::Severity;
use crate::formation::{LeaderMotion, Offset, OffsetFrame, ReportKind, Strategy};
use crate::guidance::{NavState, Target};
use crate::params::{ParamDef, ParamStore};

/// ArduPilot's Follow parameters, as far as a boat can use them.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::int(
        "FOLL_ENABLE",
        0.0,
        1.0,
        0.0,
        "FOLLOW mode: 0 disabled (refused), 1 enabled",
    ),
    ParamDef::int(
        "FOLL_SYSID",
        0.0,
        255.0,
        0.0,
        "system id to follow in FOLLOW (0: the first one heard)",
    ),
    ParamDef::real(
        "FOLL_DIST_MAX",
        "m",
        1.0,
        1000.0,
        100.0,
        "a leader farther than this is out of reach: keep station",
    ),
    ParamDef::real(
        "FOLL_OFS_X",
        "m",
        -1000.0,
        1000.0,
        0.0,
        "follow offset, north or forward of the leader (X, Y, Z all 0: the separation at entry)",
    ),
    ParamDef::real(
        "FOLL_OFS_Y",
        "m",
        -1000.0,
        1000.0,
        0.0,
        "follow offset, east or right of the leader",
    ),
    ParamDef::real(
        "FOLL_OFS_Z",
        "m",
        -1000.0,
        1000.0,
        0.0,
        "follow offset down: a boat stays on the surface, it only counts for 'offsets given'",
    ),
    ParamDef::int(
        "FOLL_OFS_TYPE",
        0.0,
        1.0,
        0.0,
        "follow offset frame: 0 NED, 1 relative to the leader's heading",
    ),
    ParamDef::real(
        "FOLL_POS_P",
        "1/s",
        0.0,
        2.0,
        0.1,
        "follow position gain: speed towards the offset point per metre of error",
    ),
    ParamDef::real(
        "FOLL_TIMEOUT",
        "s",
        0.5,
        60.0,
        3.0,
        "a leader not heard for this long is lost: keep station",
    ),
];

/// A latched FOLL_SYSID 0 leader is forgotten after this much silence, s
/// (ArduPilot's AP_FOLLOW_SYSID_TIMEOUT_MS).
pub const SYSID_FORGET_S: f64 = 10.0;

/// Below this speed the leader counts as stopped, m/s.
pub const STOPPED_M_S: f64 = 0.1;

/// FOLL_* as read from the store.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowSettings {
    pub enabled: bool,
    pub sysid: u8,
    pub dist_max_m: f64,
    /// FOLL_OFS_X, _Y, _Z, m.
    pub offset: [f64; 3],
    pub offset_frame: OffsetFrame,
    pub pos_p: f64,
    pub timeout_s: f64,
}

impl FollowSettings {
    pub fn from_params(p: &ParamStore) -> Self {
        let g = |n: &str| f64::from(p.get(n));
        Self {
            enabled: p.get("FOLL_ENABLE") >= 1.0,
            sysid: p.get("FOLL_SYSID") as u8,
            dist_max_m: g("FOLL_DIST_MAX"),
            offset: [g("FOLL_OFS_X"), g("FOLL_OFS_Y"), g("FOLL_OFS_Z")],
            offset_frame: if p.get("FOLL_OFS_TYPE") >= 1.0 {
                OffsetFrame::Heading
            } else {
                OffsetFrame::Ned
            },
            pos_p: g("FOLL_POS_P"),
            timeout_s: g("FOLL_TIMEOUT"),
        }
    }

    /// Offsets were given: any of the three non-zero (ArduPilot's
    /// `!_offset.get().is_zero()`).
    pub fn offsets_given(&self) -> bool {
        self.offset.iter().any(|v| *v != 0.0)
    }
}

pub const DEF: ModeDef = ModeDef {
    mode: Mode::Follow,
    name: "FOLLOW",
    needs_position: true,
    enter,
};

/// FOLLOW is refused while FOLL_ENABLE is 0, unless a coordinator has
/// assigned this boat a slot.
fn enter(cx: &mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal> {
    if !cx.settings.follow.enabled && cx.formation.assignment().is_none() {
        return Err(Refusal::new("FOLLOW: FOLL_ENABLE is 0"));
    }
    cx.formation.stop();
    Ok(Box::new(Follow::default()))
}

/// Why the boat is not following just now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Waiting {
    NoLeader,
    TooFar,
}

/// FOLLOW's state.
#[derive(Debug, Clone, Default)]
pub struct Follow {
    /// The leader of FOLL_SYSID 0 and when it was last heard.
    latched: Option<u8>,
    /// The offset taken from the separation at entry (FOLL_OFS_* all zero).
    entry_offset: Option<Offset>,
    /// Station kept while the leader is lost, out of reach or stopped.
    keeper: Option<StationKeeper>,
    waiting: Option<Waiting>,
}

impl Follow {
    /// The system followed now (FOLL_SYSID, the latched first one heard, or
    /// the slot's leader), if any.
    fn leader_id(&mut self, cx: &ModeContext<'_>) -> Option<u8> {
        if let Some(a) = cx.formation.assignment() {
            return Some(a.leader_system);
        }
        let s = &cx.settings.follow;
        if s.sysid != 0 {
            return Some(s.sysid);
        }
        let n = cx.formation.neighbours();
        if let Some(id) = self.latched {
            if n.get(id).is_some_and(|x| x.age(cx.now) <= SYSID_FORGET_S) {
                return Some(id);
            }
            self.latched = None;
            self.entry_offset = None;
        }
        self.latched = n
            .iter()
            .filter(|x| x.age(cx.now) <= s.timeout_s)
            .min_by(|a, b| a.first_t.total_cmp(&b.first_t))
            .map(|x| x.report.system_id);
        self.latched
    }

    fn keep_station(&mut self, cx: &mut ModeContext<'_>, at: Vector2<f64>) -> Demand {
        let p = cx.pos().unwrap_or(at);
        let s = cx.settings;
        let k = self
            .keeper
            .get_or_insert_with(|| StationKeeper::new(at, s.loiter_radius_m, s.loiter_speed));
        k.update(p)
    }

    fn wait(&mut self, cx: &mut ModeContext<'_>, why: Waiting, nav: &NavState) -> Demand {
        if self.waiting != Some(why) {
            self.waiting = Some(why);
            self.keeper = None;
            let text = match why {
                Waiting::NoLeader => "FOLLOW: no leader heard, keeping station",
                Waiting::TooFar => "FOLLOW: leader beyond FOLL_DIST_MAX, keeping station",
            };
            cx.text(Severity::Warning, text);
        }
        cx.formation.set_leader_lost(cx.now);
        self.keep_station(cx, nav.pos)
    }

    /// The offset and strategy for `leader`.
    fn place(
        &mut self,
        cx: &ModeContext<'_>,
        p: Vector2<f64>,
        leader: &LeaderMotion,
    ) -> (Offset, Strategy) {
        if let Some(a) = cx.formation.assignment() {
            return (a.offset(), a.strategy);
        }
        let s = &cx.settings.follow;
        if s.offsets_given() {
            let o = Offset {
                x: s.offset[0],
                y: s.offset[1],
                frame: s.offset_frame,
            };
            return (o, Strategy::Echelon);
        }
        let o = *self
            .entry_offset
            .get_or_insert_with(|| Offset::from_ned(p - leader.pos, s.offset_frame, leader.course));
        (o, Strategy::Echelon)
    }
}

impl ModeBehaviour for Follow {
    fn mode(&self) -> Mode {
        Mode::Follow
    }

    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand {
        let (Some(nav), Some(frame)) = (cx.nav, cx.frame.copied()) else {
            return Demand::Stop;
        };
        let follow = cx.settings.follow;
        let Some(id) = self.leader_id(cx) else {
            return self.wait(cx, Waiting::NoLeader, &nav);
        };
        let Some((leader, kind)) = cx.formation.leader(id, &frame, cx.now, follow.timeout_s) else {
            // A coordinator's virtual leader, heard before and silent for
            // FOLL_TIMEOUT (followed, extrapolated, until then): the
            // coordinator is lost, and the boat stops in HOLD rather than
            // run on or keep station on a plan nobody drives.
            let was_virtual = cx
                .formation
                .neighbours()
                .get(id)
                .is_some_and(|n| n.best_kind == ReportKind::VirtualLeader);
            if cx.formation.assignment().is_some() && was_virtual {
                cx.formation.set_leader_lost(cx.now);
                cx.formation.request_hold();
                return Demand::Stop;
            }
            return self.wait(cx, Waiting::NoLeader, &nav);
        };
        if (leader.pos - nav.pos).norm() > follow.dist_max_m {
            return self.wait(cx, Waiting::TooFar, &nav);
        }
        if self.waiting.take().is_some() {
            self.keeper = None;
            cx.text(Severity::Info, format!("FOLLOW: following system {id}"));
        }
        let (offset, strategy) = self.place(cx, nav.pos, &leader);
        let out = step(
            cx,
            &frame,
            &nav,
            id,
            &leader,
            kind,
            offset,
            strategy,
            follow.pos_p,
        );
        // A stopped leader with the boat in its place: keep station there.
        let stopped = out.slot_vel.norm() < STOPPED_M_S;
        if stopped && out.error.norm() < cx.settings.loiter_radius_m {
            if self
                .keeper
                .is_some_and(|k| (k.center - out.slot).norm() > 0.5)
            {
                self.keeper = None;
            }
            return self.keep_station(cx, out.slot);
        }
        self.keeper = None;
        Demand::Track(Target::Velocity {
            velocity: out.velocity,
            turn_rate: out.turn_rate,
            speed_cap: out.speed_cap,
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn step(
    cx: &mut ModeContext<'_>,
    frame: &LocalFrame,
    nav: &NavState,
    id: u8,
    leader: &LeaderMotion,
    kind: ReportKind,
    offset: Offset,
    strategy: Strategy,
    pos_p: f64,
) -> crate::formation::LawOutput {
    cx.formation.step(
        cx.now,
        frame,
        nav.pos,
        nav.ground_velocity(),
        nav.psi,
        id,
        leader,
        kind,
        offset,
        strategy,
        pos_p,
    )
}
