//! `sitl turn-report`: seeded closed-loop runs of the formation's turn at
//! the end of a survey band, measured on the simulator's truth against the
//! walls of the basin the turn is planned in.
//!
//! Each run: a formation of 2 to 6 boats (the coordinator's slots, fixed in
//! the plane across the lines, at the survey's line spacing) sails a run
//! line north, the planner's band-to-band turn (two quarter circles of the
//! boats' turn radius joined by a straight across the band) to starboard
//! or to port, and the next band's line back south. The basin's end wall
//! lies the survey's margin beyond the turn's farthest point, its side
//! walls the margin beyond the outermost lines' swaths. Drawn per seed: the
//! number of boats, the side, a current of up to 0.25 m/s from any
//! direction, message loss of up to 10 %, the boats' start a few metres off
//! their slots; the sensors' noise comes from the seed too.
//!
//! Figures per run: how far any boat's true position went beyond a wall,
//! the closest two boats came, and whether the leader finished in time.

use autopilot::formation::{LeaderPhase, VirtualLeader, VlConfig};
use gcs_bridge::coordinator::slots::{self, Shape, SlotFrame};
use mission::geo::LocalFrame;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::flotilla::{BoatSpec, Flotilla, FlotillaConfig, NetConfig, COORDINATOR_SYSID};
use crate::formation_report::{arm_and_follow, formation_params, CRUISE_M_S, FORMATION_ID};

/// The survey's line spacing: an 8 m swath less 15 % overlap, m.
pub const SPACING_M: f64 = 6.8;
/// The boats' turn radius (the planner's), m.
pub const TURN_RADIUS_M: f64 = 5.0;
/// The margin the planner keeps from a wall, m.
pub const MARGIN_M: f64 = 1.5;
/// The run line before the turn, m (the boats settle on it).
const LINE_IN_M: f64 = 140.0;
/// Shape errors count on the line in from this far along it, m.
const LINE_SETTLE_M: f64 = 40.0;
/// The line after it, m.
const LINE_OUT_M: f64 = 50.0;
/// Simulated time a run may take, s.
pub const RUN_S: f64 = 400.0;
/// The one limit a run is held to: no boat beyond a wall by more, m.
pub const OUTSIDE_LIMIT_M: f64 = 1.0;
/// A boat is back in its slot after a turn within this, m.
pub const SETTLED_M: f64 = 1.0;

/// The leader's path: north from the origin, the band-to-band turn to
/// starboard (or port) onto the line `n * spacing` across, and back south.
/// Arcs arrive as chords of 5 degrees, as a planner's mission sends them.
pub fn turn_path(n: usize, spacing: f64, radius: f64, starboard: bool) -> Vec<Vector2<f64>> {
    let side = if starboard { 1.0 } else { -1.0 };
    let band = n as f64 * spacing;
    let mut w = vec![Vector2::new(0.0, 0.0), Vector2::new(LINE_IN_M, 0.0)];
    // The first quarter: centre `radius` to the side of the line's end.
    for k in 1..=18 {
        let a = (k as f64 * 5.0).to_radians();
        w.push(Vector2::new(
            LINE_IN_M + radius * a.sin(),
            side * (radius - radius * a.cos()),
        ));
    }
    // Across the band (when it is wider than the two arcs).
    let across = (band - 2.0 * radius).max(0.0);
    let y0 = side * (radius + across);
    for k in 1..=18 {
        let a = (k as f64 * 5.0).to_radians();
        w.push(Vector2::new(
            LINE_IN_M + radius * a.cos(),
            y0 + side * radius * a.sin(),
        ));
    }
    let end_y = side * (2.0 * radius + across);
    w.push(Vector2::new(LINE_IN_M - LINE_OUT_M, end_y));
    w
}

/// One run's draws and figures.
#[derive(Debug, Clone, PartialEq)]
pub struct TurnRun {
    pub seed: u64,
    pub boats: usize,
    pub starboard: bool,
    /// m/s north, east.
    pub current: [f64; 2],
    pub loss: f64,
    /// How far the farthest boat went beyond a wall, m (0: never).
    pub outside_m: f64,
    /// Which boat (system id) and when, s.
    pub outside_at: (u8, f64),
    pub min_separation_m: f64,
    pub r_min_m: f64,
    pub finished: bool,
    /// Shape error on truth (a boat's distance from its slot) on the
    /// straights: the line in from 40 m along it to the turn, the
    /// line out once settled, RMS over boats and samples, m.
    pub straight_rms_m: f64,
    /// How far the leader sailed after its last arc until every boat was
    /// within [`SETTLED_M`] of its slot, m (`None`: never on the line out).
    pub settle_m: Option<f64>,
}

impl TurnRun {
    pub fn violated(&self) -> bool {
        self.outside_m > OUTSIDE_LIMIT_M || self.min_separation_m < self.r_min_m || !self.finished
    }
}

/// The basin's walls for a run: `[north, west, east]`, m (the south is
/// open water behind the start).
fn walls(lateral: &[f64], band: f64, starboard: bool, radius: f64) -> [f64; 3] {
    let lo = lateral.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = lateral.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lines_lo, lines_hi) = if starboard {
        (lo, hi + band)
    } else {
        (lo - band, hi)
    };
    // The outermost line's swath reaches the wall: half a spacing, plus the
    // margin kept beyond it.
    let pad = SPACING_M / 2.0 + MARGIN_M;
    [
        LINE_IN_M + radius + MARGIN_M,
        lines_lo - pad,
        lines_hi + pad,
    ]
}

/// What a batch may change from the defaults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TurnSetup {
    /// Set on every boat over the formation defaults.
    pub params: Vec<(String, f32)>,
    /// The leader's fastest turn (the coordinator's FORM_TURN_RATE), deg/s.
    pub turn_rate_deg_s: Option<f64>,
}

/// One seeded run with the defaults.
pub fn turn_run(seed: u64) -> Result<TurnRun, String> {
    turn_run_with(seed, &TurnSetup::default())
}

/// One seeded run of `setup`.
pub fn turn_run_with(seed: u64, setup: &TurnSetup) -> Result<TurnRun, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7E57_7022);
    let n = rng.gen_range(2..=6usize);
    let starboard = rng.gen_bool(0.5);
    let (cs, cd) = (
        rng.gen_range(0.0..0.25),
        rng.gen_range(0.0..std::f64::consts::TAU),
    );
    let current = [cs * cd.cos(), cs * cd.sin()];
    let loss = rng.gen_range(0.0..0.1);
    let boats: Vec<Option<u8>> = (1..=n as u8).map(Some).collect();
    let frame_slots = SlotFrame::Ned { bearing_rad: 0.0 };
    let assignments = slots::assign(
        Shape::PotentialField,
        SPACING_M,
        frame_slots,
        FORMATION_ID,
        COORDINATOR_SYSID,
        &boats,
    );
    let lateral: Vec<f64> = (0..n).map(|k| slots::lateral(k, n, SPACING_M)).collect();
    let specs = lateral
        .iter()
        .map(|y| {
            let mut b = BoatSpec::at(
                rng.gen_range(-3.0..1.0),
                y + rng.gen_range(-1.0..1.0),
                rng.gen_range(-0.2..0.2),
            );
            b.params = formation_params();
            b.current_ned = current;
            for (name, v) in &setup.params {
                let name: &'static str = leak_name(name);
                b.params.retain(|(n, _)| *n != name);
                b.params.push((name, *v));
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
        boats: specs,
    })?;
    let mut cfg = VlConfig::new(FORMATION_ID, CRUISE_M_S, slots::offsets(&assignments));
    if let Some(rate) = setup.turn_rate_deg_s {
        cfg.turn_rate_max_rad_s = rate.to_radians();
    }
    let path = turn_path(n, SPACING_M, TURN_RADIUS_M, starboard);
    let vl =
        VirtualLeader::new(cfg, LocalFrame::new(home), path, 0.0).map_err(|e| e.to_string())?;
    f.set_coordinator(vl, assignments);
    f.run_for(crate::formation_report::SETTLE_S, |_| {});
    for i in 0..n {
        arm_and_follow(&mut f, i)?;
    }
    let r_min = f64::from(f.boats[0].autopilot().params().get("FORM_R_MIN"));
    let [north, west, east] = walls(&lateral, n as f64 * SPACING_M, starboard, TURN_RADIUS_M);
    let mut outside = (0.0f64, 0u8, 0.0f64);
    let mut min_sep = f.min_separation().0;
    let mut k = 0u64;
    let offsets = slots::offsets(&assignments_of(&f));
    // The arc length where the last arc ends.
    let last_arc_end = f
        .coordinator
        .as_ref()
        .and_then(|c| c.leader.path().arcs_ahead(0.0, f64::INFINITY).last())
        .map_or(f64::INFINITY, |a| a.s1);
    let (mut sq, mut count) = (0.0, 0usize);
    let mut settle: Option<f64> = None;
    let finished = f.run_until(RUN_S, |f| {
        k += 1;
        // At 20 Hz: every boat against the walls, every pair's distance,
        // every boat's distance from its slot.
        if k.is_multiple_of(5) {
            min_sep = min_sep.min(f.min_separation().0);
            for b in &f.boats {
                let p = b.true_pos();
                let d = (p.x - north).max(west - p.y).max(p.y - east);
                if d > outside.0 {
                    outside = (d, b.system_id(), f.t());
                }
            }
            if let Some(c) = f.coordinator.as_ref() {
                let m = c.leader.motion();
                let s = c.leader.sailed_m();
                let errors: Vec<f64> = f
                    .boats
                    .iter()
                    .zip(&offsets)
                    .map(|(b, o)| (m.slot(o).0 - b.true_pos()).norm())
                    .collect();
                let worst = errors.iter().copied().fold(0.0, f64::max);
                let line_in = s >= LINE_SETTLE_M && m.turn_rate == 0.0 && s < last_arc_end;
                if s > last_arc_end && settle.is_none() && worst <= SETTLED_M {
                    settle = Some(s - last_arc_end);
                }
                if line_in || settle.is_some() {
                    sq += errors.iter().map(|e| e * e).sum::<f64>();
                    count += errors.len();
                }
            }
        }
        f.coordinator
            .as_ref()
            .is_some_and(|c| c.leader.phase() == LeaderPhase::Done)
    });
    Ok(TurnRun {
        seed,
        boats: n,
        starboard,
        current,
        loss,
        outside_m: outside.0,
        outside_at: (outside.1, outside.2),
        min_separation_m: min_sep,
        r_min_m: r_min,
        finished,
        straight_rms_m: (sq / count.max(1) as f64).sqrt(),
        settle_m: settle,
    })
}

fn assignments_of(f: &Flotilla) -> Vec<autopilot::formation::SlotAssignment> {
    f.coordinator
        .as_ref()
        .map(|c| c.assignments.clone())
        .unwrap_or_default()
}

/// A parameter name as the flotilla's boat specs hold it (names live for
/// the whole run of a report; the few given are leaked once each).
fn leak_name(name: &str) -> &'static str {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    static NAMES: Mutex<BTreeMap<String, &'static str>> = Mutex::new(BTreeMap::new());
    let mut names = NAMES.lock().unwrap_or_else(|e| e.into_inner());
    names
        .entry(name.to_string())
        .or_insert_with(|| Box::leak(name.to_string().into_boxed_str()))
}

/// `runs` runs from `first_seed` on, over `threads`.
pub fn turn_batch(
    first_seed: u64,
    runs: usize,
    threads: usize,
    setup: &TurnSetup,
) -> Result<Vec<TurnRun>, String> {
    crate::formation_report::seeded_runs(first_seed, runs, threads, |k| turn_run_with(k, setup))
}

/// The batch's figures as text.
pub fn format(runs: &[TurnRun], wall_s: f64) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let mut out: Vec<f64> = runs.iter().map(|r| r.outside_m).collect();
    out.sort_by(f64::total_cmp);
    let q = |p: f64| out[((out.len() - 1) as f64 * p).round() as usize];
    let min_sep = runs
        .iter()
        .map(|r| r.min_separation_m)
        .fold(f64::INFINITY, f64::min);
    let r_min = runs.iter().map(|r| r.r_min_m).fold(0.0, f64::max);
    let bad: Vec<&TurnRun> = runs.iter().filter(|r| r.violated()).collect();
    let _ = writeln!(
        s,
        "turn report: {} runs (2-6 boats, {SPACING_M} m apart, {TURN_RADIUS_M} m turns, walls {MARGIN_M} m beyond), {wall_s:.0} s of wall time",
        runs.len()
    );
    if out.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "  beyond a wall, m: max {:.2}  p99 {:.2}  p95 {:.2}  median {:.2}; runs beyond at all: {}",
        q(1.0),
        q(0.99),
        q(0.95),
        q(0.5),
        runs.iter().filter(|r| r.outside_m > 0.0).count()
    );
    let mut rms: Vec<f64> = runs.iter().map(|r| r.straight_rms_m).collect();
    rms.sort_by(f64::total_cmp);
    let settle = runs
        .iter()
        .map(|r| r.settle_m.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "  shape error on straights, RMS per run, m: median {:.2}  max {:.2}; settled within {SETTLED_M} m after the turn in at most {settle:.1} m",
        rms[rms.len() / 2],
        rms[rms.len() - 1]
    );
    let _ = writeln!(
        s,
        "  closest boats: {min_sep:.2} m (safety radius FORM_R_MIN {r_min:.2} m); unfinished runs: {}",
        runs.iter().filter(|r| !r.finished).count()
    );
    for r in bad.iter().take(20) {
        let _ = writeln!(
            s,
            "  FAILED seed {}: {} boats to {}, current {:.2}/{:.2} m/s, loss {:.0} %: {:.2} m beyond (boat {} at {:.0} s), closest {:.2} m, finished {}",
            r.seed,
            r.boats,
            if r.starboard { "starboard" } else { "port" },
            r.current[0],
            r.current[1],
            100.0 * r.loss,
            r.outside_m,
            r.outside_at.0,
            r.outside_at.1,
            r.min_separation_m,
            r.finished
        );
    }
    let _ = writeln!(
        s,
        "  {}",
        if bad.is_empty() {
            format!(
                "every run within {OUTSIDE_LIMIT_M} m of the walls and clear of the safety radius"
            )
        } else {
            format!("{} runs FAILED", bad.len())
        }
    );
    s
}

/// Arguments of `sitl turn-report`.
#[derive(Debug, Clone, clap::Args)]
pub struct TurnReportArgs {
    /// The first seed; runs take the seeds from it on.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    #[arg(long, default_value_t = 1000)]
    pub runs: usize,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// A boat parameter over the formation defaults, NAME=VALUE (repeatable).
    #[arg(long = "param", value_parser = parse_param)]
    pub params: Vec<(String, f32)>,
    /// The leader's fastest turn, deg/s (the coordinator's FORM_TURN_RATE;
    /// default its default).
    #[arg(long, value_parser = parse_rate)]
    pub turn_rate: Option<f64>,
}

fn parse_rate(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e| format!("{s:?}: not a number ({e})"))?;
    if !(1.0..=60.0).contains(&v) {
        return Err(format!("{v} deg/s: the turn rate must be 1 to 60 deg/s"));
    }
    Ok(v)
}

fn parse_param(s: &str) -> Result<(String, f32), String> {
    let (name, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected NAME=VALUE"))?;
    let v: f32 = v
        .trim()
        .parse()
        .map_err(|e| format!("{s:?}: the value is not a number ({e})"))?;
    let name = name.trim().to_ascii_uppercase();
    if name.is_empty() || name.len() > 16 {
        return Err(format!("{s:?}: a parameter name has 1 to 16 characters"));
    }
    Ok((name, v))
}

/// Runs the batch and prints it; exit code 0 when every run met the
/// limits, 1 otherwise.
pub fn run(args: &TurnReportArgs) -> anyhow::Result<i32> {
    if args.runs == 0 {
        anyhow::bail!("--runs must be at least 1");
    }
    // The one wall-clock reading: how long the batch takes, for the report.
    let t0 = std::time::Instant::now();
    let setup = TurnSetup {
        params: args.params.clone(),
        turn_rate_deg_s: args.turn_rate,
    };
    let runs =
        turn_batch(args.first_seed, args.runs, args.threads, &setup).map_err(anyhow::Error::msg)?;
    print!("{}", format(&runs, t0.elapsed().as_secs_f64()));
    Ok(if runs.iter().any(TurnRun::violated) {
        1
    } else {
        0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_turn_joins_the_band_and_the_walls_clear_every_line() {
        let w = turn_path(4, SPACING_M, TURN_RADIUS_M, true);
        let end = *w.last().unwrap();
        assert!((end.y - 4.0 * SPACING_M).abs() < 1e-9, "{end}");
        let top = w.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
        assert!((top - (LINE_IN_M + TURN_RADIUS_M)).abs() < 1e-9);
        let port = turn_path(2, SPACING_M, TURN_RADIUS_M, false);
        assert!((port.last().unwrap().y + 2.0 * SPACING_M).abs() < 1e-9);
        let lateral = [-3.4, 3.4];
        let [n, west, east] = walls(&lateral, 13.6, true, TURN_RADIUS_M);
        assert_eq!(n, LINE_IN_M + TURN_RADIUS_M + MARGIN_M);
        assert!((west - (-3.4 - 3.4 - 1.5)).abs() < 1e-9);
        assert!((east - (3.4 + 13.6 + 3.4 + 1.5)).abs() < 1e-9);
    }
}
