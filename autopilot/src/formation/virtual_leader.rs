//! The virtual leader of the seed's algorithm 2: a point that sails the
//! mission's path for the formation, which keeps its slots around it. Sans-IO
//! like everything else: the coordinator (or a test) feeds it the boats'
//! [`FormationStatus`] with the time, steps it, and broadcasts the
//! [`VirtualLeaderState`] it returns.
//!
//! It sails a [`FilletPath`]: the waypoints joined by tangent arcs, so that
//! its course and turn rate are those of a path the boats can follow, and
//! every boat's slot, carried with it, traces the same path translated
//! (slots fixed in the plane) or a parallel one (slots turning with it). It
//! waits for the formation only at the start (algorithm 2's "formation is
//! ok") and after an operator's stop, never at a waypoint: a waypoint is
//! passed in the middle of its fillet. Its speed changes at a limited
//! acceleration, and it slows
//! - on arcs, to turn no faster than the boats steer (`turn_rate_max_rad_s`),
//!   and, with slots that turn with it, so that the outermost slot needs no
//!   more than the boats' top speed ([`super::speed::leader_speed_limit`]);
//! - while a boat lags behind its slot, or says it is at its speed limit;
//! - to stop at the end of the path.
//!
//! A boat whose status has not been heard for `status_timeout_s` is left
//! out of "in place" (a boat in blackout must not stop the survey).

use std::collections::BTreeMap;

use mission::geo::{LocalFrame, Ned};
use nalgebra::Vector2;

use crate::control::angle;

use super::fillet::{ArcAhead, FilletPath};
use super::geometry::{LeaderMotion, Offset, OffsetFrame};
use super::messages::{status_flags, FormationStatus, LeaderPhase, VirtualLeaderState};
use super::speed;

/// How the virtual leader moves.
#[derive(Debug, Clone, PartialEq)]
pub struct VlConfig {
    pub formation_id: u8,
    /// Speed on straight legs, m/s.
    pub cruise_m_s: f64,
    /// Largest change of speed, m/s^2.
    pub accel_m_s2: f64,
    /// The fastest the leader turns, rad/s: on an arc of radius `r` it
    /// sails at most `r` times this, so that every boat, whose slot turns
    /// at the leader's rate, steers it with room to correct (the boats'
    /// own yaw-rate limit, ATC_STR_RAT_MAX, is 15 deg/s).
    pub turn_rate_max_rad_s: f64,
    /// Fillets at waypoints are no larger than this, m.
    pub max_fillet_radius_m: f64,
    /// The most any boat can give, m/s.
    pub boat_speed_max_m_s: f64,
    /// Below this a boat steers poorly (the seed's sec. 2.1.3), m/s.
    pub boat_speed_min_m_s: f64,
    /// In place: every boat heard within `status_timeout_s` is within this
    /// of its slot, m.
    pub ok_error_m: f64,
    pub status_timeout_s: f64,
    /// The leader slows from this slot error on and stops at `stop_error_m`, m.
    pub slow_error_m: f64,
    pub stop_error_m: f64,
    /// Once under way, a boat farther than this from its slot is left out
    /// (it has stopped or is giving way far off; the others sail on), m.
    pub drop_error_m: f64,
    /// The slots, for the speed limit in turns.
    pub slots: Vec<Offset>,
}

impl VlConfig {
    /// A leader at `cruise` m/s for `slots`, with the limits of the seed's
    /// boat (top speed 1.7 m/s, a little under its 1.84 m/s at full thrust;
    /// turns at 10 deg/s, two thirds of its steering's limit).
    pub fn new(formation_id: u8, cruise_m_s: f64, slots: Vec<Offset>) -> Self {
        Self {
            formation_id,
            cruise_m_s,
            accel_m_s2: 0.05,
            turn_rate_max_rad_s: 10f64.to_radians(),
            max_fillet_radius_m: 15.0,
            boat_speed_max_m_s: 1.7,
            boat_speed_min_m_s: 0.5,
            ok_error_m: 3.0,
            status_timeout_s: 3.0,
            slow_error_m: 2.0,
            stop_error_m: 8.0,
            drop_error_m: 15.0,
            slots,
        }
    }

    /// How far outside a turn the outermost slot that turns with the leader
    /// lies, m (slots fixed in the plane trace the leader's own radius).
    fn outermost_turning(&self, starboard: bool) -> f64 {
        let turning = self
            .slots
            .iter()
            .filter(|o| o.frame == OffsetFrame::Heading)
            .map(|o| o.lateral());
        speed::outermost(turning, starboard)
    }
}

/// The end of the path is reached within this, m.
const END_M: f64 = 0.02;

/// The virtual leader.
#[derive(Debug, Clone)]
pub struct VirtualLeader {
    pub cfg: VlConfig,
    frame: LocalFrame,
    wps: Vec<Vector2<f64>>,
    path: FilletPath,
    /// Arc length sailed, m.
    s: f64,
    speed: f64,
    phase: LeaderPhase,
    /// Holding at the start, or after a stop, until the formation is in
    /// place.
    hold: bool,
    /// It has left its first waypoint.
    started: bool,
    /// Slowdown factor while a boat says it is at its limit.
    limited_scale: f64,
    statuses: BTreeMap<u8, (f64, FormationStatus)>,
    last_t: Option<f64>,
    start_t: f64,
}

/// Why a leader could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VlError {
    #[error("a virtual leader needs at least two waypoints")]
    TooFewWaypoints,
}

impl VirtualLeader {
    /// A leader waiting at the first of `waypoints` (local NED of `frame`),
    /// facing the second.
    pub fn new(
        cfg: VlConfig,
        frame: LocalFrame,
        waypoints: Vec<Vector2<f64>>,
        now: f64,
    ) -> Result<Self, VlError> {
        let mut wps: Vec<Vector2<f64>> = Vec::with_capacity(waypoints.len());
        for w in waypoints {
            if wps.last().is_none_or(|l| (w - l).norm() > 1e-3) {
                wps.push(w);
            }
        }
        if wps.len() < 2 {
            return Err(VlError::TooFewWaypoints);
        }
        let path = FilletPath::new(&wps, cfg.max_fillet_radius_m.max(1e-3));
        Ok(Self {
            cfg,
            frame,
            wps,
            path,
            s: 0.0,
            speed: 0.0,
            phase: LeaderPhase::Waiting,
            hold: true,
            started: false,
            limited_scale: 1.0,
            statuses: BTreeMap::new(),
            last_t: None,
            start_t: now,
        })
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    pub fn waypoints(&self) -> &[Vector2<f64>] {
        &self.wps
    }

    /// The path it sails.
    pub fn path(&self) -> &FilletPath {
        &self.path
    }

    /// Arc length sailed along its path, m.
    pub fn sailed_m(&self) -> f64 {
        self.s
    }

    pub fn phase(&self) -> LeaderPhase {
        self.phase
    }

    /// The waypoint it is heading for (1 until the first corner is passed;
    /// the last once done).
    pub fn segment(&self) -> usize {
        self.path.passed_count(self.s).min(self.wps.len() - 1)
    }

    /// Where it is and how it moves now, in its frame.
    pub fn motion(&self) -> LeaderMotion {
        let p = self.path.at(self.s);
        LeaderMotion {
            t: self.last_t.unwrap_or(self.start_t),
            pos: p.pos,
            vel: self.speed * Vector2::new(p.course.cos(), p.course.sin()),
            course: p.course,
            turn_rate: self.speed * p.curvature,
            accel: Vector2::zeros(),
        }
    }

    /// The operator stopped the fleet (HOLD, RTL): the leader stops where it
    /// is at once (the boats were told to stop too) and, when resumed,
    /// waits there until the formation is in place again (algorithm 2).
    pub fn stop_here(&mut self) {
        self.speed = 0.0;
        if self.phase != LeaderPhase::Done {
            self.hold = true;
            self.phase = LeaderPhase::Waiting;
        }
    }

    /// A boat's status, heard at `now`.
    pub fn handle_status(&mut self, now: f64, system_id: u8, s: &FormationStatus) {
        if s.formation_id == self.cfg.formation_id {
            self.statuses.insert(system_id, (now, *s));
        }
    }

    /// The statuses that count: heard within the timeout, and, once the
    /// leader has left its start, within `drop_error_m` of their slot.
    fn fresh(&self, now: f64) -> impl Iterator<Item = &FormationStatus> {
        let timeout = self.cfg.status_timeout_s;
        let drop = if self.started {
            self.cfg.drop_error_m
        } else {
            f64::INFINITY
        };
        self.statuses
            .values()
            .filter(move |(t, s)| now - t <= timeout && s.error_m() <= drop)
            .map(|(_, s)| s)
    }

    /// "Formation is ok": at least one boat heard, and every boat heard
    /// within the timeout is within `ok_error_m` of its slot.
    pub fn formation_ok(&self, now: f64) -> bool {
        let mut any = false;
        for s in self.fresh(now) {
            any = true;
            if s.error_m() > self.cfg.ok_error_m {
                return false;
            }
        }
        any
    }

    /// The fastest it may sail an arc: within its turn rate, and the
    /// outermost turning slot within the boats' top speed.
    fn arc_speed(&self, a: &ArcAhead) -> f64 {
        let c = &self.cfg;
        let mut v = (c.turn_rate_max_rad_s * a.radius).min(c.cruise_m_s);
        let out = c.outermost_turning(a.starboard);
        if out > 0.0 {
            v = v.min(speed::leader_speed_limit(
                a.radius,
                out,
                c.boat_speed_max_m_s,
            ));
        }
        v
    }

    /// The fastest it may go from arc length `s` on: the arcs ahead (and
    /// the one it is on), the end of the path, and the boats' lag.
    fn allowed_speed(&self, now: f64, s: f64) -> f64 {
        if self.hold {
            return 0.0;
        }
        let c = &self.cfg;
        let a = c.accel_m_s2;
        let preview = c.cruise_m_s * c.cruise_m_s / (2.0 * a) + 20.0;
        let mut v = c.cruise_m_s;
        for arc in self.path.arcs_ahead(s, preview) {
            let va = self.arc_speed(&arc);
            let ahead = (arc.s0 - s).max(0.0);
            v = v.min((va * va + 2.0 * a * ahead).sqrt());
        }
        let left = (self.path.length() - s).max(0.0);
        v = v.min((2.0 * a * left).sqrt());
        // Slow for a boat that lags or is at its limit.
        let worst = self.fresh(now).map(|s| s.error_m()).fold(0.0, f64::max);
        let lag = if worst <= c.slow_error_m {
            1.0
        } else {
            (1.0 - (worst - c.slow_error_m) / (c.stop_error_m - c.slow_error_m).max(1e-6))
                .clamp(0.0, 1.0)
        };
        v * lag * self.limited_scale
    }

    /// Advances to `now` and returns the state to broadcast.
    pub fn step(&mut self, now: f64) -> VirtualLeaderState {
        let dt = match self.last_t {
            Some(t) if now > t => (now - t).min(0.5),
            _ => 0.0,
        };
        self.last_t = Some(now);
        let limited = self.fresh(now).any(|s| s.has(status_flags::SPEED_LIMITED));
        self.limited_scale = if limited {
            (self.limited_scale - 0.05 * dt).max(0.5)
        } else {
            (self.limited_scale + 0.05 * dt).min(1.0)
        };
        if self.hold && self.phase != LeaderPhase::Done && self.formation_ok(now) {
            self.hold = false;
            self.started = true;
        }
        let a = self.cfg.accel_m_s2 * dt;
        // Planned from where this step may take it, so that it is within
        // every limit at the end of the step, not only at its start.
        let reach = (self.s + (self.speed + a) * dt).min(self.path.length());
        let target = match self.phase {
            LeaderPhase::Done => 0.0,
            _ => self.allowed_speed(now, reach),
        };
        self.speed = (self.speed + (target - self.speed).clamp(-a, a)).max(0.0);
        self.s = (self.s + self.speed * dt).min(self.path.length());
        if self.phase != LeaderPhase::Done {
            if self.started && self.path.length() - self.s <= END_M {
                self.s = self.path.length();
                self.speed = 0.0;
                self.phase = LeaderPhase::Done;
            } else if self.speed > 1e-3 || target > 1e-3 {
                self.phase = LeaderPhase::Moving;
            } else {
                self.phase = LeaderPhase::Waiting;
            }
        }
        self.state(now)
    }

    /// The state as broadcast.
    pub fn state(&self, now: f64) -> VirtualLeaderState {
        let v = self.motion();
        let g = self.frame.to_geo(Ned {
            north: v.pos.x,
            east: v.pos.y,
            down: 0.0,
        });
        let (lat_e7, lon_e7) = g.to_e7();
        let speed = self.speed;
        let need = if v.turn_rate.abs() > 1e-6 {
            let r = speed / v.turn_rate.abs();
            let out = self.cfg.outermost_turning(v.turn_rate > 0.0);
            speed::slot_speed(speed, r, out)
        } else {
            speed
        };
        VirtualLeaderState {
            time_ms: ((now - self.start_t).max(0.0) * 1000.0) as u32,
            formation_id: self.cfg.formation_id,
            lat_e7,
            lon_e7,
            vn: v.vel.x as f32,
            ve: v.vel.y as f32,
            course: angle::wrap_2pi(v.course) as f32,
            turn_rate: v.turn_rate as f32,
            speed_limit: need as f32,
            segment: self.segment().min(u16::MAX as usize) as u16,
            phase: self.phase,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission::geo::Geo;

    const HOME: Geo = Geo::new(57.0, 10.0, 0.0);

    fn status(error: f64) -> FormationStatus {
        FormationStatus {
            formation_id: 1,
            slot: 0,
            error_n: error as f32,
            error_e: 0.0,
            speed_demand: 1.0,
            flags: 0,
        }
    }

    fn leader(wps: Vec<Vector2<f64>>) -> VirtualLeader {
        let slots = vec![Offset::heading(0.0, -12.0), Offset::heading(0.0, 12.0)];
        VirtualLeader::new(
            VlConfig::new(1, 1.5, slots),
            LocalFrame::new(HOME),
            wps,
            0.0,
        )
        .unwrap()
    }

    #[test]
    fn it_waits_at_the_start_until_the_formation_is_in_place() {
        let mut vl = leader(vec![Vector2::zeros(), Vector2::new(200.0, 0.0)]);
        let mut t = 0.0;
        for _ in 0..200 {
            t += 0.1;
            vl.handle_status(t, 2, &status(10.0));
            vl.step(t);
        }
        assert_eq!(vl.phase(), LeaderPhase::Waiting);
        assert_eq!(vl.motion().pos, Vector2::zeros());
        for _ in 0..400 {
            t += 0.1;
            vl.handle_status(t, 2, &status(0.5));
            vl.step(t);
        }
        assert_eq!(vl.phase(), LeaderPhase::Moving);
        assert!(vl.motion().speed() > 1.0, "{}", vl.motion().speed());
        assert!(vl.motion().speed() <= 1.5 + 1e-9);
        // A boat not heard for the timeout no longer holds it back.
        let mut quiet = leader(vec![Vector2::zeros(), Vector2::new(200.0, 0.0)]);
        quiet.handle_status(0.0, 2, &status(10.0));
        quiet.handle_status(10.0, 3, &status(0.2));
        assert!(quiet.formation_ok(10.0));
    }

    /// The distance from `p` to the polyline `wps`.
    fn off_polyline(wps: &[Vector2<f64>], p: Vector2<f64>) -> f64 {
        wps.windows(2)
            .map(|w| {
                let d = w[1] - w[0];
                let u = ((p - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                (w[0] + d * u - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn it_sails_a_chopped_arc_on_the_arc_and_slows_for_the_outer_slot() {
        // North 100 m, a quarter circle of 25 m radius to starboard (in
        // chords of 5 deg, as a planner's arc arrives), then east 100 m:
        // the port slot (12 m, turning with the leader) is outside.
        let mut wps = vec![Vector2::zeros()];
        for k in 0..=18 {
            let a = (k as f64 * 5.0).to_radians();
            wps.push(Vector2::new(100.0 + 25.0 * a.sin(), 25.0 - 25.0 * a.cos()));
        }
        wps.push(Vector2::new(125.0, 125.0));
        let mut vl = leader(wps.clone());
        vl.cfg.max_fillet_radius_m = 30.0;
        vl.path = FilletPath::new(&wps, 30.0);
        let (mut t, mut min_turn_speed, mut off) = (0.0, f64::INFINITY, 0.0f64);
        let (mut max_slot, mut min_inner) = (0.0f64, f64::INFINITY);
        let mut wobble = 0.0f64;
        while vl.phase() != LeaderPhase::Done && t < 400.0 {
            t += 0.05;
            vl.handle_status(t, 2, &status(0.3));
            let s = vl.step(t);
            let m = vl.motion();
            off = off.max(off_polyline(&wps, m.pos));
            // On the last 60 m of the eastward leg: straight, no wobble.
            if m.pos.y > 65.0 && m.pos.y < 125.0 {
                wobble = wobble.max(s.turn_rate.abs() as f64);
            }
            if s.turn_rate.abs() > 0.01 {
                min_turn_speed = min_turn_speed.min(m.speed());
                let (_, v) = m.slot(&Offset::heading(0.0, -12.0));
                max_slot = max_slot.max(v.norm());
                // The inner slot never moves backwards.
                let (_, vi) = m.slot(&Offset::heading(0.0, 12.0));
                min_inner = min_inner.min(vi.dot(&m.vel) / m.speed().max(1e-9));
            }
        }
        let end = vl.motion().pos;
        assert_eq!(vl.phase(), LeaderPhase::Done, "at {end} after {t} s");
        assert!((end - Vector2::new(125.0, 125.0)).norm() < 1e-6, "{end}");
        // On the path the waypoints draw: the chords' sagitta is 0.024 m.
        assert!(off < 0.05, "{off}");
        // The outer slot never needs more than the boats' top speed.
        assert!(max_slot <= 1.7 + 1e-6, "{max_slot}");
        assert!(min_inner > 0.0, "{min_inner}");
        assert!(wobble < 1e-9, "turn rate on the straight leg {wobble}");
        assert!(min_turn_speed < 1.5);
    }

    #[test]
    fn slots_fixed_in_the_plane_turn_at_the_leaders_rate_on_its_radius() {
        // Two lines 8 m apart joined by a U-turn of 4 m: at 10 deg/s the
        // leader sails it at 0.70 m/s.
        let r = 4.0;
        let mut wps = vec![Vector2::new(-60.0, 0.0)];
        for k in 0..=36 {
            let a = (k as f64 * 5.0).to_radians();
            wps.push(Vector2::new(r * a.sin(), r - r * a.cos()));
        }
        wps.push(Vector2::new(-60.0, 2.0 * r));
        let slots = vec![Offset::ned(0.0, -12.0), Offset::ned(0.0, 12.0)];
        let mut vl = VirtualLeader::new(
            VlConfig::new(1, 1.5, slots),
            LocalFrame::new(HOME),
            wps.clone(),
            0.0,
        )
        .unwrap();
        let (mut t, mut min_v, mut max_rate) = (0.0, f64::INFINITY, 0.0f64);
        let mut cruising = false;
        while vl.phase() != LeaderPhase::Done && t < 400.0 {
            t += 0.05;
            vl.handle_status(t, 2, &status(0.3));
            let s = vl.step(t);
            let m = vl.motion();
            cruising |= m.speed() > 1.49;
            if cruising && m.pos.x > -30.0 {
                min_v = min_v.min(m.speed());
                max_rate = max_rate.max(s.turn_rate.abs() as f64);
                // Fixed slots need the leader's own speed, no more.
                assert!((s.speed_limit as f64 - m.speed()).abs() < 1e-5);
            }
        }
        assert_eq!(vl.phase(), LeaderPhase::Done);
        assert!(cruising);
        // Never faster than 10 deg/s...
        let rate = 10f64.to_radians();
        assert!(max_rate <= rate + 1e-6, "{max_rate}");
        // ...at the speed that gives it on this (filleted) 4 m arc.
        assert!(min_v > rate * 3.9 && min_v < rate * 4.0 + 1e-6, "{min_v}");
    }

    #[test]
    fn it_never_waits_at_a_waypoint_but_slows_for_a_boat_behind_and_stops_for_one_far_behind() {
        let wps = vec![
            Vector2::zeros(),
            Vector2::new(50.0, 0.0),
            Vector2::new(100.0, 0.0),
        ];
        let mut vl = leader(wps);
        let mut t = 0.0;
        // In place until it is moving, then one boat drops 4 m behind.
        while vl.motion().speed() < 1.0 {
            t += 0.1;
            vl.handle_status(t, 2, &status(0.2));
            vl.step(t);
        }
        for _ in 0..600 {
            t += 0.1;
            vl.handle_status(t, 2, &status(4.0));
            vl.step(t);
        }
        // 4 m is a third of the way from slowing (2 m) to stopping (8 m).
        let v = vl.motion().speed();
        assert!((v - 1.0).abs() < 0.02, "{v}");
        assert_eq!(vl.phase(), LeaderPhase::Moving);
        assert_eq!(vl.segment(), 2, "past the middle waypoint without a wait");
        // A boat 9 m behind stops it where it is.
        for _ in 0..600 {
            t += 0.1;
            vl.handle_status(t, 2, &status(9.0));
            vl.step(t);
        }
        assert_eq!(vl.motion().speed(), 0.0);
        assert_eq!(vl.phase(), LeaderPhase::Waiting);
        let x = vl.motion().pos.x;
        assert!(x > 50.0 && x < 100.0, "{x}");
    }
}
