//! `sitl nav-report`: the closed-loop estimation harness.
//!
//! The simulated AAUSHIP is driven by a scripted thrust profile (open loop:
//! the same PWM for the same time whatever the estimate says, so paired runs
//! see the same truth); every measurement it produces is handed to the
//! autopilot's [`Navigator`], which is also told the thrust the commanded PWM
//! gives through the bollard map (what the real autopilot knows, not the
//! simulator's lagged truth). Estimates are compared with the truth at every
//! IMU sample. The standard scenarios are those of issue 3: a 10-minute run
//! at 1 m/s with turns, a 30 s GPS outage, a 50 m glitch for 3 s, a permanent
//! 20 m shift and a 30 deg magnetic disturbance for 10 s.

use std::fmt::Write as _;

use anyhow::Context;
use autopilot::model::VesselModel;
use autopilot::nav::{self, NavEstimate, NavHealth, Navigator};
use autopilot::params::ParamStore;
use autopilot::sensors::{thruster, ActuatorCommand, Measurement};
use mission::geo::Geo;

use crate::boat::{SimBoat, SimConfig, Truth};
use crate::environment::{EnvironmentConfig, SeaState};

/// Home of the runs: the seed's test site at Aalborg.
pub const HOME: Geo = Geo::new(57.0488, 9.9217, 0.0);

/// Options of `sitl nav-report`.
#[derive(Debug, Clone, clap::Args)]
pub struct NavReportArgs {
    /// Seed of every random source of the simulated boat.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A navigator parameter for the runs, e.g. `--set EK_Q_VEL=0.01`
    /// (repeatable); the limits stay those of the issue.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Leave out the informational rows (harder conditions, untuned values).
    #[arg(long)]
    pub no_context: bool,
}

/// The navigator's parameters at their defaults with `NAME=VALUE` overrides.
pub fn params_with(overrides: &[String]) -> anyhow::Result<ParamStore> {
    let mut params = ParamStore::new([nav::PARAMS]);
    for kv in overrides {
        let (name, value) = kv
            .split_once('=')
            .with_context(|| format!("--set {kv:?}: expected NAME=VALUE"))?;
        let value: f32 = value
            .trim()
            .parse()
            .with_context(|| format!("--set {kv:?}: {value:?} is not a number"))?;
        params
            .set(name.trim(), value)
            .with_context(|| format!("--set {kv:?}"))?;
    }
    Ok(params)
}

/// The scripted manoeuvre: cruise at 1 m/s on both mains, turns by
/// differential thrust.
#[derive(Debug, Clone)]
pub struct Profile {
    /// Force per main propeller for the cruise speed, N.
    cruise_n: f64,
    /// Force added to one main and taken from the other in a turn, N.
    turn_n: f64,
    /// `(end time s, turn)`: -1 to port, 0 straight, +1 to starboard.
    segments: Vec<(f64, f64)>,
    model: VesselModel,
}

impl Profile {
    /// 15 s straight, a full circle to starboard (which also shows the
    /// magnetometer every heading), then legs of 45 s joined by half turns
    /// to port and starboard in turn, for `duration` s.
    pub fn cruise_with_turns(duration: f64) -> Self {
        let model = VesselModel::aauship();
        let t = model.t_matrix_mains();
        let cruise_n = 1.0 * model.d[0][0] / (t[0][0] + t[0][1]);
        let mut segments = vec![(15.0, 0.0), (75.0, 1.0)];
        let mut end = 75.0;
        let mut side = -1.0;
        while end < duration {
            end += 45.0;
            segments.push((end, 0.0));
            end += 28.0;
            segments.push((end, side));
            side = -side;
        }
        Self {
            cruise_n,
            turn_n: 0.3,
            segments,
            model,
        }
    }

    /// Signed force per thruster at time `t`, N (bow thrusters unused).
    pub fn forces(&self, t: f64) -> [f64; 4] {
        let turn = self.segments.iter().find(|s| t < s.0).map_or(0.0, |s| s.1);
        let mut f = [0.0; 4];
        // A starboard turn (positive N) wants more port thrust: N = 0.0497 (F4 - F3).
        f[thruster::MAIN_STARBOARD] = self.cruise_n - turn * self.turn_n;
        f[thruster::MAIN_PORT] = self.cruise_n + turn * self.turn_n;
        f
    }

    /// The PWM command at time `t`.
    pub fn command(&self, t: f64) -> ActuatorCommand {
        let f = self.forces(t);
        ActuatorCommand {
            pwm: f.map(|fi| self.model.force_to_pwm(fi)),
        }
    }

    /// The thrust `[X, Y, K, M, N]` the navigator is told for a command: the
    /// bollard map and limits of the autopilot's own vessel model.
    pub fn tau_of(&self, cmd: &ActuatorCommand) -> [f64; 5] {
        let mut f = [0.0; 4];
        for (i, fi) in f.iter_mut().enumerate() {
            *fi = self.model.thruster_force(i, cmd.pwm[i]);
        }
        self.model.tau_from_forces(&f)
    }
}

/// Sensor faults of one run, in the simulator's terms (s, m, deg).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    pub gps_outage: Option<(f64, f64)>,
    pub gps_offset: Option<(f64, f64, f64, f64)>,
    pub mag_disturbance: Option<(f64, f64, f64)>,
}

/// The truth and the navigator's view at one IMU sample.
#[derive(Debug, Clone, Copy)]
pub struct Record {
    pub truth: Truth,
    pub est: NavEstimate,
    pub health: NavHealth,
}

impl Record {
    pub fn t(&self) -> f64 {
        self.truth.t
    }

    /// Estimated minus true position, m north and east.
    pub fn pos_error(&self) -> [f64; 2] {
        [
            self.est.ned.north - self.truth.eta[0],
            self.est.ned.east - self.truth.eta[1],
        ]
    }

    /// Estimated minus true heading, rad, wrapped.
    pub fn heading_error(&self) -> f64 {
        nav::ahrs::wrap_pi(self.est.psi - self.truth.eta[4])
    }
}

/// Runs the boat for `duration` s with `faults` in calm water and returns
/// one record per IMU sample.
pub fn simulate(
    seed: u64,
    duration: f64,
    faults: Faults,
    params: &ParamStore,
) -> anyhow::Result<Vec<Record>> {
    simulate_in(seed, duration, faults, EnvironmentConfig::calm(), params)
}

/// [`simulate`] in a given environment (sea state, current, wind).
pub fn simulate_in(
    seed: u64,
    duration: f64,
    faults: Faults,
    environment: EnvironmentConfig,
    params: &ParamStore,
) -> anyhow::Result<Vec<Record>> {
    let mut cfg = SimConfig::aauship(HOME, seed);
    cfg.environment = environment;
    let s = &mut cfg.sensors;
    s.gps.outages.extend(faults.gps_outage);
    s.gps.offsets.extend(faults.gps_offset);
    s.imu.mag_disturbances.extend(faults.mag_disturbance);
    let mut boat = SimBoat::new(cfg).context("simulated boat")?;
    let profile = Profile::cruise_with_turns(duration);
    let mut navigator = Navigator::new(params);
    navigator.set_origin(HOME).context("navigator origin")?;
    let mut out = Vec::new();
    let mut records = Vec::with_capacity((duration * 20.0) as usize + 1);
    while boat.time() < duration {
        let cmd = profile.command(boat.time());
        navigator.set_thrust(profile.tau_of(&cmd));
        boat.step(&cmd, &mut out);
        for m in out.drain(..) {
            navigator.handle(&m);
            if matches!(m, Measurement::Imu(_)) {
                records.push(Record {
                    truth: *boat.truth(),
                    est: navigator.estimate(),
                    health: navigator.health(),
                });
            }
        }
    }
    Ok(records)
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub metric: String,
    pub value: f64,
    pub unit: &'static str,
    /// The limit as printed, e.g. "<= 1.0".
    pub limit: String,
    pub pass: bool,
    /// Shown for context (harder conditions, the seed's untuned values), not
    /// one of the limits: never fails the report.
    pub informational: bool,
}

impl Check {
    /// The same figure as context: renamed, never failing the report.
    fn info(mut self, prefix: &str) -> Self {
        self.metric = format!("{prefix}{}", self.metric);
        self.informational = true;
        self
    }

    fn at_most(metric: impl Into<String>, value: f64, limit: f64, unit: &'static str) -> Self {
        Self {
            metric: metric.into(),
            value,
            unit,
            limit: format!("<= {limit}"),
            pass: value <= limit,
            informational: false,
        }
    }

    fn below(metric: impl Into<String>, value: f64, limit: f64, unit: &'static str) -> Self {
        Self {
            metric: metric.into(),
            value,
            unit,
            limit: format!("< {limit}"),
            pass: value < limit,
            informational: false,
        }
    }
}

fn rms(xs: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x * x;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

fn window(records: &[Record], t0: f64, t1: f64) -> impl Iterator<Item = &Record> {
    records.iter().filter(move |r| r.t() >= t0 && r.t() < t1)
}

fn norm2(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// The standard scenarios' timings, s.
pub mod timing {
    /// Length of the cruise run.
    pub const CRUISE: f64 = 600.0;
    /// Errors are counted from here on (the filter starts with the first fix).
    pub const SETTLE: f64 = 10.0;
    pub const OUTAGE: (f64, f64) = (200.0, 230.0);
    pub const GLITCH: (f64, f64) = (300.0, 303.0);
    pub const SHIFT_AT: f64 = 300.0;
    pub const MAG: (f64, f64) = (250.0, 260.0);
}

/// The 10-minute cruise: position, heading, roll, pitch and speed RMS.
pub fn cruise_checks(base: &[Record]) -> Vec<Check> {
    let w = || window(base, timing::SETTLE, f64::INFINITY);
    let deg = f64::to_degrees;
    vec![
        Check::at_most(
            "cruise 10 min, 1 m/s, turns: position RMS",
            rms(w().map(|r| norm2(r.pos_error()))),
            1.0,
            "m",
        ),
        Check::at_most(
            "cruise: heading RMS",
            deg(rms(w().map(Record::heading_error))),
            1.0,
            "deg",
        ),
        Check::at_most(
            "cruise: roll RMS",
            deg(rms(w().map(|r| r.est.phi - r.truth.eta[2]))),
            0.5,
            "deg",
        ),
        Check::at_most(
            "cruise: pitch RMS",
            deg(rms(w().map(|r| r.est.theta - r.truth.eta[3]))),
            0.5,
            "deg",
        ),
        Check::at_most(
            "cruise: speed over ground RMS",
            rms(w().map(|r| r.est.sog - r.truth.sog)),
            0.1,
            "m/s",
        ),
    ]
}

/// The 30 s GPS outage.
pub fn outage_checks(run: &[Record], gps_timeout: f64) -> Vec<Check> {
    let (t0, t1) = timing::OUTAGE;
    // The worst error of the dead reckoning (it grows to the end of the outage).
    let dr = window(run, t0, t1)
        .map(|r| norm2(r.pos_error()))
        .fold(0.0, f64::max);
    // How long the position had gone without fusion when the flag dropped:
    // the configured limit, give or take one IMU period.
    let flagged = window(run, t0, t1)
        .find(|r| !r.health.position_usable)
        .map_or(f64::INFINITY, |r| r.health.since_pos_fusion);
    let stays_unusable = window(run, t0 + gps_timeout + 0.3, t1).all(|r| !r.health.position_usable);
    let mut c = vec![
        Check::at_most("GPS outage 30 s: worst position error", dr, 5.0, "m"),
        Check {
            metric: "GPS outage: 'not usable' after (EK_GPS_TIMEOUT)".into(),
            value: flagged,
            unit: "s",
            limit: format!("{gps_timeout} .. {}", gps_timeout + 0.05),
            pass: flagged > gps_timeout && flagged <= gps_timeout + 0.05 + 1e-9 && stays_unusable,
            informational: false,
        },
    ];
    // Jumps: the change of the error between consecutive samples after GPS returns.
    let after: Vec<&Record> = window(run, t1, t1 + 15.0).collect();
    let jump = after
        .windows(2)
        .map(|p| {
            let (a, b) = (p[0].pos_error(), p[1].pos_error());
            norm2([b[0] - a[0], b[1] - a[1]])
        })
        .fold(0.0, f64::max);
    c.push(Check::at_most(
        "GPS outage: largest jump on return",
        jump,
        1.0,
        "m",
    ));
    let back = after
        .iter()
        .find(|r| r.health.position_usable)
        .map_or(f64::INFINITY, |r| r.t() - t1);
    c.push(Check::at_most(
        "GPS outage: usable again after return",
        back,
        1.0,
        "s",
    ));
    c
}

/// The 3 s, 50 m glitch: how far the estimate moved.
pub fn glitch_checks(run: &[Record]) -> Vec<Check> {
    let (t0, t1) = timing::GLITCH;
    let e0 = window(run, t0 - 0.5, t0)
        .last()
        .map_or([0.0; 2], Record::pos_error);
    let moved = window(run, t0, t1 + 3.0)
        .map(|r| {
            let e = r.pos_error();
            norm2([e[0] - e0[0], e[1] - e0[1]])
        })
        .fold(0.0, f64::max);
    vec![Check::below(
        "GPS glitch 50 m, 3 s: estimate moved",
        moved,
        1.0,
        "m",
    )]
}

/// The permanent 20 m shift: when the estimate took it.
pub fn shift_checks(run: &[Record], offset: [f64; 2], reset_timeout: f64) -> Vec<Check> {
    let t0 = timing::SHIFT_AT;
    let accepted = window(run, t0, f64::INFINITY)
        .find(|r| {
            let e = r.pos_error();
            norm2([e[0] - offset[0], e[1] - offset[1]]) < 3.0
        })
        .map_or(f64::INFINITY, |r| r.t() - t0);
    // The reset happens at the first fix rejected for EK_RST_TIMEOUT; that
    // fix is at most a GPS period (0.2 s) plus its latency (0.1 s) late.
    vec![Check::at_most(
        "GPS shift 20 m: accepted after (EK_RST_TIMEOUT + 0.5)",
        accepted,
        reset_timeout + 0.5,
        "s",
    )]
}

/// The 30 deg magnetic disturbance: roll and pitch against the same run without it.
pub fn mag_checks(base: &[Record], run: &[Record]) -> Vec<Check> {
    let (t0, t1) = timing::MAG;
    let (mut droll, mut dpitch) = (0.0f64, 0.0f64);
    for (a, b) in base.iter().zip(run) {
        if b.t() >= t0 && b.t() < t1 + 10.0 {
            droll = droll.max((a.est.phi - b.est.phi).abs());
            dpitch = dpitch.max((a.est.theta - b.est.theta).abs());
        }
    }
    vec![
        Check::below(
            "mag disturbance 30 deg, 10 s: roll moved",
            droll.to_degrees(),
            0.5,
            "deg",
        ),
        Check::below(
            "mag disturbance: pitch moved",
            dpitch.to_degrees(),
            0.5,
            "deg",
        ),
    ]
}

/// Every standard scenario with the navigator tuned by `params`.
pub fn standard_checks(seed: u64, params: &ParamStore) -> anyhow::Result<Vec<Check>> {
    let gps_timeout = f64::from(params.get("EK_GPS_TIMEOUT"));
    let reset_timeout = f64::from(params.get("EK_RST_TIMEOUT"));
    let base = simulate(seed, timing::CRUISE, Faults::default(), params)?;
    let mut checks = cruise_checks(&base);

    let (o0, o1) = timing::OUTAGE;
    let faults = Faults {
        gps_outage: Some((o0, o1)),
        ..Faults::default()
    };
    checks.extend(outage_checks(
        &simulate(seed, o1 + 20.0, faults, params)?,
        gps_timeout,
    ));

    let (g0, g1) = timing::GLITCH;
    let faults = Faults {
        gps_offset: Some((g0, g1, 50.0, 0.0)),
        ..Faults::default()
    };
    checks.extend(glitch_checks(&simulate(seed, g1 + 5.0, faults, params)?));

    let offset = [0.0, 20.0];
    let faults = Faults {
        gps_offset: Some((timing::SHIFT_AT, f64::INFINITY, offset[0], offset[1])),
        ..Faults::default()
    };
    let run = simulate(seed, timing::SHIFT_AT + reset_timeout + 5.0, faults, params)?;
    checks.extend(shift_checks(&run, offset, reset_timeout));

    let (m0, m1) = timing::MAG;
    let faults = Faults {
        mag_disturbance: Some((m0, m1, 30.0)),
        ..Faults::default()
    };
    let run = simulate(seed, m1 + 15.0, faults, params)?;
    checks.extend(mag_checks(&base, &run));
    Ok(checks)
}

/// Context for the standard figures, not limits of the issue: the same
/// cruise and outage in a light sea with a 0.11 m/s current (which the seed's
/// model has no state for), and the two tuning choices undone (the seed's
/// velocity process noise; no step limit when GPS returns).
pub fn context_checks(seed: u64, params: &ParamStore) -> anyhow::Result<Vec<Check>> {
    let gps_timeout = f64::from(params.get("EK_GPS_TIMEOUT"));
    let mut env = EnvironmentConfig::calm();
    env.sea_state = SeaState::LIGHT;
    env.current.north_mps = 0.1;
    env.current.east_mps = 0.05;
    let mut checks = Vec::new();
    let base = simulate_in(seed, timing::CRUISE, Faults::default(), env.clone(), params)?;
    let prefix = "[light sea, current] ";
    checks.extend(cruise_checks(&base).into_iter().map(|c| c.info(prefix)));
    let outage = Faults {
        gps_outage: Some(timing::OUTAGE),
        ..Faults::default()
    };
    let run = simulate_in(seed, timing::OUTAGE.1 + 20.0, outage, env, params)?;
    checks.extend(
        outage_checks(&run, gps_timeout)
            .into_iter()
            .take(1)
            .map(|c| c.info(prefix)),
    );

    let mut seed_q = params.clone();
    seed_q.set("EK_Q_VEL", 0.01)?;
    let run = simulate(seed, timing::CRUISE, Faults::default(), &seed_q)?;
    let speed = cruise_checks(&run)
        .pop()
        .expect("speed is the last cruise check");
    checks.push(speed.info("[seed EK_Q_VEL 0.01] "));
    let mut no_step = params.clone();
    no_step.set("EK_POS_STEP", 0.0)?;
    let run = simulate(seed, timing::OUTAGE.1 + 20.0, outage, &no_step)?;
    let jump = outage_checks(&run, gps_timeout).swap_remove(2);
    checks.push(jump.info("[EK_POS_STEP 0] "));
    Ok(checks)
}

/// The table as printed.
pub fn format_table(checks: &[Check]) -> String {
    let width = checks
        .iter()
        .map(|c| c.metric.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<width$}  {:>10}  {:<4}  {:<14}  result",
        "metric", "value", "unit", "limit"
    );
    for c in checks {
        let _ = writeln!(
            s,
            "{:<width$}  {:>10.3}  {:<4}  {:<14}  {}",
            c.metric,
            c.value,
            c.unit,
            c.limit,
            match (c.informational, c.pass) {
                (true, _) => "info",
                (false, true) => "pass",
                (false, false) => "FAIL",
            }
        );
    }
    s
}

/// `sitl nav-report`: prints the table; exit code 0 when every check passes, 1 otherwise.
pub fn run(args: &NavReportArgs) -> anyhow::Result<i32> {
    let params = params_with(&args.set)?;
    let mut checks = standard_checks(args.seed, &params)?;
    if !args.no_context {
        checks.extend(context_checks(args.seed, &params)?);
    }
    print!("{}", format_table(&checks));
    let judged = checks.iter().filter(|c| !c.informational).count();
    let failed = checks
        .iter()
        .filter(|c| !c.informational && !c.pass)
        .count();
    println!("{} passed, {} failed", judged - failed, failed);
    Ok(if failed == 0 { 0 } else { 1 })
}
