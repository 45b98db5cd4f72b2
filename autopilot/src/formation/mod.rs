//! The formation layer of a boat: where the others are, where this boat
//! should be, and the velocity that gets it there. Sans-IO: reports and
//! the time come in as arguments; nothing here opens a socket or reads a
//! clock, so the same code runs on the boat, in a fleet simulation and in
//! a microsecond unit test.
//!
//! - [`geometry`]: offsets (NED or turning with the leader), slots, a
//!   leader's motion carried forward by its age.
//! - [`fillet`]: the virtual leader's path, legs joined by tangent arcs.
//! - [`field`]: the seed's potential field (eq. 7.1-7.14) with the
//!   clustering of algorithm 1.
//! - [`law`]: echelon, duckling and potential field as one velocity law.
//! - [`trail`]: the breadcrumb trail duckling follows.
//! - [`neighbours`]: the heard systems; the silent ones become obstacles.
//! - [`speed`]: slot and leader speeds in turns.
//! - [`virtual_leader`]: algorithm 2's virtual leader, for the coordinator.
//! - [`messages`]: slot assignment, virtual-leader state, formation status.
//!
//! The FOLLOW mode ([`crate::modes::follow`]) drives a boat with it.

pub mod field;
pub mod fillet;
pub mod geometry;
pub mod law;
pub mod messages;
pub mod neighbours;
pub mod speed;
pub mod trail;
pub mod virtual_leader;

use std::collections::BTreeMap;

use mission::geo::LocalFrame;
use nalgebra::Vector2;

use crate::failsafe::fence::Wall;
use crate::params::{ParamDef, ParamStore};

pub use field::FieldGains;
pub use geometry::{LeaderMotion, Offset, OffsetFrame};
pub use law::{LawConfig, LawOutput};
pub use messages::{
    status_flags, FormationStatus, LeaderPhase, SlotAssignment, Strategy, VirtualLeaderState,
};
pub use neighbours::{NeighbourRules, Neighbours, PeerReport, ReportKind};
pub use virtual_leader::{VirtualLeader, VlConfig};

use field::{Circle, Member, Repulsor};

/// A boat sailing on its own looks this far ahead for boats to give way
/// to, m.
pub const GIVE_WAY_LOOK_M: f64 = 20.0;
/// ...within this cosine of its course (about 25 degrees either side)...
const GIVE_WAY_COS: f64 = 0.9;
/// ...and alters course this much to starboard, rad (20 degrees).
pub const GIVE_WAY_TURN_RAD: f64 = 0.35;
/// Held below a third of its speed this long by the barrier, a boat on its
/// own gives way to the nearest boat with a lower system id, s.
pub const BLOCKED_S: f64 = 20.0;
/// It moves away at this speed, m/s...
const YIELD_SPEED_M_S: f64 = 0.5;
/// ...until this far from it, m.
pub const YIELD_CLEAR_M: f64 = 15.0;
/// A boat on its own counts on this share of the formation's braking
/// (it may be in a turn as it meets another, and slows earlier).
const KEEP_CLEAR_BRAKE_SHARE: f64 = 0.5;
use trail::Trail;

/// Parameters of the formation layer (the seed's field and the rules for
/// heard neighbours). ArduPilot's FOLL_* are the FOLLOW mode's.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "FORM_K_VL",
        "",
        0.0,
        10.0,
        1.0,
        "Potential field: pull towards the slot around the leader, K_vl (eq. 7.2)",
    ),
    ParamDef::real(
        "FORM_K_IJ",
        "",
        0.0,
        10.0,
        0.2,
        "Potential field: pull towards the formation's shape, K_ij (eq. 7.4)",
    ),
    ParamDef::real(
        "FORM_K_CA",
        "m",
        0.0,
        200.0,
        15.0,
        "Potential field: repulsion from other boats, K_ca (eq. 7.7)",
    ),
    ParamDef::real(
        "FORM_K_OA",
        "m^2",
        0.0,
        2000.0,
        60.0,
        "Potential field: repulsion from obstacles and silent boats, K_oa (eq. 7.9)",
    ),
    ParamDef::real(
        "FORM_R_MIN",
        "m",
        0.5,
        50.0,
        3.0,
        "Safety radius at rest, r_min (eq. 7.11)",
    ),
    ParamDef::real(
        "FORM_K_R",
        "s",
        0.0,
        20.0,
        2.0,
        "Growth of the safety radius with the boat's speed, K_r (eq. 7.11)",
    ),
    ParamDef::real(
        "FORM_F_MIN",
        "m",
        0.5,
        100.0,
        6.0,
        "Limit of the field at rest, F_min (eq. 7.13)",
    ),
    ParamDef::real(
        "FORM_F_K",
        "s",
        0.0,
        20.0,
        2.0,
        "Growth of the field's limit with the boat's speed (eq. 7.13)",
    ),
    ParamDef::int(
        "FORM_CLUSTER",
        0.0,
        1.0,
        1.0,
        "Cluster boats and obstacles too close to pass between (algorithm 1): 0 off, 1 on",
    ),
    ParamDef::real(
        "FORM_NBR_TOUT",
        "s",
        0.2,
        60.0,
        2.0,
        "A boat not heard for this long becomes an obstacle",
    ),
    ParamDef::real(
        "FORM_NBR_GROW",
        "m/s",
        0.0,
        5.0,
        0.2,
        "Growth of a silent boat's radius with the age of its position",
    ),
    // A silent boat that stopped has coasted at most v tau = 6.75 m from
    // its last position; 20 m kept a formation off its next band, one band
    // (32 m) across, long after the boat was passed.
    ParamDef::real(
        "FORM_NBR_RMAX",
        "m",
        0.0,
        500.0,
        8.0,
        "Largest radius a silent boat's age adds",
    ),
    ParamDef::real(
        "FORM_SPD_MAX",
        "m/s",
        0.1,
        3.0,
        1.7,
        "Top speed asked of the boat in FOLLOW; beyond it the leader is told to slow",
    ),
    ParamDef::real(
        "FORM_IN_POS",
        "m",
        0.1,
        50.0,
        1.5,
        "Within this of its slot a boat reports itself in position",
    ),
    ParamDef::real(
        "FORM_IJ_MAX",
        "m",
        0.0,
        100.0,
        5.0,
        "A boat farther than this from its slot is left out of the formation's shape term",
    ),
];

/// The formation layer's settings, from FORM_* (and the hull's surge time
/// constant for a coasting silent boat).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationConfig {
    pub gains: FieldGains,
    pub rules: NeighbourRules,
    pub speed_max: f64,
    /// The deceleration the barrier counts on: half the speed reference's
    /// own limit (ATC_ACCEL_MAX), so that the reference can follow, m/s^2.
    pub brake_m_s2: f64,
    pub in_position_m: f64,
    pub member_error_max_m: f64,
}

impl FormationConfig {
    pub fn from_params(p: &ParamStore, coast_tau_s: f64) -> Self {
        let g = |n: &str| f64::from(p.get(n));
        Self {
            gains: FieldGains {
                k_vl: g("FORM_K_VL"),
                k_ij: g("FORM_K_IJ"),
                k_ca: g("FORM_K_CA"),
                k_oa: g("FORM_K_OA"),
                r_min: g("FORM_R_MIN"),
                k_r: g("FORM_K_R"),
                f_min: g("FORM_F_MIN"),
                k_f: g("FORM_F_K"),
                cluster: p.get("FORM_CLUSTER") >= 1.0,
            },
            rules: NeighbourRules {
                timeout_s: g("FORM_NBR_TOUT"),
                grow_m_s: g("FORM_NBR_GROW"),
                max_extra_m: g("FORM_NBR_RMAX"),
                coast_tau_s,
            },
            speed_max: g("FORM_SPD_MAX"),
            brake_m_s2: if p.index_of("ATC_ACCEL_MAX").is_some() {
                0.5 * g("ATC_ACCEL_MAX")
            } else {
                0.05
            },
            in_position_m: g("FORM_IN_POS"),
            member_error_max_m: g("FORM_IJ_MAX"),
        }
    }
}

/// Crumbs of a duckling trail are this far apart, m.
const TRAIL_SPACING_M: f64 = 0.5;
/// A trail keeps this much beyond the following distance, m.
const TRAIL_SPARE_M: f64 = 100.0;

/// What one step of the layer used and decided, for status and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationStep {
    pub t: f64,
    pub strategy: Strategy,
    pub leader_system: u8,
    pub output: LawOutput,
}

/// The boat's formation layer.
#[derive(Debug, Clone)]
pub struct Formation {
    pub config: FormationConfig,
    neighbours: Neighbours,
    /// This boat's slot, when a coordinator assigned one.
    assignment: Option<SlotAssignment>,
    /// Every other boat's slot heard, by system id.
    others: BTreeMap<u8, SlotAssignment>,
    trail: Option<(u8, Trail)>,
    scratch: law::Scratch,
    members: Vec<Member>,
    repulsors: Vec<Repulsor>,
    /// A boat on its own: the repulsors' system ids, when it was first
    /// blocked, and the boat it gives way to (see [`Formation::keep_clear`]).
    repulsor_ids: Vec<u8>,
    blocked_since: Option<f64>,
    yielding: Option<u8>,
    last: Option<FormationStep>,
    /// When FOLLOW last found its leader lost, s.
    lost_t: Option<f64>,
    /// FOLLOW lost the coordinator's virtual leader: the autopilot goes to
    /// HOLD on its next step.
    hold_requested: bool,
}

/// A status older than this is not reported: FOLLOW is not running, s.
const STATUS_STALE_S: f64 = 1.0;

impl Formation {
    pub fn new(config: FormationConfig) -> Self {
        Self {
            config,
            neighbours: Neighbours::default(),
            assignment: None,
            others: BTreeMap::new(),
            trail: None,
            scratch: law::Scratch::default(),
            members: Vec::new(),
            repulsors: Vec::new(),
            repulsor_ids: Vec::new(),
            blocked_since: None,
            yielding: None,
            last: None,
            lost_t: None,
            hold_requested: false,
        }
    }

    /// FOLLOW asks the autopilot for HOLD (the coordinator is lost).
    pub fn request_hold(&mut self) {
        self.hold_requested = true;
    }

    /// Whether HOLD was asked for since the last call.
    pub fn take_hold_request(&mut self) -> bool {
        std::mem::take(&mut self.hold_requested)
    }

    /// A position report of another system, heard at `now`.
    pub fn heard(&mut self, now: f64, r: &PeerReport) {
        self.neighbours.heard(now, r, None);
    }

    /// A virtual leader's state from `system_id`, heard at `now`.
    pub fn heard_leader_state(&mut self, now: f64, system_id: u8, s: &VirtualLeaderState) {
        self.neighbours.heard(
            now,
            &PeerReport::from_leader_state(system_id, s),
            Some(s.phase),
        );
    }

    /// This boat's slot.
    pub fn assign(&mut self, a: SlotAssignment) {
        self.assignment = Some(a);
    }

    /// Back to FOLL_* (no slot from a coordinator).
    pub fn clear_assignment(&mut self) {
        self.assignment = None;
    }

    /// Another boat's slot (heard on the network).
    pub fn heard_assignment(&mut self, a: SlotAssignment) {
        self.others.insert(a.target_system, a);
    }

    pub fn assignment(&self) -> Option<&SlotAssignment> {
        self.assignment.as_ref()
    }

    pub fn neighbours(&self) -> &Neighbours {
        &self.neighbours
    }

    /// The last step, if FOLLOW ran one.
    pub fn last_step(&self) -> Option<&FormationStep> {
        self.last.as_ref()
    }

    /// The leader `system_id` carried forward to `now`, unless it has not
    /// been heard for `timeout_s`.
    pub fn leader(
        &self,
        system_id: u8,
        frame: &LocalFrame,
        now: f64,
        timeout_s: f64,
    ) -> Option<(LeaderMotion, ReportKind)> {
        let n = self.neighbours.get(system_id)?;
        (n.age(now) <= timeout_s)
            .then(|| (n.motion(frame).extrapolate(now, timeout_s), n.best_kind))
    }

    /// Collision avoidance for a boat sailing on its own (AUTO, GUIDED,
    /// RTL, LOITER): the course and speed guidance asks for, kept clear of
    /// every boat heard by the same braking barrier as in a formation.
    /// Before that, a boat ahead within [`GIVE_WAY_LOOK_M`] that it closes
    /// on makes it alter course [`GIVE_WAY_TURN_RAD`] to starboard (COLREG
    /// rule 14): two boats meeting head-on on one line pass port to port
    /// instead of stopping nose to nose.
    ///
    /// Two boats that each want to be where the other is (a corner both
    /// must sound) would block each other for ever: a boat held below a
    /// third of the speed asked for [`BLOCKED_S`] gives way to the nearest
    /// boat with a lower system id (`me` is its own), moving away from it
    /// until [`YIELD_CLEAR_M`] apart, and then sails on. The lower id
    /// stands on, still inside the barrier.
    ///
    /// None of this may push the boat through a wall of its fence: `walls`
    /// (those near `p`) are in the barrier too, so that a boat keeps clear
    /// along the quay rather than onto it. Returns (course, speed).
    #[allow(clippy::too_many_arguments)]
    pub fn keep_clear(
        &mut self,
        now: f64,
        me: u8,
        frame: &LocalFrame,
        p: Vector2<f64>,
        heading: f64,
        (course, speed): (f64, f64),
        walls: &[Wall],
    ) -> (f64, f64) {
        let cfg = self.config;
        self.repulsors.clear();
        self.repulsor_ids.clear();
        for n in self.neighbours.iter() {
            // A virtual leader is nothing to collide with.
            if n.best_kind == ReportKind::VirtualLeader {
                continue;
            }
            let seen = cfg.rules.see(n, frame, now);
            if (seen.pos - p).norm() <= GIVE_WAY_LOOK_M + cfg.gains.r_min {
                self.repulsors.push(seen.repulsor);
                self.repulsor_ids.push(n.report.system_id);
            }
        }
        // Giving way: until the stand-on boat is clear (or out of sight).
        let yielded = self.yielding.and_then(|id| {
            let k = self.repulsor_ids.iter().position(|r| *r == id)?;
            ((self.repulsors[k].pos - p).norm() < YIELD_CLEAR_M).then_some(k)
        });
        if yielded.is_none() {
            self.yielding = None;
        }
        if self.repulsors.is_empty() {
            self.blocked_since = None;
            return (course, speed);
        }
        let dir = Vector2::new(course.cos(), course.sin());
        let mut wanted = speed * dir;
        if let Some(k) = yielded {
            let away = p - self.repulsors[k].pos;
            wanted = YIELD_SPEED_M_S * away / away.norm().max(1e-6);
        } else {
            for r in &self.repulsors {
                let rel = r.pos - p;
                let d = rel.norm();
                if !(1e-6..=GIVE_WAY_LOOK_M).contains(&d) {
                    continue;
                }
                let closing = (speed * dir - r.vel).dot(&(rel / d));
                if rel.dot(&dir) / d >= GIVE_WAY_COS && closing > 0.1 {
                    let c = course + GIVE_WAY_TURN_RAD;
                    wanted = speed * Vector2::new(c.cos(), c.sin());
                    break;
                }
            }
        }
        // A boat on its own turns where guidance tells it, and may be in a
        // turn as it meets another: it counts on half the formation's
        // braking, so that it slows earlier.
        let law_cfg = LawConfig {
            pos_p: 0.0,
            speed_max: cfg.speed_max,
            brake_m_s2: KEEP_CLEAR_BRAKE_SHARE * cfg.brake_m_s2,
            gains: cfg.gains,
        };
        let (kept, cap) = law::keep_clear(
            &law_cfg,
            p,
            heading,
            wanted,
            (
                &self.repulsors,
                &law::Walls {
                    near: walls,
                    planned: speed * dir,
                },
            ),
            &mut self.scratch,
        );
        let s = kept.norm().min(cap);
        let blocked = yielded.is_none() && speed > 0.2 && s < speed / 3.0;
        if !blocked {
            self.blocked_since = None;
        } else if now - *self.blocked_since.get_or_insert(now) >= BLOCKED_S {
            let nearest = self
                .repulsor_ids
                .iter()
                .zip(&self.repulsors)
                .filter(|(id, _)| **id < me)
                .map(|(id, r)| (*id, (r.pos - p).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((id, _)) = nearest {
                self.yielding = Some(id);
                self.blocked_since = None;
            }
        }
        if kept.norm() < 0.05 {
            return (wanted.y.atan2(wanted.x), 0.0);
        }
        (kept.y.atan2(kept.x), s)
    }

    /// How far from a wall [`Formation::keep_clear`] may have to heed it, m:
    /// beyond, the boat can brake from its top speed before
    /// [`law::WALL_MARGIN_M`].
    pub fn wall_range_m(&self) -> f64 {
        let c = self.config;
        law::WALL_MARGIN_M
            + c.speed_max * c.speed_max / (2.0 * KEEP_CLEAR_BRAKE_SHARE * c.brake_m_s2)
    }

    /// The boat this one gives way to now, if any ([`Formation::keep_clear`]).
    pub fn giving_way_to(&self) -> Option<u8> {
        self.yielding
    }

    /// One step of the law for a boat at `p` moving at `v` (over ground)
    /// and heading `heading` (rad), keeping `offset` from `leader` (system
    /// `leader_system`) by `strategy`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        now: f64,
        frame: &LocalFrame,
        p: Vector2<f64>,
        v: Vector2<f64>,
        heading: f64,
        leader_system: u8,
        leader: &LeaderMotion,
        leader_kind: ReportKind,
        offset: Offset,
        strategy: Strategy,
        pos_p: f64,
    ) -> LawOutput {
        let cfg = self.config;
        self.lost_t = None;
        if strategy == Strategy::Duckling {
            let behind = (-offset.x).max(0.0);
            match &mut self.trail {
                Some((id, t)) if *id == leader_system => t.push(leader.pos),
                _ => {
                    self.trail = Some((
                        leader_system,
                        Trail::new(p, leader.pos, TRAIL_SPACING_M, behind + TRAIL_SPARE_M),
                    ))
                }
            }
        } else {
            self.trail = None;
        }
        self.members.clear();
        self.repulsors.clear();
        // Every other boat is kept clear of whatever the strategy (the
        // barrier is a safety filter on the demand); only the potential
        // field also takes formation members into its field.
        let formation = self.assignment.map(|a| a.formation_id);
        for n in self.neighbours.iter() {
            let id = n.report.system_id;
            // A virtual leader is nothing to collide with.
            if id == leader_system && leader_kind == ReportKind::VirtualLeader {
                continue;
            }
            if n.best_kind == ReportKind::VirtualLeader {
                continue;
            }
            let seen = cfg.rules.see(n, frame, now);
            self.repulsors.push(seen.repulsor);
            if strategy != Strategy::PotentialField || !seen.fresh {
                continue;
            }
            let Some(a) = self.others.get(&id) else {
                continue;
            };
            if Some(a.formation_id) != formation || a.leader_system != leader_system {
                continue;
            }
            let (slot, _) = leader.slot(&a.offset());
            if (slot - seen.pos).norm() <= cfg.member_error_max_m {
                self.members.push(Member {
                    pos: seen.pos,
                    slot,
                });
            }
        }
        let trail = self.trail.as_ref().map(|(_, t)| t);
        let out = law::follow(
            &LawConfig {
                pos_p,
                speed_max: cfg.speed_max,
                brake_m_s2: cfg.brake_m_s2,
                gains: cfg.gains,
            },
            &law::LawInput {
                p,
                v,
                heading,
                leader: *leader,
                offset,
                strategy,
                trail,
                members: &self.members,
                repulsors: &self.repulsors,
            },
            &mut self.scratch,
        );
        self.last = Some(FormationStep {
            t: now,
            strategy,
            leader_system,
            output: out,
        });
        out
    }

    /// The circles of the last field evaluation (after clustering).
    pub fn circles(&self) -> &[Circle] {
        &self.scratch.circles
    }

    /// The circles the barrier of the last step kept clear of.
    pub fn barrier_circles(&self) -> &[Circle] {
        &self.scratch.barrier
    }

    /// The repulsors of the last step, before clustering.
    pub fn repulsors(&self) -> &[Repulsor] {
        &self.repulsors
    }

    /// The leader is not heard at `now`: the status says so.
    pub fn set_leader_lost(&mut self, now: f64) {
        self.lost_t = Some(now);
    }

    /// Forgets the last step (FOLLOW starts afresh).
    pub fn stop(&mut self) {
        self.last = None;
        self.trail = None;
        self.lost_t = None;
    }

    /// The status to broadcast at `now`; `None` unless FOLLOW ran within
    /// the last second.
    pub fn status(&self, now: f64) -> Option<FormationStatus> {
        let a = self.assignment;
        let last_t = self.last.map_or(f64::NEG_INFINITY, |l| l.t);
        let lost_t = self.lost_t.unwrap_or(f64::NEG_INFINITY);
        if now - last_t.max(lost_t) > STATUS_STALE_S {
            return None;
        }
        if lost_t > last_t {
            return Some(FormationStatus {
                formation_id: a.map_or(0, |a| a.formation_id),
                slot: a.map_or(0, |a| a.slot),
                error_n: f32::NAN,
                error_e: f32::NAN,
                speed_demand: 0.0,
                flags: status_flags::LEADER_LOST,
            });
        }
        let s = self.last?;
        let o = &s.output;
        let mut flags = 0;
        if o.error.norm() <= self.config.in_position_m {
            flags |= status_flags::IN_POSITION;
        }
        if o.blocked {
            flags |= status_flags::BLOCKED;
        }
        if o.speed_limited {
            flags |= status_flags::SPEED_LIMITED;
        }
        Some(FormationStatus {
            formation_id: a.map_or(0, |a| a.formation_id),
            slot: a.map_or(0, |a| a.slot),
            error_n: o.error.x as f32,
            error_e: o.error.y as f32,
            speed_demand: o.velocity.norm() as f32,
            flags,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use field::RepulsorKind;
    use mission::geo::{Geo, Ned};

    const HOME: Geo = Geo::new(57.0, 10.0, 0.0);

    fn formation() -> Formation {
        let p = ParamStore::new([PARAMS]);
        Formation::new(FormationConfig::from_params(&p, 4.5))
    }

    fn report(frame: &LocalFrame, id: u8, kind: ReportKind, n: f64, e: f64) -> PeerReport {
        PeerReport {
            system_id: id,
            kind,
            geo: frame.to_geo(Ned {
                north: n,
                east: e,
                down: 0.0,
            }),
            vel_ne: [1.0, 0.0],
            heading: Some(0.0),
            turn_rate: Some(0.0),
            accel_ne: None,
        }
    }

    fn slot(target: u8, y: f32) -> SlotAssignment {
        SlotAssignment {
            target_system: target,
            formation_id: 3,
            strategy: Strategy::PotentialField,
            slot: target,
            offset_x: 0.0,
            offset_y: y,
            offset_frame: OffsetFrame::Heading,
            leader_system: 100,
        }
    }

    fn moving(frame: &LocalFrame, id: u8, n: f64, e: f64, vel: [f64; 2]) -> PeerReport {
        PeerReport {
            vel_ne: vel,
            heading: Some(vel[1].atan2(vel[0])),
            ..report(frame, id, ReportKind::GlobalPosition, n, e)
        }
    }

    #[test]
    fn a_boat_on_its_own_meeting_another_head_on_alters_to_starboard() {
        let frame = LocalFrame::new(HOME);
        let mut f = formation();
        let p = Vector2::zeros();
        // Nobody near: the demand is left alone.
        f.heard(0.0, &moving(&frame, 2, 60.0, 0.0, [-1.5, 0.0]));
        assert_eq!(
            f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 1.5), &[]),
            (0.0, 1.5)
        );
        // Head-on on its line, 15 m ahead and closing at 3 m/s, far more
        // than it could brake from: it turns away, to starboard
        // (clockwise), never to port.
        f.heard(0.0, &moving(&frame, 2, 15.0, 0.0, [-1.5, 0.0]));
        let (course, speed) = f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 1.5), &[]);
        assert!(
            course > 0.2 && course < std::f64::consts::PI,
            "course {course}"
        );
        assert!(speed <= 1.5 + 1e-9, "speed {speed}");
        // Further off, closing slowly: only the starboard alteration.
        f.heard(0.0, &moving(&frame, 2, 19.0, 0.0, [-0.05, 0.0]));
        let (course, speed) = f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 0.3), &[]);
        assert!((course - GIVE_WAY_TURN_RAD).abs() < 1e-9, "course {course}");
        assert!((speed - 0.3).abs() < 1e-9, "speed {speed}");
        // One abeam and moving the same way is no reason to turn.
        f.heard(0.0, &moving(&frame, 2, 0.0, 8.0, [1.5, 0.0]));
        let (course, speed) = f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 1.5), &[]);
        assert!(
            course.abs() < 1e-9 && (speed - 1.5).abs() < 1e-9,
            "{course} {speed}"
        );
    }

    #[test]
    fn a_boat_on_its_own_does_not_close_on_a_boat_stopped_just_ahead() {
        let frame = LocalFrame::new(HOME);
        let mut f = formation();
        let p = Vector2::zeros();
        // 5 m dead ahead, stopped: inside the radius plus the margin.
        f.heard(0.0, &moving(&frame, 2, 5.0, 0.0, [0.0, 0.0]));
        let (course, speed) = f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 1.5), &[]);
        let closing = speed * course.cos();
        assert!(
            closing <= 1e-6,
            "closes at {closing} m/s (course {course}, speed {speed})"
        );
        // A virtual leader there is nothing to keep clear of.
        let mut f = formation();
        f.heard(
            0.0,
            &report(&frame, 100, ReportKind::VirtualLeader, 5.0, 0.0),
        );
        assert_eq!(
            f.keep_clear(0.0, 2, &frame, p, 0.0, (0.0, 1.5), &[]),
            (0.0, 1.5)
        );
    }

    #[test]
    fn members_pull_silent_boats_repel_and_the_virtual_leader_does_neither() {
        let frame = LocalFrame::new(HOME);
        let mut f = formation();
        f.assign(slot(1, 0.0));
        f.heard_assignment(slot(2, 8.0));
        f.heard_assignment(slot(3, -8.0));
        f.heard(
            0.0,
            &report(&frame, 100, ReportKind::VirtualLeader, 0.0, 0.0),
        );
        // Boat 2 sits 1 m behind its slot; boat 3 was last heard at t = 0.
        f.heard(
            9.5,
            &report(&frame, 2, ReportKind::GlobalPosition, -1.0, 8.0),
        );
        f.heard(
            0.0,
            &report(&frame, 3, ReportKind::GlobalPosition, 0.0, -8.0),
        );
        let (leader, kind) = f.leader(100, &frame, 0.0, 3.0).unwrap();
        let out = f.step(
            10.0,
            &frame,
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            0.0,
            100,
            &leader,
            kind,
            Offset::heading(0.0, 0.0),
            Strategy::PotentialField,
            0.1,
        );
        // Two repulsors (boats 2 and 3), boat 3 as an obstacle; one member.
        assert_eq!(f.repulsors().len(), 2);
        assert_eq!(
            f.repulsors()
                .iter()
                .filter(|r| r.kind == RepulsorKind::Obstacle)
                .count(),
            1
        );
        let field = out.field.unwrap();
        assert!(field.f_ij.x < 0.0, "held back with the lagging member");
        let s = f.status(10.0).unwrap();
        assert_eq!(s.formation_id, 3);
        assert!(s.has(status_flags::IN_POSITION));
        assert!(f.status(12.0).is_none(), "stale once FOLLOW stops");
        f.set_leader_lost(10.5);
        assert!(f.status(10.5).unwrap().has(status_flags::LEADER_LOST));
    }

    #[test]
    fn a_leader_not_heard_for_the_timeout_is_lost() {
        let frame = LocalFrame::new(HOME);
        let mut f = formation();
        f.heard(
            0.0,
            &report(&frame, 5, ReportKind::GlobalPosition, 0.0, 0.0),
        );
        assert!(f.leader(5, &frame, 2.9, 3.0).is_some());
        assert!(f.leader(5, &frame, 3.1, 3.0).is_none());
        assert!(f.leader(6, &frame, 0.0, 3.0).is_none());
    }
}
