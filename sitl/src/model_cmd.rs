//! `sitl model`: open-loop runs of one boat for model verification, as the
//! seed did in sec. 6.8 and app. A, and `--report`, the table of checks of the
//! simulator against the seed's numbers (SPEC section 2).
//!
//! The CSV has one row per step: the truth (SI units, radians) and, held from
//! the last delivered measurement, a few sensor readings (empty before the
//! first), so a run can be compared with logged sensor data.

use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use autopilot::model::VesselModel;
use autopilot::sensors::{ActuatorCommand, Measurement};
use mission::geo::Geo;
use nalgebra::Complex;

use crate::boat::{InitialState, SimBoat, SimConfig, SimError, Truth};
use crate::environment::SeaState;
use crate::hull::Hull;
use crate::seabed::{DepthGrid, Seabed};
use crate::vessel::state_matrix;

/// Home of the model runs: the seed's test site at Aalborg.
pub const AALBORG: Geo = Geo::new(57.0488, 9.9217, 0.0);

/// Open-loop manoeuvres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scenario {
    /// Both mains at `--pwm` for the first half, then zero.
    SurgeStep,
    /// Released from `--initial-roll` (default 10 deg), no thrust.
    RollDecay,
    /// Released from `--initial-pitch` (default 5 deg), no thrust.
    PitchDecay,
    /// Port main at `--pwm`, starboard off: a turn to starboard.
    Turn,
    /// 10 s straight on both mains at `--pwm`, then differential thrust
    /// switched each time the heading passes +-20 deg of the start (20/20).
    Zigzag,
}

impl Scenario {
    fn default_duration_s(self) -> f64 {
        match self {
            Scenario::SurgeStep => 60.0,
            Scenario::RollDecay => 5.0,
            Scenario::PitchDecay => 3.0,
            Scenario::Turn => 60.0,
            Scenario::Zigzag => 120.0,
        }
    }
}

/// Options of `sitl model`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    #[arg(long, value_enum, default_value_t = Scenario::SurgeStep)]
    pub scenario: Scenario,
    /// Signed PWM command of the propellers used by the scenario (-255..255).
    /// The mains reach their force limit at about 117.
    #[arg(long, default_value_t = 110.0, allow_negative_numbers = true)]
    pub pwm: f64,
    /// Initial roll, deg (default 10 for roll-decay, else 0).
    #[arg(long, allow_negative_numbers = true)]
    pub initial_roll: Option<f64>,
    /// Initial pitch, deg (default 5 for pitch-decay, else 0).
    #[arg(long, allow_negative_numbers = true)]
    pub initial_pitch: Option<f64>,
    /// Length of the run, s (default per scenario).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Integration step, s (at most 0.01).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub dt: f64,
    /// Seed of every random source.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sea state: calm, light, moderate or rough.
    #[arg(long, default_value = "calm", value_parser = parse_sea_state)]
    pub sea_state: SeaState,
    /// Hull file (TOML); default the seed's AAUSHIP.
    #[arg(long)]
    pub hull: Option<PathBuf>,
    /// Depth grid (ESRI ASCII, depths in m, x east / y north of home, m);
    /// default the built-in synthetic harbour.
    #[arg(long)]
    pub seabed: Option<PathBuf>,
    /// Write the CSV here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the verification table instead of a CSV; exit 1 if a check fails.
    #[arg(long)]
    pub report: bool,
}

fn parse_sea_state(s: &str) -> Result<SeaState, String> {
    SeaState::by_name(s)
        .ok_or_else(|| format!("unknown sea state `{s}` (calm, light, moderate, rough)"))
}

/// One fully specified open-loop run.
#[derive(Debug, Clone)]
pub struct Run {
    pub scenario: Scenario,
    pub pwm: f64,
    pub roll0_deg: f64,
    pub pitch0_deg: f64,
    pub duration_s: f64,
    pub dt: f64,
    pub seed: u64,
    pub sea_state: SeaState,
    pub hull: Hull,
    /// The bottom; `None` for the built-in harbour.
    pub seabed: Option<Arc<Seabed>>,
}

impl Run {
    /// Checks the options and fills in the scenario's defaults.
    pub fn from_args(a: &ModelArgs) -> anyhow::Result<Self> {
        let hull = match &a.hull {
            Some(p) => Hull::load(p)?,
            None => Hull::aauship(),
        };
        if !(a.pwm.is_finite() && a.pwm.abs() <= ActuatorCommand::PWM_MAX) {
            anyhow::bail!("--pwm: must be within -255..255, got {}", a.pwm);
        }
        let seabed = match &a.seabed {
            Some(p) => Some(Arc::new(Seabed::Grid(DepthGrid::load(p)?))),
            None => None,
        };
        let duration_s = a.duration.unwrap_or(a.scenario.default_duration_s());
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
            anyhow::bail!("--duration: must be 0..86400 s, got {duration_s}");
        }
        let roll0_deg = a
            .initial_roll
            .unwrap_or(if a.scenario == Scenario::RollDecay {
                10.0
            } else {
                0.0
            });
        let pitch0_deg = a
            .initial_pitch
            .unwrap_or(if a.scenario == Scenario::PitchDecay {
                5.0
            } else {
                0.0
            });
        for (name, v) in [
            ("--initial-roll", roll0_deg),
            ("--initial-pitch", pitch0_deg),
        ] {
            if !(v.is_finite() && v.abs() <= 45.0) {
                anyhow::bail!("{name}: must be within -45..45 deg, got {v}");
            }
        }
        if !(a.dt.is_finite() && a.dt >= 1e-4 && a.dt <= 0.01) {
            anyhow::bail!(
                "--dt: must be 0.0001..0.01 s (at least 100 Hz), got {}",
                a.dt
            );
        }
        Ok(Self {
            scenario: a.scenario,
            pwm: a.pwm,
            roll0_deg,
            pitch0_deg,
            duration_s,
            dt: a.dt,
            seed: a.seed,
            sea_state: a.sea_state,
            hull,
            seabed,
        })
    }

    fn config(&self) -> SimConfig {
        let mut cfg = SimConfig::aauship(AALBORG, self.seed);
        cfg.hull = self.hull.clone();
        cfg.environment.sea_state = self.sea_state;
        if let Some(s) = &self.seabed {
            cfg.environment.seabed = s.clone();
        }
        cfg.dt = self.dt;
        cfg.initial = InitialState {
            phi: self.roll0_deg.to_radians(),
            theta: self.pitch0_deg.to_radians(),
            ..InitialState::default()
        };
        cfg
    }

    /// Runs the scenario, calling `each` with the boat after every step
    /// (and once at t = 0) and the measurements delivered in that step.
    pub fn simulate(&self, mut each: impl FnMut(&SimBoat, &[Measurement])) -> Result<(), SimError> {
        let mut boat = SimBoat::new(self.config())?;
        let steps = (self.duration_s / self.dt).round() as u64;
        let mut out = Vec::with_capacity(16);
        each(&boat, &out);
        let psi0 = boat.truth().eta[4];
        let mut zig_starboard = true;
        for k in 0..steps {
            let t = k as f64 * self.dt;
            let p = self.pwm;
            let cmd = match self.scenario {
                Scenario::SurgeStep if t < self.duration_s / 2.0 => ActuatorCommand::mains(p, p),
                Scenario::SurgeStep | Scenario::RollDecay | Scenario::PitchDecay => {
                    ActuatorCommand::default()
                }
                Scenario::Turn => ActuatorCommand::mains(0.0, p),
                Scenario::Zigzag => {
                    let dpsi = boat.truth().eta[4] - psi0;
                    if t < 10.0 {
                        ActuatorCommand::mains(p, p)
                    } else {
                        if zig_starboard && dpsi >= 20f64.to_radians() {
                            zig_starboard = false;
                        } else if !zig_starboard && dpsi <= -20f64.to_radians() {
                            zig_starboard = true;
                        }
                        if zig_starboard {
                            ActuatorCommand::mains(0.0, p)
                        } else {
                            ActuatorCommand::mains(p, 0.0)
                        }
                    }
                }
            };
            out.clear();
            boat.step(&cmd, &mut out);
            each(&boat, &out);
        }
        Ok(())
    }

    /// Writes the CSV of the run.
    pub fn write_csv(&self, w: &mut impl Write) -> anyhow::Result<()> {
        writeln!(w, "{CSV_HEADER}")?;
        let mut held = Held::default();
        let mut line = String::with_capacity(256);
        let mut io_err = None;
        self.simulate(|boat, meas| {
            if io_err.is_some() {
                return;
            }
            held.update(boat, meas);
            line.clear();
            csv_row(&mut line, boat.truth(), &held);
            if let Err(e) = writeln!(w, "{line}") {
                io_err = Some(e);
            }
        })?;
        if let Some(e) = io_err {
            return Err(e).context("writing the CSV");
        }
        w.flush()?;
        Ok(())
    }
}

/// Columns of the CSV.
pub const CSV_HEADER: &str = "t,x,y,phi,theta,psi,u,v,p,q,r,u_dot,f_starboard,f_port,sog,cog,\
water_depth,gps_north,gps_east,gps_sog,accel_x,accel_y,accel_z,gyro_z,depth";

/// The last measurement of each kind (sample and hold), for the CSV.
#[derive(Debug, Default)]
struct Held {
    gps: Option<[f64; 3]>,
    imu: Option<[f64; 4]>,
    depth: Option<Option<f64>>,
}

impl Held {
    fn update(&mut self, boat: &SimBoat, meas: &[Measurement]) {
        for m in meas {
            match m {
                Measurement::Gps(f) => {
                    let n = boat.frame().to_ned(Geo::new(f.lat_deg, f.lon_deg, f.alt_m));
                    self.gps = Some([n.north, n.east, f.sog]);
                }
                Measurement::Imu(s) => {
                    self.imu = Some([s.accel.x, s.accel.y, s.accel.z, s.gyro.z]);
                }
                Measurement::Depth(d) => self.depth = Some(d.depth_m),
                Measurement::Battery(_) => {}
            }
        }
    }
}

fn csv_row(s: &mut String, t: &Truth, h: &Held) {
    let [x, y, phi, theta, psi] = t.eta;
    let [u, v, p, q, r] = t.nu;
    let vals = [
        t.t,
        x,
        y,
        phi,
        theta,
        psi,
        u,
        v,
        p,
        q,
        r,
        t.nu_dot[0],
        t.thrust_n[autopilot::sensors::thruster::MAIN_STARBOARD],
        t.thrust_n[autopilot::sensors::thruster::MAIN_PORT],
        t.sog,
        t.cog,
        t.water_depth_m,
    ];
    for (i, v) in vals.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        let _ = write!(s, "{v}");
    }
    let mut opt = |v: Option<f64>| {
        s.push(',');
        if let Some(v) = v {
            let _ = write!(s, "{v}");
        }
    };
    for i in 0..3 {
        opt(h.gps.map(|g| g[i]));
    }
    for i in 0..4 {
        opt(h.imu.map(|g| g[i]));
    }
    opt(h.depth.flatten());
}

/// Outcome of one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Pass,
    Fail,
    /// A known deviation of the seed's own model, stated rather than tested.
    Note,
}

/// One row of the report.
#[derive(Debug, Clone)]
pub struct Check {
    pub name: String,
    pub computed: String,
    pub seed: String,
    pub tolerance: String,
    pub status: Status,
    pub note: String,
}

/// Damping and damped frequency of a free decay, from its extrema: `sigma`
/// (1/s) from the slope of `ln |extremum|` against time, `omega_d` (rad/s)
/// from the mean half-period between extrema. Uses the first `n` extrema
/// (parabolic interpolation between samples).
pub fn fit_free_decay(t: &[f64], y: &[f64], n: usize) -> Option<(f64, f64)> {
    let mut ext: Vec<(f64, f64)> = Vec::new();
    if y.len() < 3 {
        return None;
    }
    ext.push((t[0], y[0]));
    for i in 1..y.len() - 1 {
        let (a, b, c) = (y[i - 1], y[i], y[i + 1]);
        if (b - a) * (c - b) < 0.0 {
            let denom = a - 2.0 * b + c;
            let off = if denom != 0.0 {
                0.5 * (a - c) / denom
            } else {
                0.0
            };
            let h = t[i + 1] - t[i];
            let yb = b - 0.25 * (a - c) * off;
            ext.push((t[i] + off * h, yb));
            if ext.len() == n {
                break;
            }
        }
    }
    if ext.len() < 3 {
        return None;
    }
    let m = ext.len() as f64;
    let (st, sl) = ext
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, y)| (a + t, b + y.abs().ln()));
    let (mt, ml) = (st / m, sl / m);
    let (mut num, mut den) = (0.0, 0.0);
    for (t, y) in &ext {
        num += (t - mt) * (y.abs().ln() - ml);
        den += (t - mt) * (t - mt);
    }
    let sigma = -num / den;
    let half = (ext[ext.len() - 1].0 - ext[0].0) / (m - 1.0);
    Some((sigma, std::f64::consts::PI / half))
}

fn pct(computed: f64, seed: f64) -> f64 {
    100.0 * (computed - seed) / seed
}

fn rel_check(
    name: &str,
    computed: f64,
    seed: f64,
    seed_text: &str,
    tol_pct: f64,
    note: &str,
) -> Check {
    let dev = pct(computed, seed);
    Check {
        name: name.into(),
        computed: format!("{computed:.3}"),
        seed: seed_text.into(),
        tolerance: format!("{tol_pct}% (is {dev:+.1}%)"),
        status: if dev.abs() <= tol_pct {
            Status::Pass
        } else {
            Status::Fail
        },
        note: note.into(),
    }
}

/// Runs a free decay of one angle (index 2 roll, 3 pitch) and fits it.
fn free_decay(hull: &Hull, dt: f64, index: usize, angle_deg: f64) -> Option<(f64, f64)> {
    let run = Run {
        scenario: if index == 2 {
            Scenario::RollDecay
        } else {
            Scenario::PitchDecay
        },
        pwm: 0.0,
        roll0_deg: if index == 2 { angle_deg } else { 0.0 },
        pitch0_deg: if index == 3 { angle_deg } else { 0.0 },
        duration_s: 3.0,
        dt,
        seed: 1,
        sea_state: SeaState::CALM,
        hull: hull.clone(),
        seabed: None,
    };
    let (mut t, mut y) = (Vec::new(), Vec::new());
    run.simulate(|b, _| {
        t.push(b.truth().t);
        y.push(b.truth().eta[index]);
    })
    .ok()?;
    fit_free_decay(&t, &y, 6)
}

/// A surge step of `force_n` per main propeller with the motor lag off:
/// returns (time constant to 63.2 %, steady surge m/s, steady pitch rad).
fn surge_step(hull: &Hull, dt: f64, force_n: f64) -> Option<(f64, f64, f64)> {
    let mut body = hull.clone();
    body.motor_lag_s = 0.0;
    let pwm = body.model.force_to_pwm(force_n);
    let run = Run {
        scenario: Scenario::SurgeStep,
        pwm,
        roll0_deg: 0.0,
        pitch0_deg: 0.0,
        duration_s: 120.0,
        dt,
        seed: 1,
        sea_state: SeaState::CALM,
        hull: body,
        seabed: None,
    };
    let (mut t, mut u, mut theta) = (Vec::new(), Vec::new(), Vec::new());
    run.simulate(|b, _| {
        let tr = b.truth();
        if tr.t <= 60.0 + 1e-9 {
            t.push(tr.t);
            u.push(tr.nu[0]);
            theta.push(tr.eta[3]);
        }
    })
    .ok()?;
    let u_ss = *u.last()?;
    let target = (1.0 - (-1.0f64).exp()) * u_ss;
    let k = u.iter().position(|&x| x >= target)?;
    let frac = (target - u[k - 1]) / (u[k] - u[k - 1]);
    let tau = t[k - 1] + frac * (t[k] - t[k - 1]);
    Some((tau, u_ss, *theta.last()?))
}

fn eig_text(c: &Complex<f64>) -> String {
    if c.im.abs() < 1e-9 {
        format!("{:.2}", c.re)
    } else {
        format!("{:.2}±{:.2}j", c.re, c.im.abs())
    }
}

/// The verification table of `hull` against the seed's numbers.
pub fn report(hull: &Hull, dt: f64) -> Vec<Check> {
    let model: &VesselModel = &hull.model;
    let mut checks = Vec::new();
    let eig: Vec<Complex<f64>> = state_matrix(model)
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    let seed_modes: [(&str, Complex<f64>); 6] = [
        ("eigenvalue: pitch mode", Complex::new(-3.31, 10.58)),
        ("eigenvalue: roll mode", Complex::new(-1.60, 11.34)),
        ("eigenvalue: real mode 1", Complex::new(-2.62, 0.0)),
        ("eigenvalue: real mode 2", Complex::new(-0.23, 0.0)),
        ("eigenvalue: real mode 3", Complex::new(-0.22, 0.0)),
        ("eigenvalue: free (x, y, psi)", Complex::new(0.0, 0.0)),
    ];
    let mut used = vec![false; eig.len()];
    for (name, want) in seed_modes {
        // Nearest unused computed eigenvalue (conjugates compare by |im|).
        let dist = |c: &Complex<f64>| (c.re - want.re).hypot(c.im.abs() - want.im);
        let best = (0..eig.len())
            .filter(|&i| !used[i])
            .min_by(|&a, &b| dist(&eig[a]).total_cmp(&dist(&eig[b])));
        let Some(i) = best else { break };
        used[i] = true;
        let d = dist(&eig[i]);
        checks.push(Check {
            name: name.into(),
            computed: eig_text(&eig[i]),
            seed: eig_text(&want),
            tolerance: "0.01 abs".into(),
            status: if d <= 0.01 {
                Status::Pass
            } else {
                Status::Fail
            },
            note: String::new(),
        });
    }
    let zeros = eig.iter().filter(|c| c.norm() < 1e-6).count();
    checks.push(Check {
        name: "eigenvalues at zero".into(),
        computed: zeros.to_string(),
        seed: "3".into(),
        tolerance: "exact".into(),
        status: if zeros == 3 {
            Status::Pass
        } else {
            Status::Fail
        },
        note: String::new(),
    });

    match surge_step(hull, dt, 1.0) {
        Some((tau, u_ss, theta)) => {
            checks.push(rel_check(
                "surge time constant (s)",
                tau,
                4.5,
                "4.5 (m/X_u)",
                5.0,
                "simulated 1 N step, motor lag off",
            ));
            checks.push(rel_check(
                "surge at 1 N per propeller (m/s)",
                u_ss,
                0.70,
                "0.70",
                2.0,
                "",
            ));
            checks.push(Check {
                name: "steady pitch in that surge (deg)".into(),
                computed: format!("{:.3}", theta.to_degrees()),
                seed: "0.34 at its test speed; ~4 observed".into(),
                tolerance: "-".into(),
                status: Status::Note,
                note: "known defect of the seed's model (sec. 6.8): pitch in surge far too small"
                    .into(),
            });
        }
        None => checks.push(failed("surge step", "could not be simulated")),
    }
    let u_full = model.full_ahead_surge_mps();
    checks.push(Check {
        name: "surge at full command (m/s)".into(),
        computed: format!("{u_full:.3}"),
        seed: format!("< {} (valid range)", model.valid_surge_mps),
        tolerance: "-".into(),
        status: if u_full < model.valid_surge_mps {
            Status::Pass
        } else {
            Status::Fail
        },
        note: "thrust limits keep the boat in the model's range".into(),
    });

    match free_decay(hull, dt, 3, 5.0) {
        Some((sigma, wd)) => {
            checks.push(rel_check(
                "pitch decay sigma (1/s)",
                sigma,
                (3.45 + 3.16) / 2.0,
                "3.45 / 3.16 (mean 3.31)",
                10.0,
                "",
            ));
            checks.push(rel_check(
                "pitch damped frequency (rad/s)",
                wd,
                (10.29 + 10.69) / 2.0,
                "10.29 / 10.69 (mean 10.49)",
                10.0,
                "",
            ));
        }
        None => checks.push(failed("pitch decay", "no oscillation to fit")),
    }
    match free_decay(hull, dt, 2, 10.0) {
        Some((sigma, wd)) => {
            checks.push(rel_check(
                "roll damped frequency (rad/s)",
                wd,
                (10.45 + 10.13) / 2.0,
                "10.45 / 10.13 (mean 10.29)",
                12.0,
                "the seed's matrices give ~10 % above its fit",
            ));
            let seed_sigma = (0.95 + 0.72) / 2.0;
            checks.push(Check {
                name: "roll decay sigma (1/s)".into(),
                computed: format!("{sigma:.3}"),
                seed: "0.95 / 0.72 (mean 0.835)".into(),
                tolerance: format!("- (is {:+.0}%)", pct(sigma, seed_sigma)),
                status: Status::Note,
                note: "the seed's model damps roll ~2x its fitted decay; its matrices are kept"
                    .into(),
            });
        }
        None => checks.push(failed("roll decay", "no oscillation to fit")),
    }
    checks
}

fn failed(name: &str, why: &str) -> Check {
    Check {
        name: name.into(),
        computed: "-".into(),
        seed: "-".into(),
        tolerance: "-".into(),
        status: Status::Fail,
        note: why.into(),
    }
}

/// The report as a text table.
pub fn format_report(hull_name: &str, checks: &[Check]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model report for hull `{hull_name}` against the seed (SPEC section 2)"
    );
    let _ = writeln!(
        s,
        "{:<34} {:<14} {:<36} {:<18} {:<6} note",
        "check", "computed", "seed", "tolerance", "result"
    );
    for c in checks {
        let status = match c.status {
            Status::Pass => "PASS",
            Status::Fail => "FAIL",
            Status::Note => "NOTE",
        };
        let _ = writeln!(
            s,
            "{:<34} {:<14} {:<36} {:<18} {:<6} {}",
            c.name, c.computed, c.seed, c.tolerance, status, c.note
        );
    }
    let fails = checks.iter().filter(|c| c.status == Status::Fail).count();
    let _ = writeln!(
        s,
        "{} checks, {} failed, {} stated deviations",
        checks.len(),
        fails,
        checks.iter().filter(|c| c.status == Status::Note).count()
    );
    s
}

/// Runs `sitl model`; returns the process exit code.
pub fn run(args: &ModelArgs) -> anyhow::Result<i32> {
    let run = Run::from_args(args)?;
    if args.report {
        let checks = report(&run.hull, run.dt);
        let text = format_report(&run.hull.name, &checks);
        match &args.out {
            Some(p) => {
                std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?
            }
            None => print!("{text}"),
        }
        let failed = checks.iter().any(|c| c.status == Status::Fail);
        return Ok(if failed { 1 } else { 0 });
    }
    match &args.out {
        Some(p) => {
            let f =
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
            run.write_csv(&mut std::io::BufWriter::new(f))?;
        }
        None => {
            let stdout = std::io::stdout();
            run.write_csv(&mut std::io::BufWriter::new(stdout.lock()))?;
        }
    }
    Ok(0)
}
