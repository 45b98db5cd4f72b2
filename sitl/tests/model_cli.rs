//! `sitl model` end to end: determinism of the CSV, the report, and clear
//! errors for bad options, a bad hull file and a truncated depth grid.

use std::path::PathBuf;
use std::process::Command;

use sitl::environment::SeaState;
use sitl::hull::Hull;
use sitl::model_cmd::{Run, Scenario, CSV_HEADER};
use sitl::seabed::DepthGrid;

fn csv(seed: u64, sea_state: SeaState) -> Vec<u8> {
    let run = Run {
        scenario: Scenario::Zigzag,
        pwm: 112.0,
        roll0_deg: 0.0,
        pitch0_deg: 0.0,
        duration_s: 30.0,
        dt: 0.01,
        seed,
        sea_state,
        hull: Hull::aauship(),
        seabed: None,
    };
    let mut out = Vec::new();
    run.write_csv(&mut out).unwrap();
    out
}

#[test]
fn same_seed_same_bytes_other_seed_differs() {
    let a = csv(7, SeaState::MODERATE);
    assert_eq!(a, csv(7, SeaState::MODERATE));
    let b = csv(8, SeaState::MODERATE);
    assert_ne!(a, b);
    // The truth columns differ too, not only the sensor columns.
    let truth = |bytes: &[u8]| -> Vec<String> {
        String::from_utf8(bytes.to_vec())
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(11).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_ne!(truth(&a), truth(&b));
    // In calm water the truth is the same for every seed; the sensors differ.
    let (c1, c2) = (csv(1, SeaState::CALM), csv(2, SeaState::CALM));
    assert_eq!(truth(&c1), truth(&c2));
    assert_ne!(c1, c2);
}

fn sitl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitl"))
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("sitl-test-{}-{name}", std::process::id()))
}

#[test]
fn the_binary_writes_the_csv_to_stdout_deterministically() {
    let args = [
        "model",
        "--scenario",
        "roll-decay",
        "--initial-roll",
        "-8",
        "--duration",
        "2",
        "--seed",
        "3",
    ];
    let a = sitl().args(args).output().unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    let text = String::from_utf8(a.stdout.clone()).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert_eq!(header, CSV_HEADER);
    assert!(header.starts_with("t,x,y,phi,theta,psi,u,v,p,q,r"));
    assert_eq!(lines.clone().count(), 201);
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .take(11)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        (first[3] - (-8f64).to_radians()).abs() < 1e-12,
        "phi0 {}",
        first[3]
    );
    let b = sitl().args(args).output().unwrap();
    assert_eq!(a.stdout, b.stdout);

    let out = tmp("out.csv");
    let c = sitl().args(args).arg("--out").arg(&out).output().unwrap();
    assert!(c.status.success() && c.stdout.is_empty());
    assert_eq!(std::fs::read(&out).unwrap(), a.stdout);
    let _ = std::fs::remove_file(out);
}

#[test]
fn the_report_prints_every_check_and_passes() {
    let o = sitl().args(["model", "--report"]).output().unwrap();
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(o.status.success(), "{text}");
    for row in [
        "eigenvalue: pitch mode",
        "surge time constant",
        "surge at 1 N per propeller",
        "pitch decay sigma",
        "pitch damped frequency",
        "roll damped frequency",
        "roll decay sigma",
    ] {
        assert!(text.contains(row), "missing {row}:\n{text}");
    }
    let roll = text
        .lines()
        .find(|l| l.starts_with("roll decay sigma"))
        .unwrap();
    assert!(roll.contains("NOTE") && roll.contains("2x"), "{roll}");
    assert!(!text.contains("FAIL"));
}

fn fails_with(args: &[&str], needle: &str) {
    let o = sitl().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(o.stdout.is_empty(), "{args:?} wrote output");
}

#[test]
fn bad_options_are_refused_clearly() {
    fails_with(&["model", "--scenario", "barrel-roll"], "barrel-roll");
    fails_with(&["model", "--dt", "0.05"], "--dt");
    fails_with(&["model", "--dt", "abc"], "abc");
    fails_with(&["model", "--pwm", "300"], "--pwm");
    fails_with(&["model", "--duration", "-1"], "--duration");
    fails_with(&["model", "--initial-roll", "80"], "--initial-roll");
    fails_with(&["model", "--sea-state", "hurricane"], "hurricane");
    fails_with(
        &["model", "--hull", "no/such/file.toml"],
        "no/such/file.toml",
    );
    fails_with(&["fly"], "fly");
}

#[test]
fn a_bad_hull_file_names_the_field() {
    let good = include_str!("../hulls/aauship.toml");
    let bad = good.replacen(
        "[0.0, -0.975, 0.1094, 0.0, 0.01273]",
        "[0.0, -0.975, 0.1094, 0.0]",
        1,
    );
    let path = tmp("hull.toml");
    std::fs::write(&path, bad).unwrap();
    fails_with(
        &["model", "--hull", path.to_str().unwrap()],
        "field `dynamics.damping` row 2: expected 5 numbers, got 4",
    );
    // The shipped file works.
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/hulls/aauship.toml");
    let o = sitl()
        .args(["model", "--duration", "1", "--hull", shipped])
        .output()
        .unwrap();
    assert!(o.status.success());
    let _ = std::fs::remove_file(path);
}

#[test]
fn a_truncated_depth_grid_file_is_refused() {
    let path = tmp("grid.asc");
    std::fs::write(
        &path,
        "ncols 4\nnrows 3\nxllcorner -20\nyllcorner -15\ncellsize 10\n5 5 6 6\n5 6 7",
    )
    .unwrap();
    let e = DepthGrid::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("line 7") && e.contains("expected 4 values, got 3"),
        "{e}"
    );
    std::fs::write(
        &path,
        "ncols 4\nnrows 3\nxllcorner -20\nyllcorner -15\ncellsize 10\n5 5 6 6\n5 6 7 7\n",
    )
    .unwrap();
    let e = DepthGrid::load(&path).unwrap_err().to_string();
    assert!(e.contains("ends after 2 of 3 data rows"), "{e}");
    fails_with(
        &[
            "model",
            "--duration",
            "1",
            "--seabed",
            path.to_str().unwrap(),
        ],
        "ends after 2 of 3 data rows",
    );
    let _ = std::fs::remove_file(path);
}

fn rows(scenario: Scenario, duration_s: f64) -> Vec<Vec<f64>> {
    let run = Run {
        scenario,
        pwm: 115.0,
        roll0_deg: 0.0,
        pitch0_deg: 0.0,
        duration_s,
        dt: 0.01,
        seed: 1,
        sea_state: SeaState::CALM,
        hull: Hull::aauship(),
        seabed: None,
    };
    let mut out = Vec::new();
    run.write_csv(&mut out).unwrap();
    String::from_utf8(out)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').take(11).map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn turn_and_zigzag_manoeuvre_as_described() {
    // Turn: port propeller only, a steady turn to starboard (r > 0).
    let turn = rows(Scenario::Turn, 60.0);
    let late = &turn[5000..];
    assert!(late.iter().all(|r| r[10] > 0.05), "r {}", late[0][10]);
    let r_spread = late.iter().map(|r| r[10]).fold(f64::MIN, f64::max)
        - late.iter().map(|r| r[10]).fold(f64::MAX, f64::min);
    assert!(r_spread < 1e-3, "not steady: {r_spread}");
    // Zigzag: after the straight run the heading swings past +-20 deg both ways.
    let zz = rows(Scenario::Zigzag, 120.0);
    let psi: Vec<f64> = zz.iter().map(|r| r[5].to_degrees()).collect();
    // Straight: only the products of inertia couple a little yaw in (< 0.01 deg).
    assert!(psi[..1000].iter().all(|p| p.abs() < 0.01));
    let (max, min) = psi
        .iter()
        .fold((f64::MIN, f64::MAX), |(a, b), &p| (a.max(p), b.min(p)));
    assert!(
        max > 20.0 && min < -20.0 && max < 60.0 && min > -60.0,
        "{min} {max}"
    );
    let crossings = psi.windows(2).filter(|w| w[0] < 0.0 && w[1] >= 0.0).count();
    assert!(crossings >= 2, "{crossings}");
}
