//! `sitl hil` as a real autopilot sees it: the real binary, its ports
//! opened by path, the GPS read by the autopilot's own NMEA reader, the LLI
//! board driven by FLEET_LLI_PROPELLERS, the truth read off UDP.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use autopilot::drivers::nmea::{GpsReading, Nmea, NmeaOutput};
use fleet_link::dialect::MavMessage;
use fleet_link::{Addr, FrameDecoder, RawFrame};

/// What the GPS port's reader thread saw.
enum GpsEvent {
    Fix(Instant, GpsReading),
    /// The read failed or ended (the port was pulled), with the reader's
    /// counts clean or not.
    Lost {
        clean: bool,
    },
}

/// The simulator and its log lines.
struct Sim {
    child: Child,
    log: Receiver<String>,
}

impl Sim {
    fn spawn(args: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sitl"))
            .arg("hil")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .env("RUST_LOG", "info")
            .spawn()
            .expect("spawn sitl");
        let stderr = child.stderr.take().unwrap();
        let (tx, log) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                eprintln!("sitl| {line}");
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Sim { child, log }
    }

    /// Waits for a log line containing `what`.
    fn wait_log(&self, what: &str, within: Duration) {
        let end = Instant::now() + within;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.log.recv_timeout(left) {
                Ok(l) if l.contains(what) => return,
                Ok(_) => {}
                Err(e) => panic!("no log line with `{what}` within {within:?}: {e:?}"),
            }
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads the GPS port until it fails, fixes to `tx`.
fn read_gps(path: &Path, tx: mpsc::Sender<GpsEvent>) {
    let mut f = File::open(path).expect("open the gps port");
    std::thread::spawn(move || {
        let mut nmea = Nmea::new();
        let t0 = Instant::now();
        let mut buf = [0u8; 512];
        loop {
            match f.read(&mut buf) {
                Ok(n) if n > 0 => {
                    nmea.push(t0.elapsed().as_secs_f64(), &buf[..n]);
                    while let Some(o) = nmea.poll() {
                        if let NmeaOutput::Gps(g) = o {
                            if tx.send(GpsEvent::Fix(Instant::now(), g)).is_err() {
                                return;
                            }
                        }
                    }
                }
                Ok(_) | Err(_) => {
                    let c = nmea.counts();
                    let clean = c.bad_checksum + c.bad_fields + c.unknown_type + c.no_checksum == 0;
                    let _ = tx.send(GpsEvent::Lost { clean });
                    return;
                }
            }
        }
    });
}

fn next_fix(rx: &Receiver<GpsEvent>) -> (Instant, GpsReading) {
    match rx.recv_timeout(Duration::from_secs(3)) {
        Ok(GpsEvent::Fix(at, g)) => (at, g),
        Ok(GpsEvent::Lost { .. }) => panic!("the gps port was lost"),
        Err(e) => panic!("no fix within 3 s: {e:?}"),
    }
}

fn propellers(pwm: [i16; 4], seq: u8) -> Vec<u8> {
    let m = MavMessage::FLEET_LLI_PROPELLERS(fleet_link::dialect::FLEET_LLI_PROPELLERS_DATA {
        time_boot_ms: u32::from(seq) * 50,
        pwm,
    });
    RawFrame::encode(Addr::new(1, 1), seq, &m).bytes().to_vec()
}

#[test]
fn a_boat_on_pseudo_terminals() {
    let dir = tempfile::tempdir().unwrap();
    let ptys = dir.path().join("dev");
    let truth = UdpSocket::bind("127.0.0.1:0").unwrap();
    let truth_addr = truth.local_addr().unwrap().to_string();
    let sim = Sim::spawn(&[
        "--ptys",
        ptys.to_str().unwrap(),
        "--duration",
        "20",
        "--gps-unplug",
        "5+3",
        "--truth",
        &truth_addr,
    ]);
    sim.wait_log("hil ready", Duration::from_secs(10));
    let started = Instant::now();
    for p in ["gps", "echosounder", "lli"] {
        let m = std::fs::symlink_metadata(ptys.join(p)).unwrap();
        assert!(m.file_type().is_symlink(), "{p}");
    }

    // The truth: speed over ground of every SIM_STATE, with its arrival.
    let speeds: Arc<Mutex<Vec<(Instant, f64)>>> = Arc::default();
    {
        let speeds = speeds.clone();
        truth
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            loop {
                let Ok(n) = truth.recv(&mut buf) else {
                    continue;
                };
                let mut d = FrameDecoder::new();
                d.push(&buf[..n]);
                while let Some(Ok(f)) = d.next_frame() {
                    assert_eq!(f.sender(), Addr::new(1, 1));
                    if let Ok(MavMessage::SIM_STATE(s)) = f.decode() {
                        let v = f64::from(s.vn).hypot(f64::from(s.ve));
                        speeds.lock().unwrap().push((Instant::now(), v));
                    }
                }
            }
        });
    }
    let speed_now = |speeds: &Arc<Mutex<Vec<(Instant, f64)>>>| {
        let s = speeds.lock().unwrap();
        let (at, v) = *s.last().expect("SIM_STATE arrives");
        assert!(
            at.elapsed() < Duration::from_millis(500),
            "the truth is late"
        );
        v
    };

    // The LLI board: HIGHRES_IMU from sysid 1, component 158.
    let lli = OpenOptions::new()
        .read(true)
        .write(true)
        .open(ptys.join("lli"))
        .unwrap();
    let mut lli_out = lli.try_clone().unwrap();
    let (imu_tx, imu_rx) = mpsc::channel();
    {
        let mut lli = lli;
        std::thread::spawn(move || {
            let mut d = FrameDecoder::new();
            let mut buf = [0u8; 1024];
            while let Ok(n) = lli.read(&mut buf) {
                if n == 0 {
                    break;
                }
                d.push(&buf[..n]);
                while let Some(r) = d.next_frame() {
                    // The first bytes may be the tail of a frame.
                    let Ok(f) = r else { continue };
                    assert_eq!(f.sender(), Addr::new(1, 158));
                    if let Ok(MavMessage::HIGHRES_IMU(m)) = f.decode() {
                        if imu_tx.send(m).is_err() {
                            return;
                        }
                    }
                }
            }
        });
    }
    let imu = imu_rx
        .recv_timeout(Duration::from_secs(2))
        .expect("HIGHRES_IMU");
    assert!(
        (f64::from(imu.zacc) + 9.8).abs() < 0.5,
        "at rest: -g, {}",
        imu.zacc
    );

    // The GPS at 5 Hz, read by the autopilot's own reader.
    let (gps_tx, gps_rx) = mpsc::channel();
    read_gps(&ptys.join("gps"), gps_tx.clone());
    let first = next_fix(&gps_rx);
    assert!(first.1.fix.fix.has_position());
    let mut last = first.1;
    let mut count_from = None;
    let mut count = 0;

    // Mains at +150 at 20 Hz for 3 s, reading the GPS meanwhile.
    let v0 = speed_now(&speeds);
    let mut seq = 0u8;
    let push_end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < push_end {
        lli_out
            .write_all(&propellers([0, 0, 150, 150], seq))
            .unwrap();
        seq = seq.wrapping_add(1);
        while let Ok(GpsEvent::Fix(at, g)) = gps_rx.try_recv() {
            let (u0, u1) = (last.utc.unwrap(), g.utc.unwrap());
            assert_eq!(
                u1.time_of_day_us - u0.time_of_day_us,
                200_000,
                "5 Hz epochs"
            );
            assert!(g.fix.fix.has_position());
            assert_eq!((g.fix.satellites, &g.talker), (10, b"GN"));
            last = g;
            let from = *count_from.get_or_insert(at);
            if at.duration_since(from) < Duration::from_secs(2) {
                count += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!((9..=12).contains(&count), "{count} fixes in 2 s");
    let v_pushed = speed_now(&speeds);
    assert!(
        v_pushed > v0 + 0.2,
        "forward speed from the commands: {v0} -> {v_pushed}"
    );
    // Commands stop: the watchdog stops the thrusters, the boat slows.
    sim.wait_log("watchdog stops the thrusters", Duration::from_secs(2));
    let stopped = Instant::now();
    let v_tripped = speed_now(&speeds);
    assert!(
        stopped.duration_since(push_end) >= Duration::from_millis(400),
        "the board holds a command for 0.5 s"
    );

    // The unplug at 5 s: the reader sees the port fail, the path is gone.
    loop {
        match gps_rx.recv_timeout(Duration::from_secs(4)) {
            Ok(GpsEvent::Fix(..)) => {}
            Ok(GpsEvent::Lost { clean }) => {
                assert!(clean, "every sentence read cleanly");
                break;
            }
            Err(e) => panic!("the gps port was not pulled: {e:?}"),
        }
    }
    let lost = started.elapsed().as_secs_f64();
    assert!((4.0..6.5).contains(&lost), "unplugged at {lost} s");
    assert!(std::fs::symlink_metadata(ptys.join("gps")).is_err());
    // Back at 8 s, at the same path, with fixes again.
    sim.wait_log("gps plugged in again", Duration::from_secs(5));
    let back = started.elapsed().as_secs_f64();
    assert!((7.0..9.5).contains(&back), "plugged in at {back} s");
    // Four seconds without thrust (it would still be gaining speed with it).
    let v_coasted = speed_now(&speeds);
    eprintln!("speed over ground: {v0:.3} at rest, {v_pushed:.3} after 3 s of +150, {v_tripped:.3} when the watchdog stopped it, {v_coasted:.3} at {back:.1} s");
    assert!(
        v_coasted < v_tripped - 0.1,
        "slowing down without commands: {v_tripped} -> {v_coasted}"
    );
    let (tx, rx) = mpsc::channel();
    read_gps(&ptys.join("gps"), tx);
    let (_, g) = next_fix(&rx);
    assert!(g.fix.fix.has_position());
    assert!(g.utc.unwrap().time_of_day_us > last.utc.unwrap().time_of_day_us + 2_500_000);

    // SIGTERM: a clean stop, exit 0, the links removed.
    let mut sim = sim;
    let pid = sim.child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let status = sim.child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
    for p in ["gps", "echosounder", "lli"] {
        assert!(std::fs::symlink_metadata(ptys.join(p)).is_err(), "{p} left");
    }
    assert!(started.elapsed() < Duration::from_secs(15));
}

#[test]
fn a_duration_ends_the_run_with_exit_0() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(["hil", "--ptys"])
        .arg(dir.path())
        .args(["--duration", "0.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}

fn refused(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .arg("hil")
        .args(args)
        .args(["--duration", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success(), "{out:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_options_and_occupied_paths_are_refused_plainly() {
    let dir = tempfile::tempdir().unwrap();
    let ptys = dir.path().join("dev");
    let e = refused(&[
        "--ptys".as_ref(),
        ptys.as_os_str(),
        "--gps-unplug".as_ref(),
        "5".as_ref(),
    ]);
    assert!(e.contains("expected AT+FOR"), "{e}");
    // --ptys a regular file.
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let e = refused(&["--ptys".as_ref(), file.as_os_str()]);
    assert!(e.contains("cannot create") && e.contains("file"), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    // A port's path held by a regular file.
    std::fs::create_dir(&ptys).unwrap();
    std::fs::write(ptys.join("lli"), "x").unwrap();
    let e = refused(&["--ptys".as_ref(), ptys.as_os_str()]);
    assert!(
        e.contains("lli") && e.contains("not a symbolic link"),
        "{e}"
    );
    assert!(!ptys.join("gps").exists(), "nothing made before the check");
}
