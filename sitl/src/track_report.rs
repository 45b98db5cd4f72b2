//! `sitl track-report`: the path-following scenarios of the guidance issue,
//! sailed in closed loop (simulator -> sensors -> AHRS + EKF -> modes,
//! guidance, control -> propellers) on injected time, with the figures
//! measured on the TRUE position of the simulated boat, never on the
//! estimate.
//!
//! Scenarios:
//! - a lawnmower of six 200 m lines 10 m apart at 1 m/s: cross-track RMS on
//!   the straight parts (after the first 20 m of each line), waypoints
//!   reached in order, turn overshoot;
//! - a start 20 m off the first line: time to come within 1 m, overshoot;
//! - the lawnmower in a 0.3 m/s current across the lines, with plain LOS,
//!   with ILOS and with LOS on the course over ground crabbing into the
//!   EKF's current estimate (LOS_MODE 2, the default): the mean downstream
//!   offset;
//! - the offset start again with a noiseless GPS, which leaves guidance and
//!   control alone.

use std::fmt::Write as _;

use autopilot::autopilot::{Autopilot, AutopilotEvent, Mode};
use autopilot::params::ParamStore;
use autopilot::sensors::{ActuatorCommand, Measurement};
use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{frame, MissionItem, MissionPlan};
use nalgebra::Vector2;

use crate::boat::{InitialState, SimBoat, SimConfig, SimError};

/// Where the scenarios are sailed (Aalborg harbour, the seed's site).
pub const HOME: Geo = Geo::new(57.0480, 9.9187, 0.0);

/// The autopilot runs every this many simulator steps (20 Hz at dt 0.01 s).
pub const CONTROL_EVERY: u64 = 5;

/// Time the boat lies still before arming, for the AHRS and EKF to settle, s.
pub const SETTLE_S: f64 = 15.0;

/// One simulated boat with its autopilot in the loop.
pub struct ClosedLoop {
    pub sim: SimBoat,
    pub ap: Autopilot,
    buf: Vec<Measurement>,
    cmd: ActuatorCommand,
    steps: u64,
    /// Every autopilot event so far, in order.
    pub events: Vec<AutopilotEvent>,
}

impl ClosedLoop {
    pub fn new(cfg: SimConfig, params: ParamStore) -> Result<Self, SimError> {
        Ok(Self {
            sim: SimBoat::new(cfg)?,
            ap: Autopilot::new(params),
            buf: Vec::with_capacity(16),
            cmd: ActuatorCommand::default(),
            steps: 0,
            events: Vec::new(),
        })
    }

    /// Simulator time, s.
    pub fn t(&self) -> f64 {
        self.sim.time()
    }

    /// One simulator step; the autopilot steps every [`CONTROL_EVERY`].
    pub fn step(&mut self) {
        self.buf.clear();
        self.sim.step(&self.cmd, &mut self.buf);
        for m in &self.buf {
            self.ap.handle_measurement(m);
        }
        self.steps += 1;
        if self.steps.is_multiple_of(CONTROL_EVERY) {
            self.cmd = self.ap.step(self.sim.time());
            while let Some(e) = self.ap.poll_event() {
                self.events.push(e);
            }
        }
    }

    /// Steps for `seconds` of simulated time, calling `each` after every
    /// autopilot step.
    pub fn run_for(&mut self, seconds: f64, mut each: impl FnMut(&ClosedLoop)) {
        let end = self.t() + seconds;
        while self.t() < end - 1e-9 {
            self.step();
            if self.steps.is_multiple_of(CONTROL_EVERY) {
                each(self);
            }
        }
    }

    /// Steps until `done` holds (checked after every autopilot step) or
    /// `max_s` have passed; true if `done` held.
    pub fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&ClosedLoop) -> bool) -> bool {
        let end = self.t() + max_s;
        while self.t() < end - 1e-9 {
            self.step();
            if self.steps.is_multiple_of(CONTROL_EVERY) && done(self) {
                return true;
            }
        }
        false
    }

    /// True position north, east of home, m.
    pub fn true_pos(&self) -> Vector2<f64> {
        let e = self.sim.truth().eta;
        Vector2::new(e[0], e[1])
    }

    /// The position of a point given in the simulator's frame, as latitude
    /// and longitude.
    pub fn geo_of(&self, north: f64, east: f64) -> Geo {
        self.sim.frame().to_geo(Ned {
            north,
            east,
            down: 0.0,
        })
    }

    /// Lies still for [`SETTLE_S`] so that the filters converge, then arms
    /// (pre-arm checks on).
    pub fn settle_and_arm(&mut self) -> Result<(), String> {
        self.run_for(SETTLE_S, |_| {});
        self.ap.arm(self.t(), false).map_err(|r| r.reason)
    }

    /// The seqs of MISSION_ITEM_REACHED so far.
    pub fn reached(&self) -> Vec<u16> {
        self.events
            .iter()
            .filter_map(|e| match e {
                AutopilotEvent::MissionItemReached(s) => Some(*s),
                _ => None,
            })
            .collect()
    }

    pub fn mission_finished(&self) -> bool {
        self.events.contains(&AutopilotEvent::MissionFinished)
    }
}

/// A mission plan from points of the simulator frame: a home item (frame 0,
/// as QGC sends it) at seq 0, then one NAV_WAYPOINT per point.
pub fn plan_through(frame: &LocalFrame, home: Geo, points: &[Vector2<f64>]) -> MissionPlan {
    let mut home_item = MissionItem::waypoint(0, home);
    home_item.frame = frame::GLOBAL;
    let mut items = vec![home_item];
    for p in points {
        items.push(MissionItem::waypoint(
            0,
            frame.to_geo(Ned {
                north: p.x,
                east: p.y,
                down: 0.0,
            }),
        ));
    }
    let mut plan = MissionPlan::new(items);
    plan.renumber();
    plan
}

/// The corners of a lawnmower of `lines` lines of `length_m` north-south,
/// `spacing_m` apart eastwards, the first line starting at `start`.
pub fn lawnmower_points(
    start: Vector2<f64>,
    lines: usize,
    length_m: f64,
    spacing_m: f64,
) -> Vec<Vector2<f64>> {
    let mut pts = Vec::with_capacity(2 * lines);
    for k in 0..lines {
        let e = start.y + spacing_m * k as f64;
        let (a, b) = if k % 2 == 0 {
            (start.x, start.x + length_m)
        } else {
            (start.x + length_m, start.x)
        };
        pts.push(Vector2::new(a, e));
        pts.push(Vector2::new(b, e));
    }
    pts
}

/// Cross-track error of `p` against the line `a -> b`, m (positive to
/// starboard), and the along-track distance, m.
fn line_errors(a: Vector2<f64>, b: Vector2<f64>, p: Vector2<f64>) -> (f64, f64) {
    let pe = autopilot::guidance::los::path_errors(a, b, p);
    (pe.xtrack_m, pe.along_m)
}

/// Figures of one survey line, on the true position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineStats {
    /// Samples on the straight part (after the first 20 m), 20 Hz.
    pub samples: usize,
    /// RMS and mean of the cross-track error there, m.
    pub rms_m: f64,
    pub mean_m: f64,
    /// Mean of the offset along the current's direction, m (downstream positive).
    pub mean_downstream_m: f64,
    /// The same mean on the autopilot's own estimate (what guidance sees), m.
    pub est_mean_downstream_m: f64,
    pub max_abs_m: f64,
    /// Largest excursion beyond the line on the far side of the turn that
    /// led onto it, m (0 for the first line).
    pub overshoot_m: f64,
}

/// The result of one lawnmower run.
#[derive(Debug, Clone, PartialEq)]
pub struct LawnmowerReport {
    pub lines: Vec<LineStats>,
    pub rms_m: f64,
    pub mean_downstream_m: f64,
    /// The mean downstream offset on the estimate, m.
    pub est_mean_downstream_m: f64,
    pub max_overshoot_m: f64,
    pub reached: Vec<u16>,
    pub expected: Vec<u16>,
    pub finished: bool,
    pub duration_s: f64,
}

impl LawnmowerReport {
    pub fn in_order(&self) -> bool {
        self.reached == self.expected
    }
}

/// Settings of a lawnmower run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawnmowerSpec {
    pub lines: usize,
    pub length_m: f64,
    pub spacing_m: f64,
    pub speed_m_s: f64,
    /// Current, m/s north and east.
    pub current_ned: [f64; 2],
    /// LOS_MODE: 0 plain LOS, 1 ILOS, 2 LOS on the course crabbing into the estimated current.
    pub los_mode: u8,
    /// Skipped at the start of each line, m.
    pub lead_in_m: f64,
    /// WP_RADIUS, m.
    pub wp_radius_m: f64,
}

impl LawnmowerSpec {
    /// The lawnmower: six 200 m lines 10 m apart at 1 m/s.
    pub fn standard() -> Self {
        Self {
            lines: 6,
            length_m: 200.0,
            spacing_m: 10.0,
            speed_m_s: 1.0,
            current_ned: [0.0, 0.0],
            los_mode: 2,
            lead_in_m: 20.0,
            wp_radius_m: 2.0,
        }
    }
}

/// The parameters a scenario runs with: defaults, plus its speed and LOS mode.
fn scenario_params(speed: f64, los_mode: u8) -> Result<ParamStore, String> {
    let mut p = Autopilot::default_params();
    // Every other parameter at its default.
    p.set("WP_SPEED", speed as f32).map_err(|e| e.to_string())?;
    p.set("LOS_MODE", f32::from(los_mode))
        .map_err(|e| e.to_string())?;
    Ok(p)
}

fn sim_config(seed: u64, initial: InitialState, current_ned: [f64; 2]) -> SimConfig {
    let mut cfg = SimConfig::aauship(HOME, seed);
    cfg.initial = initial;
    cfg.environment.current.north_mps = current_ned[0];
    cfg.environment.current.east_mps = current_ned[1];
    cfg
}

/// Sails a lawnmower in AUTO and measures it.
pub fn lawnmower(seed: u64, spec: &LawnmowerSpec) -> Result<LawnmowerReport, String> {
    let cfg = sim_config(seed, InitialState::default(), spec.current_ned);
    let mut params = scenario_params(spec.speed_m_s, spec.los_mode)?;
    params
        .set("WP_RADIUS", spec.wp_radius_m as f32)
        .map_err(|e| e.to_string())?;
    let mut cl = ClosedLoop::new(cfg, params).map_err(|e| e.to_string())?;
    let pts = lawnmower_points(Vector2::zeros(), spec.lines, spec.length_m, spec.spacing_m);
    let plan = plan_through(cl.sim.frame(), HOME, &pts);
    let expected: Vec<u16> = (1..=pts.len() as u16).collect();
    cl.ap.set_mission(plan);
    cl.settle_and_arm()?;
    let t0 = cl.t();
    cl.ap.start_mission(t0).map_err(|r| r.reason)?;

    let cur = Vector2::new(spec.current_ned[0], spec.current_ned[1]);
    let downstream = if cur.norm() > 0.0 {
        cur / cur.norm()
    } else {
        Vector2::zeros()
    };
    let mut acc = vec![(0usize, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64); spec.lines];
    // Line k runs from pts[2k] to pts[2k+1]; the boat is on it while the
    // current item is the seq of pts[2k+1] (= 2k + 2).
    let budget =
        3.0 * (spec.lines as f64 * (spec.length_m + spec.spacing_m)) / spec.speed_m_s + 300.0;
    let lead_in = spec.lead_in_m;
    cl.run_until(budget, |c| {
        let seq = c.ap.mission_current() as usize;
        if seq >= 2 && seq.is_multiple_of(2) && c.ap.mode() == Mode::Auto && !c.mission_finished() {
            let k = seq / 2 - 1;
            if k < acc.len() {
                let (a, b) = (pts[2 * k], pts[2 * k + 1]);
                let p = c.true_pos();
                let (e, s) = line_errors(a, b, p);
                let a_k = &mut acc[k];
                if k > 0 {
                    // Beyond the line, away from the previous one.
                    let away = (a - pts[2 * k - 1]).normalize();
                    a_k.5 = a_k.5.max((p - a).dot(&away));
                }
                if s >= lead_in && s <= (b - a).norm() {
                    a_k.0 += 1;
                    a_k.1 += e * e;
                    a_k.2 += e;
                    a_k.3 += (p - a).dot(&downstream) - (b - a).normalize().dot(&downstream) * s;
                    a_k.4 = a_k.4.max(e.abs());
                    // Guidance's own cross-track error (starboard positive),
                    // turned into the current's direction like the true one.
                    let n_stbd = Vector2::new(-(b - a).y, (b - a).x).normalize();
                    a_k.6 += c.ap.nav_controller().xtrack_m * n_stbd.dot(&downstream);
                }
            }
        }
        c.mission_finished()
    });
    let lines: Vec<LineStats> = acc
        .iter()
        .map(|&(n, s2, s1, sd, mx, ov, se)| {
            let nf = n.max(1) as f64;
            LineStats {
                samples: n,
                rms_m: (s2 / nf).sqrt(),
                mean_m: s1 / nf,
                mean_downstream_m: sd / nf,
                est_mean_downstream_m: se / nf,
                max_abs_m: mx,
                overshoot_m: ov,
            }
        })
        .collect();
    let n: usize = lines.iter().map(|l| l.samples).sum();
    let nf = n.max(1) as f64;
    let rms = (acc.iter().map(|a| a.1).sum::<f64>() / nf).sqrt();
    let mean_down = acc.iter().map(|a| a.3).sum::<f64>() / nf;
    let est_mean_down = acc.iter().map(|a| a.6).sum::<f64>() / nf;
    Ok(LawnmowerReport {
        max_overshoot_m: lines.iter().map(|l| l.overshoot_m).fold(0.0, f64::max),
        lines,
        rms_m: rms,
        mean_downstream_m: mean_down,
        est_mean_downstream_m: est_mean_down,
        reached: cl.reached(),
        expected,
        finished: cl.mission_finished(),
        duration_s: cl.t() - t0,
    })
}

/// The result of the offset start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvergeReport {
    pub offset_m: f64,
    /// From the mission start until the true cross-track error first comes
    /// within 1 m, s.
    pub time_to_1m_s: Option<f64>,
    /// From the mission start until the boat first crosses the line, s.
    pub time_to_cross_s: Option<f64>,
    /// The approach's overshoot: the largest excursion past the line from
    /// the start until [`APPROACH_SETTLE_S`] after the first crossing, m.
    pub overshoot_m: f64,
    /// Largest |cross-track error| from [`APPROACH_SETTLE_S`] after the
    /// first crossing to the end of the line, m: how far the boat wanders
    /// on a line it holds (GPS noise through the estimate).
    pub max_after_m: f64,
    /// RMS of the cross-track error over the same stretch, m.
    pub rms_after_m: f64,
}

/// How long after the first crossing of the line the approach is taken to
/// last, s: about two periods of the slowest heading-path mode (a lookahead
/// of 10 m at 1 m/s).
pub const APPROACH_SETTLE_S: f64 = 20.0;

/// Starts `offset_m` to port of a 400 m line (heading along it, at rest) and
/// sails it in AUTO. `perfect_gps` removes the GPS noise (0.01 m^2 and
/// 0.001 (m/s)^2), so that what is left is guidance and control.
pub fn offset_start(
    seed: u64,
    offset_m: f64,
    los_mode: u8,
    perfect_gps: bool,
) -> Result<ConvergeReport, String> {
    let init = InitialState {
        y: -offset_m,
        ..Default::default()
    };
    let mut cfg = sim_config(seed, init, [0.0, 0.0]);
    if perfect_gps {
        cfg.sensors.gps.position_var_m2 = [0.01, 0.01];
        cfg.sensors.gps.velocity_var = 0.001;
    }
    let mut cl =
        ClosedLoop::new(cfg, scenario_params(1.0, los_mode)?).map_err(|e| e.to_string())?;
    let (a, b) = (Vector2::new(0.0, 0.0), Vector2::new(400.0, 0.0));
    cl.ap
        .set_mission(plan_through(cl.sim.frame(), HOME, &[a, b]));
    cl.settle_and_arm()?;
    let t0 = cl.t();
    cl.ap.start_mission(t0).map_err(|r| r.reason)?;
    // Sail the line a -> b itself, not a diagonal to its start.
    cl.ap.set_mission_current(2).map_err(|r| r.reason)?;
    let (mut t_in, mut t_cross): (Option<f64>, Option<f64>) = (None, None);
    let (mut overshoot, mut max_after) = (0.0f64, 0.0f64);
    let (mut sum2, mut n_after) = (0.0f64, 0usize);
    cl.run_until(600.0, |c| {
        let (e, s) = line_errors(a, b, c.true_pos());
        let t = c.t() - t0;
        if t_in.is_none() && e.abs() <= 1.0 {
            t_in = Some(t);
        }
        // Started to port (negative e): past the line is positive e.
        if t_cross.is_none() && e >= 0.0 {
            t_cross = Some(t);
        }
        match t_cross {
            Some(tc) if t > tc + APPROACH_SETTLE_S => {
                max_after = max_after.max(e.abs());
                sum2 += e * e;
                n_after += 1;
            }
            _ => overshoot = overshoot.max(e),
        }
        s >= 390.0 || c.mission_finished()
    });
    Ok(ConvergeReport {
        offset_m,
        time_to_1m_s: t_in,
        time_to_cross_s: t_cross,
        overshoot_m: overshoot,
        max_after_m: max_after,
        rms_after_m: (sum2 / n_after.max(1) as f64).sqrt(),
    })
}

/// Every figure of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackReport {
    pub seed: u64,
    pub lawnmower: LawnmowerReport,
    /// The same lawnmower with WP_RADIUS 5 m: earlier switching, less turn overshoot.
    pub lawnmower_r5: LawnmowerReport,
    pub converge: ConvergeReport,
    /// The same start with a noiseless GPS: guidance and control alone.
    pub converge_perfect_gps: ConvergeReport,
    pub current_los: LawnmowerReport,
    pub current_ilos: LawnmowerReport,
    pub current_ff: LawnmowerReport,
}

/// The targets.
pub mod target {
    /// Cross-track RMS on the straight parts, m.
    pub const XTRACK_RMS_M: f64 = 0.5;
    /// Convergence band, m, and the largest oscillation afterwards, m.
    pub const CONVERGE_M: f64 = 1.0;
    pub const OSCILLATION_M: f64 = 0.5;
    /// Mean cross-track error in the cross current with ILOS, m.
    pub const CURRENT_MEAN_M: f64 = 0.2;
}

/// The cross-current: 0.3 m/s towards east, across the north-south lines.
pub const CROSS_CURRENT_NED: [f64; 2] = [0.0, 0.3];

pub fn run_all(seed: u64) -> Result<TrackReport, String> {
    let std = LawnmowerSpec::standard();
    let current = |mode| LawnmowerSpec {
        current_ned: CROSS_CURRENT_NED,
        los_mode: mode,
        ..std
    };
    Ok(TrackReport {
        seed,
        lawnmower: lawnmower(seed, &std)?,
        lawnmower_r5: lawnmower(
            seed,
            &LawnmowerSpec {
                wp_radius_m: 5.0,
                ..std
            },
        )?,
        converge: offset_start(seed, 20.0, 2, false)?,
        converge_perfect_gps: offset_start(seed, 20.0, 2, true)?,
        current_los: lawnmower(seed, &current(0))?,
        current_ilos: lawnmower(seed, &current(1))?,
        current_ff: lawnmower(seed, &current(2))?,
    })
}

impl TrackReport {
    /// Each target with its figure and whether it is met.
    pub fn checks(&self) -> Vec<(String, bool)> {
        let l = &self.lawnmower;
        let c = &self.converge;
        vec![
            (
                format!("lawnmower cross-track RMS {:.3} m <= {} m", l.rms_m, target::XTRACK_RMS_M),
                l.rms_m <= target::XTRACK_RMS_M,
            ),
            (
                format!("lawnmower waypoints reached in order ({} of {})", l.reached.len(), l.expected.len()),
                l.in_order() && l.finished,
            ),
            (
                format!(
                    "offset start within {} m after {}",
                    target::CONVERGE_M,
                    c.time_to_1m_s.map_or("never".into(), |t| format!("{t:.1} s"))
                ),
                c.time_to_1m_s.is_some(),
            ),
            (
                format!(
                    "offset start: overshoot past the line {:.3} m <= {} m (with a noiseless GPS {:.3} m)",
                    c.overshoot_m,
                    target::OSCILLATION_M,
                    self.converge_perfect_gps.overshoot_m
                ),
                c.overshoot_m <= target::OSCILLATION_M,
            ),
            (
                format!(
                    "cross current: ILOS mean offset {:.3} m < {} m (plain LOS {:.3} m; on the estimate ILOS {:.3} m, LOS {:.3} m)",
                    self.current_ilos.mean_downstream_m,
                    target::CURRENT_MEAN_M,
                    self.current_los.mean_downstream_m,
                    self.current_ilos.est_mean_downstream_m,
                    self.current_los.est_mean_downstream_m
                ),
                self.current_ilos.mean_downstream_m.abs() < target::CURRENT_MEAN_M,
            ),
            (
                format!(
                    "cross current: LOS crabbing into the estimated current: mean offset {:.3} m < {} m (RMS {:.3} m)",
                    self.current_ff.mean_downstream_m,
                    target::CURRENT_MEAN_M,
                    self.current_ff.rms_m,
                ),
                self.current_ff.mean_downstream_m.abs() < target::CURRENT_MEAN_M,
            ),
        ]
    }

    pub fn all_met(&self) -> bool {
        self.checks().iter().all(|c| c.1)
    }

    pub fn format(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "track report, seed {} (cross-track on the TRUE position, EKF in the loop, GPS 3 m^2 per axis at 5 Hz)", self.seed);
        let table = |s: &mut String, name: &str, r: &LawnmowerReport| {
            let _ = writeln!(
                s,
                "\n{name}: {:.0} s, reached {:?}{}",
                r.duration_s,
                r.reached,
                if r.in_order() {
                    " (in order)"
                } else {
                    " (NOT in order)"
                }
            );
            let _ = writeln!(
                s,
                "  line  samples  rms_m   mean_m  downstream_m  (estimate)  max_m  overshoot_m"
            );
            for (i, l) in r.lines.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  {:>4}  {:>7}  {:>5.3}  {:>6.3}  {:>12.3}  {:>10.3}  {:>5.2}  {:>11.2}",
                    i + 1,
                    l.samples,
                    l.rms_m,
                    l.mean_m,
                    l.mean_downstream_m,
                    l.est_mean_downstream_m,
                    l.max_abs_m,
                    l.overshoot_m
                );
            }
            let _ = writeln!(
                s,
                "  all   rms {:.3} m, mean downstream {:.3} m (estimate {:.3} m), largest turn overshoot {:.2} m",
                r.rms_m, r.mean_downstream_m, r.est_mean_downstream_m, r.max_overshoot_m
            );
        };
        table(
            &mut s,
            "lawnmower 6 x 200 m, 10 m apart, 1 m/s, LOS_MODE 2 (default), WP_RADIUS 2 m (default)",
            &self.lawnmower,
        );
        table(&mut s, "the same with WP_RADIUS 5 m", &self.lawnmower_r5);
        let fmt_t = |t: Option<f64>| t.map_or("never".into(), |t| format!("{t:.1} s"));
        for (name, c) in [
            ("", &self.converge),
            (" (noiseless GPS)", &self.converge_perfect_gps),
        ] {
            let _ = writeln!(
                s,
                "\noffset start {} m to port{name}: within 1 m after {}, crosses the line after {}, overshoot {:.3} m; from {APPROACH_SETTLE_S} s after the crossing to the end of the line: RMS {:.3} m, max |e| {:.3} m",
                c.offset_m,
                fmt_t(c.time_to_1m_s),
                fmt_t(c.time_to_cross_s),
                c.overshoot_m,
                c.rms_after_m,
                c.max_after_m,
            );
        }
        table(
            &mut s,
            "0.3 m/s current across the lines, plain LOS",
            &self.current_los,
        );
        table(
            &mut s,
            "0.3 m/s current across the lines, ILOS (LOS_MODE 1)",
            &self.current_ilos,
        );
        table(
            &mut s,
            "0.3 m/s current across the lines, LOS on the course crabbing into the estimated current (LOS_MODE 2, default)",
            &self.current_ff,
        );
        let _ = writeln!(s, "\ntargets:");
        for (text, ok) in self.checks() {
            let _ = writeln!(s, "  [{}] {text}", if ok { "met" } else { "MISSED" });
        }
        s
    }
}

/// Arguments of `sitl track-report`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrackReportArgs {
    /// Seed of the simulator's random streams (sensor noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs every scenario and prints the report; exit code 0 when every target
/// is met, 1 otherwise.
pub fn run(args: &TrackReportArgs) -> anyhow::Result<i32> {
    let r = run_all(args.seed).map_err(anyhow::Error::msg)?;
    print!("{}", r.format());
    Ok(if r.all_met() { 0 } else { 1 })
}
