//! The virtual leader of the seed's algorithm 2: a point that moves along
//! the mission's waypoints by LOS and switches to the next waypoint only
//! when the formation is in place ("formation is ok"), otherwise it stops
//! at the waypoint and waits. Sans-IO like everything else: the coordinator
//! (or a test) feeds it the boats' [`FormationStatus`] with the time, steps
//! it, and broadcasts the [`VirtualLeaderState`] it returns.
//!
//! The point moves like a boat would, so that the slots around it move
//! smoothly: its course turns towards the LOS course at a limited rate
//! (never tighter than `min_radius_m`), its speed changes at a limited
//! acceleration, and it slows down
//! - before and through a turn, so that the outermost slot needs no more
//!   than the boats' top speed ([`super::speed::leader_speed_limit`]);
//! - while a boat lags far behind its slot, or says it is at its speed limit;
//! - to stop at the next waypoint while the formation is not in place;
//!
//! and its turn rate is limited so that, whatever the path asks, the
//! outermost slot never needs more than the boats' top speed and the
//! innermost keeps steerage way.
//!
//! A boat whose status has not been heard for `status_timeout_s` is left
//! out of "in place" (a boat in blackout must not stop the survey).

use std::collections::BTreeMap;

use mission::geo::{LocalFrame, Ned};
use nalgebra::Vector2;

use crate::control::angle;
use crate::guidance::los;

use super::geometry::{LeaderMotion, Offset};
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
    /// LOS lookahead on its path, m.
    pub lookahead_m: f64,
    /// Tightest turn, m.
    pub min_radius_m: f64,
    /// Gain from course error to turn rate, 1/s.
    pub course_gain: f64,
    /// The turn rate follows the gain's demand with this lag, s (with the
    /// LOS lookahead `Delta`, stable for a lag under `Delta / v`).
    pub turn_lag_s: f64,
    /// Largest change of turn rate, rad/s^2: a slot `d` m out changes
    /// speed by at most `d` times this per second.
    pub turn_accel_rad_s2: f64,
    /// The most any boat can give, m/s.
    pub boat_speed_max_m_s: f64,
    /// Below this a boat steers poorly (the seed's sec. 2.1.3), m/s: the
    /// leader turns no tighter than keeps the inner slot above it (or
    /// above half its own speed, when slower).
    pub boat_speed_min_m_s: f64,
    /// Waypoint acceptance radius, m.
    pub acceptance_m: f64,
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
    /// boat (top speed 1.7 m/s, a little under its 1.84 m/s at full thrust).
    pub fn new(formation_id: u8, cruise_m_s: f64, slots: Vec<Offset>) -> Self {
        Self {
            formation_id,
            cruise_m_s,
            accel_m_s2: 0.05,
            lookahead_m: 12.0,
            min_radius_m: 8.0,
            course_gain: 0.3,
            turn_lag_s: 1.0,
            turn_accel_rad_s2: 0.006,
            boat_speed_max_m_s: 1.7,
            boat_speed_min_m_s: 0.5,
            acceptance_m: 2.0,
            ok_error_m: 3.0,
            status_timeout_s: 3.0,
            slow_error_m: 2.0,
            stop_error_m: 8.0,
            drop_error_m: 15.0,
            slots,
        }
    }
}

/// Turns are slowed for as if they were this much tighter than planned.
const TURN_HEADROOM: f64 = 0.8;

/// The virtual leader.
#[derive(Debug, Clone)]
pub struct VirtualLeader {
    pub cfg: VlConfig,
    frame: LocalFrame,
    wps: Vec<Vector2<f64>>,
    /// The waypoint it is heading for (`wps[seg - 1] -> wps[seg]`).
    seg: usize,
    pos: Vector2<f64>,
    course: f64,
    speed: f64,
    turn_rate: f64,
    phase: LeaderPhase,
    /// Holding at the start or at a reached waypoint until the formation is
    /// in place.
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
        let d = wps[1] - wps[0];
        Ok(Self {
            cfg,
            frame,
            pos: wps[0],
            course: d.y.atan2(d.x),
            wps,
            seg: 1,
            speed: 0.0,
            turn_rate: 0.0,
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

    pub fn phase(&self) -> LeaderPhase {
        self.phase
    }

    pub fn segment(&self) -> usize {
        self.seg
    }

    /// Where it is and how it moves now, in its frame.
    pub fn motion(&self) -> LeaderMotion {
        LeaderMotion {
            t: self.last_t.unwrap_or(self.start_t),
            pos: self.pos,
            vel: self.speed * Vector2::new(self.course.cos(), self.course.sin()),
            course: self.course,
            turn_rate: self.turn_rate,
            accel: Vector2::zeros(),
        }
    }

    /// The operator stopped the fleet (HOLD, RTL): the leader stops where it
    /// is at once (the boats were told to stop too) and, when resumed,
    /// waits there until the formation is in place again (algorithm 2).
    pub fn stop_here(&mut self) {
        self.speed = 0.0;
        self.turn_rate = 0.0;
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

    /// The radius the leader will turn on at waypoint `k`, m (infinite
    /// for a straight continuation).
    fn radius_at(&self, k: usize) -> (f64, bool) {
        if k == 0 || k + 1 >= self.wps.len() {
            return (f64::INFINITY, true);
        }
        let a = self.wps[k] - self.wps[k - 1];
        let b = self.wps[k + 1] - self.wps[k];
        let turn = angle::diff(b.y.atan2(b.x), a.y.atan2(a.x));
        if turn.abs() < 1e-6 {
            return (f64::INFINITY, true);
        }
        let chord = a.norm().min(b.norm()).min(2.0 * self.cfg.lookahead_m);
        ((chord / turn.abs()).max(self.cfg.min_radius_m), turn > 0.0)
    }

    /// The leader speed that keeps every slot within the boats' limit on
    /// the turn at waypoint `k`.
    fn turn_speed(&self, k: usize) -> f64 {
        let (r, starboard) = self.radius_at(k);
        if !r.is_finite() {
            return self.cfg.cruise_m_s;
        }
        let out = speed::outermost(self.cfg.slots.iter().map(|o| o.lateral()), starboard);
        // Planned for a turn a fifth tighter than the path's, so that the
        // turn-rate limit leaves room to correct.
        speed::leader_speed_limit(TURN_HEADROOM * r, out, self.cfg.boat_speed_max_m_s)
            .min(self.cfg.cruise_m_s)
    }

    /// The fastest it may go now: turns ahead (and the one it is in), the
    /// end of the path, and a waypoint it must stop at.
    fn allowed_speed(&self, now: f64) -> f64 {
        if self.hold {
            return 0.0;
        }
        let a = self.cfg.accel_m_s2;
        let mut v = self.cfg.cruise_m_s;
        // Distance along the path to each waypoint ahead.
        let mut dist = (self.wps[self.seg] - self.pos).norm();
        let preview = self.cfg.cruise_m_s * self.cfg.cruise_m_s / (2.0 * a) + 20.0;
        // The turn just passed still holds while the leader is on it.
        if self.seg >= 2 {
            let back = (self.pos - self.wps[self.seg - 1]).norm();
            if back < self.cfg.lookahead_m {
                v = v.min(self.turn_speed(self.seg - 1));
            }
        }
        let ok = self.formation_ok(now);
        for k in self.seg..self.wps.len() {
            let vk = if k + 1 == self.wps.len() || (!ok && k == self.seg) {
                0.0
            } else {
                self.turn_speed(k)
            };
            v = v.min((vk * vk + 2.0 * a * dist).sqrt());
            if dist > preview {
                break;
            }
            if k + 1 < self.wps.len() {
                dist += (self.wps[k + 1] - self.wps[k]).norm();
            }
        }
        // Slow for a boat that lags or is at its limit.
        let worst = self.fresh(now).map(|s| s.error_m()).fold(0.0, f64::max);
        let c = &self.cfg;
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

        if self.phase != LeaderPhase::Done {
            self.switch_waypoints(now);
        }
        let target = match self.phase {
            LeaderPhase::Done => 0.0,
            _ => self.allowed_speed(now),
        };
        let a = self.cfg.accel_m_s2 * dt;
        self.speed = (self.speed + (target - self.speed).clamp(-a, a)).max(0.0);
        if self.phase != LeaderPhase::Done {
            self.phase = if self.speed > 1e-3 || target > 1e-3 {
                LeaderPhase::Moving
            } else {
                LeaderPhase::Waiting
            };
        }
        // LOS on the segment, the course turning at a limited rate.
        let (from, to) = (self.wps[self.seg - 1], self.wps[self.seg]);
        let pe = los::path_errors(from, to, self.pos);
        let los_course = pe.psi_p + (-pe.xtrack_m / self.cfg.lookahead_m).atan();
        let wanted = self.cfg.course_gain * angle::diff(los_course, self.course);
        let max_rate = self.max_turn_rate(wanted > 0.0);
        let target_rate = if self.phase == LeaderPhase::Moving {
            wanted.clamp(-max_rate, max_rate)
        } else {
            0.0
        };
        let da = self.cfg.turn_accel_rad_s2 * dt;
        let lagged = (target_rate - self.turn_rate) * (dt / (self.cfg.turn_lag_s + dt));
        self.turn_rate += lagged.clamp(-da, da);
        // Never beyond what the speed allows now (it may have dropped).
        let bound = self.max_turn_rate(self.turn_rate > 0.0);
        self.turn_rate = self.turn_rate.clamp(-bound, bound);
        self.course = angle::wrap_pi(self.course + self.turn_rate * dt);
        self.pos += self.speed * Vector2::new(self.course.cos(), self.course.sin()) * dt;
        self.state(now)
    }

    /// The fastest it may turn to starboard (or port) at its speed now,
    /// rad/s: no tighter than `min_radius_m`, the outermost slot within the
    /// top speed, the innermost above the steering minimum.
    fn max_turn_rate(&self, starboard: bool) -> f64 {
        let v = self.speed;
        let c = &self.cfg;
        let lateral = || c.slots.iter().map(|o| o.lateral());
        let mut w = v / c.min_radius_m.max(1e-3);
        let out = speed::outermost(lateral(), starboard);
        if out > 0.0 {
            w = w.min(((c.boat_speed_max_m_s - v) / out).max(0.0));
        }
        let inner = speed::outermost(lateral(), !starboard);
        if inner > 0.0 {
            let floor = c.boat_speed_min_m_s.min(0.5 * v);
            w = w.min(((v - floor) / inner).max(0.0));
        }
        w
    }

    fn switch_waypoints(&mut self, now: f64) {
        let ok = self.formation_ok(now);
        if self.hold {
            if !ok {
                return;
            }
            self.hold = false;
            self.started = true;
        }
        let (from, to) = (self.wps[self.seg - 1], self.wps[self.seg]);
        let pe = los::path_errors(from, to, self.pos);
        let near = (to - self.pos).norm() <= self.cfg.acceptance_m;
        let passed = pe.along_m >= pe.length_m;
        if !(near || passed) {
            return;
        }
        if self.seg + 1 == self.wps.len() {
            self.phase = LeaderPhase::Done;
            return;
        }
        if ok {
            self.seg += 1;
        } else {
            self.hold = true;
        }
    }

    /// The state as broadcast.
    pub fn state(&self, now: f64) -> VirtualLeaderState {
        let g = self.frame.to_geo(Ned {
            north: self.pos.x,
            east: self.pos.y,
            down: 0.0,
        });
        let (lat_e7, lon_e7) = g.to_e7();
        let v = self.motion();
        let need = if self.turn_rate.abs() > 1e-6 {
            let r = self.speed / self.turn_rate.abs();
            let out = speed::outermost(
                self.cfg.slots.iter().map(|o| o.lateral()),
                self.turn_rate > 0.0,
            );
            speed::slot_speed(self.speed, r, out)
        } else {
            self.speed
        };
        VirtualLeaderState {
            time_ms: ((now - self.start_t).max(0.0) * 1000.0) as u32,
            formation_id: self.cfg.formation_id,
            lat_e7,
            lon_e7,
            vn: v.vel.x as f32,
            ve: v.vel.y as f32,
            course: angle::wrap_2pi(self.course) as f32,
            turn_rate: self.turn_rate as f32,
            speed_limit: need as f32,
            segment: self.seg.min(u16::MAX as usize) as u16,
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

    #[test]
    fn it_sails_a_corner_smoothly_and_slows_for_the_outer_slot() {
        // North 100 m, a quarter circle of 25 m radius to starboard (in
        // chords of 5 deg, as a planner's arc arrives), then east 100 m:
        // the port slot (12 m) is outside.
        let mut wps = vec![Vector2::zeros()];
        for k in 0..=18 {
            let a = (k as f64 * 5.0).to_radians();
            wps.push(Vector2::new(100.0 + 25.0 * a.sin(), 25.0 - 25.0 * a.cos()));
        }
        wps.push(Vector2::new(125.0, 125.0));
        let mut vl = leader(wps);
        let (mut t, mut min_turn_speed, mut max_rate) = (0.0, f64::INFINITY, 0.0f64);
        let (mut max_slot, mut min_inner) = (0.0f64, f64::INFINITY);
        let mut wobble = 0.0f64;
        let mut last = vl.state(0.0);
        while vl.phase() != LeaderPhase::Done && t < 400.0 {
            t += 0.05;
            vl.handle_status(t, 2, &status(0.3));
            let s = vl.step(t);
            let m = vl.motion();
            max_rate = max_rate.max((s.turn_rate - last.turn_rate).abs() as f64 / 0.05);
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
            last = s;
        }
        let end = vl.motion().pos;
        assert_eq!(vl.phase(), LeaderPhase::Done, "at {end} after {t} s");
        assert!((end - Vector2::new(125.0, 125.0)).norm() < 3.0, "{end}");
        // The outer slot never needs more than the boats' top speed.
        assert!(max_slot <= 1.7 + 1e-6, "{max_slot}");
        assert!(min_inner > 0.0, "{min_inner}");
        assert!(wobble < 1e-3, "turn rate on the straight leg {wobble}");
        assert!(min_turn_speed < 1.5);
        // Turn rate changes smoothly.
        assert!(max_rate <= 0.006 + 1e-6, "{max_rate}");
    }

    #[test]
    fn it_stops_at_a_waypoint_while_a_boat_is_out_of_place() {
        let mut vl = leader(vec![
            Vector2::zeros(),
            Vector2::new(50.0, 0.0),
            Vector2::new(100.0, 0.0),
        ]);
        let mut t = 0.0;
        // In place until it is moving, then one boat drops 4 m behind.
        while vl.motion().speed() < 1.0 {
            t += 0.1;
            vl.handle_status(t, 2, &status(0.2));
            vl.step(t);
        }
        for _ in 0..3000 {
            t += 0.1;
            vl.handle_status(t, 2, &status(4.0));
            vl.step(t);
        }
        assert_eq!(vl.phase(), LeaderPhase::Waiting);
        assert_eq!(vl.segment(), 1);
        assert!((vl.motion().pos - Vector2::new(50.0, 0.0)).norm() < 2.5);
    }
}
