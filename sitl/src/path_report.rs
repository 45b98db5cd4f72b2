//! `sitl path-report`: does a boat in AUTO stay on the inside of the
//! curves and corners it is asked to sail? One simulated boat, in closed
//! loop (simulator -> sensors -> AHRS + EKF -> AUTO, guidance, control ->
//! propellers) on injected time, with seeded sensor noise and a current,
//! sails five plans at the survey's cruise speed (1.5 m/s):
//!
//! The boat starts (at rest) at the first waypoint, heading along the
//! first leg.
//!
//! - a straight line of 200 m, for the cross-track error on a straight;
//! - a U-turn of radius 5 m (the planner's turn radius) chopped into
//!   waypoints at 0.2 m chord tolerance, as `mission::survey` writes it;
//! - a rectangle with four 90-degree corners;
//! - a 30-degree corner (the legs 30 degrees apart: the boat turns through
//!   150 degrees), as a perimeter pass has at an acute corner of its basin;
//! - a right-angle corner sailed round a loop of the turn radius (past the
//!   corner, 270 degrees the other way, back through it), as a perimeter
//!   pass sails a sharp corner where the loop fits.
//!
//! Measured on the TRUE position, from 20 m along the first leg on (the
//! boat starts from rest): the largest outward excursion from the
//! planned path (the polyline of the waypoints; outward is the side away from the turns) and the cross-track RMS on the straights (10 m after a
//! corner to 5 m before the next one). `--seeds N` runs N seeds and prints
//! the percentiles.

use std::fmt::Write as _;

use autopilot::autopilot::Mode;
use nalgebra::Vector2;

use crate::boat::{InitialState, SimConfig};
use crate::track_report::{plan_through, ClosedLoop, HOME, SETTLE_S};

/// The survey's cruise speed, m/s (`mission::survey::planner::Speeds`).
pub const CRUISE_M_S: f64 = 1.5;
/// The planner's turn radius, m.
pub const TURN_RADIUS_M: f64 = 5.0;
/// The planner's chord tolerance, m.
pub const CHORD_TOL_M: f64 = 0.2;
/// Speed of the current the boat sails in, m/s (its direction depends on the seed).
pub const CURRENT_M_S: f64 = 0.15;
/// The bound the issue sets on the outward excursion, m.
pub const EXCURSION_LIMIT_M: f64 = 1.0;

/// Measuring starts once the boat is this far along its first leg, m: the
/// start from rest is left out.
pub const LEAD_IN_M: f64 = 20.0;
/// Straight-line samples start this far after a segment's start, m.
const STRAIGHT_SKIP_START_M: f64 = 10.0;
/// ... and end this far before its end, m.
const STRAIGHT_SKIP_END_M: f64 = 5.0;

/// The plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    Straight,
    UTurn,
    Rectangle,
    Corner30,
    CornerLoop,
}

impl Scenario {
    pub const ALL: [Scenario; 5] = [
        Scenario::Straight,
        Scenario::UTurn,
        Scenario::Rectangle,
        Scenario::Corner30,
        Scenario::CornerLoop,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Scenario::Straight => "straight line 200 m (excursion to either side)",
            Scenario::UTurn => "U-turn, radius 5 m chopped at 0.2 m",
            Scenario::Rectangle => "rectangle 40 x 20 m, 90-degree corners",
            Scenario::Corner30 => "30-degree corner (150-degree turn)",
            Scenario::CornerLoop => "right-angle corner sailed round a loop of radius 5 m",
        }
    }

    /// The waypoints, north and east m.
    pub fn points(self) -> Vec<Vector2<f64>> {
        let v = Vector2::new;
        match self {
            Scenario::Straight => vec![v(0.0, 0.0), v(200.0, 0.0)],
            Scenario::UTurn => {
                let r = TURN_RADIUS_M;
                let mut pts = vec![v(0.0, 0.0), v(40.0, 0.0)];
                // Centre (40, r): a turn to starboard from north to south.
                let step = 2.0 * (1.0 - CHORD_TOL_M / r).acos();
                let n = (std::f64::consts::PI / step).ceil() as usize;
                for i in 1..=n {
                    let a = std::f64::consts::PI * i as f64 / n as f64;
                    pts.push(v(40.0 + r * a.sin(), r - r * a.cos()));
                }
                pts.push(v(0.0, 2.0 * r));
                pts
            }
            Scenario::Rectangle => vec![
                v(0.0, 0.0),
                v(40.0, 0.0),
                v(40.0, 20.0),
                v(0.0, 20.0),
                v(0.0, 0.0),
                v(40.0, 0.0),
            ],
            Scenario::Corner30 => {
                let back = 150f64.to_radians();
                vec![
                    v(0.0, 0.0),
                    v(40.0, 0.0),
                    v(40.0 + 40.0 * back.cos(), 40.0 * back.sin()),
                ]
            }
            Scenario::CornerLoop => {
                // North to the corner (40, 0), then east; past it by r, round
                // 270 degrees to port, back through the corner.
                let r = TURN_RADIUS_M;
                let mut pts = vec![v(0.0, 0.0), v(40.0 + r, 0.0)];
                let sweep = 1.5 * std::f64::consts::PI;
                let step = 2.0 * (1.0 - CHORD_TOL_M / r).acos();
                let n = (sweep / step).ceil() as usize;
                // Centre (40 + r, -r), to port of the first leg: the loop
                // starts east of it heading north and ends west of the
                // corner heading east (as `mission::survey`'s corner loop).
                let c = v(40.0 + r, -r);
                for i in 1..=n {
                    let phi = std::f64::consts::FRAC_PI_2 - sweep * i as f64 / n as f64;
                    pts.push(c + v(r * phi.cos(), r * phi.sin()));
                }
                pts.push(v(40.0, 40.0));
                pts
            }
        }
    }
}

/// The figures of one run, on the true position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunFigures {
    /// Largest distance outside the planned path, on its outward side, m.
    pub max_outward_m: f64,
    /// Largest distance inside it, m (how much a corner is cut).
    pub max_inward_m: f64,
    /// Cross-track RMS on the straights, m, and its sample count.
    pub straight_rms_m: f64,
    pub straight_samples: usize,
    /// Waypoints reached in order and the mission finished.
    pub in_order: bool,
    pub finished: bool,
    /// From the mission start to its end, s.
    pub duration_s: f64,
}

/// Where `p` lies against the polyline `pts`: the signed distance to its
/// nearest point (positive to starboard), and, when that point is on a
/// segment's straight part, the segment's index, the along-track distance
/// on it and the segment's length.
pub fn polyline_offset(pts: &[Vector2<f64>], p: Vector2<f64>) -> (f64, Option<(usize, f64, f64)>) {
    let mut best = (f64::INFINITY, 0.0, None);
    for i in 0..pts.len().saturating_sub(1) {
        let (a, b) = (pts[i], pts[i + 1]);
        let d = b - a;
        let len = d.norm();
        if len < 1e-9 {
            continue;
        }
        let t = d / len;
        let along = (p - a).dot(&t);
        let (q, seg) = if along <= 0.0 {
            (a, None)
        } else if along >= len {
            (b, None)
        } else {
            (a + t * along, Some((i, along, len)))
        };
        let dist = (p - q).norm();
        if dist < best.0 {
            // Side: against the segment, or at a vertex against the mean
            // direction of the two segments that meet there.
            let dir = match seg {
                Some(_) => t,
                None => {
                    let j = if along <= 0.0 { i } else { i + 1 };
                    let t_in = if j > 0 {
                        (pts[j] - pts[j - 1]).normalize()
                    } else {
                        t
                    };
                    let t_out = if j + 1 < pts.len() {
                        (pts[j + 1] - pts[j]).normalize()
                    } else {
                        t
                    };
                    let m = t_in + t_out;
                    if m.norm() > 1e-9 {
                        m
                    } else {
                        t_in
                    }
                }
            };
            let rel = p - q;
            let side = dir.x * rel.y - dir.y * rel.x;
            best = (dist, if side >= 0.0 { 1.0 } else { -1.0 }, seg);
        }
    }
    (best.0 * best.1, best.2)
}

/// +1 when the path turns to port overall (its outside is to starboard),
/// -1 when it turns to starboard, 0 when it is straight (both sides are
/// outside).
pub fn outward_sign(pts: &[Vector2<f64>]) -> f64 {
    let mut turn = 0.0;
    for w in pts.windows(3) {
        let (a, b) = (w[1] - w[0], w[2] - w[1]);
        turn += (a.x * b.y - a.y * b.x).atan2(a.dot(&b));
    }
    if turn < -1e-9 {
        1.0
    } else if turn > 1e-9 {
        -1.0
    } else {
        0.0
    }
}

/// The current of a seed: [`CURRENT_M_S`] towards a direction spread over
/// the compass by the seed (golden-ratio steps), north and east m/s.
pub fn current_of(seed: u64) -> [f64; 2] {
    let frac = (seed as f64 * 0.618_033_988_749_895).fract();
    let dir = frac * std::f64::consts::TAU;
    [CURRENT_M_S * dir.cos(), CURRENT_M_S * dir.sin()]
}

/// Sails one scenario with one seed and measures it.
pub fn run_one(scenario: Scenario, seed: u64) -> Result<RunFigures, String> {
    let pts = scenario.points();
    let first = pts[1] - pts[0];
    let cur = current_of(seed);
    // The boat drifts with the current while it settles: it starts upstream
    // so as to lie near the first waypoint when the mission starts.
    let mut cfg = SimConfig::aauship(HOME, seed);
    cfg.initial = InitialState {
        x: pts[0].x - cur[0] * SETTLE_S,
        y: pts[0].y - cur[1] * SETTLE_S,
        psi: first.y.atan2(first.x),
        ..Default::default()
    };
    cfg.environment.current.north_mps = cur[0];
    cfg.environment.current.east_mps = cur[1];
    let mut params = autopilot::autopilot::Autopilot::default_params();
    params
        .set("WP_SPEED", CRUISE_M_S as f32)
        .map_err(|e| e.to_string())?;
    let mut cl = ClosedLoop::new(cfg, params).map_err(|e| e.to_string())?;
    let plan = plan_through(cl.sim.frame(), HOME, &pts);
    let expected: Vec<u16> = (1..=pts.len() as u16).collect();
    cl.ap.set_mission(plan);
    cl.settle_and_arm()?;
    let t0 = cl.t();
    cl.ap.start_mission(t0).map_err(|r| r.reason)?;
    let length: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let budget = 3.0 * length / CRUISE_M_S + 120.0;
    let out_sign = outward_sign(&pts);
    let (mut out_max, mut in_max) = (0.0f64, 0.0f64);
    let (mut s2, mut n) = (0.0, 0usize);
    let mut measuring = false;
    cl.run_until(budget, |c| {
        if c.ap.mode() != Mode::Auto || c.mission_finished() {
            return c.mission_finished();
        }
        // The start from rest is not what is measured: from LEAD_IN_M on.
        let lead = autopilot::guidance::los::path_errors(pts[0], pts[1], c.true_pos());
        measuring |= lead.along_m >= LEAD_IN_M;
        if !measuring {
            return false;
        }
        let (e, seg) = polyline_offset(&pts, c.true_pos());
        let out = if out_sign == 0.0 {
            e.abs()
        } else {
            out_sign * e
        };
        out_max = out_max.max(out);
        in_max = in_max.max(-out_sign * e);
        if let Some((_, along, len)) = seg {
            if along >= STRAIGHT_SKIP_START_M && along <= len - STRAIGHT_SKIP_END_M {
                s2 += e * e;
                n += 1;
            }
        }
        false
    });
    Ok(RunFigures {
        max_outward_m: out_max,
        max_inward_m: in_max,
        straight_rms_m: (s2 / n.max(1) as f64).sqrt(),
        straight_samples: n,
        in_order: cl.reached() == expected,
        finished: cl.mission_finished(),
        duration_s: cl.t() - t0,
    })
}

/// The `q`-quantile (0..1) of sorted values, nearest rank.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// Figures of one scenario over many seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub scenario: Scenario,
    pub runs: Vec<RunFigures>,
}

impl Summary {
    fn sorted(&self, f: impl Fn(&RunFigures) -> f64) -> Vec<f64> {
        let mut v: Vec<f64> = self.runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Runs that broke the 1 m bound, missed a waypoint or did not finish.
    pub fn failures(&self) -> usize {
        self.runs
            .iter()
            .filter(|r| r.max_outward_m >= EXCURSION_LIMIT_M || !r.in_order || !r.finished)
            .count()
    }

    /// RMS of the straight-line cross-track over every run's samples, m.
    pub fn straight_rms_m(&self) -> f64 {
        let (s2, n) = self.runs.iter().fold((0.0, 0usize), |(s, n), r| {
            (
                s + r.straight_rms_m * r.straight_rms_m * r.straight_samples as f64,
                n + r.straight_samples,
            )
        });
        (s2 / n.max(1) as f64).sqrt()
    }

    fn format(&self, s: &mut String) {
        let out = self.sorted(|r| r.max_outward_m);
        let inw = self.sorted(|r| r.max_inward_m);
        let dur = self.sorted(|r| r.duration_s);
        let _ = writeln!(s, "{} ({} runs)", self.scenario.name(), self.runs.len());
        let row = |s: &mut String, name: &str, v: &[f64], unit: &str| {
            let _ = writeln!(
                s,
                "  {name:<22} p50 {:6.2}  p90 {:6.2}  p99 {:6.2}  max {:6.2} {unit}",
                quantile(v, 0.5),
                quantile(v, 0.9),
                quantile(v, 0.99),
                v.last().copied().unwrap_or(f64::NAN)
            );
        };
        row(s, "outward excursion", &out, "m");
        row(s, "inward (corner cut)", &inw, "m");
        row(s, "mission time", &dur, "s");
        let _ = writeln!(
            s,
            "  straight cross-track RMS {:.3} m; runs at or over {EXCURSION_LIMIT_M} m, out of order or unfinished: {}",
            self.straight_rms_m(),
            self.failures()
        );
    }
}

/// Runs every scenario for seeds `first..first + count`.
pub fn run_seeds(first: u64, count: u64) -> Result<Vec<Summary>, String> {
    Scenario::ALL
        .iter()
        .map(|&scenario| {
            let runs = (first..first + count)
                .map(|seed| run_one(scenario, seed))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Summary { scenario, runs })
        })
        .collect()
}

/// Arguments of `sitl path-report`.
#[derive(Debug, Clone, clap::Args)]
pub struct PathReportArgs {
    /// First seed of the simulator's random streams (sensor noise, current direction).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of seeds to run, from `--seed` on.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
}

/// Runs the scenarios and prints the figures; exit code 0 when every run
/// stayed within 1 m outward with its waypoints reached in order, 1 otherwise.
pub fn run(args: &PathReportArgs) -> anyhow::Result<i32> {
    let all = run_seeds(args.seed, args.seeds).map_err(anyhow::Error::msg)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "sitl path-report: seeds {}..{}, {CRUISE_M_S} m/s, current {CURRENT_M_S} m/s (direction by seed), truth\n",
        args.seed,
        args.seed + args.seeds - 1
    );
    for sum in &all {
        sum.format(&mut s);
    }
    print!("{s}");
    Ok(if all.iter().all(|x| x.failures() == 0) {
        0
    } else {
        1
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    #[test]
    fn offset_from_a_polyline_is_signed_by_side() {
        let pts = [v(0.0, 0.0), v(10.0, 0.0), v(10.0, 10.0)];
        // East of the first (northward) leg: starboard.
        let (e, seg) = polyline_offset(&pts, v(5.0, 1.0));
        assert!((e - 1.0).abs() < 1e-12);
        assert_eq!(seg.map(|s| s.0), Some(0));
        // Beyond the corner, outside it: to port of the mean direction
        // of the two legs (north-east).
        let (e, seg) = polyline_offset(&pts, v(12.0, -1.0));
        assert!((e + 5f64.sqrt()).abs() < 1e-12, "{e}");
        assert!(seg.is_none());
        // The path turns to starboard: its outside is to port.
        assert_eq!(outward_sign(&pts), -1.0);
    }

    #[test]
    fn the_u_turn_keeps_its_chords_within_tolerance() {
        let pts = Scenario::UTurn.points();
        let c = v(40.0, TURN_RADIUS_M);
        for w in pts[1..pts.len() - 1].windows(2) {
            let mid = (w[0] + w[1]) / 2.0;
            let sag = TURN_RADIUS_M - (mid - c).norm();
            assert!(
                sag <= CHORD_TOL_M + 1e-9 && sag > 0.5 * CHORD_TOL_M,
                "{sag}"
            );
        }
        assert_eq!(outward_sign(&pts), -1.0);
    }

    #[test]
    fn currents_differ_by_seed_and_keep_their_speed() {
        let (a, b) = (current_of(1), current_of(2));
        assert!((a[0].hypot(a[1]) - CURRENT_M_S).abs() < 1e-12);
        assert!((a[0] - b[0]).abs() + (a[1] - b[1]).abs() > 0.05);
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 2.0);
        assert_eq!(quantile(&v, 0.99), 4.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
    }
}
