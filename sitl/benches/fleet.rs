//! How many boats `sitl run` keeps at real time on this machine, and the
//! CPU share of one boat.
//!
//!     cargo bench -p sitl --bench fleet [-- SIM_SECONDS]
//!
//! Each boat is what `sitl run` builds: simulated vessel at 100 Hz, full
//! autopilot at 20 Hz, the MAVLink vehicle streaming its default telemetry
//! to two UDP destinations (a GCS and a MAVSDK port, drained here as a
//! client would) and a TCP server. The fleet runs unpaced on one tokio
//! runtime for SIM_SECONDS (default 20) of sim time; fleets double in size
//! until the run is slower than real time (or the 254 system ids run out).
//! A boat's CPU share is process CPU time / (sim time x boats): the
//! fraction of one core one boat takes at real time.

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use nix::sys::resource::{getrusage, UsageWho};
use sitl::fleet::{Fleet, FleetConfig, PortPlan};

fn cpu_seconds() -> f64 {
    let u = getrusage(UsageWho::RUSAGE_SELF).expect("getrusage");
    let t = |tv: nix::sys::time::TimeVal| tv.tv_sec() as f64 + tv.tv_usec() as f64 * 1e-6;
    t(u.user_time()) + t(u.system_time())
}

/// A UDP socket that counts the frames it receives, on a thread of its own
/// (it plays the ground station, which is not part of the fleet's cost, but
/// shares the machine as a real one would).
fn sink() -> (SocketAddr, Arc<AtomicU64>) {
    let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).expect("bind sink");
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let addr = s.local_addr().unwrap();
    let count = Arc::new(AtomicU64::new(0));
    let c = count.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 65536];
        loop {
            if let Ok((n, _)) = s.recv_from(&mut buf) {
                // One frame per datagram is what the endpoint sends.
                if n > 0 {
                    c.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    });
    (addr, count)
}

struct Result {
    boats: usize,
    speed: f64,
    cpu_per_boat: f64,
    msgs_per_boat_s: f64,
}

fn run_fleet(rt: &tokio::runtime::Runtime, boats: usize, sim_s: f64, dir: &Path) -> Result {
    let (gcs, gcs_count) = sink();
    let (mavsdk, _) = sink();
    let config = FleetConfig {
        ships: boats,
        home: mission::geo::Geo {
            lat_deg: 57.05,
            lon_deg: 9.92,
            alt_m: 0.0,
        },
        heading_rad: 0.0,
        starts: Vec::new(),
        seed: 1,
        ports: PortPlan {
            first_sysid: 1,
            bind_ip: Ipv4Addr::LOCALHOST.into(),
            udp_out_ip: Ipv4Addr::LOCALHOST.into(),
            // Every boat's "MAVSDK port" is the one sink: the cost is in the
            // send, not in the port number.
            udp_out_base: None,
            gcs: Some(gcs),
            udp_bind_base: 0,
            tcp_base: Some(0),
            extra_destinations: vec![mavsdk],
        },
        state_dir: dir.join(format!("state-{boats}")),
        tlog_dir: None,
        tlog_max_bytes: u64::MAX,
        sounding_dir: None,
        seabed_origin: None,
        seabed: None,
        wake: None,
    };
    rt.block_on(async {
        let mut fleet = Fleet::open(&config).await.expect("fleet");
        let steps = (sim_s / sitl::fleet::SIM_DT).round() as u64;
        let cpu0 = cpu_seconds();
        let wall0 = Instant::now();
        let gcs0 = gcs_count.load(Ordering::Relaxed);
        for k in 0..steps {
            fleet.step();
            if k % 10 == 0 {
                tokio::task::yield_now().await;
            }
        }
        let wall = wall0.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - cpu0;
        // Let the sink catch up before counting.
        tokio::time::sleep(Duration::from_millis(300)).await;
        let msgs = (gcs_count.load(Ordering::Relaxed) - gcs0) as f64;
        Result {
            boats,
            speed: sim_s / wall,
            cpu_per_boat: cpu / (sim_s * boats as f64),
            msgs_per_boat_s: msgs / (sim_s * boats as f64),
        }
    })
}

fn main() {
    let sim_s: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(20.0);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = std::env::temp_dir().join(format!("sitl-fleet-bench-{}", std::process::id()));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("fleet benchmark: {sim_s} s of sim time per fleet, {cores} cores");
    println!("boats  speed(x real time)  CPU/boat(% of a core)  GCS msgs/s/boat");
    let mut results = Vec::new();
    let mut n = 1;
    loop {
        let r = run_fleet(&rt, n, sim_s, &dir);
        println!(
            "{:5}  {:18.2}  {:21.3}  {:15.1}",
            r.boats,
            r.speed,
            100.0 * r.cpu_per_boat,
            r.msgs_per_boat_s
        );
        let slower = r.speed < 1.0;
        results.push(r);
        if slower || n == 254 {
            break;
        }
        n = (n * 2).min(254);
    }
    // The largest fleet measured at real time or faster, and what its
    // speed says the machine could carry.
    let best = results.iter().rfind(|r| r.speed >= 1.0);
    match best {
        Some(r) => println!(
            "real time: {} boats measured at {:.2}x; about {:.0} boats at 1.0x by that margin; CPU per boat {:.3} % of a core",
            r.boats,
            r.speed,
            (r.boats as f64 * r.speed).floor().min(254.0),
            100.0 * r.cpu_per_boat
        ),
        None => println!("not even one boat keeps real time"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
