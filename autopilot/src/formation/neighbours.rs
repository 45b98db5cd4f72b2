//! The other systems a boat hears: where they are, from their
//! GLOBAL_POSITION_INT, FOLLOW_TARGET or virtual-leader state.
//!
//! A neighbour heard within the timeout is an agent at its last position
//! carried forward with its velocity. One not heard for longer is never
//! dropped: it becomes an obstacle. The model is the seed's blackout (sec.
//! 2.1.2: a boat that loses power and drifts): it coasts from its last
//! position with its last velocity, slowing with the hull's surge time
//! constant (`p + v tau (1 - exp(-age / tau))`), and the radius it adds to
//! the safety radius grows with the age of the position at FORM_NBR_GROW,
//! up to FORM_NBR_RMAX.

use std::collections::BTreeMap;

use mission::geo::{Geo, LocalFrame};
use nalgebra::Vector2;

use super::field::{Repulsor, RepulsorKind};
use super::geometry::LeaderMotion;
use super::messages::{LeaderPhase, VirtualLeaderState};

/// Which message a report came from, in increasing precedence: once a
/// system has sent a richer kind, the poorer ones from it are ignored
/// (ArduPilot: "once FOLLOW_TARGET is seen, it wins").
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ReportKind {
    GlobalPosition,
    FollowTarget,
    VirtualLeader,
}

/// One position report of another system, as the vehicle decoded it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeerReport {
    pub system_id: u8,
    pub kind: ReportKind,
    pub geo: Geo,
    /// Velocity over ground north, east, m/s.
    pub vel_ne: [f64; 2],
    /// Heading or course, rad from north, when the sender knows it.
    pub heading: Option<f64>,
    /// Turn rate, rad/s, when the sender gives it (FOLLOW_TARGET rates,
    /// the virtual leader's turn rate).
    pub turn_rate: Option<f64>,
    /// Acceleration north, east, m/s^2, when the sender gives it.
    pub accel_ne: Option<[f64; 2]>,
}

impl PeerReport {
    /// A virtual leader's state as a report.
    pub fn from_leader_state(system_id: u8, s: &VirtualLeaderState) -> Self {
        Self {
            system_id,
            kind: ReportKind::VirtualLeader,
            geo: s.geo(),
            vel_ne: [f64::from(s.vn), f64::from(s.ve)],
            heading: Some(f64::from(s.course)),
            turn_rate: Some(f64::from(s.turn_rate)),
            accel_ne: None,
        }
    }
}

/// What is known of one other system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub report: PeerReport,
    /// When the report was heard, s (this boat's clock).
    pub heard_t: f64,
    /// When this system was first heard, s.
    pub first_t: f64,
    /// Heading and turn rate smoothed from successive headings (an
    /// alpha-beta tracker), for senders that give no turn rate: a boat's
    /// heading wobbles with its steering, and a slot 24 m abeam swings
    /// with it. rad, rad/s.
    pub est_heading: Option<f64>,
    pub est_turn_rate: f64,
    /// The richest kind heard from it so far.
    pub best_kind: ReportKind,
    /// The virtual leader's phase, when it is one.
    pub phase: Option<LeaderPhase>,
}

/// Gains of the heading tracker per report (10 Hz reports: about 1 s to
/// follow a heading step, 5 s for the turn rate).
const TRACK_ALPHA: f64 = 0.2;
const TRACK_BETA: f64 = 0.01;
/// Largest turn rate the tracker believes, rad/s.
const TRACK_RATE_MAX: f64 = 0.5;
/// Reports closer together than this do not update the tracker, s.
const TURN_RATE_MIN_DT_S: f64 = 0.02;

impl Neighbour {
    /// The report's turn rate, or the estimate.
    pub fn turn_rate(&self) -> f64 {
        self.report.turn_rate.unwrap_or(self.est_turn_rate)
    }

    /// Its motion as last heard, in `frame` (not carried forward).
    pub fn motion(&self, frame: &LocalFrame) -> LeaderMotion {
        let n = frame.to_ned(Geo::new(
            self.report.geo.lat_deg,
            self.report.geo.lon_deg,
            0.0,
        ));
        let vel = Vector2::new(self.report.vel_ne[0], self.report.vel_ne[1]);
        let heading = match self.report.turn_rate {
            Some(_) => self.report.heading,
            None => self.est_heading.or(self.report.heading),
        };
        let course = heading.unwrap_or_else(|| {
            if vel.norm() > 0.1 {
                vel.y.atan2(vel.x)
            } else {
                0.0
            }
        });
        LeaderMotion {
            t: self.heard_t,
            pos: Vector2::new(n.north, n.east),
            vel,
            course,
            turn_rate: self.turn_rate(),
            accel: self
                .report
                .accel_ne
                .map_or(Vector2::zeros(), |a| Vector2::new(a[0], a[1])),
        }
    }

    pub fn age(&self, now: f64) -> f64 {
        (now - self.heard_t).max(0.0)
    }
}

/// How heard systems turn into agents and obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourRules {
    /// Not heard for longer than this: an obstacle, s (FORM_NBR_TOUT).
    pub timeout_s: f64,
    /// Growth of an obstacle's radius with its position's age, m/s (FORM_NBR_GROW).
    pub grow_m_s: f64,
    /// Largest radius an obstacle adds, m (FORM_NBR_RMAX).
    pub max_extra_m: f64,
    /// Surge time constant of a coasting hull, s (the model's m / X_u).
    pub coast_tau_s: f64,
}

/// A neighbour as the field sees it now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub system_id: u8,
    pub pos: Vector2<f64>,
    pub vel: Vector2<f64>,
    /// Heard within the timeout.
    pub fresh: bool,
    pub age_s: f64,
    pub repulsor: Repulsor,
}

impl NeighbourRules {
    /// Where `n` is taken to be at `now`, and what it repels with.
    pub fn see(&self, n: &Neighbour, frame: &LocalFrame, now: f64) -> Seen {
        let m = n.motion(frame);
        let age = n.age(now);
        if age <= self.timeout_s {
            let e = m.extrapolate(now, self.timeout_s);
            Seen {
                system_id: n.report.system_id,
                pos: e.pos,
                vel: e.vel,
                fresh: true,
                age_s: age,
                repulsor: Repulsor {
                    pos: e.pos,
                    vel: e.vel,
                    extra_radius: 0.0,
                    kind: RepulsorKind::Agent,
                },
            }
        } else {
            let tau = self.coast_tau_s.max(1e-3);
            let pos = m.pos + m.vel * tau * (1.0 - (-age / tau).exp());
            let extra = (self.grow_m_s * age).min(self.max_extra_m).max(0.0);
            let vel = m.vel * (-age / tau).exp();
            Seen {
                system_id: n.report.system_id,
                pos,
                vel,
                fresh: false,
                age_s: age,
                repulsor: Repulsor {
                    pos,
                    vel,
                    extra_radius: extra,
                    kind: RepulsorKind::Obstacle,
                },
            }
        }
    }
}

/// The table of heard systems.
#[derive(Debug, Clone, Default)]
pub struct Neighbours {
    by_id: BTreeMap<u8, Neighbour>,
}

impl Neighbours {
    /// Records a report heard at `now`. A poorer kind than one already
    /// heard from the same system is ignored.
    pub fn heard(&mut self, now: f64, r: &PeerReport, phase: Option<LeaderPhase>) {
        if !(r.geo.lat_deg.is_finite() && r.geo.lon_deg.is_finite())
            || r.vel_ne.iter().any(|v| !v.is_finite())
        {
            return;
        }
        match self.by_id.get_mut(&r.system_id) {
            None => {
                self.by_id.insert(
                    r.system_id,
                    Neighbour {
                        report: *r,
                        heard_t: now,
                        first_t: now,
                        est_heading: r.heading,
                        est_turn_rate: 0.0,
                        best_kind: r.kind,
                        phase,
                    },
                );
            }
            Some(n) => {
                if r.kind < n.best_kind {
                    return;
                }
                let dt = now - n.heard_t;
                match (r.heading, n.est_heading) {
                    (Some(h), Some(est)) if dt >= TURN_RATE_MIN_DT_S => {
                        let predicted = est + n.est_turn_rate * dt;
                        let residual = crate::control::angle::diff(h, predicted);
                        n.est_heading = Some(crate::control::angle::wrap_pi(
                            predicted + TRACK_ALPHA * residual,
                        ));
                        n.est_turn_rate = (n.est_turn_rate + TRACK_BETA * residual / dt)
                            .clamp(-TRACK_RATE_MAX, TRACK_RATE_MAX);
                    }
                    (Some(h), None) => n.est_heading = Some(h),
                    (None, _) => n.est_heading = None,
                    _ => {}
                }
                n.report = *r;
                n.heard_t = now;
                n.best_kind = r.kind;
                if phase.is_some() {
                    n.phase = phase;
                }
            }
        }
    }

    pub fn get(&self, system_id: u8) -> Option<&Neighbour> {
        self.by_id.get(&system_id)
    }

    pub fn iter(&self) -> impl Iterator<Item = &Neighbour> {
        self.by_id.values()
    }

    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: Geo = Geo::new(57.0, 10.0, 0.0);

    fn report(id: u8, kind: ReportKind, north: f64, vel: [f64; 2]) -> PeerReport {
        let frame = LocalFrame::new(HOME);
        PeerReport {
            system_id: id,
            kind,
            geo: frame.to_geo(mission::geo::Ned {
                north,
                east: 0.0,
                down: 0.0,
            }),
            vel_ne: vel,
            heading: Some(0.0),
            turn_rate: None,
            accel_ne: None,
        }
    }

    fn rules() -> NeighbourRules {
        NeighbourRules {
            timeout_s: 2.0,
            grow_m_s: 0.5,
            max_extra_m: 10.0,
            coast_tau_s: 4.5,
        }
    }

    #[test]
    fn a_fresh_neighbour_is_an_agent_carried_forward() {
        let frame = LocalFrame::new(HOME);
        let mut t = Neighbours::default();
        t.heard(
            10.0,
            &report(2, ReportKind::GlobalPosition, 5.0, [1.0, 0.0]),
            None,
        );
        let s = rules().see(t.get(2).unwrap(), &frame, 11.0);
        assert!(s.fresh);
        assert_eq!(s.repulsor.kind, RepulsorKind::Agent);
        assert!((s.pos.x - 6.0).abs() < 1e-6, "{}", s.pos);
    }

    #[test]
    fn a_silent_neighbour_becomes_a_coasting_obstacle_whose_radius_grows() {
        let frame = LocalFrame::new(HOME);
        let mut t = Neighbours::default();
        t.heard(
            0.0,
            &report(2, ReportKind::GlobalPosition, 0.0, [1.5, 0.0]),
            None,
        );
        let r = rules();
        let s5 = r.see(t.get(2).unwrap(), &frame, 5.0);
        assert!(!s5.fresh);
        assert_eq!(s5.repulsor.kind, RepulsorKind::Obstacle);
        assert!((s5.repulsor.extra_radius - 2.5).abs() < 1e-12);
        // It coasts at most v tau = 6.75 m.
        let s60 = r.see(t.get(2).unwrap(), &frame, 60.0);
        assert!(s60.pos.x < 6.75 && s60.pos.x > 6.7, "{}", s60.pos);
        assert!(s60.pos.x > s5.pos.x);
        // The radius stops at FORM_NBR_RMAX; the obstacle is never dropped.
        assert_eq!(s60.repulsor.extra_radius, 10.0);
        let s_late = r.see(t.get(2).unwrap(), &frame, 1e6);
        assert_eq!(s_late.repulsor.kind, RepulsorKind::Obstacle);
    }

    #[test]
    fn once_follow_target_is_heard_global_position_is_ignored() {
        let mut t = Neighbours::default();
        t.heard(
            0.0,
            &report(7, ReportKind::FollowTarget, 1.0, [0.0, 0.0]),
            None,
        );
        t.heard(
            0.5,
            &report(7, ReportKind::GlobalPosition, 50.0, [0.0, 0.0]),
            None,
        );
        let n = t.get(7).unwrap();
        assert_eq!(n.heard_t, 0.0);
        assert_eq!(n.report.kind, ReportKind::FollowTarget);
        t.heard(
            1.0,
            &report(7, ReportKind::FollowTarget, 2.0, [0.0, 0.0]),
            None,
        );
        assert_eq!(t.get(7).unwrap().heard_t, 1.0);
    }

    #[test]
    fn the_turn_rate_is_estimated_from_successive_headings() {
        let mut t = Neighbours::default();
        for k in 0..100 {
            let time = k as f64 * 0.25;
            let mut r = report(3, ReportKind::GlobalPosition, 0.0, [1.0, 0.0]);
            r.heading = Some(crate::control::angle::wrap_pi(0.05 * time));
            t.heard(time, &r, None);
        }
        let w = t.get(3).unwrap().turn_rate();
        assert!((w - 0.05).abs() < 1e-3, "{w}");
        // A heading that wobbles by a degree either way at 10 Hz (as a
        // boat's does with its steering) gives a steady turn rate.
        let mut t = Neighbours::default();
        let mut worst = 0.0f64;
        for k in 0..600 {
            let time = k as f64 * 0.1;
            let mut r = report(4, ReportKind::GlobalPosition, 0.0, [1.0, 0.0]);
            r.heading = Some(1f64.to_radians() * (k as f64 * 2.399_963).sin());
            t.heard(time, &r, None);
            if k > 100 {
                worst = worst.max(t.get(4).unwrap().turn_rate().abs());
            }
        }
        assert!(worst < 0.01, "{worst}");
    }
}
