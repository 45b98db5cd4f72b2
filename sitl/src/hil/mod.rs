//! `sitl hil`: one simulated boat as the hardware of a real autopilot, on
//! pseudo-terminals that speak what the boat's devices speak.
//!
//! - `DIR/gps`: a u-blox-like GNSS receiver at 5 Hz, NMEA 0183
//!   ([`nmea::gps_epoch`]) or with `--gps-protocol ubx` one UBX NAV-PVT
//!   per fix ([`ubx::gps_frame`]), each epoch written when the fix is
//!   delivered (after its latency).
//! - `DIR/echosounder`: DPT and DBT per ping ([`nmea::depth`]).
//! - `DIR/lli`: the LLI board, MAVLink 2 ([`lli::Board`]): HIGHRES_IMU and
//!   BATTERY_STATUS out, FLEET_LLI_PROPELLERS in, which drives the
//!   simulated thrusters; a command older than the watchdog's 0.5 s stops
//!   them.
//! - `--truth ADDR`: SIM_STATE at 10 Hz over UDP, for a test's referee.
//!
//! The autopilot on the other side runs on the host's clock, so the
//! simulation runs in real time only: the boat is stepped at its dt until
//! sim time catches up with the monotonic wall clock, then the ports are
//! served and the loop sleeps a few ms. A machine that falls behind is told
//! once; physics is never skipped. `--gps-unplug AT+FOR` pulls the GPS at
//! sim time AT for FOR seconds ([`pty::Port::unplug`]).

pub mod lli;
pub mod nmea;
pub mod pty;
pub mod ubx;

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use autopilot::sensors::Measurement;
use clap::{Args, ValueEnum};
use fleet_link::{Addr, RawFrame};

use crate::boat::{SimBoat, SimConfig};
use crate::run::{init_logging, parse_home, spawn_stop_on_signal, Home};

/// The ports' names in DIR.
pub const GPS: &str = "gps";
pub const ECHOSOUNDER: &str = "echosounder";
pub const LLI: &str = "lli";

/// SIM_STATE's rate on `--truth`, Hz.
pub const TRUTH_RATE_HZ: f64 = 10.0;
/// How far the simulation may fall behind the wall clock before it is told, s.
pub const BEHIND_S: f64 = 1.0;
/// The loop's sleep between rounds.
const IDLE: Duration = Duration::from_millis(2);
/// Counts of the LLI link are logged at most this often (when they changed).
const COUNTS_EVERY_S: f64 = 10.0;

/// Options of `sitl hil`.
#[derive(Debug, Clone, Args)]
pub struct HilArgs {
    /// Directory of the ports' links (`gps`, `echosounder`, `lli`), made if
    /// missing.
    #[arg(long, value_name = "DIR")]
    pub ptys: PathBuf,
    /// The boat's start: LAT,LON,ALT,HDG (degrees, metres, degrees from north).
    #[arg(long, default_value = "57.05,9.92,0,0", value_parser = parse_home)]
    pub home: Home,
    /// Seed of every random stream of the run; with `--sysid S`, the
    /// streams of boat S of `sitl run --seed` (the same sensor noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The system id of the board's frames and of the truth.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=254))]
    pub sysid: u8,
    /// Send SIM_STATE (the true state) at 10 Hz to this UDP address.
    #[arg(long, value_name = "ADDR")]
    pub truth: Option<SocketAddr>,
    /// Simulated seconds to run, then exit 0; forever if absent.
    #[arg(long)]
    pub duration: Option<f64>,
    /// AT+FOR: at sim time AT (s) unplug the GPS for FOR seconds
    /// (repeatable).
    #[arg(long = "gps-unplug", value_name = "AT+FOR", value_parser = parse_unplug)]
    pub gps_unplug: Vec<Unplug>,
    /// What the GPS port speaks: NMEA 0183 sentences, or u-blox UBX
    /// NAV-PVT frames.
    #[arg(long, value_enum, default_value_t = GpsProtocol::Nmea)]
    pub gps_protocol: GpsProtocol,
}

/// `--gps-protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GpsProtocol {
    Nmea,
    Ubx,
}

/// `--gps-unplug AT+FOR`, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unplug {
    pub at: f64,
    pub for_s: f64,
}

fn parse_unplug(s: &str) -> Result<Unplug, String> {
    let bad = || format!("expected AT+FOR (seconds of sim time, e.g. 5+3), got `{s}`");
    let (a, f) = s.split_once('+').ok_or_else(bad)?;
    let at: f64 = a.trim().parse().map_err(|_| bad())?;
    let for_s: f64 = f.trim().parse().map_err(|_| bad())?;
    if !(at.is_finite() && at >= 0.0 && for_s.is_finite() && for_s > 0.0) {
        return Err(format!("AT must be >= 0 and FOR > 0 s, got `{s}`"));
    }
    Ok(Unplug { at, for_s })
}

/// Runs the boat until `--duration` or a stop signal; returns the exit code.
pub fn run(args: &HilArgs) -> anyhow::Result<i32> {
    init_logging();
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d >= 0.0,
            "--duration must be >= 0, got {d}"
        );
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    runtime.block_on(run_async(args))
}

/// The sim times at which the GPS may change state (the windows' edges),
/// in order.
fn unplug_events(windows: &[Unplug]) -> Vec<f64> {
    let mut v: Vec<f64> = windows
        .iter()
        .flat_map(|w| [w.at, w.at + w.for_s])
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Whether the GPS is plugged at sim time `t` (inside no window).
fn gps_plugged(windows: &[Unplug], t: f64) -> bool {
    !windows.iter().any(|w| t >= w.at && t < w.at + w.for_s)
}

async fn run_async(args: &HilArgs) -> anyhow::Result<i32> {
    let dir = &args.ptys;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    pty::check_paths(dir, &[GPS, ECHOSOUNDER, LLI])?;

    // The boat of system id S is `sitl run`'s boat S (same seed, same
    // physics step): the same random streams, so that a mission sailed
    // here and there meets the same sensor noise.
    let seed = crate::fleet::boat_seed(args.seed, usize::from(args.sysid) - 1);
    let mut cfg = SimConfig::aauship(args.home.geo, seed);
    cfg.dt = crate::fleet::SIM_DT;
    cfg.initial.psi = args.home.heading_deg.to_radians();
    let mut boat = SimBoat::new(cfg).context("the simulated boat")?;
    let dt = boat.config().dt;
    let sounder = boat.config().sensors.echosounder.clone();

    let mut gps = pty::Port::open(dir, GPS)?;
    let mut echo = pty::Port::open(dir, ECHOSOUNDER)?;
    let mut lli_port = pty::Port::open(dir, LLI)?;
    for p in [&gps, &echo, &lli_port] {
        tracing::info!(path = %p.path().display(), "port ready");
    }
    let truth = match args.truth {
        Some(addr) => {
            let any: SocketAddr = if addr.is_ipv4() {
                "0.0.0.0:0".parse()?
            } else {
                "[::]:0".parse()?
            };
            let s = UdpSocket::bind(any).context("cannot bind the truth socket")?;
            s.set_nonblocking(true)?;
            Some((s, addr))
        }
        None => None,
    };
    let truth_from = Addr::new(args.sysid, 1);
    let mut truth_seq = 0u8;
    let mut truth_told = false;
    let mut next_truth = 0.0;

    let stop = Arc::new(AtomicBool::new(false));
    spawn_stop_on_signal(stop.clone());

    let mut board = lli::Board::new(args.sysid);
    let mut unplugs = unplug_events(&args.gps_unplug).into_iter().peekable();
    let mut out = Vec::new();
    let mut buf = [0u8; 1024];
    let mut behind_told = false;
    let mut next_counts = COUNTS_EVERY_S;
    let mut told_counts = lli::BoardCounts::default();
    let end = args.duration;
    let started = Instant::now();
    eprintln!("sitl: hil ready, ports in {}", dir.display());

    'run: while !stop.load(Ordering::Relaxed) {
        let wall = started.elapsed().as_secs_f64();
        loop {
            let n = lli_port.read(&mut buf);
            if n == 0 {
                break;
            }
            board.receive(boat.time(), &buf[..n]);
        }
        while boat.time() + dt <= wall + 1e-9 {
            if end.is_some_and(|d| boat.time() + 0.5 * dt >= d) {
                break 'run;
            }
            let cmd = board.command(boat.time());
            out.clear();
            boat.step(&cmd, &mut out);
            let t = boat.time();
            while let Some(&at) = unplugs.peek() {
                if at > t + 1e-9 {
                    break;
                }
                unplugs.next();
                // Overlapping windows: the state is what the windows say now.
                let want = gps_plugged(&args.gps_unplug, t);
                if want && !gps.is_plugged() {
                    gps.plug()?;
                    tracing::info!(t = format!("{t:.2}"), path = %gps.path().display(), "gps plugged in again");
                } else if !want && gps.is_plugged() {
                    gps.unplug();
                    tracing::info!(t = format!("{t:.2}"), path = %gps.path().display(), "gps unplugged");
                }
            }
            let time_usec = (t * 1e6).round() as u64;
            for m in &out {
                match m {
                    Measurement::Gps(f) => match args.gps_protocol {
                        GpsProtocol::Nmea => gps.write(nmea::gps_epoch(f).as_bytes()),
                        GpsProtocol::Ubx => gps.write(&ubx::gps_frame(f)),
                    },
                    Measurement::Depth(d) => echo.write(
                        nmea::depth(d, sounder.transducer_depth_m, sounder.max_range_m).as_bytes(),
                    ),
                    Measurement::Imu(s) => {
                        let f = board.frame(&lli::imu_message(s, time_usec));
                        lli_port.write(f.bytes());
                    }
                    Measurement::Battery(b) => {
                        for msg in lli::battery_messages(b, time_usec) {
                            let f = board.frame(&msg);
                            lli_port.write(f.bytes());
                        }
                    }
                }
            }
            if let Some((sock, addr)) = &truth {
                if t + 0.5 * dt >= next_truth {
                    next_truth += 1.0 / TRUTH_RATE_HZ;
                    let msg = crate::fleet::sim_state(boat.truth());
                    let f = RawFrame::encode(truth_from, truth_seq, &msg);
                    truth_seq = truth_seq.wrapping_add(1);
                    if let Err(e) = sock.send_to(f.bytes(), addr) {
                        if !truth_told {
                            truth_told = true;
                            tracing::warn!(%addr, "cannot send the truth: {e}");
                        }
                    }
                }
            }
            if t >= next_counts {
                next_counts += COUNTS_EVERY_S;
                if board.counts != told_counts {
                    told_counts = board.counts;
                    let c = board.counts;
                    tracing::info!(
                        t = format!("{t:.1}"),
                        commands = c.commands,
                        other = c.other,
                        bad = c.bad,
                        dropped_bytes = lli_port.dropped_bytes,
                        "lli link"
                    );
                }
            }
        }
        let lag = started.elapsed().as_secs_f64() - boat.time();
        if lag > BEHIND_S && !behind_told {
            behind_told = true;
            tracing::warn!(
                t = format!("{:.2}", boat.time()),
                lag = format!("{lag:.2}"),
                "falling behind real time (physics is not skipped; told once)"
            );
        }
        tokio::time::sleep(IDLE).await;
    }
    drop((gps, echo, lli_port));
    eprintln!(
        "sitl: hil stopped at t = {:.2} s after {:.1} s of wall time",
        boat.time(),
        started.elapsed().as_secs_f64()
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unplug_is_at_plus_for() {
        assert_eq!(
            parse_unplug("5+3"),
            Ok(Unplug {
                at: 5.0,
                for_s: 3.0
            })
        );
        assert_eq!(parse_unplug("0.5 + 1.5").unwrap().for_s, 1.5);
        for bad in ["5", "5+", "+3", "x+3", "5+0", "-1+2", "5+inf"] {
            assert!(parse_unplug(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn overlapping_windows_unplug_for_their_union() {
        let w = [
            Unplug {
                at: 1.0,
                for_s: 2.0,
            },
            Unplug {
                at: 2.0,
                for_s: 2.0,
            },
        ];
        assert!(gps_plugged(&w, 0.9));
        assert!(!gps_plugged(&w, 1.0));
        assert!(!gps_plugged(&w, 3.5));
        assert!(gps_plugged(&w, 4.0));
        let e = unplug_events(&w);
        assert_eq!(e.len(), 4);
        assert_eq!(e, [1.0, 2.0, 3.0, 4.0]);
    }
}
