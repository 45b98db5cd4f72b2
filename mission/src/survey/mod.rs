//! Survey planning: from an area to run lines and turns a boat, or a
//! formation of boats, can sail.
//!
//! - [`area`]: areas in WGS84 and in a validated local metric frame.
//! - [`validate`]: what makes an area valid, with errors naming the ring
//!   and vertex; [`index`]: the edge grid behind point queries.
//! - [`offset`]: inward offsets of an area through `geo`'s buffer.
//! - [`scan`]: scanline intervals, with the shore margin applied exactly.
//! - [`planner`]: bands, cells, turns, ordering, formations.
//! - [`headland`]: perimeter passes along the shore and around holes.
//! - [`route`]: what each boat sails on its own, in order, and how the
//!   boats share it.
//! - [`strategy`]: formation, partition or a mix of both, each estimated
//!   over bearings and perimeter levels, the fastest chosen.
//! - [`transit`]: transits round obstacles on a visibility graph.
//! - [`clearance`]: whether what is sailed keeps to the water.
//! - [`dubins`], [`path`]: the geometry of what a boat sails.
//! - [`coverage`]: how much of the area the swaths cover.
//! - [`qgc`], [`compare`]: QGroundControl's Survey pattern on the same
//!   area, and the figures both are judged by.
//! - [`footprint`]: line spacing from the echosounder's footprint.
//!
//! [`survey`] and [`split`] are the entry points from WGS84 to plan files.

pub mod area;
pub mod clearance;
pub mod compare;
pub mod coverage;
pub mod dubins;
pub mod footprint;
pub mod headland;
pub mod index;
pub mod offset;
pub mod path;
pub mod planner;
pub mod qgc;
pub mod route;
pub mod scan;
pub mod strategy;
pub mod transit;
pub mod validate;

use crate::format::layers::Layers;
use crate::format::{fence_from_area, PlanFile};
use crate::geo::{Geo, LocalFrame};
use crate::item::{cmd, MissionItem, MissionPlan};
use area::{to_geo, Area, AreaError, GeoArea, P2};
use path::{Path, Role};
pub use planner::{Angle, NarrowTurns, Params, Plan, PlanError, Speeds, TurnMode};
pub use strategy::{Estimate, Strategy};

/// Chord tolerance for turning arcs into waypoints, m.
pub const DEFAULT_CHORD_TOLERANCE_M: f64 = 0.2;

/// Why a survey could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurveyError {
    #[error("area: {0}")]
    Area(#[from] AreaError),
    #[error("{0}")]
    Plan(#[from] PlanError),
}

/// A planned survey with the frame it was planned in.
#[derive(Debug, Clone)]
pub struct Survey {
    pub frame: LocalFrame,
    pub area: Area,
    pub geo_area: GeoArea,
    pub plan: Plan,
    pub margin_m: f64,
    /// The estimate of every strategy considered (one for a strategy
    /// given), the plan's among them.
    pub estimates: Vec<Estimate>,
}

/// Plan a survey of a WGS84 area with `params.strategy` (the fastest
/// estimated for [`Strategy::Auto`]).
pub fn survey(area: &GeoArea, params: &Params) -> Result<Survey, SurveyError> {
    let (frame, local) = localise(area)?;
    let (plan, estimates) = strategy::choose(&local, params)?;
    Ok(Survey {
        frame,
        area: local,
        geo_area: area.clone(),
        plan,
        margin_m: params.margin_m,
        estimates,
    })
}

/// Split the area among `boats` boats working independently: the bands
/// of run lines are cut into contiguous groups of about equal run length,
/// and each boat gets its own lawnmower over its group.
pub fn split(area: &GeoArea, params: &Params, boats: usize) -> Result<Vec<Survey>, SurveyError> {
    if !(1..=64).contains(&boats) {
        return Err(PlanError::Ships(boats).into());
    }
    let (frame, local) = localise(area)?;
    let single = Params {
        ships: 1,
        ..params.clone()
    };
    let plans = planner::plan_split(&local, &single, boats)?;
    Ok(plans
        .into_iter()
        .map(|plan| Survey {
            frame,
            area: local.clone(),
            geo_area: area.clone(),
            plan,
            margin_m: params.margin_m,
            estimates: Vec::new(),
        })
        .collect())
}

fn localise(area: &GeoArea) -> Result<(LocalFrame, Area), SurveyError> {
    let origin = area.centroid().ok_or(AreaError::Empty)?;
    let origin = Geo::checked(origin.lat_deg, origin.lon_deg, 0.0).map_err(|source| {
        AreaError::Coordinate {
            ring: area::RingId {
                polygon: 0,
                hole: None,
            },
            vertex: 0,
            source,
        }
    })?;
    let frame = LocalFrame::new(origin);
    let local = area.to_local(&frame)?;
    Ok((frame, local))
}

impl Survey {
    fn geo(&self, p: P2) -> Geo {
        to_geo(&self.frame, p)
    }

    /// Where a boat sailing `path` starts, and its heading there (rad
    /// from north); `None` for an empty path.
    pub fn start_pose(&self, path: &Path) -> Option<(Geo, f64)> {
        let s = path.start()?;
        let ahead = [s.p[0] + s.heading.cos(), s.p[1] + s.heading.sin()];
        let (a, b) = (self.geo(s.p), self.geo(ahead));
        let n = LocalFrame::new(a).to_ned(b);
        Some((a, n.east.atan2(n.north)))
    }

    /// Mission items for a path: a speed command, then waypoints, with
    /// speed changes into and out of turns when the turn speed differs.
    fn items_for(&self, path: &Path, chord_tol_m: f64) -> Vec<MissionItem> {
        let speed =
            |v: f64| MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, v as f32, -1.0, 0.0]);
        let (cruise, turn) = (self.plan.cruise_speed_m_s, self.plan.turn_speed_m_s);
        let differs = (cruise - turn).abs() > 1e-3;
        let mut items = vec![speed(cruise)];
        let mut last: Option<P2> = None;
        let mut prev_role = Role::Run;
        for (piece, role) in &path.pieces {
            let mut one = Path::default();
            one.push(*piece, *role);
            let pts = one.waypoints(chord_tol_m);
            if differs && (*role == Role::Run) != (prev_role == Role::Run) {
                items.push(speed(if *role == Role::Run { cruise } else { turn }));
            }
            prev_role = *role;
            for p in pts {
                if last.is_some_and(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-6) {
                    continue;
                }
                items.push(MissionItem::waypoint(0, self.geo(p)));
                last = Some(p);
            }
        }
        items
    }

    /// The plan file of the leader's path (the boat's, for one boat), with
    /// the area as geofence. `home` defaults to the start of the survey.
    pub fn plan_file(&self, home: Option<Geo>, chord_tol_m: f64) -> PlanFile {
        self.file_for(&self.plan.leader, home, chord_tol_m)
    }

    /// One plan file per boat of the formation, each its offset path.
    pub fn boat_plan_files(&self, home: Option<Geo>, chord_tol_m: f64) -> Vec<PlanFile> {
        self.plan
            .boat_paths()
            .iter()
            .map(|p| self.file_for(p, home, chord_tol_m))
            .collect()
    }

    /// Per boat, the plan of what it sails on its own ([`Plan::own_part`]):
    /// for a boat in formation what it sails after the formation's passes
    /// (perimeter passes, pieces of run line the formation could not
    /// reach), for another its whole part, home first; `None` for a boat
    /// with nothing of its own. A coordinator sails the formation's plan
    /// with boats 1..=in_formation; each boat sails this one in AUTO, a
    /// boat in formation after it, another from the start.
    pub fn own_plans(&self, home: Option<Geo>, chord_tol_m: f64) -> Vec<Option<MissionPlan>> {
        (0..self.plan.boats.len())
            .map(|j| {
                let own = self.plan.own_part(j);
                let start = own.start()?;
                let home = home.unwrap_or_else(|| self.geo(start.p));
                Some(PlanFile::with_home(home, self.items_for(&own, chord_tol_m)))
            })
            .collect()
    }

    /// Boat `j`'s whole path as a survey of one boat (what a boat of a
    /// partition is given).
    pub fn boat(&self, j: usize) -> Survey {
        let path = self.plan.boats.get(j).cloned().unwrap_or_default();
        let mut plan = self.plan.clone();
        plan.leader = path.clone();
        plan.boats = vec![path];
        plan.in_formation = 1;
        plan.offsets_m = vec![0.0];
        Survey {
            plan,
            estimates: Vec::new(),
            ..self.clone()
        }
    }

    fn file_for(&self, path: &Path, home: Option<Geo>, chord_tol_m: f64) -> PlanFile {
        let start = path.start().map(|s| self.geo(s.p)).unwrap_or_default();
        PlanFile {
            mission: PlanFile::with_home(home.unwrap_or(start), self.items_for(path, chord_tol_m)),
            fence: fence_from_area(&self.geo_area),
            rally: Default::default(),
            area: Some(self.geo_area.clone()),
            cruise_speed_m_s: Some(self.plan.cruise_speed_m_s),
        }
    }

    /// Map layers: area, every boat's run lines, turns, paths, start.
    pub fn layers(&self, chord_tol_m: f64) -> Layers {
        let g = |p: P2| self.geo(p);
        let mut turns = Vec::new();
        let turning: Vec<&Path> = if self.plan.leader.pieces.is_empty() {
            self.plan.boats.iter().collect()
        } else {
            vec![&self.plan.leader]
        };
        for (piece, role) in turning.iter().flat_map(|p| &p.pieces) {
            if *role != Role::Run {
                let mut one = Path::default();
                one.push(*piece, *role);
                turns.push(one.waypoints(chord_tol_m).into_iter().map(g).collect());
            }
        }
        let single = self.plan.boats.len() == 1;
        let mut paths = Vec::new();
        if !self.plan.leader.pieces.is_empty() && (single || self.plan.in_formation > 1) {
            paths.push((
                if single { "boat" } else { "leader" }.to_string(),
                self.plan
                    .leader
                    .waypoints(chord_tol_m)
                    .into_iter()
                    .map(g)
                    .collect(),
            ));
        }
        if !single {
            for (i, p) in self.plan.boat_paths().iter().enumerate() {
                paths.push((
                    format!("boat {}", i + 1),
                    p.waypoints(chord_tol_m).into_iter().map(g).collect(),
                ));
            }
        }
        Layers {
            area: Some(self.geo_area.clone()),
            lines: self
                .plan
                .run_lines()
                .into_iter()
                .map(|[a, b]| [g(a), g(b)])
                .collect(),
            turns,
            paths,
            start: self
                .plan
                .leader
                .start()
                .or_else(|| self.plan.boats.first().and_then(Path::start))
                .map(|s| g(s.p)),
        }
    }

    /// Coverage of the area (less the margin) by every boat's swath.
    pub fn coverage(&self, cell_m: f64) -> coverage::Coverage {
        coverage::coverage(
            &self.area,
            self.margin_m,
            &self.plan.boat_paths(),
            self.plan.spacing_m / 2.0,
            cell_m,
        )
    }
}
