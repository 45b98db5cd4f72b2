//! What the survey measures as it sails, from the simulator's truth: each
//! boat's track, distance and energy, its error from the slot it keeps
//! (in formation) or the line it sails (on its own), the closest two boats
//! came, how far each boat was outside the area's water (outside its
//! outer ring or inside a hole, on the boat's true position at every
//! sample while it is armed), and a live coverage count for the progress
//! line.
//!
//! Errors are counted on straights only, as the formation report does:
//! from [`SETTLE_S`] after the leader last turned (faster than
//! [`TURN_RATE`]) or waited, and on a
//! boat's own lines from [`LEG_SETTLE_M`] after the start of each leg.

use autopilot::formation::messages::LeaderPhase;
use autopilot::vehicle::backend::VehicleBackend;
use autopilot::vehicle::modes;
use mission::geo::{Geo, LocalFrame};
use mission::item::{cmd, MissionPlan};
use mission::report::outside::Outside;
use mission::sounding::Sounding;
use mission::survey::area::{to_local, Area, P2};
use nalgebra::Vector2;

use super::coordinated::Coordinated;

/// Seconds after the leader's last turn or wait before a sample counts.
pub const SETTLE_S: f64 = 20.0;
/// The leader turns faster than this: not a straight, rad/s.
const TURN_RATE: f64 = 2e-3;
/// Metres into a boat's own leg before its cross-track error counts.
pub const LEG_SETTLE_M: f64 = 10.0;
/// Own legs shorter than this are turns, not lines, m.
const MIN_LEG_M: f64 = 20.0;
/// Truth is sampled at this interval (sim time), s.
pub const SAMPLE_DT: f64 = 0.1;
/// Track points for the pictures, s apart.
const TRACK_DT: f64 = 1.0;

/// A boat's own plan as its waypoints: (mission item, local position).
type Legs = Vec<(u16, Vector2<f64>)>;

/// One boat's figures so far.
#[derive(Debug, Clone, Default)]
pub struct BoatTruth {
    pub system_id: u8,
    pub track: Vec<(f64, Geo)>,
    pub distance_m: f64,
    pub energy_wh: f64,
    /// True error from the slot point, m (formation, straights).
    pub formation: Vec<f64>,
    /// True cross-track error, m (formation: across the leader's course;
    /// own passes: from the leg).
    pub cross_track: Vec<f64>,
    /// Its true position against the area's water, sampled every
    /// [`SAMPLE_DT`] while armed.
    pub outside: Outside,
    last: Option<Vector2<f64>>,
    next_track_t: f64,
}

/// Everything gathered.
pub struct Figures {
    frame: LocalFrame,
    pub boats: Vec<BoatTruth>,
    pub min_separation_m: f64,
    /// Where the closest pair was: fleet time, the two boats (system ids).
    pub min_separation_at: (f64, u8, u8),
    /// Every sounding the boats sent, in order.
    pub soundings: Vec<Sounding>,
    coverage: LiveCoverage,
    next_sample_t: f64,
    leader_changed_t: f64,
    /// Each boat's own plan and its legs, by fleet index: the plan it was
    /// given, then whichever it sails in AUTO (a re-sail plan).
    own: Vec<Option<(MissionPlan, Legs)>>,
}

/// The waypoints of `plan` after its home item, in `frame`.
fn legs_of(frame: &LocalFrame, plan: &MissionPlan) -> Legs {
    plan.items
        .iter()
        .skip(1)
        .filter(|i| i.command == cmd::NAV_WAYPOINT)
        .filter_map(|i| {
            let g = i.global_position()?;
            let n = frame.to_ned(g);
            Some((i.seq, Vector2::new(n.north, n.east)))
        })
        .collect()
}

impl Figures {
    pub fn new(
        frame: LocalFrame,
        c: &Coordinated,
        own: &[Option<MissionPlan>],
        coverage: LiveCoverage,
    ) -> Self {
        let boats = c
            .fleet
            .boats()
            .iter()
            .map(|b| BoatTruth {
                system_id: b.system_id(),
                ..BoatTruth::default()
            })
            .collect();
        let own = own
            .iter()
            .map(|p| p.as_ref().map(|p| (p.clone(), legs_of(&frame, p))))
            .collect();
        Self {
            frame,
            boats,
            min_separation_m: f64::INFINITY,
            min_separation_at: (0.0, 0, 0),
            soundings: Vec::new(),
            coverage,
            next_sample_t: 0.0,
            leader_changed_t: 0.0,
            own,
        }
    }

    /// The local frame the figures are measured in.
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// All boats' samples against the area together.
    pub fn fleet_outside(&self) -> Outside {
        let mut all = Outside::default();
        for b in &self.boats {
            all.merge(&b.outside);
        }
        all
    }

    pub fn coverage_percent(&self) -> f64 {
        self.coverage.percent()
    }

    /// A sounding the fleet sent.
    pub fn sounding(&mut self, s: Sounding) {
        if s.healthy {
            let p = to_local(&self.frame, Geo::new(s.lat_deg(), s.lon_deg(), 0.0));
            self.coverage.mark(p);
        }
        self.soundings.push(s);
    }

    fn local(&self, g: Geo) -> Vector2<f64> {
        let n = self.frame.to_ned(g);
        Vector2::new(n.north, n.east)
    }

    /// Samples the truth when due.
    pub fn sample(&mut self, c: &Coordinated) {
        let t = c.time();
        if t + 1e-9 < self.next_sample_t {
            return;
        }
        self.next_sample_t = t + SAMPLE_DT;
        let leader = c.coordinator().leader().map(|l| {
            let s = l.state(c.coordinator().fleet_time());
            (l.phase(), f64::from(s.course), f64::from(s.turn_rate))
        });
        // A straight: the leader under way and not turning for SETTLE_S.
        let turning = match leader {
            Some((LeaderPhase::Moving, _, rate)) => rate.abs() > TURN_RATE,
            _ => true,
        };
        if turning {
            self.leader_changed_t = t;
        }
        let on_straight = !turning && t - self.leader_changed_t >= SETTLE_S;
        let truths: Vec<Vector2<f64>> = c
            .fleet
            .boats()
            .iter()
            .map(|b| self.local(b.truth().geo))
            .collect();
        for i in 0..truths.len() {
            for j in i + 1..truths.len() {
                let d = (truths[i] - truths[j]).norm();
                if d < self.min_separation_m {
                    self.min_separation_m = d;
                    self.min_separation_at = (t, self.boats[i].system_id, self.boats[j].system_id);
                }
            }
        }
        for (i, b) in c.fleet.boats().iter().enumerate() {
            let p = truths[i];
            let truth = b.truth();
            let bt = &mut self.boats[i];
            if let Some(q) = bt.last {
                bt.distance_m += (p - q).norm();
            }
            bt.last = Some(p);
            let watts: f64 = truth
                .battery
                .iter()
                .map(|bank| bank.cells_v.iter().sum::<f64>() * bank.current_a)
                .sum();
            bt.energy_wh += watts * SAMPLE_DT / 3600.0;
            if t >= bt.next_track_t {
                bt.next_track_t = t + TRACK_DT;
                bt.track.push((t, truth.geo));
            }
            let ap = b.autopilot();
            if ap.armed() {
                bt.outside
                    .add(self.coverage.area(), t, to_local(&self.frame, truth.geo));
            }
            let mode = ap.mode().number();
            if mode == modes::FOLLOW && on_straight {
                let (Some(status), Some(est)) = (
                    ap.formation_status(t),
                    b.vehicle().backend().snapshot(t).position,
                ) else {
                    continue;
                };
                // The slot point the boat steers for: its estimate plus the
                // error it reports.
                let slot = self.local(est.geo)
                    + Vector2::new(f64::from(status.error_n), f64::from(status.error_e));
                let e = slot - p;
                let course = leader.map_or(0.0, |(_, c, _)| c);
                let across = Vector2::new(-course.sin(), course.cos());
                let bt = &mut self.boats[i];
                bt.formation.push(e.norm());
                bt.cross_track.push(e.dot(&across));
            } else if mode == modes::AUTO {
                let Some(Some((plan, legs))) = self.own.get_mut(i) else {
                    continue;
                };
                if ap.mission() != plan {
                    *plan = ap.mission().clone();
                    *legs = legs_of(&self.frame, plan);
                }
                let seq = ap.mission_current();
                let Some(k) = legs.iter().position(|(s, _)| *s == seq) else {
                    continue;
                };
                if k == 0 {
                    continue;
                }
                let (a, z) = (legs[k - 1].1, legs[k].1);
                let d = z - a;
                let len = d.norm();
                if len < MIN_LEG_M {
                    continue;
                }
                let u = d / len;
                let along = (p - a).dot(&u);
                if along < LEG_SETTLE_M || along > len {
                    continue;
                }
                let across = Vector2::new(-u.y, u.x);
                self.boats[i].cross_track.push((p - a).dot(&across));
            }
        }
    }
}

/// The share of the area's cells within half a swath of a healthy
/// sounding, counted as soundings arrive (the report's own count is
/// made afresh from the soundings at the end).
pub struct LiveCoverage {
    area: Area,
    cell: f64,
    radius: f64,
    origin: P2,
    cols: usize,
    rows: usize,
    /// 0: outside the area, 1: inside, not yet sounded, 2: sounded.
    cells: Vec<u8>,
    inside: usize,
    sounded: usize,
}

impl LiveCoverage {
    /// `area` in the survey's local plane (`[east, north]`, m), swath in m.
    pub fn new(area: Area, swath_m: f64) -> Self {
        let cell = swath_m / 4.0;
        let [e0, n0, e1, n1] = area.bbox();
        let cols = ((e1 - e0) / cell).ceil() as usize + 1;
        let rows = ((n1 - n0) / cell).ceil() as usize + 1;
        let origin = [e0, n0];
        let mut cells = vec![0u8; cols * rows];
        let mut inside = 0;
        for r in 0..rows {
            for k in 0..cols {
                let p = [e0 + (k as f64 + 0.5) * cell, n0 + (r as f64 + 0.5) * cell];
                if area.contains(p) {
                    cells[r * cols + k] = 1;
                    inside += 1;
                }
            }
        }
        Self {
            area,
            cell,
            radius: swath_m / 2.0,
            origin,
            cols,
            rows,
            cells,
            inside,
            sounded: 0,
        }
    }

    pub fn area(&self) -> &Area {
        &self.area
    }

    /// A healthy sounding at `p` (`[east, north]`).
    fn mark(&mut self, p: P2) {
        let q = [p[0] - self.origin[0], p[1] - self.origin[1]];
        let reach = (self.radius / self.cell).ceil() as i64 + 1;
        let (k0, r0) = (
            (q[0] / self.cell).floor() as i64,
            (q[1] / self.cell).floor() as i64,
        );
        for r in r0 - reach..=r0 + reach {
            for k in k0 - reach..=k0 + reach {
                if r < 0 || k < 0 || r as usize >= self.rows || k as usize >= self.cols {
                    continue;
                }
                let idx = r as usize * self.cols + k as usize;
                if self.cells[idx] != 1 {
                    continue;
                }
                let ce = (k as f64 + 0.5) * self.cell - q[0];
                let cn = (r as f64 + 0.5) * self.cell - q[1];
                if ce.hypot(cn) <= self.radius {
                    self.cells[idx] = 2;
                    self.sounded += 1;
                }
            }
        }
    }

    pub fn percent(&self) -> f64 {
        if self.inside == 0 {
            return 0.0;
        }
        100.0 * self.sounded as f64 / self.inside as f64
    }
}
