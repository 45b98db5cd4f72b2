//! Forwarding through the bridge, UDP to UDP on loopback, side by side with
//! MAVProxy when it is installed: delivered rate and loss at offered rates
//! up to saturation, and the latency the router adds at 10 000 msg/s.
//!
//! ```text
//! cargo bench -p gcs-bridge --bench forward                 # the bridge alone
//! MAVPROXY=.venv/bin/mavproxy.py cargo bench -p gcs-bridge --bench forward
//! FORWARD_RATES=10000,200000 cargo bench -p gcs-bridge --bench forward
//! ```
//!
//! How the figures are made, the same way for every row:
//! - A sender thread offers MAVLink 2 SYSTEM_TIME frames, one per datagram
//!   (as every MAVLink router sends them), to the router's `udpin` port,
//!   paced in 100 us steps: the frames due at each step leave in one
//!   `sendmmsg` (64 a call at most). One sender socket serves the whole
//!   ladder (a router answers every sender it heard lately; a socket per
//!   rate would leave it dead links to feed).
//! - A receiver thread reads the router's `udpout` port with `recvmmsg`
//!   (4 MiB socket buffer), parses every datagram and counts the
//!   SYSTEM_TIME frames that decode; each carries its send time, so the
//!   latency is send to parse, batching on both sides included.
//! - "asked" is the rate wanted, "offered" what the sender managed, "lost"
//!   offered minus delivered frames, counted at the receiver.
//! - "direct" is the same sender and receiver with no router between: the
//!   loopback baseline that "added latency" is measured against.
//! - Each router climbs the ladder of rates, 2 s each, and stops at the
//!   first it loses more than a fifth of; then a latency run at 10 000
//!   msg/s. The summary gives the highest offered rate up to which nothing
//!   at all was lost, the peak delivered rate, and the latency run's loss
//!   and p50/p99, also with the direct ones subtracted.
//! - On the ladder the sender and receiver threads run SCHED_BATCH, the
//!   routers under the normal policy: the harness gets its share of the
//!   cores but does not preempt the router each time a datagram wakes it
//!   (with three busy threads on two cores the receiver would otherwise
//!   interrupt the router between every two datagrams of a batch). The
//!   latency run is under the normal policy, as a ground station would
//!   be: a datagram wakes the receiver at once.
//!
//! The sender, the receiver and the router share the machine's cores;
//! figures vary from run to run on a shared machine, so compare the rows
//! of one run.

use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use fleet_link::dialect::{MavMessage, SYSTEM_TIME_DATA};
use fleet_link::{udp_batch, Addr, FrameDecoder, RawFrame};

const SENDER: Addr = Addr::new(1, 1);

/// The receiver's socket, with room for a burst (every router's alike).
fn receiving_socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let _ = socket2::SockRef::from(&s).set_recv_buffer_size(4 << 20);
    s
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// What one run delivered.
struct Run {
    offered_per_s: f64,
    sent: u64,
    received: u64,
    elapsed_s: f64,
    latencies_us: Vec<f64>,
}

impl Run {
    /// What the sender managed to offer (it may fall short of the rate asked).
    fn sent_per_s(&self) -> f64 {
        self.sent as f64 / self.elapsed_s
    }

    fn delivered_per_s(&self) -> f64 {
        self.received as f64 / self.elapsed_s
    }

    fn loss_percent(&self) -> f64 {
        100.0 * (1.0 - self.received as f64 / self.sent.max(1) as f64)
    }

    fn percentile(&mut self, p: f64) -> f64 {
        if self.latencies_us.is_empty() {
            return f64::NAN;
        }
        self.latencies_us.sort_by(f64::total_cmp);
        let i = ((self.latencies_us.len() - 1) as f64 * p).round() as usize;
        self.latencies_us[i]
    }
}

/// Offers `rate` frames/s for `duration` to `to`, receiving on `rx`.
///
/// The sender sends the frames due every 100 us in one `sendmmsg` (up to
/// 64 a call); the receiver reads with `recvmmsg` (up to 64 a call) and
/// counts the SYSTEM_TIME frames it parses. Both are the same for every
/// router, so that the harness costs each the same CPU time.
fn offer(
    tx: &UdpSocket,
    to: SocketAddr,
    rx: UdpSocket,
    rate: f64,
    duration: Duration,
    policy: Policy,
) -> Run {
    policy.apply();
    let start = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    rx.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let stop_rx = stop.clone();
    let receiver = thread::spawn(move || {
        policy.apply();
        let mut batch = udp_batch::RecvBatch::new(udp_batch::MAX_BATCH);
        let mut got = 0u64;
        let mut latencies = Vec::new();
        let mut last_arrival = Instant::now();
        let mut d = FrameDecoder::new();
        loop {
            match udp_batch::recv(&rx, &mut batch) {
                Ok(_) => {
                    last_arrival = Instant::now();
                    let now_ns = start.elapsed().as_nanos() as u64;
                    for (bytes, _) in batch.iter() {
                        d.push(bytes);
                        d.finish();
                        while let Some(Ok(f)) = d.next_frame() {
                            if let Ok(MavMessage::SYSTEM_TIME(t)) = f.decode() {
                                got += 1;
                                latencies
                                    .push((now_ns.saturating_sub(t.time_unix_usec)) as f64 / 1e3);
                            }
                        }
                    }
                }
                Err(_) => {
                    // The sender is done and nothing came for a while.
                    if stop_rx.load(Ordering::Relaxed)
                        && last_arrival.elapsed() > Duration::from_millis(300)
                    {
                        return (got, latencies);
                    }
                }
            }
        }
    });
    let mut sent = 0u64;
    let mut burst: Vec<(SocketAddr, RawFrame)> = Vec::with_capacity(udp_batch::MAX_BATCH);
    let send_start = Instant::now();
    while send_start.elapsed() < duration {
        // Frames due by now, sent back to back (pacing in 100 us steps).
        let due = (send_start.elapsed().as_secs_f64() * rate) as u64;
        while sent < due {
            burst.clear();
            let now_ns = start.elapsed().as_nanos() as u64;
            while sent < due && burst.len() < udp_batch::MAX_BATCH {
                let msg = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                    time_unix_usec: now_ns,
                    time_boot_ms: sent as u32,
                });
                burst.push((to, RawFrame::encode(SENDER, sent as u8, &msg)));
                sent += 1;
            }
            udp_batch::send(tx, &burst, |_, _| {});
        }
        let next = Duration::from_secs_f64((sent + 1) as f64 / rate);
        let now = send_start.elapsed();
        if next > now + Duration::from_micros(100) {
            thread::sleep(Duration::from_micros(100));
        }
    }
    let elapsed_s = send_start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let (received, latencies_us) = receiver.join().unwrap();
    Run {
        offered_per_s: rate,
        sent,
        received,
        elapsed_s,
        latencies_us,
    }
}

/// A router under test: started, fed on `input`, forwarding to `output`.
struct Router {
    name: &'static str,
    child: Option<Child>,
    input: SocketAddr,
    output: UdpSocket,
    /// The one sender of the whole ladder: a router answers every sender it
    /// heard lately, so a new socket per rate would add links to feed.
    sender: UdpSocket,
}

impl Drop for Router {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn start_bridge() -> Router {
    let input: SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().unwrap();
    let output = receiving_socket();
    let child = Command::new(env!("CARGO_BIN_EXE_gcs-bridge"))
        .args([
            format!("udpin://{input}"),
            format!("udpout://{}", output.local_addr().unwrap()),
            "--stats-every".into(),
            "0".into(),
        ])
        .env("RUST_LOG", "warn")
        .stderr(Stdio::null())
        .spawn()
        .expect("the gcs-bridge binary");
    Router {
        name: "gcs-bridge",
        child: Some(child),
        input,
        output,
        sender: UdpSocket::bind("127.0.0.1:0").unwrap(),
    }
}

fn start_mavproxy(path: &str) -> Router {
    let input: SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().unwrap();
    let output = receiving_socket();
    // MAVProxy writes its own tlog; keep it out of the source tree.
    let logs = std::env::temp_dir().join(format!("forward-bench-mavproxy-{}", std::process::id()));
    std::fs::create_dir_all(&logs).expect("a directory for MAVProxy's logs");
    let child = Command::new(path)
        .args([
            format!("--master=udpin:{input}"),
            format!("--state-basedir={}", logs.display()),
            format!("--out=udpout:{}", output.local_addr().unwrap()),
            "--daemon".into(),
            "--non-interactive".into(),
            "--nowait".into(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("mavproxy.py");
    Router {
        name: "MAVProxy",
        child: Some(child),
        input,
        output,
        sender: UdpSocket::bind("127.0.0.1:0").unwrap(),
    }
}

fn direct() -> Router {
    let output = receiving_socket();
    Router {
        name: "direct (no router)",
        child: None,
        input: output.local_addr().unwrap(),
        output,
        sender: UdpSocket::bind("127.0.0.1:0").unwrap(),
    }
}

/// Sends probes until one comes through (the router is up), then drains.
fn wait_ready(r: &Router) -> bool {
    r.output
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let probe = RawFrame::encode(
        SENDER,
        0,
        &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA::default()),
    );
    let mut buf = [0u8; 2048];
    for _ in 0..100 {
        let _ = r.sender.send_to(probe.bytes(), r.input);
        if r.output.recv(&mut buf).is_ok() {
            while r.output.recv(&mut buf).is_ok() {}
            return true;
        }
    }
    false
}

fn measure(r: &Router, rate: f64, duration: Duration, policy: Policy) -> Run {
    offer(
        &r.sender,
        r.input,
        r.output.try_clone().unwrap(),
        rate,
        duration,
        policy,
    )
}

/// How the harness threads are scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Policy {
    /// The normal policy, as a ground station's would be: a datagram wakes
    /// the receiver at once. For the latency run.
    Normal,
    /// SCHED_BATCH: the threads take their share of the cores but do not
    /// preempt the router each time a datagram wakes them (with three
    /// busy threads on two cores the receiver, woken by every datagram,
    /// would otherwise interrupt the router between every two datagrams of
    /// a batch). For the rate ladder.
    Batch,
}

impl Policy {
    /// Puts the calling thread under this policy (routers are processes of
    /// their own and keep the normal one).
    fn apply(self) {
        #[cfg(target_os = "linux")]
        {
            let policy = match self {
                Policy::Normal => libc::SCHED_OTHER,
                Policy::Batch => libc::SCHED_BATCH,
            };
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: a plain system call on the calling thread (id 0) with
            // a valid parameter block; failure leaves the policy as it was.
            let r = unsafe { libc::sched_setscheduler(0, policy, &param) };
            if r != 0 {
                eprintln!("{self:?} scheduling refused");
            }
        }
    }
}

/// Offered rates, each for [`SECONDS`]; a router's ladder stops at the
/// first rate it loses more than a fifth of.
const RATES: [f64; 14] = [
    1_000.0, 2_000.0, 5_000.0, 10_000.0, 20_000.0, 50_000.0, 100_000.0, 150_000.0, 200_000.0,
    250_000.0, 300_000.0, 400_000.0, 500_000.0, 600_000.0,
];
const SECONDS: u64 = 2;
/// The rate of the latency run.
const LATENCY_RATE: f64 = 10_000.0;

/// What one router did.
struct Summary {
    name: &'static str,
    /// The highest offered rate up to which every rate of the ladder was
    /// delivered whole.
    lossless_to: Option<f64>,
    peak_delivered: f64,
    /// The latency run.
    latency: Run,
}

fn print_row(name: &str, run: &mut Run) {
    let (p50, p99) = (run.percentile(0.5), run.percentile(0.99));
    println!(
        "{:<26} {:>10.0} {:>10.0} {:>12.0} {:>9} {:>7.2} {:>9.1} {:>9.1}",
        name,
        run.offered_per_s,
        run.sent_per_s(),
        run.delivered_per_s(),
        run.sent.saturating_sub(run.received),
        run.loss_percent(),
        p50,
        p99
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let duration = Duration::from_secs(SECONDS);
    // FORWARD_RATES=50000,100000: only these rates (a quick look).
    let rates: Vec<f64> = match std::env::var("FORWARD_RATES") {
        Ok(list) => list
            .split(',')
            .filter_map(|r| r.trim().parse().ok())
            .collect(),
        Err(_) => RATES.to_vec(),
    };
    let mut routers = vec![direct(), start_bridge()];
    if let Ok(path) = std::env::var("MAVPROXY") {
        routers.push(start_mavproxy(&path));
    }
    println!("UDP to UDP on loopback, one frame per datagram, {duration:?} per rate");
    println!("(ladder: harness SCHED_BATCH; latency run: normal scheduling)\n");
    println!(
        "{:<26} {:>10} {:>10} {:>12} {:>9} {:>7} {:>9} {:>9}",
        "router", "asked/s", "offered/s", "delivered/s", "lost", "loss %", "p50 us", "p99 us"
    );
    let mut summaries = Vec::new();
    for r in &routers {
        if !wait_ready(r) {
            println!("{:<26} did not forward a probe: skipped", r.name);
            continue;
        }
        let mut lossless_to = None;
        let mut peak_delivered: f64 = 0.0;
        let mut whole_so_far = true;
        for &rate in &rates {
            let mut run = measure(r, rate, duration, Policy::Batch);
            print_row(r.name, &mut run);
            whole_so_far &= run.received >= run.sent;
            if whole_so_far {
                lossless_to = Some(run.sent_per_s());
            }
            peak_delivered = peak_delivered.max(run.delivered_per_s());
            // Past saturation the rest only says "saturated" again.
            if run.loss_percent() > 20.0 {
                break;
            }
        }
        let mut latency = measure(r, LATENCY_RATE, duration, Policy::Normal);
        print_row(&format!("{} (lat.)", r.name), &mut latency);
        summaries.push(Summary {
            name: r.name,
            lossless_to,
            peak_delivered,
            latency,
        });
    }
    let base = summaries
        .first_mut()
        .map(|s| (s.latency.percentile(0.5), s.latency.percentile(0.99)))
        .unwrap_or((f64::NAN, f64::NAN));
    println!(
        "\nsummary: saturation from the ladder; latency from the run at {LATENCY_RATE:.0} msg/s,"
    );
    println!("added = minus the direct loopback's\n");
    println!(
        "{:<20} {:>13} {:>13} {:>7} {:>8} {:>8} {:>8} {:>8}",
        "router",
        "lossless to/s",
        "peak deliv/s",
        "loss %",
        "p50 us",
        "p99 us",
        "+p50 us",
        "+p99 us"
    );
    for s in &mut summaries {
        let (p50, p99) = (s.latency.percentile(0.5), s.latency.percentile(0.99));
        println!(
            "{:<20} {:>13} {:>13.0} {:>7.2} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
            s.name,
            s.lossless_to
                .map_or_else(|| "-".to_string(), |v| format!("{v:.0}")),
            s.peak_delivered,
            s.latency.loss_percent(),
            p50,
            p99,
            p50 - base.0,
            p99 - base.1
        );
    }
}
