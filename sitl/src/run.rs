//! `sitl run`: N boats in one process, on one tokio runtime, one clock.
//!
//! The simulation clock advances in steps of [`fleet::SIM_DT`]; the wall
//! clock only paces it (`--speedup`). With `--speedup max` the fleet runs as
//! fast as the machine allows while no client is attached, and at real time
//! while one is, so that a ground station sees a sensible boat.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use mission::geo::Geo;
use tokio::sync::Notify;

use crate::fleet::{self, Fleet, FleetConfig, PortPlan};

/// Options of `sitl run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Number of boats (system ids FIRST..FIRST+N-1, at most 254).
    #[arg(long, default_value_t = 1)]
    pub ships: usize,
    /// System id of the first boat; every port moves with it (boat with
    /// system id S uses the ports of slot S-1), so that several `sitl run`
    /// processes can sit behind one `gcs-bridge`.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=254))]
    pub first_sysid: u8,
    /// Simulated seconds per wall-clock second; `max` (or 0): as fast as
    /// possible while no client is attached, real time while one is.
    #[arg(long, default_value = "1", value_parser = parse_speedup)]
    pub speedup: Speedup,
    /// Boat 0's start and every boat's heading: LAT,LON,ALT,HDG (degrees,
    /// metres, degrees from north). Further boats start on a grid 5 m apart.
    #[arg(long, default_value = "57.05,9.92,0,0", value_parser = parse_home)]
    pub home: Home,
    /// Seed of every random stream of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated seconds to run; forever if absent.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Persistent state, one subdirectory per boat (`sys001`, ...).
    #[arg(long, default_value = "./sitl-state")]
    pub state_dir: PathBuf,
    /// Ground station address every boat sends to.
    #[arg(long, default_value = "127.0.0.1:14550")]
    pub gcs: SocketAddr,
    /// Send nothing to a ground station address.
    #[arg(long)]
    pub no_gcs: bool,
    /// Boat i sends to UDP BASE+i (boats 10 and up: BASE+20+(i-10)), MAVSDK's convention.
    #[arg(long, default_value_t = 14540)]
    pub udp_base_port: u16,
    /// Send to no per-boat UDP port.
    #[arg(long)]
    pub no_udp_out: bool,
    /// Boat i's own UDP socket binds BASE+i; 0: any free port.
    #[arg(long, default_value_t = 18570)]
    pub udp_bind_base_port: u16,
    /// Boat i serves TCP on BASE+10*i, ArduPilot SITL's convention.
    #[arg(long, default_value_t = 5760)]
    pub tcp_base_port: u16,
    /// Serve no TCP.
    #[arg(long)]
    pub no_tcp: bool,
    /// A further UDP destination for every boat (repeatable), e.g. a
    /// MAVProxy or a second ground station on another host.
    #[arg(long = "udp-out", value_name = "ADDR")]
    pub udp_out: Vec<SocketAddr>,
    /// Address the boats' sockets bind (0.0.0.0: reachable from other hosts).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Write a `.tlog` per boat (every frame in and out) into DIR, a new
    /// file at every start (`sys001-0001.tlog`, `sys001-0002.tlog`, ...);
    /// default: the state directory.
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Each tlog stops growing at this size (MB).
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u64).range(1..))]
    pub tlog_max_mb: u64,
    /// Write no tlog.
    #[arg(long)]
    pub no_tlog: bool,
    /// Write each boat's sounding log (every echosounder ping with its
    /// position and attitude, CSV) into DIR, a new file at every start
    /// (`sys001-0001.soundings.csv`); default: beside the tlogs (the state
    /// directory with `--no-tlog`).
    #[arg(long)]
    pub soundings: Option<PathBuf>,
    /// Write no sounding log.
    #[arg(long)]
    pub no_soundings: bool,
    /// Print a status line every this many simulated seconds (0: never).
    #[arg(long, default_value_t = 10.0)]
    pub status_every: f64,
    /// The boats of this process do not hear each other (no local bus).
    #[arg(long)]
    pub no_bus: bool,
    /// Probability that the local bus loses a message between two boats, 0..1.
    #[arg(long, default_value_t = 0.0)]
    pub bus_loss: f64,
    /// Boats farther apart than this (m) do not hear each other on the bus.
    #[arg(long)]
    pub bus_range: Option<f64>,
}

impl RunArgs {
    /// The local bus between the boats, from `--no-bus`, `--bus-loss`,
    /// `--bus-range`.
    fn bus(&self) -> anyhow::Result<fleet::BusConfig> {
        anyhow::ensure!(
            (0.0..=1.0).contains(&self.bus_loss),
            "--bus-loss must be within 0..1, got {}",
            self.bus_loss
        );
        if let Some(r) = self.bus_range {
            anyhow::ensure!(
                r.is_finite() && r > 0.0,
                "--bus-range must be > 0 m, got {r}"
            );
        }
        Ok(fleet::BusConfig {
            enabled: !self.no_bus,
            loss: self.bus_loss,
            range_m: self.bus_range,
        })
    }
}

/// `--speedup`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speedup {
    Factor(f64),
    Max,
}

pub(crate) fn parse_speedup(s: &str) -> Result<Speedup, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speedup::Max);
    }
    let x: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number or `max`"))?;
    if x == 0.0 {
        Ok(Speedup::Max)
    } else if x.is_finite() && x > 0.0 {
        Ok(Speedup::Factor(x))
    } else {
        Err(format!("speedup must be > 0 (or 0/max), got {s}"))
    }
}

/// `--home`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub geo: Geo,
    pub heading_deg: f64,
}

pub(crate) fn parse_home(s: &str) -> Result<Home, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(format!("expected LAT,LON,ALT,HDG, got `{s}`"));
    }
    let mut v = [0.0; 4];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p.parse().map_err(|_| format!("`{p}` is not a number"))?;
    }
    let geo = Geo::checked(v[0], v[1], v[2]).map_err(|e| e.to_string())?;
    if !v[3].is_finite() {
        return Err("heading must be finite".into());
    }
    Ok(Home {
        geo,
        heading_deg: v[3],
    })
}

impl RunArgs {
    fn fleet_config(&self) -> FleetConfig {
        let ports = PortPlan {
            first_sysid: self.first_sysid,
            bind_ip: self.bind,
            udp_out_ip: self.gcs.ip(),
            udp_out_base: (!self.no_udp_out).then_some(self.udp_base_port),
            gcs: (!self.no_gcs).then_some(self.gcs),
            udp_bind_base: self.udp_bind_base_port,
            tcp_base: (!self.no_tcp).then_some(self.tcp_base_port),
            extra_destinations: self.udp_out.clone(),
        };
        let tlog_dir = if self.no_tlog {
            None
        } else {
            Some(self.tlog.clone().unwrap_or_else(|| self.state_dir.clone()))
        };
        let sounding_dir = if self.no_soundings {
            None
        } else {
            self.soundings
                .clone()
                .or_else(|| tlog_dir.clone())
                .or_else(|| Some(self.state_dir.clone()))
        };
        FleetConfig {
            ships: self.ships,
            home: self.home.geo,
            heading_rad: self.home.heading_deg.to_radians(),
            starts: Vec::new(),
            seed: self.seed,
            ports,
            state_dir: self.state_dir.clone(),
            tlog_dir,
            tlog_max_bytes: self.tlog_max_mb << 20,
            sounding_dir,
            seabed_origin: None,
            seabed: None,
            wake: Some(Arc::new(Notify::new())),
        }
    }
}

/// Log lines go to stderr; RUST_LOG overrides the default level (info).
pub(crate) fn init_logging() {
    fleet_link::logging::init();
}

/// Runs the fleet until `--duration` or a stop signal; returns the exit code.
pub fn run(args: &RunArgs) -> anyhow::Result<i32> {
    init_logging();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("sitl")
        .build()
        .context("cannot start the tokio runtime")?;
    runtime.block_on(run_async(args))
}

async fn run_async(args: &RunArgs) -> anyhow::Result<i32> {
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d >= 0.0,
            "--duration must be >= 0, got {d}"
        );
    }
    raise_open_file_limit();
    let config = args.fleet_config();
    let bus = args.bus()?;
    let mut fleet = Fleet::open(&config).await?;
    fleet.set_bus(bus);
    for b in fleet.boats() {
        let e = b.endpoint();
        tracing::info!(
            sysid = b.system_id(),
            udp = ?e.local_udp_addr(),
            tcp = ?e.local_tcp_addr(),
            "boat ready"
        );
    }
    let first = &fleet.boats()[0];
    let transports: Vec<String> = config
        .ports
        .endpoint(0, None)?
        .transports
        .iter()
        .map(|t| t.to_string())
        .collect();
    eprintln!(
        "sitl: {} boat(s) ready, system ids {}..={}; boat {}: UDP {} ({}), TCP {:?}",
        fleet.boats().len(),
        first.system_id(),
        fleet.boats()[fleet.boats().len() - 1].system_id(),
        first.system_id(),
        first
            .endpoint()
            .local_udp_addr()
            .map_or("-".into(), |a| a.to_string()),
        transports.join(", "),
        first.endpoint().local_tcp_addr(),
    );

    let stop = Arc::new(AtomicBool::new(false));
    spawn_stop_on_signal(stop.clone());

    let wake = config
        .wake
        .clone()
        .expect("the runner's fleet has a wake-up");
    let mut pacer = Pacer::new(args.speedup, wake);
    let mut next_flush = Instant::now() + Duration::from_secs(1);
    let mut next_status = args.status_every;
    let end = args.duration;
    while !stop.load(Ordering::Relaxed) {
        if end.is_some_and(|d| fleet.time() + 0.5 * fleet::SIM_DT >= d) {
            break;
        }
        fleet.step();
        let t = fleet.time();
        if args.status_every > 0.0 && t + 0.5 * fleet::SIM_DT >= next_status {
            next_status += args.status_every;
            status_line(&fleet, &pacer);
        }
        pacer.pace(t, &mut fleet).await;
        if Instant::now() >= next_flush {
            fleet.flush();
            next_flush = Instant::now() + Duration::from_secs(1);
        }
    }
    fleet.close();
    eprintln!(
        "sitl: stopped at t = {:.2} s after {:.1} s of wall time",
        fleet.time(),
        pacer.started.elapsed().as_secs_f64()
    );
    Ok(0)
}

fn status_line(fleet: &Fleet, pacer: &Pacer) {
    let wall = pacer.started.elapsed().as_secs_f64();
    let rejected: u64 = fleet
        .boats()
        .iter()
        .map(|b| b.endpoint().counts().rejected_total())
        .sum();
    tracing::info!(
        t = format!("{:.1}", fleet.time()),
        wall = format!("{wall:.1}"),
        clients = fleet.has_clients(),
        rejected,
        "fleet"
    );
}

/// What a paced runner steps: whether a client is attached, and answering
/// the links between steps.
pub(crate) trait Paced {
    fn has_clients(&self) -> bool;
    fn service_link(&mut self);
}

impl Paced for Fleet {
    fn has_clients(&self) -> bool {
        Fleet::has_clients(self)
    }

    fn service_link(&mut self) {
        Fleet::service_link(self)
    }
}

/// Paces sim time against the wall clock.
pub(crate) struct Pacer {
    speedup: Speedup,
    /// Notified by every boat's endpoint when a frame arrives.
    wake: Arc<Notify>,
    pub(crate) started: Instant,
    /// Sim time and wall time at the last (re)anchoring.
    anchor: Option<(f64, Instant, f64)>,
    steps_since_yield: u32,
    /// When "falling behind" was last logged.
    warned: Option<Instant>,
}

/// How far behind the wall clock the simulation may fall and still catch
/// up: [`MAX_BURST_SIM_S`] of sim time (at `--speedup 10`, 50 ms of wall
/// time), and never more than a second of wall time.
fn max_lag(factor: f64) -> Duration {
    Duration::from_secs_f64((MAX_BURST_SIM_S / factor).min(1.0))
}

/// The most sim time a catch-up may run ahead of real-time peers, s.
const MAX_BURST_SIM_S: f64 = 0.5;
/// "Falling behind" is logged at most this often.
const WARN_EVERY: Duration = Duration::from_secs(10);

impl Pacer {
    pub(crate) fn new(speedup: Speedup, wake: Arc<Notify>) -> Self {
        Self {
            speedup,
            wake,
            started: Instant::now(),
            anchor: None,
            steps_since_yield: 0,
            warned: None,
        }
    }

    /// The factor in force: `None` is "unpaced".
    fn factor(&self, clients: bool) -> Option<f64> {
        match self.speedup {
            Speedup::Factor(x) => Some(x),
            Speedup::Max if clients => Some(1.0),
            Speedup::Max => None,
        }
    }

    /// Waits until sim time `t` is due on the wall clock, answering the
    /// fleet's links whenever a frame arrives meanwhile (a request that
    /// arrives mid-step is answered at once, not at the next step).
    pub(crate) async fn pace(&mut self, t: f64, fleet: &mut impl Paced) {
        let Some(factor) = self.factor(fleet.has_clients()) else {
            self.anchor = None;
            // Unpaced: still let the I/O tasks run now and then.
            self.steps_since_yield += 1;
            if self.steps_since_yield >= 10 {
                self.steps_since_yield = 0;
                tokio::task::yield_now().await;
            }
            return;
        };
        let now = Instant::now();
        let (t0, w0, f0) = match self.anchor {
            Some(a) if a.2 == factor => a,
            _ => {
                let a = (t, now, factor);
                self.anchor = Some(a);
                a
            }
        };
        let target = w0 + Duration::from_secs_f64(((t - t0) / factor).max(0.0));
        if target > now {
            let deadline = tokio::time::sleep_until(target.into());
            tokio::pin!(deadline);
            loop {
                tokio::select! {
                    _ = &mut deadline => break,
                    _ = self.wake.notified() => fleet.service_link(),
                }
            }
        } else if now > target + max_lag(f0) {
            // Too far behind: the machine cannot keep this pace. Start over
            // from here instead of racing to catch up: a burst of sim time
            // would outrun the processes the boats talk to (a coordinator
            // is silent for FOLL_TIMEOUT of the boats' time).
            if self
                .warned
                .is_none_or(|w| now.duration_since(w) >= WARN_EVERY)
            {
                tracing::warn!(t, factor = f0, "falling behind the requested speed");
                self.warned = Some(now);
            }
            self.anchor = Some((t, now, factor));
            tokio::task::yield_now().await;
        } else {
            tokio::task::yield_now().await;
        }
    }
}

pub(crate) fn spawn_stop_on_signal(stop: Arc<AtomicBool>) {
    tokio::spawn(async move {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{signal, SignalKind};
            let (Ok(mut term), Ok(mut int)) = (
                signal(SignalKind::terminate()),
                signal(SignalKind::interrupt()),
            ) else {
                tracing::warn!("cannot watch for stop signals");
                return;
            };
            tokio::select! {
                _ = term.recv() => {}
                _ = int.recv() => {}
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
        }
        stop.store(true, Ordering::Relaxed);
    });
}

/// Each boat holds two sockets and a tlog, each client one more: raise the
/// soft limit of open files to the hard limit so that large fleets fit.
pub(crate) fn raise_open_file_limit() {
    #[cfg(unix)]
    {
        use nix::sys::resource::{getrlimit, setrlimit, Resource};
        if let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE) {
            if soft < hard {
                let _ = setrlimit(Resource::RLIMIT_NOFILE, hard, hard);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speedup_accepts_factors_and_max() {
        assert_eq!(parse_speedup("2.5"), Ok(Speedup::Factor(2.5)));
        assert_eq!(parse_speedup("max"), Ok(Speedup::Max));
        assert_eq!(parse_speedup("0"), Ok(Speedup::Max));
        assert!(parse_speedup("-1").is_err());
        assert!(parse_speedup("fast").is_err());
        assert!(parse_speedup("inf").is_err());
    }

    #[test]
    fn home_is_lat_lon_alt_heading() {
        let h = parse_home("57.05, 9.92, 1.5, 90").unwrap();
        assert_eq!(h.geo.lat_deg, 57.05);
        assert_eq!(h.geo.alt_m, 1.5);
        assert_eq!(h.heading_deg, 90.0);
        assert!(parse_home("57.05,9.92,0").is_err());
        assert!(parse_home("95,9.92,0,0").is_err(), "latitude past 90");
        assert!(parse_home("57,x,0,0").is_err());
    }

    #[test]
    fn max_speed_runs_unpaced_only_without_clients() {
        let wake = Arc::new(Notify::new());
        let p = Pacer::new(Speedup::Max, wake.clone());
        assert_eq!(p.factor(false), None);
        assert_eq!(p.factor(true), Some(1.0));
        assert_eq!(
            Pacer::new(Speedup::Factor(3.0), wake).factor(true),
            Some(3.0)
        );
    }
}
