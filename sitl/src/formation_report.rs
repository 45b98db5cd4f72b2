//! `sitl formation-report`: the formation scenarios of the formation issue,
//! sailed by a [`Flotilla`] (every boat in closed loop with its MAVLink
//! vehicle, the boats joined by a simulated lossy network), with every
//! figure measured on the TRUE positions of the simulated boats, the seed's
//! GPS noise (3 m^2 per axis) in their estimates.
//!
//! Scenarios:
//! - four boats line abreast, 8 m apart, around a virtual leader sailing
//!   the planner's 4-boat lawnmower of the harbour basin
//!   (`mission/tests/data/harbour.geojson`) at 1.5 m/s: the seed's
//!   potential field, then echelon (boats 2-4 at fixed offsets from boat 1)
//!   and duckling (each boat 8 m behind the one ahead on its track);
//! - a boat of the potential-field formation that goes silent, and one
//!   that stops dead, mid-survey;
//! - the local minimum of the seed's fig. 7.4: two boats moored closer
//!   than twice the safety radius between a boat and its slot, with and
//!   without clustering (algorithm 1);
//! - FOLLOW with plain ArduPilot parameters: boat 2 with FOLL_SYSID 1 and
//!   an offset behind boat 1, which goes somewhere in GUIDED;
//! - seeded batch runs: random starts, 0-30 % message loss, one random
//!   blackout each; every separation checked against the safety radius.

use std::fmt::Write as _;

use autopilot::formation::{
    trail::Trail, LeaderMotion, LeaderPhase, Offset, OffsetFrame, SlotAssignment, Strategy,
    VirtualLeader, VlConfig,
};
use fleet_link::dialect::{
    MavCmd, MavFrame, MavMessage, MavParamType, MavResult, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    PARAM_SET_DATA,
};
use mission::geo::{Geo, LocalFrame, Ned};
use mission::survey::{self, Params, Speeds};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::flotilla::{BoatSpec, Failure, Flotilla, FlotillaConfig, NetConfig, COORDINATOR_SYSID};

/// The harbour basin the lawnmower covers.
const HARBOUR_GEOJSON: &str = include_str!("../../mission/tests/data/harbour.geojson");

/// The formation's id.
pub const FORMATION_ID: u8 = 1;
/// Line spacing and boats of the survey.
pub const SPACING_M: f64 = 8.0;
pub const SHIPS: usize = 4;
/// Survey speed, and the boats' speed limits the planner plans the turns
/// for: the seed's boat does 1.84 m/s at full thrust (SPEC section 3), the
/// planner keeps the outer boat at 1.7 and the inner at 0.5 m/s.
pub const CRUISE_M_S: f64 = 1.5;
pub const BOAT_MAX_M_S: f64 = 1.7;
pub const BOAT_MIN_M_S: f64 = 0.5;
/// The filters settle this long, the boats lying still, before FOLLOW, s.
pub const SETTLE_S: f64 = 15.0;
/// A straight-leg sample counts once the leader has sailed straight this
/// long (the boats have settled out of the turn), s.
pub const STRAIGHT_AFTER_S: f64 = 20.0;
/// The leader is turning above this turn rate, rad/s.
pub const TURNING_RAD_S: f64 = 2e-3;

/// The targets.
pub mod target {
    /// Formation error RMS on straight legs, m.
    pub const STRAIGHT_RMS_M: f64 = 0.5;
    /// 95th percentile of the formation error in turns, m.
    pub const TURN_P95_M: f64 = 2.0;
}

/// The planner's 4-boat lawnmower of the harbour: the leader's waypoints
/// and the boats' slots.
#[derive(Debug, Clone)]
pub struct Lawnmower {
    /// The leader's waypoints; the first is home.
    pub waypoints: Vec<Geo>,
    /// Each boat's offset to starboard of the leader's track, m.
    pub lateral_m: Vec<f64>,
    pub leader_radius_m: f64,
    pub turn_speed_m_s: f64,
    pub length_m: f64,
}

/// Plans the harbour survey as `mission survey --spacing 8 --ships 4
/// --max-speed 1.7` does.
pub fn harbour_lawnmower() -> Result<Lawnmower, String> {
    let file = mission::format::geojson::from_str(HARBOUR_GEOJSON).map_err(|e| e.to_string())?;
    let area = file.area.ok_or("the harbour file has no area")?;
    let params = Params {
        spacing_m: SPACING_M,
        ships: SHIPS,
        speeds: Speeds {
            cruise: CRUISE_M_S,
            min: BOAT_MIN_M_S,
            max: BOAT_MAX_M_S,
        },
        strategy: survey::Strategy::Formation,
        ..Params::default()
    };
    let s = survey::survey(&area, &params).map_err(|e| e.to_string())?;
    let pts = s.plan.leader.waypoints(survey::DEFAULT_CHORD_TOLERANCE_M);
    let waypoints: Vec<Geo> = pts
        .iter()
        .map(|p| survey::area::to_geo(&s.frame, *p))
        .collect();
    Ok(Lawnmower {
        waypoints,
        // The planner's offsets are to the left of the track.
        lateral_m: s.plan.offsets_m.iter().map(|d| -d).collect(),
        leader_radius_m: s.plan.leader_radius_m,
        turn_speed_m_s: s.plan.turn_speed_m_s,
        length_m: s.plan.leader.length(),
    })
}

/// How the four boats keep formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// All four around the virtual leader by the seed's potential field.
    PotentialField,
    /// Boat 2 (next to the middle) at its slot from the virtual leader;
    /// the others at fixed offsets from boat 2 (fixed in the plane, as the
    /// leader's slots are).
    Echelon,
    /// Boat 1 on the virtual leader; each other boat 8 m behind the one
    /// ahead, on its track.
    Duckling,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::PotentialField => "potential field",
            Layout::Echelon => "echelon",
            Layout::Duckling => "duckling",
        }
    }
}

/// The boat the others of the echelon keep their offsets from: one of
/// the middle two, so that no offset is more than two spacings and the
/// leader is never the innermost boat of a turn (where it is slowest and
/// steers worst).
pub const ECHELON_LEADER: usize = 1;

/// Distance between ducklings, m.
pub const DUCKLING_GAP_M: f64 = 8.0;

/// The parameters every boat of the scenarios runs with.
pub fn formation_params() -> Vec<(&'static str, f32)> {
    vec![
        ("FOLL_ENABLE", 1.0),
        ("FOLL_POS_P", 0.2),
        // Neighbours' positions at 10 Hz, as MAVLINK.md advises for a leader.
        ("SR0_POSITION", 10.0),
        // The speed reference follows a slot's speed through a turn (the
        // inner slot slows by 1 m/s in about 5 s); the default 0.1 m/s^2
        // suits a lone boat's lines.
        ("ATC_ACCEL_MAX", 0.3),
    ]
}

/// An offset `forward` m ahead and `starboard` m to starboard of a boat
/// sailing `course` (rad from north), fixed in the plane: the coordinator's
/// slots (FORM_OFS_TYPE 0) across the plan's first leg.
fn fixed(forward: f64, starboard: f64, course: f64) -> Offset {
    let d = Offset::heading(forward, starboard).to_ned(course);
    Offset::ned(d.x, d.y)
}

/// Boat `i`'s slot in `layout`, the offsets fixed in the plane across the
/// first leg's `course` as the coordinator lays them (a duckling follows
/// its track): its offset, strategy and leader.
fn assignment(layout: Layout, lateral: &[f64], i: usize, course: f64) -> SlotAssignment {
    let (strategy, x, y, leader) = match (layout, i) {
        (Layout::PotentialField, _) => {
            (Strategy::PotentialField, 0.0, lateral[i], COORDINATOR_SYSID)
        }
        (Layout::Echelon, ECHELON_LEADER) => {
            (Strategy::Echelon, 0.0, lateral[i], COORDINATOR_SYSID)
        }
        (Layout::Echelon, _) => (
            Strategy::Echelon,
            0.0,
            lateral[i] - lateral[ECHELON_LEADER],
            ECHELON_LEADER as u8 + 1,
        ),
        (Layout::Duckling, 0) => (Strategy::Echelon, 0.0, 0.0, COORDINATOR_SYSID),
        (Layout::Duckling, _) => (Strategy::Duckling, -DUCKLING_GAP_M, 0.0, i as u8),
    };
    let o = match strategy {
        Strategy::Duckling => Offset::heading(x, y),
        _ => fixed(x, y, course),
    };
    SlotAssignment {
        target_system: i as u8 + 1,
        formation_id: FORMATION_ID,
        strategy,
        slot: i as u8,
        offset_x: o.x as f32,
        offset_y: o.y as f32,
        offset_frame: o.frame,
        leader_system: leader,
    }
}

/// The slots the virtual leader must keep within the boats' speeds.
fn leader_slots(layout: Layout, lateral: &[f64], course: f64) -> Vec<Offset> {
    match layout {
        Layout::Duckling => vec![Offset::heading(0.0, 0.0)],
        _ => lateral.iter().map(|y| fixed(0.0, *y, course)).collect(),
    }
}

fn command_long(target: u8, command: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command,
        target_system: target,
        target_component: 1,
        ..COMMAND_LONG_DATA::DEFAULT
    })
}

fn param_set(target: u8, name: &str, v: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: v,
        target_system: target,
        target_component: 1,
        param_id: autopilot::params::encode_param_id(name).into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Arms boat `i` and puts it in FOLLOW, as a ground station does:
/// COMPONENT_ARM_DISARM, then DO_SET_MODE 6. Both must be accepted.
pub fn arm_and_follow(f: &mut Flotilla, i: usize) -> Result<(), String> {
    let id = f.boats[i].system_id();
    for msg in [
        command_long(id, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        command_long(id, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0),
    ] {
        f.gcs_send(i, &msg);
        let last = f.acks_from(id).last().copied();
        if last != Some(MavResult::MAV_RESULT_ACCEPTED) {
            return Err(format!("boat {id}: {last:?}"));
        }
    }
    Ok(())
}

/// Where the virtual leader's waypoints are in the flotilla's frame.
fn local(frame: &LocalFrame, g: &[Geo]) -> Vec<Vector2<f64>> {
    g.iter()
        .map(|g| {
            let n = frame.to_ned(*g);
            Vector2::new(n.north, n.east)
        })
        .collect()
}

/// The first `length_m` of a polyline (all of it for `None`).
fn truncate(wps: &[Vector2<f64>], length_m: Option<f64>) -> Vec<Vector2<f64>> {
    let Some(max) = length_m else {
        return wps.to_vec();
    };
    let mut out = vec![wps[0]];
    let mut l = 0.0;
    for w in wps.windows(2) {
        let d = (w[1] - w[0]).norm();
        if l + d >= max {
            out.push(w[0] + (w[1] - w[0]) * ((max - l) / d.max(1e-9)));
            break;
        }
        l += d;
        out.push(w[1]);
    }
    out
}

/// Settings of a lawnmower run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawnmowerSpec {
    pub layout: Layout,
    pub seed: u64,
    /// Sail the first this many metres of the leader's path (all: `None`).
    pub length_m: Option<f64>,
    pub net: NetConfig,
    /// Boat index and what happens to it, this long after the leader starts.
    pub failure: Option<(usize, FailureKind, f64)>,
}

/// Which failure, for [`LawnmowerSpec::failure`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    Blackout,
    StopDead,
}

impl LawnmowerSpec {
    pub fn new(layout: Layout, seed: u64) -> Self {
        Self {
            layout,
            seed,
            length_m: None,
            net: NetConfig::default(),
            failure: None,
        }
    }
}

/// Samples of the formation error, m, with their summaries.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorSamples {
    pub straight: Vec<f64>,
    pub turn: Vec<f64>,
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|e| e * e).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// The `q` quantile (0..1) by the nearest rank.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[k]
}

impl ErrorSamples {
    pub fn straight_rms(&self) -> f64 {
        rms(&self.straight)
    }
    pub fn turn_p95(&self) -> f64 {
        percentile(&self.turn, 0.95)
    }
    pub fn max(&self) -> f64 {
        self.straight
            .iter()
            .chain(&self.turn)
            .copied()
            .fold(0.0, f64::max)
    }
}

/// The figures of one lawnmower run.
#[derive(Debug, Clone, PartialEq)]
pub struct LawnmowerReport {
    pub spec: LawnmowerSpec,
    /// Every boat's samples together, and each boat's.
    pub all: ErrorSamples,
    pub per_boat: Vec<ErrorSamples>,
    /// Smallest true distance between two working boats, m, and when.
    pub min_separation_m: f64,
    pub min_separation_t: f64,
    /// Smallest distance of the failed boat to any other, m.
    pub min_to_failed_m: f64,
    /// The safety radius at rest (FORM_R_MIN), m.
    pub r_min_m: f64,
    /// The leader reached its last waypoint.
    pub finished: bool,
    /// Leader path sailed, m, and the time from its start, s.
    pub path_m: f64,
    pub duration_s: f64,
    pub net: crate::flotilla::NetStats,
}

/// A lawnmower's flotilla in FOLLOW, the leader's waypoints, their frame and
/// the first leg's course (the slots lie across it).
type LawnmowerSetup = (Flotilla, Vec<Vector2<f64>>, LocalFrame, f64);

/// Builds the four boats in their slots 15 m behind the leader's start,
/// with their filters settled, in FOLLOW.
fn lawnmower_flotilla(spec: &LawnmowerSpec, lm: &Lawnmower) -> Result<LawnmowerSetup, String> {
    let home = lm.waypoints[0];
    let frame = LocalFrame::new(home);
    let wps = truncate(&local(&frame, &lm.waypoints), spec.length_m);
    let d = wps[1] - wps[0];
    let course = d.y.atan2(d.x);
    let start = LeaderMotion {
        t: 0.0,
        pos: wps[0] - d.normalize() * 15.0,
        vel: Vector2::zeros(),
        course,
        turn_rate: 0.0,
        accel: Vector2::zeros(),
    };
    let mut boats = Vec::new();
    for i in 0..SHIPS {
        let offset = match spec.layout {
            Layout::Duckling => Offset::heading(-DUCKLING_GAP_M * i as f64, 0.0),
            _ => fixed(0.0, lm.lateral_m[i], course),
        };
        let (p, _) = start.slot(&offset);
        let mut b = BoatSpec::at(p.x, p.y, course);
        b.params = formation_params();
        boats.push(b);
    }
    let mut f = Flotilla::new(&FlotillaConfig {
        home,
        seed: spec.seed,
        net: spec.net,
        boats,
    })?;
    let mut cfg = VlConfig::new(
        FORMATION_ID,
        CRUISE_M_S,
        leader_slots(spec.layout, &lm.lateral_m, course),
    );
    cfg.boat_speed_max_m_s = BOAT_MAX_M_S;
    cfg.boat_speed_min_m_s = BOAT_MIN_M_S;
    let vl = VirtualLeader::new(cfg, frame, wps.clone(), 0.0).map_err(|e| e.to_string())?;
    let assignments = (0..SHIPS)
        .map(|i| assignment(spec.layout, &lm.lateral_m, i, course))
        .collect();
    f.set_coordinator(vl, assignments);
    f.run_for(SETTLE_S, |_| {});
    for i in 0..SHIPS {
        arm_and_follow(&mut f, i)?;
    }
    Ok((f, wps, frame, course))
}

/// What each boat should be doing now by `layout` (slots fixed across
/// `course`), on the truth: its slot minus where it is.
fn errors(
    f: &Flotilla,
    layout: Layout,
    (lateral, course): (&[f64], f64),
    trails: &[Trail],
    out: &mut Vec<f64>,
) {
    out.clear();
    let Some(c) = f.coordinator.as_ref() else {
        return;
    };
    let vl = c.leader.motion();
    for (i, b) in f.boats.iter().enumerate() {
        let p = b.true_pos();
        let slot = match (layout, i) {
            (Layout::PotentialField, _) | (Layout::Echelon, ECHELON_LEADER) => {
                vl.slot(&fixed(0.0, lateral[i], course)).0
            }
            (Layout::Duckling, 0) => vl.pos,
            (Layout::Echelon, _) => {
                let l = &f.boats[ECHELON_LEADER];
                l.true_pos() + fixed(0.0, lateral[i] - lateral[ECHELON_LEADER], course).to_ned(0.0)
            }
            (Layout::Duckling, _) => {
                let ahead = f.boats[i - 1].true_pos();
                trails[i - 1]
                    .point_behind(ahead, DUCKLING_GAP_M)
                    .map_or(ahead, |tp| tp.pos)
            }
        };
        out.push((slot - p).norm());
    }
}

/// Sails the lawnmower and measures it.
pub fn lawnmower(spec: &LawnmowerSpec, lm: &Lawnmower) -> Result<LawnmowerReport, String> {
    let (mut f, wps, _, course) = lawnmower_flotilla(spec, lm)?;
    let r_min = f64::from(f.boats[0].autopilot().params().get("FORM_R_MIN"));
    let path_m: f64 = wps.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let n = f.boats.len();
    let mut per_boat = vec![ErrorSamples::default(); n];
    let mut trails: Vec<Trail> = f
        .boats
        .iter()
        .map(|b| Trail::new(b.true_pos(), b.true_pos(), 0.5, 200.0))
        .collect();
    let mut started: Option<f64> = None;
    let mut last_turn = f64::NEG_INFINITY;
    let (mut min_sep, mut min_sep_t, mut min_failed) = (f64::INFINITY, 0.0, f64::INFINITY);
    let mut failed: Option<usize> = None;
    let mut err = Vec::with_capacity(n);
    let budget = 2.5 * path_m / CRUISE_M_S + 600.0;
    let layout = spec.layout;
    let lateral = lm.lateral_m.clone();
    let mut done = false;
    let end = f.t() + budget;
    while f.t() < end && !done {
        f.run_for(0.05, |_| {});
        let t = f.t();
        for (i, b) in f.boats.iter().enumerate() {
            trails[i].push(b.true_pos());
        }
        let Some(c) = f.coordinator.as_ref() else {
            break;
        };
        let vl = c.leader.motion();
        let phase = c.leader.phase();
        if started.is_none() && phase == LeaderPhase::Moving {
            started = Some(t);
            if let Some((k, kind, after)) = spec.failure {
                let at = t + after;
                f.boats[k].set_failure(match kind {
                    FailureKind::Blackout => Failure::Blackout {
                        start: at,
                        end: f64::INFINITY,
                    },
                    FailureKind::StopDead => Failure::StopDead { start: at },
                });
            }
        }
        if phase == LeaderPhase::Done {
            done = true;
        }
        let Some(t0) = started else {
            continue;
        };
        if let Some((k, _, after)) = spec.failure {
            if t >= t0 + after {
                failed = Some(k);
            }
        }
        // Separations: among the working boats, and to the failed one.
        for a in 0..n {
            for b2 in (a + 1)..n {
                let d = (f.boats[a].true_pos() - f.boats[b2].true_pos()).norm();
                if failed == Some(a) || failed == Some(b2) {
                    min_failed = min_failed.min(d);
                } else if d < min_sep {
                    min_sep = d;
                    min_sep_t = t;
                }
            }
        }
        if vl.turn_rate.abs() > TURNING_RAD_S {
            last_turn = t;
        }
        let straight = t - last_turn > STRAIGHT_AFTER_S && t - t0 > STRAIGHT_AFTER_S;
        errors(&f, layout, (&lateral, course), &trails, &mut err);
        for (i, e) in err.iter().enumerate() {
            if failed == Some(i) {
                continue;
            }
            if straight {
                per_boat[i].straight.push(*e);
            } else {
                per_boat[i].turn.push(*e);
            }
        }
    }
    let mut all = ErrorSamples::default();
    for b in &per_boat {
        all.straight.extend(&b.straight);
        all.turn.extend(&b.turn);
    }
    Ok(LawnmowerReport {
        spec: *spec,
        all,
        per_boat,
        min_separation_m: min_sep,
        min_separation_t: min_sep_t,
        min_to_failed_m: min_failed,
        r_min_m: r_min,
        finished: done,
        path_m,
        duration_s: f.t() - started.unwrap_or(f.t()),
        net: f.stats,
    })
}

/// The local-minimum scenario's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalMinimumReport {
    pub cluster: bool,
    /// Closest the boat came to its slot, m, and where it ended.
    pub closest_to_slot_m: f64,
    pub end_pos: Vector2<f64>,
    /// Smallest distance to either moored boat, m.
    pub min_to_moored_m: f64,
    /// Within 3 m of the slot: passed.
    pub passed: bool,
    /// Largest number of repulsors one circle of its field held.
    pub largest_cluster: usize,
}

/// Where the boat starts, the moored pair, and the slot beyond it (fig.
/// 7.4): the straight line from the start to the slot passes 0.5 m on the
/// pair's side of the first moored boat's centre.
pub const START: (f64, f64) = (0.0, -6.0);
pub const MOORED: [(f64, f64); 2] = [(40.0, -1.5), (40.0, 1.5)];
pub const SLOT: (f64, f64) = (80.0, 4.0);

/// A boat in FOLLOW by the potential field, its slot 80 m ahead, beyond two
/// boats moored 3 m apart (closer than twice the safety radius), as in
/// the seed's fig. 7.4: it meets the first boat, slides round it towards
/// the second, and with `cluster` off settles in the pocket between them;
/// with it on it sees them as one circle, slides round that the other way
/// and reaches its slot (fig. 7.5).
pub fn local_minimum(seed: u64, cluster: bool) -> Result<LocalMinimumReport, String> {
    let home = crate::track_report::HOME;
    let frame = LocalFrame::new(home);
    let mut boats = vec![BoatSpec::at(START.0, START.1, 0.0)];
    boats[0].params = formation_params();
    boats[0]
        .params
        .push(("FORM_CLUSTER", if cluster { 1.0 } else { 0.0 }));
    for (n, e) in MOORED {
        boats.push(BoatSpec::at(n, e, 0.0));
    }
    let mut f = Flotilla::new(&FlotillaConfig {
        home,
        seed,
        net: NetConfig::default(),
        boats,
    })?;
    let slot = Vector2::new(SLOT.0, SLOT.1);
    // A leader waiting at the slot until the boat is there.
    let vl = VirtualLeader::new(
        VlConfig::new(FORMATION_ID, 0.5, vec![Offset::ZERO]),
        frame,
        vec![slot, slot + Vector2::new(1.0, 0.0)],
        0.0,
    )
    .map_err(|e| e.to_string())?;
    let a = SlotAssignment {
        target_system: 1,
        formation_id: FORMATION_ID,
        strategy: Strategy::PotentialField,
        slot: 0,
        offset_x: 0.0,
        offset_y: 0.0,
        offset_frame: OffsetFrame::Ned,
        leader_system: COORDINATOR_SYSID,
    };
    f.set_coordinator(vl, vec![a]);
    f.run_for(SETTLE_S, |_| {});
    arm_and_follow(&mut f, 0)?;
    let (mut closest, mut min_moored, mut largest) = (f64::INFINITY, f64::INFINITY, 0usize);
    f.run_until(240.0, |f| {
        let p = f.boats[0].true_pos();
        closest = closest.min((p - slot).norm());
        for b in &f.boats[1..] {
            min_moored = min_moored.min((p - b.true_pos()).norm());
        }
        if let Some(s) = f.boats[0].autopilot().formation().last_step() {
            if let Some(fo) = s.output.field {
                largest = largest.max(fo.largest_cluster);
            }
        }
        closest < 1.0
    });
    Ok(LocalMinimumReport {
        cluster,
        closest_to_slot_m: closest,
        end_pos: f.boats[0].true_pos(),
        min_to_moored_m: min_moored,
        passed: closest <= 3.0,
        largest_cluster: largest,
    })
}

/// The plain-FOLLOW scenario's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowReport {
    /// The offset boat 2 was given (forward, starboard of boat 1), m.
    pub offset: (f64, f64),
    /// Its error against boat 1's true position and heading while boat 1
    /// sails straight: RMS and largest, m.
    pub rms_m: f64,
    pub max_m: f64,
    pub samples: usize,
    /// Every reply of boat 2 to the ground station was ACCEPTED.
    pub accepted: bool,
    pub min_separation_m: f64,
}

/// Boat 2, given FOLL_ENABLE 1, FOLL_SYSID 1 and an offset 6 m behind and
/// 5 m to starboard of boat 1's heading (FOLL_OFS_TYPE 1) by PARAM_SET and
/// put in FOLLOW by DO_SET_MODE, follows boat 1, which a ground station
/// sends 400 m north in GUIDED (DO_REPOSITION).
pub fn plain_follow(seed: u64, net: NetConfig) -> Result<FollowReport, String> {
    let home = crate::track_report::HOME;
    let boats = vec![BoatSpec::at(0.0, 0.0, 0.0), BoatSpec::at(-10.0, 8.0, 0.0)];
    let mut f = Flotilla::new(&FlotillaConfig {
        home,
        seed,
        net,
        boats,
    })?;
    f.run_for(SETTLE_S, |_| {});
    let (ofs_x, ofs_y) = (-6.0, 5.0);
    for (name, v) in [
        ("FOLL_ENABLE", 1.0),
        ("FOLL_SYSID", 1.0),
        ("FOLL_OFS_X", ofs_x as f32),
        ("FOLL_OFS_Y", ofs_y as f32),
        ("FOLL_OFS_TYPE", 1.0),
    ] {
        f.gcs_send(1, &param_set(2, name, v));
    }
    let p = f.boats[1].autopilot().params();
    let set_ok = p.get("FOLL_SYSID") == 1.0 && p.get("FOLL_OFS_TYPE") == 1.0;
    // Boat 1 to 400 m north in GUIDED.
    let target = f.boats[0].sim.frame().to_geo(Ned {
        north: 400.0,
        east: 0.0,
        down: 0.0,
    });
    let (x, y) = target.to_e7();
    for msg in [
        command_long(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2: 1.0,
            param4: f32::NAN,
            x,
            y,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ..COMMAND_INT_DATA::DEFAULT
        }),
    ] {
        f.gcs_send(0, &msg);
    }
    arm_and_follow(&mut f, 1)?;
    let accepted = set_ok
        && f.acks_from(2)
            .iter()
            .all(|r| *r == MavResult::MAV_RESULT_ACCEPTED)
        && f.acks_from(1)
            .iter()
            .all(|r| *r == MavResult::MAV_RESULT_ACCEPTED);
    let mut sq = Vec::new();
    let mut min_sep = f64::INFINITY;
    let t0 = f.t();
    f.run_until(600.0, |f| {
        let l = &f.boats[0];
        let p1 = l.true_pos();
        min_sep = min_sep.min((f.boats[1].true_pos() - p1).norm());
        // Once boat 1 is under way and boat 2 has closed up: 60 s on,
        // until boat 1 nears its point.
        if f.t() - t0 > 60.0 && p1.x < 380.0 {
            let slot = p1 + Offset::heading(ofs_x, ofs_y).to_ned(l.truth().eta[4]);
            sq.push((slot - f.boats[1].true_pos()).norm());
        }
        p1.x >= 380.0
    });
    Ok(FollowReport {
        offset: (ofs_x, ofs_y),
        rms_m: rms(&sq),
        max_m: sq.iter().copied().fold(0.0, f64::max),
        samples: sq.len(),
        accepted,
        min_separation_m: min_sep,
    })
}

/// One seeded batch run's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchRun {
    pub seed: u64,
    pub loss: f64,
    /// The boat blacked out, when and for how long, s.
    pub blackout: (usize, f64, f64),
    pub min_separation_m: f64,
    pub r_min_m: f64,
    /// The leader reached its last waypoint in the time allowed.
    pub finished: bool,
}

impl BatchRun {
    pub fn violated(&self) -> bool {
        self.min_separation_m < self.r_min_m
    }
}

/// The batch runs' short path: 80 m north, a 180 deg turn of the
/// planner's radius for four boats, 40 m back south.
pub fn batch_path() -> Vec<Vector2<f64>> {
    let r = 22.0;
    let mut w = vec![Vector2::new(0.0, 0.0), Vector2::new(80.0, 0.0)];
    for k in 1..=36 {
        let a = (k as f64 * 5.0).to_radians();
        w.push(Vector2::new(80.0 + r * a.sin(), r - r * a.cos()));
    }
    w.push(Vector2::new(40.0, 2.0 * r));
    w
}

/// Simulated time a batch run may take, s.
pub const BATCH_RUN_S: f64 = 360.0;

/// One batch run: four boats in random places and headings in a 50 x 50 m
/// box behind the start (at least 8 m apart), message loss drawn from
/// 0..30 %, one boat's radio dead for 10..40 s at a random time in the
/// first 150 s; the potential-field formation forms up and sails
/// [`batch_path`]. Every separation is checked at 20 Hz.
/// A batch run's draws: message loss, and the boat blacked out, when and
/// for how long (s).
pub type BatchDraws = (f64, (usize, f64, f64));

/// A batch run's flotilla, in FOLLOW, with its draws.
pub fn batch_setup(seed: u64) -> Result<(Flotilla, BatchDraws), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xBA7C_0000);
    let loss = rng.gen_range(0.0..0.3);
    let mut pts: Vec<Vector2<f64>> = Vec::new();
    while pts.len() < SHIPS {
        let p = Vector2::new(rng.gen_range(-60.0..-10.0), rng.gen_range(-25.0..25.0));
        if pts.iter().all(|q| (p - q).norm() >= 8.0) {
            pts.push(p);
        }
    }
    let victim = rng.gen_range(0..SHIPS);
    let b_start = SETTLE_S + rng.gen_range(20.0..150.0);
    let b_len = rng.gen_range(10.0..40.0);
    let lateral = [-12.0, -4.0, 4.0, 12.0];
    let boats = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut b = BoatSpec::at(
                p.x,
                p.y,
                rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            b.params = formation_params();
            if i == victim {
                b.failures.push(Failure::Blackout {
                    start: b_start,
                    end: b_start + b_len,
                });
            }
            b
        })
        .collect();
    let home = crate::track_report::HOME;
    let mut f = Flotilla::new(&FlotillaConfig {
        home,
        seed,
        net: NetConfig {
            loss,
            ..NetConfig::default()
        },
        boats,
    })?;
    let slots = leader_slots(Layout::PotentialField, &lateral, 0.0);
    let vl = VirtualLeader::new(
        VlConfig::new(FORMATION_ID, CRUISE_M_S, slots),
        LocalFrame::new(home),
        batch_path(),
        0.0,
    )
    .map_err(|e| e.to_string())?;
    let assignments = (0..SHIPS)
        .map(|i| assignment(Layout::PotentialField, &lateral, i, 0.0))
        .collect();
    f.set_coordinator(vl, assignments);
    f.run_for(SETTLE_S, |_| {});
    for i in 0..SHIPS {
        arm_and_follow(&mut f, i)?;
    }
    Ok((f, (loss, (victim, b_start, b_len))))
}

pub fn batch_run(seed: u64) -> Result<BatchRun, String> {
    let (mut f, (loss, blackout)) = batch_setup(seed)?;
    let r_min = f64::from(f.boats[0].autopilot().params().get("FORM_R_MIN"));
    let mut min_sep = f.min_separation().0;
    let finished = f.run_until(BATCH_RUN_S, |f| {
        min_sep = min_sep.min(f.min_separation().0);
        f.coordinator
            .as_ref()
            .is_some_and(|c| c.leader.phase() == LeaderPhase::Done)
    });
    Ok(BatchRun {
        seed,
        loss,
        blackout,
        min_separation_m: min_sep,
        r_min_m: r_min,
        finished,
    })
}

/// The batch: `runs` runs from `first_seed` on, spread over `threads`.
pub fn batch(first_seed: u64, runs: usize, threads: usize) -> Result<Vec<BatchRun>, String> {
    seeded_runs(first_seed, runs, threads, batch_run)
}

/// `run` of each seed from `first_seed` on, `runs` of them, spread over
/// `threads`, in seed order; the first error ends the batch.
pub fn seeded_runs<T: Send>(
    first_seed: u64,
    runs: usize,
    threads: usize,
    run: impl Fn(u64) -> Result<T, String> + Sync,
) -> Result<Vec<T>, String> {
    let threads = threads.clamp(1, 64);
    let seeds: Vec<u64> = (0..runs as u64).map(|k| first_seed + k).collect();
    let chunks: Vec<&[u64]> = seeds.chunks(runs.div_ceil(threads).max(1)).collect();
    let run = &run;
    // Chunks are consecutive seeds, joined in order: the result is in
    // seed order.
    let results: Vec<Result<Vec<T>, String>> = std::thread::scope(|s| {
        let hs: Vec<_> = chunks
            .iter()
            .map(|c| s.spawn(move || c.iter().map(|&k| run(k)).collect()))
            .collect();
        hs.into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a batch thread panicked".into()))
            })
            .collect()
    });
    let mut out = Vec::with_capacity(runs);
    for r in results {
        out.extend(r?);
    }
    Ok(out)
}

/// Every figure of the report.
#[derive(Debug, Clone)]
pub struct FormationReport {
    pub seed: u64,
    pub lawnmower: Lawnmower,
    pub field: LawnmowerReport,
    pub echelon: LawnmowerReport,
    pub duckling: LawnmowerReport,
    pub blackout: LawnmowerReport,
    pub stop_dead: LawnmowerReport,
    pub minimum_without: LocalMinimumReport,
    pub minimum_with: LocalMinimumReport,
    pub follow: FollowReport,
    pub batch: Vec<BatchRun>,
    /// Wall time of the batch, s (measured by the caller, which may).
    pub batch_wall_s: Option<f64>,
}

/// Length of the leader path sailed by the failure scenarios, m.
pub const FAILURE_PATH_M: f64 = 1200.0;
/// The failure comes this long after the leader starts, s.
pub const FAILURE_AFTER_S: f64 = 150.0;

/// The failure scenarios: boat 2 of the potential-field formation.
pub fn failure_spec(seed: u64, kind: FailureKind) -> LawnmowerSpec {
    LawnmowerSpec {
        length_m: Some(FAILURE_PATH_M),
        failure: Some((1, kind, FAILURE_AFTER_S)),
        ..LawnmowerSpec::new(Layout::PotentialField, seed)
    }
}

impl FormationReport {
    /// Each target with its figure and whether it is met.
    pub fn checks(&self) -> Vec<(String, bool)> {
        let f = &self.field;
        let mut c = vec![
            (
                format!(
                    "potential field: formation error RMS on straight legs {:.3} m <= {} m",
                    f.all.straight_rms(),
                    target::STRAIGHT_RMS_M
                ),
                f.all.straight_rms() <= target::STRAIGHT_RMS_M && !f.all.straight.is_empty(),
            ),
            (
                format!(
                    "potential field: 95th percentile in turns {:.3} m <= {} m",
                    f.all.turn_p95(),
                    target::TURN_P95_M
                ),
                f.all.turn_p95() <= target::TURN_P95_M && !f.all.turn.is_empty(),
            ),
            (
                format!(
                    "potential field: closest two boats {:.2} m >= safety radius {} m",
                    f.min_separation_m, f.r_min_m
                ),
                f.min_separation_m >= f.r_min_m,
            ),
            (
                format!(
                    "potential field: the whole lawnmower sailed ({:.0} m)",
                    f.path_m
                ),
                f.finished,
            ),
        ];
        for (name, r) in [("blackout", &self.blackout), ("stop dead", &self.stop_dead)] {
            c.push((
                format!(
                    "{name}: the others keep formation, RMS on straight legs {:.3} m <= {} m, turns p95 {:.3} m <= {} m",
                    r.all.straight_rms(),
                    target::STRAIGHT_RMS_M,
                    r.all.turn_p95(),
                    target::TURN_P95_M
                ),
                r.all.straight_rms() <= target::STRAIGHT_RMS_M
                    && r.all.turn_p95() <= target::TURN_P95_M
                    && r.finished,
            ));
            c.push((
                format!(
                    "{name}: the others keep clear, closest to it {:.2} m, to each other {:.2} m, >= {} m",
                    r.min_to_failed_m, r.min_separation_m, r.r_min_m
                ),
                r.min_to_failed_m >= r.r_min_m && r.min_separation_m >= r.r_min_m,
            ));
        }
        let (a, b) = (&self.minimum_without, &self.minimum_with);
        c.push((
            format!(
                "local minimum (fig. 7.4): without clustering stuck {:.1} m from its slot; with it passes ({:.1} m)",
                a.closest_to_slot_m, b.closest_to_slot_m
            ),
            !a.passed && b.passed,
        ));
        c.push((
            format!(
                "local minimum: clear of the moored boats by {:.2} m / {:.2} m (>= {} m)",
                a.min_to_moored_m, b.min_to_moored_m, f.r_min_m
            ),
            a.min_to_moored_m >= f.r_min_m && b.min_to_moored_m >= f.r_min_m,
        ));
        let p = &self.follow;
        c.push((
            format!(
                "FOLLOW with FOLL_SYSID 1, FOLL_OFS {} / {} m, FOLL_OFS_TYPE 1: error RMS {:.3} m, max {:.3} m ({} samples), every command accepted",
                p.offset.0, p.offset.1, p.rms_m, p.max_m, p.samples
            ),
            p.accepted && p.samples > 1000 && p.rms_m <= 1.0,
        ));
        let bad = self.batch.iter().filter(|r| r.violated()).count();
        let worst = self
            .batch
            .iter()
            .map(|r| r.min_separation_m)
            .fold(f64::INFINITY, f64::min);
        c.push((
            format!(
                "{} seeded runs (random starts, 0-30 % loss, one blackout): {bad} with a separation below the safety radius (closest {worst:.2} m){}",
                self.batch.len(),
                self.batch_wall_s
                    .map_or(String::new(), |w| format!(", {w:.1} s wall time"))
            ),
            bad == 0 && !self.batch.is_empty(),
        ));
        c
    }

    pub fn all_met(&self) -> bool {
        self.checks().iter().all(|c| c.1)
    }

    pub fn format(&self) -> String {
        let mut s = String::new();
        let lm = &self.lawnmower;
        let _ = writeln!(
            s,
            "formation report, seed {} (errors on the TRUE positions; GPS 3 m^2 per axis at 5 Hz; every boat in closed loop with its MAVLink vehicle)",
            self.seed
        );
        let _ = writeln!(
            s,
            "\nlawnmower: the planner's 4-boat survey of harbour.geojson, 8 m spacing, leader path {:.0} m, {} waypoints, leader turn radius {:.1} m at {:.2} m/s, cruise {CRUISE_M_S} m/s",
            lm.length_m,
            lm.waypoints.len(),
            lm.leader_radius_m,
            lm.turn_speed_m_s
        );
        let _ = writeln!(
            s,
            "  strategy          straight RMS  turn p95  max    closest pair  duration  samples straight/turn"
        );
        for r in [&self.field, &self.echelon, &self.duckling] {
            let _ = writeln!(
                s,
                "  {:<16}  {:>10.3} m  {:>6.3} m  {:>5.2}  {:>10.2} m  {:>6.0} s  {}/{}",
                r.spec.layout.name(),
                r.all.straight_rms(),
                r.all.turn_p95(),
                r.all.max(),
                r.min_separation_m,
                r.duration_s,
                r.all.straight.len(),
                r.all.turn.len()
            );
        }
        let _ = writeln!(s, "  per boat (potential field): straight RMS / turn p95");
        for (i, b) in self.field.per_boat.iter().enumerate() {
            let _ = writeln!(
                s,
                "    boat {} (slot {:+.0} m): {:.3} m / {:.3} m",
                i + 1,
                lm.lateral_m[i],
                b.straight_rms(),
                b.turn_p95()
            );
        }
        for (name, r) in [
            ("boat 2 goes silent", &self.blackout),
            ("boat 2 stops dead", &self.stop_dead),
        ] {
            let _ = writeln!(
                s,
                "\n{name} {FAILURE_AFTER_S} s into the first {FAILURE_PATH_M} m: the others straight RMS {:.3} m, turn p95 {:.3} m; closest to it {:.2} m; closest pair of the others {:.2} m; leader finished: {}",
                r.all.straight_rms(),
                r.all.turn_p95(),
                r.min_to_failed_m,
                r.min_separation_m,
                r.finished
            );
        }
        for m in [&self.minimum_without, &self.minimum_with] {
            let _ = writeln!(
                s,
                "\nlocal minimum, clustering {}: closest to the slot {:.2} m, ended at ({:.1}, {:.1}) m, closest to a moored boat {:.2} m, largest cluster {}",
                if m.cluster { "on" } else { "off" },
                m.closest_to_slot_m,
                m.end_pos.x,
                m.end_pos.y,
                m.min_to_moored_m,
                m.largest_cluster
            );
        }
        let p = &self.follow;
        let _ = writeln!(
            s,
            "\nFOLLOW (plain ArduPilot parameters): boat 2 at {:.0} m forward, {:.0} m starboard of boat 1 in GUIDED: RMS {:.3} m, max {:.3} m, closest {:.2} m",
            p.offset.0, p.offset.1, p.rms_m, p.max_m, p.min_separation_m
        );
        if !self.batch.is_empty() {
            let fin = self.batch.iter().filter(|r| r.finished).count();
            let mut seps: Vec<f64> = self.batch.iter().map(|r| r.min_separation_m).collect();
            seps.sort_by(f64::total_cmp);
            let _ = writeln!(
                s,
                "\nbatch: {} runs, closest approach: min {:.2} m, 1st percentile {:.2} m, median {:.2} m; {} of them sailed the whole path in {BATCH_RUN_S} s",
                self.batch.len(),
                seps[0],
                percentile(&seps, 0.01),
                percentile(&seps, 0.5),
                fin
            );
            // A run that broke the radius, by its seed: rerun it alone
            // with `batch_run(seed)`.
            for r in self.batch.iter().filter(|r| r.violated()) {
                let _ = writeln!(
                    s,
                    "  below the safety radius: seed {}, loss {:.1} %, boat {} silent {:.0}-{:.0} s, closest {:.2} m",
                    r.seed,
                    100.0 * r.loss,
                    r.blackout.0 + 1,
                    r.blackout.1,
                    r.blackout.1 + r.blackout.2,
                    r.min_separation_m
                );
            }
        }
        let _ = writeln!(s, "\ntargets:");
        for (text, ok) in self.checks() {
            let _ = writeln!(s, "  [{}] {text}", if ok { "met" } else { "MISSED" });
        }
        s
    }
}

/// Runs every scenario but the batch (the caller times that one).
pub fn run_scenarios(seed: u64) -> Result<FormationReport, String> {
    let lm = harbour_lawnmower()?;
    let lawn = |layout| lawnmower(&LawnmowerSpec::new(layout, seed), &lm);
    Ok(FormationReport {
        seed,
        field: lawn(Layout::PotentialField)?,
        echelon: lawn(Layout::Echelon)?,
        duckling: lawn(Layout::Duckling)?,
        blackout: lawnmower(&failure_spec(seed, FailureKind::Blackout), &lm)?,
        stop_dead: lawnmower(&failure_spec(seed, FailureKind::StopDead), &lm)?,
        minimum_without: local_minimum(seed, false)?,
        minimum_with: local_minimum(seed, true)?,
        follow: plain_follow(seed, NetConfig::default())?,
        lawnmower: lm,
        batch: Vec::new(),
        batch_wall_s: None,
    })
}

/// Arguments of `sitl formation-report`.
#[derive(Debug, Clone, clap::Args)]
pub struct FormationReportArgs {
    /// Seed of the simulator's random streams (sensor noise, network).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seeded batch runs (random starts, loss, a blackout each).
    #[arg(long, default_value_t = 1000)]
    pub runs: usize,
    /// Threads for the batch.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// Runs every scenario and prints the report; exit code 0 when every target
/// is met, 1 otherwise.
pub fn run(args: &FormationReportArgs) -> anyhow::Result<i32> {
    let mut r = run_scenarios(args.seed).map_err(anyhow::Error::msg)?;
    // The one wall-clock reading: how long the batch takes, for the report.
    let t0 = std::time::Instant::now();
    r.batch = batch(args.seed * 1_000_003, args.runs, args.threads).map_err(anyhow::Error::msg)?;
    r.batch_wall_s = Some(t0.elapsed().as_secs_f64());
    print!("{}", r.format());
    Ok(if r.all_met() { 0 } else { 1 })
}
