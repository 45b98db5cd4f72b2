//! `mission upload` and `mission download`, the binary, against a vehicle on
//! loopback TCP: files in, the vehicle's store, files out.

#[path = "support/vehicle.rs"]
mod vehicle;

use std::path::PathBuf;
use std::process::{Command, Output};

use mission::format::read_any;
use mission::item::MissionType;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "mission-cli-protocol-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run the tool; a refused connection means the vehicle's listener is not up
/// yet, so try again (real sockets: there is nothing to step).
fn mission(args: &[&str]) -> Output {
    for _ in 0..200 {
        let out = Command::new(env!("CARGO_BIN_EXE_mission"))
            .args(args)
            .output()
            .expect("run mission");
        let stderr = String::from_utf8_lossy(&out.stderr);
        if !stderr.contains("Connection refused") {
            return out;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("the vehicle never listened");
}

const WAYPOINTS: &str = "QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t57.0480000\t9.9180000\t0.000000\t1
1\t0\t3\t16\t0\t0\t0\t0\t57.0481234\t9.9181234\t0.000000\t1
2\t0\t3\t178\t1\t1.6\t-1\t0\t0\t0\t0\t1
3\t0\t3\t16\t0\t0\t0\t0\t57.0485678\t9.9185678\t0.000000\t1
4\t0\t3\t19\t5\t0\t0\t0\t57.0489012\t9.9189012\t0.000000\t1
";

#[test]
fn upload_then_download_a_waypoints_file() {
    let dir = temp_dir("round-trip");
    let input = dir.join("in.waypoints");
    std::fs::write(&input, WAYPOINTS).unwrap();
    let v = vehicle::Vehicle::spawn_for(2);

    let out = mission(&["upload", "--to", &v.addr, input.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("upload mission") && stderr.contains("5/5") && stderr.contains("accepted"),
        "{stderr}"
    );

    let output = dir.join("out.waypoints");
    let out = mission(&["download", "--from", &v.addr, output.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let server = v.join();

    let sent = read_any(&input).unwrap().mission;
    let back = read_any(&output).unwrap().mission;
    assert!(
        server.plan(MissionType::Mission).same_bits(&sent),
        "stored as read"
    );
    assert!(
        back.same_bits(&sent),
        "downloaded file holds the same mission"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_addresses_and_files_fail_clearly() {
    let out = mission(&["upload", "--to", "bluetooth:boat", "missing.waypoints"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("missing.waypoints"),
        "the file is read first: {stderr}"
    );

    let dir = temp_dir("bad");
    let input = dir.join("in.waypoints");
    std::fs::write(&input, WAYPOINTS).unwrap();
    let out = mission(&["upload", "--to", "bluetooth:boat", input.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("use tcp:HOST:PORT"));
    let out = mission(&["download", "--from", "tcp:127.0.0.1:9", "out.xyz"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown file format"));
    std::fs::remove_dir_all(&dir).unwrap();
}
