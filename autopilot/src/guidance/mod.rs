//! Guidance: where to steer and how fast, from the boat's state and a
//! target. Two kinds of target cover every mode:
//!
//! - [`Target::Line`]: follow the straight line between two waypoints (LOS,
//!   ILOS, or LOS on the course over ground crabbing into the navigator's
//!   current estimate, [`los`]), as RTL and GUIDED do;
//! - [`Target::Path`]: follow a mission's path through the waypoints ahead,
//!   its corners filleted and slowed for ([`path`]), as AUTO does;
//! - [`Target::Point`]: go to, or keep up with, a reference point that may
//!   move ([`point`]), as GUIDED and LOITER do with a still point;
//! - [`Target::Velocity`]: sail a velocity over ground, as FOLLOW does with
//!   the velocity its formation law asks for.
//!
//! The output is a desired heading and surge speed for the controllers, and
//! the figures NAV_CONTROLLER_OUTPUT reports. Guidance knows nothing about
//! missions or modes; [`switching`] decides when a waypoint is reached.

pub mod los;
pub mod path;
pub mod point;
pub mod switching;

use crate::control::angle;
use crate::params::{ParamDef, ParamStore};
use nalgebra::Vector2;

/// Parameters of guidance.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "WP_RADIUS",
        "m",
        0.5,
        100.0,
        2.0,
        "Waypoint acceptance radius (a mission item's param2 overrides it)",
    ),
    ParamDef::real(
        "WP_SPEED",
        "m/s",
        0.1,
        2.0,
        1.0,
        "Speed along mission lines",
    ),
    ParamDef::real(
        "LOS_LOOKAHEAD",
        "m",
        1.0,
        100.0,
        10.0,
        "LOS lookahead distance on the line",
    ),
    ParamDef::real(
        "LOS_LOOK_MIN",
        "m",
        0.5,
        100.0,
        5.0,
        "Lookahead far from the line (shrinks towards this)",
    ),
    ParamDef::real(
        "LOS_LOOK_GAMMA",
        "1/m^2",
        0.0,
        10.0,
        0.0,
        "How fast the lookahead shrinks with cross-track error (0 = constant)",
    ),
    ParamDef::int(
        "LOS_MODE",
        0.0,
        2.0,
        2.0,
        "0 plain LOS, 1 integral LOS (cancels a current's drift), 2 LOS on the course over ground, crabbing into the navigator's current estimate",
    ),
    ParamDef::real("LOS_ILOS_K", "", 0.0, 5.0, 1.0, "ILOS integral gain sigma (LOS_MODE 1)"),
    ParamDef::real(
        "LOS_CRAB_MAX",
        "deg",
        0.0,
        60.0,
        35.0,
        "Largest crab angle the ILOS integral may hold",
    ),
    ParamDef::real(
        "LOS_ILOS_RATE",
        "m/s",
        0.0,
        2.0,
        0.1,
        "ILOS integrates only while the cross-track error changes slower than this",
    ),
    ParamDef::real(
        "WP_CORNER_CUT",
        "m",
        0.1,
        20.0,
        1.0,
        "How far inside a sharp corner of a mission's path AUTO may turn (more where the corner is too sharp to turn on the boat's smallest radius)",
    ),
    ParamDef::real(
        "PT_SLOW_DIST",
        "m",
        0.5,
        50.0,
        4.0,
        "Distance scale over which a point approach slows down",
    ),
];

/// The navigation state guidance and control need, in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavState {
    /// Time of validity, s.
    pub t: f64,
    /// Position north, east of the origin, m.
    pub pos: Vector2<f64>,
    /// Heading, rad from north.
    pub psi: f64,
    /// Surge and sway velocity, m/s.
    pub u: f64,
    pub v: f64,
    /// Yaw rate, rad/s.
    pub r: f64,
    /// Estimated water current, north and east, m/s (zero when unknown).
    pub current: Vector2<f64>,
}

impl NavState {
    /// Velocity over ground, north and east, m/s: the hull's through the
    /// water turned by the heading, plus the current.
    pub fn ground_velocity(&self) -> Vector2<f64> {
        let (s, c) = self.psi.sin_cos();
        Vector2::new(c * self.u - s * self.v, s * self.u + c * self.v) + self.current
    }
}

/// What guidance is asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Follow the line `from -> to` (north, east m) at `speed` m/s.
    Line {
        from: Vector2<f64>,
        to: Vector2<f64>,
        speed: f64,
    },
    /// Reach and keep up with the point `at` (m) moving at `velocity`
    /// (NED m/s), closing at up to `speed` m/s.
    Point {
        at: Vector2<f64>,
        velocity: Vector2<f64>,
        speed: f64,
    },
    /// Sail `velocity` over ground (NED m/s): the heading of the velocity
    /// through the water that gives it (crabbing into the estimated current
    /// with LOS_MODE 2) at its speed. `turn_rate` (rad/s) is how fast that
    /// velocity turns: the heading is led by it times the heading
    /// reference's lag, `2 zeta / omega_n` (HDG_REF_ZETA, HDG_REF_WN), so
    /// that a steady turn is tracked without lagging. The surge speed
    /// never exceeds `speed_cap` (m/s; infinite for none): what the boat may
    /// sail along its present heading while it turns.
    Velocity {
        velocity: Vector2<f64>,
        turn_rate: f64,
        speed_cap: f64,
    },
    /// Follow a mission's path at up to `speed` m/s: the line `from ->
    /// ahead[0]` and on through `ahead[1..count]` (the waypoints the boat
    /// sails through without stopping), with the waypoints before `from`
    /// that guidance remembers. Corners are filleted inside and slowed
    /// for ([`path`]).
    Path {
        from: Vector2<f64>,
        ahead: [Vector2<f64>; path::MAX_AHEAD],
        count: usize,
        speed: f64,
        /// The boat stops at the last of `ahead` (the mission's end, a hold,
        /// a loiter): it slows to arrive there at rest rather than coast
        /// past it.
        stop: bool,
    },
}

/// Guidance settings, read from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    pub lookahead_m: f64,
    pub lookahead_min_m: f64,
    pub lookahead_gamma: f64,
    pub integral: bool,
    /// Steer the LOS course over ground: crab into the navigator's current
    /// estimate (LOS_MODE 2).
    pub current_ff: bool,
    pub ilos_sigma: f64,
    pub crab_max_rad: f64,
    /// The ILOS integral runs only while |e_dot| is below this, m/s.
    pub ilos_rate_m_s: f64,
    pub slow_dist_m: f64,
    /// Lag of the heading reference model to a steady turn, s.
    pub heading_lag_s: f64,
    /// Time constant of the heading reference's yaw rate, s: the turn-rate
    /// feed-forward looks this far ahead along the path.
    pub rate_tau_s: f64,
    /// The smooth path's corner cut and the boat's limits.
    pub path: path::PathLimits,
}

impl GuidanceConfig {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            lookahead_m: p.get("LOS_LOOKAHEAD") as f64,
            lookahead_min_m: p.get("LOS_LOOK_MIN") as f64,
            lookahead_gamma: p.get("LOS_LOOK_GAMMA") as f64,
            integral: p.get("LOS_MODE") == 1.0,
            current_ff: p.get("LOS_MODE") == 2.0,
            ilos_sigma: p.get("LOS_ILOS_K") as f64,
            crab_max_rad: (p.get("LOS_CRAB_MAX") as f64).to_radians(),
            ilos_rate_m_s: p.get("LOS_ILOS_RATE") as f64,
            slow_dist_m: p.get("PT_SLOW_DIST") as f64,
            heading_lag_s: if p.index_of("HDG_REF_WN").is_some() {
                2.0 * f64::from(p.get("HDG_REF_ZETA")) / f64::from(p.get("HDG_REF_WN"))
            } else {
                0.0
            },
            rate_tau_s: if p.index_of("HDG_REF_WN").is_some() {
                1.0 / (2.0 * f64::from(p.get("HDG_REF_ZETA")) * f64::from(p.get("HDG_REF_WN")))
            } else {
                0.0
            },
            path: path::PathLimits {
                corner_cut_m: p.get("WP_CORNER_CUT") as f64,
                // Without the controllers' parameters: their defaults.
                rate_max: if p.index_of("ATC_STR_RAT_MAX").is_some() {
                    f64::from(p.get("ATC_STR_RAT_MAX")).to_radians()
                } else {
                    15f64.to_radians()
                },
                accel_max: if p.index_of("ATC_ACCEL_MAX").is_some() {
                    f64::from(p.get("ATC_ACCEL_MAX"))
                } else {
                    0.1
                },
            },
        }
    }
}

/// Guidance's answer for one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GuidanceOutput {
    /// Desired heading, rad in (-pi, pi].
    pub heading: f64,
    /// Desired surge speed, m/s (reduced while the heading error is large).
    pub speed: f64,
    /// Cross-track error, m (positive to starboard of the line; 0 for a point).
    pub xtrack_m: f64,
    /// Distance to the waypoint or point, m.
    pub dist_m: f64,
    /// Bearing from the boat to the waypoint or point, rad.
    pub bearing: f64,
}

/// Guidance with its one piece of memory: the ILOS integral of the line
/// being followed.
#[derive(Debug, Clone)]
pub struct Guidance {
    pub config: GuidanceConfig,
    ilos: los::Ilos,
    /// The line the integral belongs to, and its path angle.
    line: Option<(Vector2<f64>, Vector2<f64>, f64)>,
    /// Last cross-track error (m) and its low-passed rate (m/s).
    last_xtrack: Option<f64>,
    xtrack_rate: f64,
    /// Time the rate filter has run on this line, s.
    rate_age_s: f64,
    /// The waypoints of the path behind the current line's start, oldest
    /// first, and the last path line (`from`, `to`).
    behind: Vec<Vector2<f64>>,
    path_line: Option<(Vector2<f64>, Vector2<f64>)>,
}

/// A velocity target slower than this is not steered for (its direction
/// means nothing at that speed): the boat holds its heading and drifts, m/s.
pub const VELOCITY_STEER_MIN_M_S: f64 = 0.1;

/// Time constant of the cross-track rate filter, s.
const XTRACK_RATE_TAU_S: f64 = 1.0;
/// A turn at the end of the line being sailed sharper than this (rad) is a
/// turn back: the path hands the boat to the next line only once it is
/// past this one (see the path step).
const HANDOVER_TURN_RAD: f64 = 2.0 * std::f64::consts::FRAC_PI_3;

impl Guidance {
    pub fn new(config: GuidanceConfig) -> Self {
        Self {
            config,
            ilos: los::Ilos::default(),
            line: None,
            last_xtrack: None,
            xtrack_rate: 0.0,
            rate_age_s: 0.0,
            behind: Vec::with_capacity(path::MAX_BEHIND + 1),
            path_line: None,
        }
    }

    /// Forgets the integral (a new mode, a new start).
    pub fn reset(&mut self) {
        self.ilos = los::Ilos::default();
        self.line = None;
        self.last_xtrack = None;
        self.xtrack_rate = 0.0;
        self.rate_age_s = 0.0;
        self.behind.clear();
        self.path_line = None;
    }

    /// The crab correction the ILOS integral holds, rad (positive steers to port).
    pub fn crab_rad(&self) -> f64 {
        self.ilos
            .crab_tan(self.config.lookahead_m, self.config.ilos_sigma)
            .atan()
    }

    /// One step of `dt` s.
    pub fn step(&mut self, dt: f64, nav: &NavState, target: &Target) -> GuidanceOutput {
        if !matches!(target, Target::Path { .. }) {
            self.behind.clear();
            self.path_line = None;
        }
        let mut out = match *target {
            Target::Line { from, to, speed } => self.line_step(dt, nav, from, to, speed),
            Target::Path {
                from,
                ahead,
                count,
                speed,
                stop,
            } => self.path_step(
                dt,
                nav,
                from,
                &ahead[..count.clamp(1, path::MAX_AHEAD)],
                (speed, stop),
            ),
            Target::Point {
                at,
                velocity,
                speed,
            } => {
                self.line = None;
                let vd =
                    point::desired_velocity(nav.pos, at, velocity, speed, self.config.slow_dist_m);
                let rel = at - nav.pos;
                let speed = vd.norm();
                GuidanceOutput {
                    // Below a few cm/s there is no meaningful direction: keep the heading.
                    heading: if speed > 0.05 {
                        vd.y.atan2(vd.x)
                    } else {
                        nav.psi
                    },
                    speed,
                    xtrack_m: 0.0,
                    dist_m: rel.norm(),
                    bearing: rel.y.atan2(rel.x),
                }
            }
            Target::Velocity {
                velocity,
                turn_rate,
                speed_cap,
            } => {
                self.line = None;
                let through_water = if self.config.current_ff {
                    velocity - nav.current
                } else {
                    velocity
                };
                let mut speed = through_water.norm();
                // Too slow to steer by: hold the heading, stop the propellers.
                let heading = if speed > VELOCITY_STEER_MIN_M_S {
                    through_water.y.atan2(through_water.x) + turn_rate * self.config.heading_lag_s
                } else {
                    speed = 0.0;
                    nav.psi
                };
                GuidanceOutput {
                    heading,
                    speed: speed.min(speed_cap.max(0.0)),
                    xtrack_m: 0.0,
                    dist_m: 0.0,
                    bearing: heading,
                }
            }
        };
        out.heading = angle::wrap_pi(out.heading);
        // Slow down while turning: no forward speed while facing away.
        let err = angle::diff(out.heading, nav.psi);
        out.speed = (out.speed * err.cos()).max(0.0);
        out
    }

    fn line_step(
        &mut self,
        dt: f64,
        nav: &NavState,
        from: Vector2<f64>,
        to: Vector2<f64>,
        speed: f64,
    ) -> GuidanceOutput {
        let c = self.config;
        let pe = los::path_errors(from, to, nav.pos);
        self.enter_line(from, to, pe.psi_p);
        let delta = los::lookahead_m(
            pe.xtrack_m,
            c.lookahead_m,
            c.lookahead_min_m,
            c.lookahead_gamma,
        );
        let sigma = if c.integral { c.ilos_sigma } else { 0.0 };
        // Anti-windup: no integration while the boat is still closing in on
        // (or leaving) the line; a steady offset has a small rate.
        if let (Some(last), true) = (self.last_xtrack, dt > 0.0) {
            let a = dt / (XTRACK_RATE_TAU_S + dt);
            self.xtrack_rate += a * ((pe.xtrack_m - last) / dt - self.xtrack_rate);
            self.rate_age_s += dt;
        }
        self.last_xtrack = Some(pe.xtrack_m);
        // The rate is known once the filter has run for two time constants.
        let integrate =
            self.rate_age_s >= 2.0 * XTRACK_RATE_TAU_S && self.xtrack_rate.abs() <= c.ilos_rate_m_s;
        let course = self.ilos.step(
            dt,
            pe.psi_p,
            pe.xtrack_m,
            delta,
            sigma,
            c.crab_max_rad,
            integrate,
        );
        let heading = if c.current_ff {
            course - los::current_crab(course, nav.current, nav.u.max(0.2), c.crab_max_rad)
        } else {
            course
        };
        let rel = to - nav.pos;
        GuidanceOutput {
            heading,
            speed,
            xtrack_m: pe.xtrack_m,
            dist_m: rel.norm(),
            bearing: rel.y.atan2(rel.x),
        }
    }

    /// Follows the path `behind, from, ahead...` (`ahead[0]` the line's end).
    fn path_step(
        &mut self,
        dt: f64,
        nav: &NavState,
        from: Vector2<f64>,
        ahead: &[Vector2<f64>],
        (speed, stop): (f64, bool),
    ) -> GuidanceOutput {
        let to = ahead[0];
        let c = self.config;
        // ILOS's integral belongs to one line: with LOS_MODE 1 the boat
        // sails the mission line by line.
        if c.integral {
            self.behind.clear();
            self.path_line = None;
            return self.line_step(dt, nav, from, to, speed);
        }
        self.line = None;
        let same = |a: Vector2<f64>, b: Vector2<f64>| (a - b).norm() < 1e-6;
        match self.path_line {
            Some((f, _)) if same(f, from) => {}
            // The next line of the same path: its start joins the past.
            Some((f, t)) if same(t, from) => {
                self.behind.push(f);
                if self.behind.len() > path::MAX_BEHIND {
                    self.behind.remove(0);
                }
            }
            _ => self.behind.clear(),
        }
        self.path_line = Some((from, to));
        let mut pts: Vec<Vector2<f64>> = Vec::with_capacity(self.behind.len() + 1 + ahead.len());
        pts.extend_from_slice(&self.behind);
        pts.push(from);
        pts.extend_from_slice(ahead);
        // A path that turns back on itself has no inside to turn in: it is
        // cut at the reversal, so that the boat sails to that waypoint.
        let cur = self.behind.len();
        let (lo, hi) = path::reversal_bounds(&pts, cur);
        let smooth = path::SmoothPath::new(&pts[lo..=hi], &c.path);
        // The nearest point on the line being sailed, the ones behind it
        // (not one sailed the other way: a re-sail's second line, a swath
        // beside the first, would hand the boat back to the first) or the
        // next one: never further along. Before a sharp turn back ([`HANDOVER_TURN_RAD`]) the
        // next line only once the boat is past the end of this one's
        // fillet: a short line to it would otherwise hand the boat to the
        // line back before it reached its waypoint, which it would then
        // never reach.
        let seg = cur - lo;
        let rel = to - nav.pos;
        let sharp = ahead.get(1).is_some_and(|&next| {
            let (a, b) = (to - from, next - to);
            (a.x * b.y - a.y * b.x).atan2(a.dot(&b)).abs() > HANDOVER_TURN_RAD
        });
        let near = match smooth.nearest_ahead_of(nav.pos, seg, seg) {
            Some(n) if !sharp || smooth.segment_end(seg).is_some_and(|end| n.s >= end - 1e-6) => {
                smooth.nearest_ahead_of(nav.pos, seg, seg + 1)
            }
            n => n,
        };
        let Some(near) = near else {
            return self.line_step(dt, nav, from, to, speed);
        };
        let delta = los::lookahead_m(
            near.xtrack_m,
            c.lookahead_m,
            c.lookahead_min_m,
            c.lookahead_gamma,
        );
        let course = los::los_course(near.psi_p, near.xtrack_m, delta);
        let heading = if c.current_ff {
            course - los::current_crab(course, nav.current, nav.u.max(0.2), c.crab_max_rad)
        } else {
            course
        };
        // Turn-rate feed-forward from the curvature a reference time
        // constant ahead, at the speed over ground along the path.
        let tangent = Vector2::new(near.psi_p.cos(), near.psi_p.sin());
        let u_path = nav.ground_velocity().dot(&tangent).max(0.0);
        let kappa = smooth.curvature(near.s + u_path * c.rate_tau_s);
        let heading = heading + u_path * kappa * c.heading_lag_s;
        let decel = path::DECEL_SHARE * c.path.accel_max;
        let mut speed = speed.min(smooth.speed_limit(near.s, decel));
        // Where it stops (the path's end, when the boat stops there), it
        // slows to arrive at rest instead of coasting on past the point;
        // so it does where the path turns back on itself (a reversal, where
        // it cut the path), as a skid-steered rover pivots: it turns round
        // there from rest, not from a coast metres beyond.
        let reversal_ahead = hi + 1 < pts.len();
        if (stop && hi + 1 == pts.len()) || reversal_ahead {
            let left = (smooth.length() - near.s).max(0.0);
            speed = speed.min((2.0 * decel * left).sqrt());
        }
        GuidanceOutput {
            heading,
            speed,
            xtrack_m: near.xtrack_m,
            dist_m: rel.norm(),
            bearing: rel.y.atan2(rel.x),
        }
    }

    /// On a change of line, carries the current estimate the integral holds
    /// over to the new line: the old crab correction is a cross-flow (per
    /// unit speed) along the old line's normal; its component on the new
    /// normal is the new line's correction. A boat sailing a lawnmower
    /// across a current thus starts each line already crabbing.
    fn enter_line(&mut self, from: Vector2<f64>, to: Vector2<f64>, psi_p: f64) {
        let same = matches!(self.line, Some((f, t, _)) if (f - from).norm() < 1e-6 && (t - to).norm() < 1e-6);
        if same {
            return;
        }
        let c = self.config;
        let carried = match self.line {
            Some((_, _, old_psi)) if c.integral => {
                let tan_old = self.ilos.crab_tan(c.lookahead_m, c.ilos_sigma);
                let n_old = Vector2::new(-old_psi.sin(), old_psi.cos());
                let n_new = Vector2::new(-psi_p.sin(), psi_p.cos());
                tan_old * n_old.dot(&n_new)
            }
            _ => 0.0,
        };
        self.ilos.set_crab_tan(carried, c.lookahead_m, c.ilos_sigma);
        self.line = Some((from, to, psi_p));
        self.last_xtrack = None;
        self.xtrack_rate = 0.0;
        self.rate_age_s = 0.0;
        self.rate_age_s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guidance(integral: bool) -> Guidance {
        let mut p = ParamStore::new([PARAMS]);
        p.set("LOS_MODE", if integral { 1.0 } else { 0.0 }).unwrap();
        p.set("LOS_LOOK_GAMMA", 0.0).unwrap();
        Guidance::new(GuidanceConfig::from_params(&p))
    }

    fn at(n: f64, e: f64, psi: f64) -> NavState {
        NavState {
            pos: Vector2::new(n, e),
            psi,
            ..Default::default()
        }
    }

    #[test]
    fn on_the_line_heading_along_it_at_full_speed() {
        let mut g = guidance(false);
        let line = Target::Line {
            from: Vector2::new(0.0, 0.0),
            to: Vector2::new(0.0, 100.0),
            speed: 1.0,
        };
        let o = g.step(0.05, &at(0.0, 20.0, std::f64::consts::FRAC_PI_2), &line);
        assert!((o.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((o.speed - 1.0).abs() < 1e-12);
        assert!((o.dist_m - 80.0).abs() < 1e-12);
    }

    #[test]
    fn off_the_line_steers_back_by_atan_e_over_lookahead() {
        let mut g = guidance(false);
        let line = Target::Line {
            from: Vector2::new(0.0, 0.0),
            to: Vector2::new(100.0, 0.0),
            speed: 1.0,
        };
        // 10 m to starboard with the 10 m lookahead: 45 deg to port.
        let o = g.step(0.05, &at(10.0, 10.0, 0.0), &line);
        assert!((o.heading + std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!((o.xtrack_m - 10.0).abs() < 1e-12);
        // Speed scaled by cos(45 deg) while the boat still points north.
        assert!((o.speed - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn facing_away_from_a_point_turns_without_speed() {
        let mut g = guidance(false);
        let t = Target::Point {
            at: Vector2::new(-50.0, 0.0),
            velocity: Vector2::zeros(),
            speed: 1.0,
        };
        let o = g.step(0.05, &at(0.0, 0.0, 0.0), &t);
        assert!((o.heading.abs() - std::f64::consts::PI).abs() < 1e-9);
        assert_eq!(o.speed, 0.0);
        assert!((o.dist_m - 50.0).abs() < 1e-12);
    }

    #[test]
    fn a_velocity_target_steers_its_direction_through_the_water() {
        let mut p = ParamStore::new([PARAMS]);
        p.set("LOS_MODE", 2.0).unwrap();
        let mut g = Guidance::new(GuidanceConfig::from_params(&p));
        let mut nav = at(0.0, 0.0, 0.0);
        let t = Target::Velocity {
            velocity: Vector2::new(1.0, 0.0),
            turn_rate: 0.0,
            speed_cap: f64::INFINITY,
        };
        let o = g.step(0.05, &nav, &t);
        assert!(o.heading.abs() < 1e-12 && (o.speed - 1.0).abs() < 1e-12);
        // A current from the west: head a little west of north, faster.
        nav.current = Vector2::new(0.0, 0.3);
        let o = g.step(0.05, &nav, &t);
        assert!((o.heading + 0.3f64.atan()).abs() < 1e-12, "{}", o.heading);
        assert!(o.speed > 1.0);
        let v = nav.ground_velocity();
        assert!((v - Vector2::new(0.0, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn the_integral_carries_over_to_the_reverse_line() {
        let mut g = guidance(true);
        let north = Target::Line {
            from: Vector2::new(0.0, 0.0),
            to: Vector2::new(200.0, 0.0),
            speed: 1.0,
        };
        // Held 1 m to starboard (a current from port) for a while.
        for _ in 0..2000 {
            g.step(0.05, &at(50.0, 1.0, 0.0), &north);
        }
        let crab = g.crab_rad();
        assert!(crab > 0.05, "correction to port: {crab}");
        // The next line runs south: the same current is now from starboard.
        let south = Target::Line {
            from: Vector2::new(200.0, 10.0),
            to: Vector2::new(0.0, 10.0),
            speed: 1.0,
        };
        g.step(0.0, &at(200.0, 10.0, std::f64::consts::PI), &south);
        assert!((g.crab_rad() + crab).abs() < 1e-9);
    }

    #[test]
    fn course_mode_crabs_into_the_estimated_current_on_the_line() {
        let mut p = ParamStore::new([PARAMS]);
        p.set("LOS_MODE", 2.0).unwrap();
        let mut g = Guidance::new(GuidanceConfig::from_params(&p));
        let line = Target::Line {
            from: Vector2::new(0.0, 0.0),
            to: Vector2::new(100.0, 0.0),
            speed: 1.0,
        };
        let mut nav = at(10.0, 0.0, 0.0);
        nav.u = 1.0;
        nav.current = Vector2::new(0.0, 0.3);
        let o = g.step(0.05, &nav, &line);
        // On the line, heading asin(0.3) to port: over ground along the line.
        assert!((o.heading + 0.3f64.asin()).abs() < 1e-9, "{}", o.heading);
        // Plain LOS ignores the estimate.
        let mut plain = guidance(false);
        assert!(plain.step(0.05, &nav, &line).heading.abs() < 1e-12);
    }

    fn path_target(from: Vector2<f64>, pts: &[Vector2<f64>], speed: f64) -> Target {
        let mut ahead = [pts[0]; path::MAX_AHEAD];
        ahead[..pts.len()].copy_from_slice(pts);
        Target::Path {
            from,
            ahead,
            count: pts.len(),
            speed,
            stop: false,
        }
    }

    #[test]
    fn a_path_that_ends_where_the_boat_stops_is_sailed_to_rest_there() {
        let p = ParamStore::new([PARAMS, crate::control::PARAMS]);
        let c = GuidanceConfig::from_params(&p);
        let decel = path::DECEL_SHARE * c.path.accel_max;
        let end = [Vector2::new(60.0, 0.0)];
        let mut nav = at(50.0, 0.0, 0.0);
        nav.u = 1.5;
        let goes_on = path_target(Vector2::zeros(), &end, 1.5);
        let mut stops = goes_on;
        if let Target::Path { stop, .. } = &mut stops {
            *stop = true;
        }
        // A path that goes on beyond what guidance sees: cruise speed.
        let o = Guidance::new(c).step(0.05, &nav, &goes_on);
        assert!((o.speed - 1.5).abs() < 1e-9, "{o:?}");
        // The mission's end 10 m ahead: no faster than stops there.
        let o = Guidance::new(c).step(0.05, &nav, &stops);
        assert!(
            (o.speed - (2.0 * decel * 10.0).sqrt()).abs() < 1e-6,
            "{o:?}"
        );
        nav.pos.x = 59.9;
        let o = Guidance::new(c).step(0.05, &nav, &stops);
        assert!((o.speed - (2.0 * decel * 0.1).sqrt()).abs() < 1e-6, "{o:?}");
    }

    #[test]
    fn a_path_that_turns_back_on_itself_is_sailed_to_rest_at_the_turn() {
        let p = ParamStore::new([PARAMS, crate::control::PARAMS]);
        let c = GuidanceConfig::from_params(&p);
        let decel = path::DECEL_SHARE * c.path.accel_max;
        // North 60 m, then straight back south: a reversal at (60, 0).
        let back = [Vector2::new(60.0, 0.0), Vector2::new(0.0, 0.5)];
        let mut nav = at(50.0, 0.0, 0.0);
        nav.u = 1.5;
        let o = Guidance::new(c).step(0.05, &nav, &path_target(Vector2::zeros(), &back, 1.5));
        let to_rest = (2.0 * decel * 10.0).sqrt();
        assert!(
            o.speed <= to_rest + 1e-6 && o.speed > 0.8 * to_rest,
            "{o:?}"
        );
        // A gentle turn there instead: no stop.
        let turn = [Vector2::new(60.0, 0.0), Vector2::new(100.0, 20.0)];
        let o = Guidance::new(c).step(0.05, &nav, &path_target(Vector2::zeros(), &turn, 1.5));
        assert!(o.speed > to_rest + 0.2, "{o:?}");
    }

    #[test]
    fn a_short_line_before_a_sharp_turn_back_is_sailed_to_its_end() {
        // A re-sail plan from where the boat lies: 4 m north-west to the
        // line's start, then back south-east past the boat. The boat,
        // heading south-west, is nearer the next line than this one; it
        // must still sail this one first (else it never reaches its
        // waypoint, and stops where the next line's extension ends).
        let c = GuidanceConfig::from_params(&ParamStore::new([PARAMS, crate::control::PARAMS]));
        let from = Vector2::new(0.0, 0.0);
        let nw = Vector2::new(3.0, -2.6);
        let se = nw + 40.0 * Vector2::new(-0.8, 0.6);
        let mut target = path_target(from, &[nw, se], 1.5);
        if let Target::Path { stop, .. } = &mut target {
            *stop = true;
        }
        let mut g = Guidance::new(c);
        let nav = at(-0.3, -0.2, -2.4);
        let o = g.step(0.05, &nav, &target);
        let to_wp = (nw - nav.pos).y.atan2((nw - nav.pos).x);
        assert!(
            angle::diff(o.heading, to_wp).abs() < 45f64.to_radians(),
            "heading {:.0} deg, the waypoint at {:.0} deg",
            o.heading.to_degrees(),
            to_wp.to_degrees()
        );
    }

    #[test]
    fn a_path_slows_before_its_corner_and_turns_into_it_early() {
        let mut p = ParamStore::new([PARAMS, crate::control::PARAMS]);
        p.set("WP_CORNER_CUT", 3.0).unwrap();
        let c = GuidanceConfig::from_params(&p);
        assert_eq!(c.path.corner_cut_m, 3.0);
        assert!((c.path.rate_max - 15f64.to_radians()).abs() < 1e-6);
        let mut g = Guidance::new(c);
        let corner = [Vector2::new(40.0, 0.0), Vector2::new(40.0, 40.0)];
        let target = path_target(Vector2::zeros(), &corner, 1.5);
        let mut nav = at(5.0, 0.0, 0.0);
        nav.u = 1.5;
        // Far from the corner: cruise speed, straight along the line.
        let o = g.step(0.05, &nav, &target);
        assert!(
            (o.speed - 1.5).abs() < 1e-9 && o.heading.abs() < 1e-12,
            "{o:?}"
        );
        // The fillet of the 3 m cut (radius 3 / (sqrt 2 - 1) = 7.2 m)
        // starts 7.2 m before the vertex: there the boat slows to the turn
        // speed and heads to starboard of the first leg already.
        let r = 3.0 / (2f64.sqrt() - 1.0);
        nav.pos = Vector2::new(40.0 - r + 0.5, 0.0);
        let o = g.step(0.05, &nav, &target);
        let v_turn = c.path.turn_speed(r);
        assert!(o.speed <= v_turn + 1e-9 && o.speed > 0.5, "{o:?}");
        assert!(o.heading > 0.05, "{o:?}");
        // A smaller cut turns later: at the same place still straight on.
        p.set("WP_CORNER_CUT", 0.5).unwrap();
        let mut tight = Guidance::new(GuidanceConfig::from_params(&p));
        let o = tight.step(0.05, &nav, &target);
        assert!(o.heading.abs() < 1e-9, "{o:?}");
    }

    #[test]
    fn a_path_target_remembers_the_corner_behind_it() {
        let p = ParamStore::new([PARAMS, crate::control::PARAMS]);
        let mut g = Guidance::new(GuidanceConfig::from_params(&p));
        let (a, b, c) = (
            Vector2::new(40.0, 0.0),
            Vector2::new(40.0, 40.0),
            Vector2::new(80.0, 40.0),
        );
        let mut nav = at(38.5, 0.0, 0.0);
        nav.u = 1.0;
        let before = g.step(0.05, &nav, &path_target(Vector2::zeros(), &[a, b, c], 1.0));
        // The waypoint is switched inside the fillet: the next line starts
        // at the corner, and guidance still sails the same fillet.
        let after = g.step(0.05, &nav, &path_target(a, &[b, c], 1.0));
        assert!(
            (after.heading - before.heading).abs() < 1e-9,
            "{before:?} {after:?}"
        );
        assert!((after.xtrack_m - before.xtrack_m).abs() < 1e-9);
        // Without that memory (a fresh start at the corner) the line is
        // taken as it is: 1.5 m before its start, heading along it.
        g.reset();
        let fresh = g.step(0.05, &nav, &path_target(a, &[b, c], 1.0));
        assert!((after.heading - fresh.heading).abs() > 0.1);
    }
}
