//! `sitl survey`: the main job. Plans a survey of an area for a fleet
//! (the built-in harbour basin by default), starts the fleet and its swarm
//! coordinator in this process, sails the survey in formation as fast as
//! the machine allows, each boat's own perimeter passes after the
//! formation's, and writes the bathymetry report from the soundings.
//!
//! - [`coordinated`]: the fleet and `gcs-bridge`'s coordinator on one
//!   clock, with an in-process ground station.
//! - [`job`]: that ground station's steps (the fence, arm, AUTO, own
//!   passes, disarm).
//! - [`fence`]: the area as every boat's geofence, and its breaches.
//! - [`figures`]: what is measured from the truth as it sails.
//! - [`progress`]: the progress bar on a terminal, plain lines otherwise.
//!
//! Nothing here is a shortcut past MAVLink: the coordinator is the one the
//! bridge runs, and the job commands it and the boats with the messages a
//! ground station sends. Every boat writes its `.tlog` and sounding log
//! into the logs directory, from which `mission report` makes the same
//! depth grid again.

pub mod coordinated;
pub mod fence;
pub mod figures;
pub mod job;
pub mod progress;
mod report;

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use fleet_link::dialect::MavMessage;
use mission::geo::{Geo, LocalFrame};
use mission::sounding::Sounding;
use mission::survey::area::GeoArea;
use tokio::sync::Notify;

use crate::fleet::{self, Fleet, FleetConfig, PortPlan};
use crate::run::{parse_speedup, Pacer, Speedup};
use crate::seabed::{DepthGrid, Seabed};
use coordinated::{Coordinated, CoordinatorSetup};
use figures::{Figures, LiveCoverage};
use job::{Job, Phase};

/// The built-in area: a harbour basin (the seabed of [`Seabed::harbour`]
/// lies under its centre).
pub const HARBOUR_GEOJSON: &str = include_str!("../../areas/harbour.geojson");

/// Options of `sitl survey`.
#[derive(Debug, Clone, Args)]
pub struct SurveyArgs {
    /// The area to survey (GeoJSON, KML, or a QGC .plan with a polygon);
    /// default: the built-in harbour basin.
    #[arg(long)]
    pub area: Option<PathBuf>,
    /// Boats of the fleet (system ids 1..=N).
    #[arg(long, default_value_t = 4)]
    pub ships: usize,
    /// The echosounder's swath on the bottom, m: a sounding covers the
    /// cells within half of it (the depth grid's cells are a quarter of it).
    #[arg(long, default_value_t = 8.0)]
    pub swath: f64,
    /// Overlap of neighbouring swaths, percent: the line spacing is the
    /// swath less this share, so that a boat a little off its line leaves
    /// no gap.
    #[arg(long, default_value_t = 15.0)]
    pub overlap: f64,
    /// How the fleet shares the area: auto (the fastest estimated),
    /// formation, split (each boat a part) or mix[:K] (K boats in
    /// formation, the others on the perimeter and leftovers from the start).
    #[arg(long, default_value = "auto", value_parser = parse_strategy)]
    pub strategy: mission::survey::Strategy,
    /// Distance the plan keeps from the shore and from holes, m: at least
    /// the boats' FENCE_MARGIN, within which a boat refuses a plan.
    #[arg(long, default_value_t = 2.0)]
    pub margin: f64,
    /// Formation (the coordinator's FORM_SHAPE): 0 line abreast, 1 echelon,
    /// 2 duckling, 3 potential field.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=3))]
    pub shape: u8,
    /// Simulated seconds per wall-clock second; `max`: as fast as the
    /// machine allows while no ground station is attached, real time
    /// while one is.
    #[arg(long, default_value = "max", value_parser = parse_speedup)]
    pub speedup: Speedup,
    /// The report directory (replaced whole when the report is written).
    #[arg(long, default_value = "survey-report")]
    pub out: PathBuf,
    /// Each boat's `.tlog` and sounding log, and the area, as new numbered
    /// files.
    #[arg(long, default_value = "survey-logs")]
    pub logs: PathBuf,
    /// Seed of every random stream of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The true seabed: an ESRI ASCII depth grid (x east, y north of the
    /// area's centre, m); default: the built-in harbour.
    #[arg(long)]
    pub seabed: Option<PathBuf>,
    /// The coordinator's system id.
    #[arg(long, default_value_t = 250, value_parser = clap::value_parser!(u8).range(1..=254))]
    pub coordinator: u8,
    /// Persistent state of the boats and the coordinator; default: a new
    /// temporary directory, removed at the end (every survey starts from
    /// the default parameters).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Ground station address the boats and the coordinator send to.
    #[arg(long, default_value = "127.0.0.1:14550")]
    pub gcs: SocketAddr,
    /// Send nothing to a ground station address.
    #[arg(long)]
    pub no_gcs: bool,
    /// Boat i's own UDP socket binds BASE+i (the coordinator's BASE+253); 0: any free port.
    #[arg(long, default_value_t = 18570)]
    pub udp_bind_base_port: u16,
    /// Boat i serves TCP on BASE+10*i.
    #[arg(long, default_value_t = 5760)]
    pub tcp_base_port: u16,
    /// Serve no TCP.
    #[arg(long)]
    pub no_tcp: bool,
    /// Give up after this much fleet time, s; default: three times the
    /// planned duration and ten minutes more.
    #[arg(long)]
    pub max_time: Option<f64>,
}

fn parse_strategy(s: &str) -> Result<mission::survey::Strategy, String> {
    mission::survey::Strategy::parse(s)
}

impl SurveyArgs {
    /// The line spacing: the swath less the overlap, m.
    pub fn spacing(&self) -> f64 {
        self.swath * (1.0 - self.overlap / 100.0)
    }
}

/// What a survey run ended with.
pub struct Outcome {
    pub phase: Phase,
    pub interrupted: bool,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
}

/// Runs the survey and writes the report; returns the exit code (0: the
/// survey was sailed to its end).
pub fn run(args: &SurveyArgs) -> anyhow::Result<i32> {
    crate::run::init_logging();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("sitl-survey")
        .build()
        .context("cannot start the tokio runtime")?;
    runtime.block_on(run_async(args))
}

/// The survey planned, before any boat exists.
struct Planned {
    area: GeoArea,
    area_text: String,
    survey: mission::survey::Survey,
    /// The coordinator's plan (`None` for one boat, which sails the plan
    /// itself in AUTO).
    formation: Option<mission::item::MissionPlan>,
    own: Vec<Option<mission::item::MissionPlan>>,
    /// Every boat's fence: the area.
    fence: mission::item::MissionPlan,
    home: Geo,
    heading_rad: f64,
    /// Where each boat starts, and its heading.
    starts: Vec<(Geo, f64)>,
    /// Boats 1..=this sail the formation.
    in_formation: usize,
    planned_s: f64,
}

fn plan(args: &SurveyArgs) -> anyhow::Result<Planned> {
    anyhow::ensure!(
        (1..=24).contains(&args.ships),
        "--ships must be 1..=24 (the coordinator's FORM_FLEET holds system ids 1-24), got {}",
        args.ships
    );
    anyhow::ensure!(
        args.swath.is_finite() && args.swath > 0.0,
        "--swath must be a positive number of metres, got {}",
        args.swath
    );
    anyhow::ensure!(
        args.overlap.is_finite() && (0.0..90.0).contains(&args.overlap),
        "--overlap must be 0..90 %, got {}",
        args.overlap
    );
    anyhow::ensure!(
        args.margin.is_finite() && (0.0..=20.0).contains(&args.margin),
        "--margin must be 0..20 m, got {}",
        args.margin
    );
    let spacing = args.spacing();
    anyhow::ensure!(
        (2.0..=100.0).contains(&spacing),
        "the line spacing (--swath less --overlap) must be 2..100 m (the coordinator's FORM_SPACING), got {spacing}"
    );
    let (name, area_text) = match &args.area {
        Some(p) => (
            p.display().to_string(),
            std::fs::read_to_string(p).with_context(|| format!("--area {}", p.display()))?,
        ),
        None => (
            "the built-in harbour".to_string(),
            HARBOUR_GEOJSON.to_string(),
        ),
    };
    let area = match &args.area {
        Some(p) => {
            mission::format::read_any(p)
                .map_err(|e| anyhow::anyhow!("--area {}: {e}", p.display()))?
                .area
        }
        None => {
            mission::format::geojson::from_str(HARBOUR_GEOJSON)
                .map_err(|e| anyhow::anyhow!("the built-in harbour: {e}"))?
                .area
        }
    }
    .with_context(|| format!("{name}: no polygon to survey in this file"))?;
    // The area is every boat's fence, and a boat refuses a plan that comes
    // within FENCE_MARGIN of its fence: the plan keeps --margin (by default
    // that FENCE_MARGIN) from the shore and from holes, and every boat's
    // plan is checked as the boat will check it.
    let fence_plan = mission::format::fence_from_area(&area);
    let tol = mission::survey::DEFAULT_CHORD_TOLERANCE_M;
    let params = mission::survey::planner::Params {
        spacing_m: spacing,
        ships: args.ships,
        margin_m: args.margin,
        strategy: args.strategy,
        ..Default::default()
    };
    let survey = mission::survey::survey(&area, &params).map_err(|e| {
        anyhow::anyhow!(
            "{name}: the fleet of {} cannot survey this area: {e}",
            args.ships
        )
    })?;
    let k = survey.plan.in_formation;
    let file = if k > 0 {
        survey.plan_file(None, tol)
    } else {
        survey.boat(0).plan_file(None, tol)
    };
    let (formation, mut own) = if args.ships > 1 && k > 0 {
        (Some(file.mission.clone()), survey.own_plans(None, tol))
    } else if args.ships > 1 {
        (None, survey.own_plans(None, tol))
    } else {
        (None, vec![Some(file.mission.clone())])
    };
    let mut refused: Vec<String> = Vec::new();
    for (i, p) in own.iter().enumerate() {
        if let Some(r) = p.as_ref().and_then(|p| fence::plan_refused(&fence_plan, p)) {
            refused.push(format!("boat {}: {r}", i + 1));
        }
    }
    if let Some(r) = formation
        .as_ref()
        .and_then(|p| fence::plan_refused(&fence_plan, p))
    {
        refused.push(format!("the formation's leader: {r}"));
    }
    anyhow::ensure!(
        refused.is_empty(),
        "{name}: planned {} m from the edges, a plan comes within the boats' FENCE_MARGIN ({} m) of their fence: {}",
        args.margin,
        fence::fence_margin_m(),
        refused.join("; ")
    );
    let estimates: Vec<String> = survey
        .estimates
        .iter()
        .map(|e| format!("{} {:.0} min", e.strategy, e.time_s / 60.0))
        .collect();
    eprintln!(
        "sitl survey: {} chosen (estimated {:.0} min){}",
        survey.plan.strategy,
        survey.plan.survey_time_s() / 60.0,
        if estimates.len() > 1 {
            format!("; estimates: {}", estimates.join(", "))
        } else {
            String::new()
        }
    );
    let waypoints: Vec<Geo> = file
        .mission
        .items
        .iter()
        .skip(1)
        .filter(|i| i.command == mission::item::cmd::NAV_WAYPOINT)
        .filter_map(|i| i.global_position())
        .collect();
    anyhow::ensure!(
        waypoints.len() >= 2,
        "{name}: the plan has fewer than two waypoints: nothing to sail"
    );
    // Each boat starts where its work starts, heading along it: a boat of
    // the formation at its slot on the first line, a boat on its own at
    // the start of its own plan (so that no boat crosses the basin, or a
    // pier, to reach it). The fleet's home is the formation's first
    // waypoint (or boat 1's start).
    let first = LocalFrame::new(waypoints[0]);
    let second = first.to_ned(waypoints[1]);
    let heading_rad = second.east.atan2(second.north);
    let home = waypoints[0];
    let mut starts: Vec<(Geo, f64)> = (0..args.ships)
        .map(|j| {
            let path = if j < k {
                survey.plan.boats.get(j).cloned().unwrap_or_default()
            } else {
                survey.plan.own_part(j)
            };
            survey
                .start_pose(&path)
                .unwrap_or((fleet::start_position(home, j), heading_rad))
        })
        .collect();
    // The planner routes a boat outside the formation from the formation's
    // start: it starts instead at the first waypoint of its plan clear of
    // every boat that starts before it.
    if args.ships > 1 {
        for j in k..args.ships {
            let taken: Vec<Geo> = starts[..j].iter().map(|(g, _)| *g).collect();
            if let Some(Some(p)) = own.get_mut(j) {
                if let Some(s) = start_clear_of(p, &taken, 2.0 * spacing) {
                    starts[j] = s;
                }
            }
        }
    }
    let planned_s = survey.plan.survey_time_s();
    Ok(Planned {
        area,
        area_text,
        formation,
        survey,
        own,
        fence: fence_plan,
        home,
        heading_rad,
        starts,
        in_formation: if args.ships > 1 { k } else { 0 },
        planned_s,
    })
}

/// Drops the waypoints at the head of `plan` (after its home item) within
/// `clear_m` of any of `taken`, and gives where the boat starts then: its
/// first waypoint left, heading for the next. `None`: no waypoint is clear,
/// the plan is left as it is.
fn start_clear_of(
    plan: &mut mission::item::MissionPlan,
    taken: &[Geo],
    clear_m: f64,
) -> Option<(Geo, f64)> {
    use mission::item::cmd;
    let clear = |g: Geo| {
        taken.iter().all(|t| {
            let d = LocalFrame::new(*t).to_ned(g);
            d.north.hypot(d.east) >= clear_m
        })
    };
    let first = plan.items.iter().enumerate().skip(1).find_map(|(i, it)| {
        (it.command == cmd::NAV_WAYPOINT)
            .then(|| it.global_position())
            .flatten()
            .filter(|g| clear(*g))
            .map(|g| (i, g))
    })?;
    let next = plan.items[first.0 + 1..]
        .iter()
        .filter(|it| it.command == cmd::NAV_WAYPOINT)
        .find_map(|it| it.global_position())?;
    let d = LocalFrame::new(first.1).to_ned(next);
    let mut i = 0usize;
    plan.items.retain(|it| {
        i += 1;
        !(i > 1 && i <= first.0 && it.command == cmd::NAV_WAYPOINT)
    });
    plan.renumber();
    Some((first.1, d.east.atan2(d.north)))
}

async fn run_async(args: &SurveyArgs) -> anyhow::Result<i32> {
    let planned = plan(args)?;
    // The report's directory must be ours to replace before anything sails.
    report::check_out_dir(&args.out)?;
    let seabed = match &args.seabed {
        Some(p) => Arc::new(Seabed::Grid(DepthGrid::load(p)?)),
        None => Arc::new(Seabed::harbour()),
    };
    let seabed_origin = planned.survey.frame.origin();
    crate::run::raise_open_file_limit();
    std::fs::create_dir_all(&args.logs)
        .with_context(|| format!("cannot create the logs directory {}", args.logs.display()))?;
    let area_log = fleet_link::tlog::next_numbered(&args.logs, "area", ".geojson");
    mission::atomic::write(&area_log, planned.area_text.as_bytes())
        .with_context(|| format!("cannot write {}", area_log.display()))?;
    let temp_state = match &args.state_dir {
        Some(_) => None,
        None => Some(tempfile::tempdir().context("cannot create a temporary state directory")?),
    };
    let state_dir = args.state_dir.clone().unwrap_or_else(|| {
        temp_state
            .as_ref()
            .expect("made above")
            .path()
            .to_path_buf()
    });
    let loopback = IpAddr::V4(Ipv4Addr::LOCALHOST);
    let gcs = (!args.no_gcs).then_some(args.gcs);
    let wake = Arc::new(Notify::new());
    let config = FleetConfig {
        ships: args.ships,
        home: planned.home,
        heading_rad: planned.heading_rad,
        starts: planned.starts.clone(),
        seed: args.seed,
        ports: PortPlan {
            gcs,
            udp_out_base: None,
            udp_bind_base: args.udp_bind_base_port,
            tcp_base: (!args.no_tcp).then_some(args.tcp_base_port),
            ..PortPlan::default()
        },
        state_dir: state_dir.clone(),
        tlog_dir: Some(args.logs.clone()),
        tlog_max_bytes: 512 << 20,
        sounding_dir: Some(args.logs.clone()),
        seabed_origin: Some(seabed_origin),
        seabed: Some(seabed.clone()),
        wake: Some(wake.clone()),
    };
    let mut fleet = Fleet::open(&config).await?;
    fleet.set_bus(fleet::BusConfig::default());
    let coordinator_port = if args.udp_bind_base_port == 0 {
        0
    } else {
        args.udp_bind_base_port.saturating_add(253)
    };
    let setup = CoordinatorSetup {
        system_id: args.coordinator,
        state_dir: state_dir.join("coordinator"),
        plan: planned.formation.clone().unwrap_or_default(),
        fence: planned.fence.clone(),
        params: vec![
            ("FORM_SPACING", args.spacing() as f32),
            ("FORM_SHAPE", f32::from(args.shape)),
            ("WP_SPEED", planned.survey.plan.cruise_speed_m_s as f32),
            // Gaps are re-sailed on lines as far from the edges as the plan.
            ("SURV_MARGIN", args.margin as f32),
            ("SURV_SWATH", args.swath as f32),
            // Boats 1..=in_formation (bit k-1 for boat k); the others sail
            // on their own.
            (
                "FORM_FLEET",
                ((1u32 << planned.in_formation.min(24)) - 1) as f32,
            ),
        ],
        endpoint: Some(Coordinated::endpoint_config(
            args.coordinator,
            SocketAddr::new(loopback, coordinator_port),
            gcs,
        )),
    };
    let mut c = Coordinated::open(fleet, setup).await?;
    let boats: Vec<u8> = c.fleet.boats().iter().map(|b| b.system_id()).collect();
    let deadline = args.max_time.unwrap_or(3.0 * planned.planned_s + 600.0);
    let mut job = Job::new(
        &boats,
        if planned.formation.is_some() {
            planned.in_formation
        } else {
            0
        },
        planned.own.clone(),
        planned.fence.clone(),
        deadline,
    );
    let coverage = LiveCoverage::new(planned.survey.area.clone(), args.swath);
    let mut figures = Figures::new(planned.survey.frame, &c, &planned.own, coverage);
    let formation_items = planned
        .formation
        .as_ref()
        .map_or(0, |p| p.items.len().saturating_sub(1));
    let total_wps = formation_items + job.own_progress(&c).1;
    let mut progress = progress::Progress::new(total_wps);
    eprintln!(
        "sitl survey: {} boats and the coordinator (system {}) over {}: {} formation items, planned {:.0} min; report to {}",
        args.ships,
        args.coordinator,
        args.area
            .as_ref()
            .map_or("the built-in harbour".into(), |p| p.display().to_string()),
        formation_items,
        planned.planned_s / 60.0,
        args.out.display()
    );

    let stop = Arc::new(AtomicBool::new(false));
    crate::run::spawn_stop_on_signal(stop.clone());
    let mut pacer = Pacer::new(args.speedup, wake);
    let started = Instant::now();
    let mut next_flush = Instant::now() + std::time::Duration::from_secs(1);
    let mut interrupted = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        c.step();
        let inbox = c.take_gcs_inbox();
        for (from, msg) in &inbox {
            if let MavMessage::WATER_DEPTH(w) = msg {
                figures.sounding(Sounding::from_water_depth(from.system_id, w));
            }
        }
        job.step(&mut c, &inbox);
        figures.sample(&c);
        if matches!(job.phase(), Phase::Done | Phase::Failed(_)) {
            break;
        }
        let reached = formation_reached(&c, formation_items) + job.own_progress(&c).0;
        progress.update(c.time(), reached, figures.coverage_percent(), job.phase());
        pacer.pace(c.time(), &mut c).await;
        if Instant::now() >= next_flush {
            c.flush();
            next_flush = Instant::now() + std::time::Duration::from_secs(1);
        }
    }
    c.close();
    progress.finish();
    let outcome = Outcome {
        phase: job.phase().clone(),
        interrupted,
        sim_time_s: c.time(),
        wall_time_s: started.elapsed().as_secs_f64(),
    };
    match (&outcome.phase, interrupted) {
        (_, true) => eprintln!(
            "sitl survey: interrupted at {:.0} s of fleet time; writing the report of what was gathered",
            outcome.sim_time_s
        ),
        (Phase::Failed(why), _) => eprintln!("sitl survey: {why}; writing the report of what was gathered"),
        _ => eprintln!(
            "sitl survey: sailed in {:.0} s of fleet time ({:.1} s of wall time)",
            outcome.sim_time_s, outcome.wall_time_s
        ),
    }
    let logs: Vec<PathBuf> = c
        .fleet
        .boats()
        .iter()
        .filter_map(|b| b.tlog_path().map(|p| p.to_path_buf()))
        .collect();
    let summary = report::write(
        args,
        &planned.area,
        &seabed,
        seabed_origin,
        figures,
        &job,
        &outcome,
        &area_log,
        &logs,
    )?;
    eprintln!("{summary}");
    drop(temp_state);
    Ok(match (&outcome.phase, interrupted) {
        (Phase::Done, false) => 0,
        (_, true) => 130,
        _ => 1,
    })
}

/// Items of the formation's plan (of `items`) the leader has passed.
fn formation_reached(c: &Coordinated, items: usize) -> usize {
    let f = c.coordinator();
    if f.plan_finished() {
        return items;
    }
    usize::from(f.current_seq()).saturating_sub(1).min(items)
}
