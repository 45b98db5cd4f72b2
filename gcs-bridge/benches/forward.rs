//! Forwarding through the bridge, UDP to UDP on loopback, side by side with
//! MAVProxy when it is installed: delivered rate and loss at offered rates
//! up to saturation, and the latency the router adds at 10 000 msg/s.
//!
//! ```text
//! cargo bench -p gcs-bridge --bench forward                 # the bridge alone
//! MAVPROXY=.venv/bin/mavproxy.py cargo bench -p gcs-bridge --bench forward
//! ```
//!
//! A sender thread offers MAVLink 2 SYSTEM_TIME frames (one per datagram,
//! as every MAVLink router sends them) at a paced rate to the router's
//! `udpin` port; a receiver thread counts what the router sends on to its
//! `udpout` port and reads each frame's send time from its payload. The
//! same sender and receiver talking directly give the loopback baseline
//! that "added latency" is measured against. Figures vary from run to run
//! on a shared machine; compare the two routers within one run.

use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use fleet_link::dialect::{MavMessage, SYSTEM_TIME_DATA};
use fleet_link::{Addr, FrameDecoder, RawFrame};

const SENDER: Addr = Addr::new(1, 1);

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
fn offer(to: SocketAddr, rx: UdpSocket, rate: f64, duration: Duration) -> Run {
    let start = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    rx.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let stop_rx = stop.clone();
    let receiver = thread::spawn(move || {
        let mut buf = [0u8; 2048];
        let mut got = 0u64;
        let mut latencies = Vec::new();
        let mut last_arrival = Instant::now();
        let mut d = FrameDecoder::new();
        loop {
            match rx.recv(&mut buf) {
                Ok(n) => {
                    last_arrival = Instant::now();
                    d.push(&buf[..n]);
                    d.finish();
                    while let Some(Ok(f)) = d.next_frame() {
                        if let Ok(MavMessage::SYSTEM_TIME(t)) = f.decode() {
                            got += 1;
                            let now_ns = start.elapsed().as_nanos() as u64;
                            latencies.push((now_ns.saturating_sub(t.time_unix_usec)) as f64 / 1e3);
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
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sent = 0u64;
    let send_start = Instant::now();
    while send_start.elapsed() < duration {
        // Frames due by now, sent back to back (pacing in 100 us steps).
        let due = (send_start.elapsed().as_secs_f64() * rate) as u64;
        while sent < due {
            let msg = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: start.elapsed().as_nanos() as u64,
                time_boot_ms: sent as u32,
            });
            let f = RawFrame::encode(SENDER, sent as u8, &msg);
            let _ = tx.send_to(f.bytes(), to);
            sent += 1;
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
    let output = UdpSocket::bind("127.0.0.1:0").unwrap();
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
    }
}

fn start_mavproxy(path: &str) -> Router {
    let input: SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().unwrap();
    let output = UdpSocket::bind("127.0.0.1:0").unwrap();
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
    }
}

fn direct() -> Router {
    let output = UdpSocket::bind("127.0.0.1:0").unwrap();
    Router {
        name: "direct (no router)",
        child: None,
        input: output.local_addr().unwrap(),
        output,
    }
}

/// Sends probes until one comes through (the router is up), then drains.
fn wait_ready(r: &Router) -> bool {
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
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
        let _ = tx.send_to(probe.bytes(), r.input);
        if r.output.recv(&mut buf).is_ok() {
            while r.output.recv(&mut buf).is_ok() {}
            return true;
        }
    }
    false
}

fn measure(r: &Router, rate: f64, duration: Duration) -> Run {
    offer(r.input, r.output.try_clone().unwrap(), rate, duration)
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let duration = Duration::from_secs(2);
    let rates = [
        10_000.0, 50_000.0, 100_000.0, 200_000.0, 300_000.0, 400_000.0,
    ];
    let mut routers = vec![direct(), start_bridge()];
    if let Ok(path) = std::env::var("MAVPROXY") {
        routers.push(start_mavproxy(&path));
    }
    println!("UDP to UDP on loopback, one frame per datagram, {duration:?} per rate\n");
    println!(
        "{:<20} {:>10} {:>12} {:>8} {:>10} {:>10}",
        "router", "offered/s", "delivered/s", "loss %", "p50 us", "p99 us"
    );
    let mut p99_at_10k = Vec::new();
    for r in &routers {
        if !wait_ready(r) {
            println!("{:<20} did not forward a probe: skipped", r.name);
            continue;
        }
        for &rate in &rates {
            let mut run = measure(r, rate, duration);
            let (p50, p99) = (run.percentile(0.5), run.percentile(0.99));
            println!(
                "{:<20} {:>10.0} {:>12.0} {:>8.2} {:>10.1} {:>10.1}",
                r.name,
                run.offered_per_s,
                run.delivered_per_s(),
                run.loss_percent(),
                p50,
                p99
            );
            if rate == 10_000.0 {
                p99_at_10k.push((r.name, p99));
            }
            // Past saturation the rest only says "saturated" again.
            if run.loss_percent() > 50.0 {
                break;
            }
        }
    }
    if let Some(&(_, base)) = p99_at_10k.first() {
        println!(
            "\np99 latency added at 10 000 msg/s (minus the direct loopback p99 of {base:.1} us):"
        );
        for (name, p99) in p99_at_10k.iter().skip(1) {
            println!("  {name:<18} {:>8.1} us", p99 - base);
        }
    }
}
