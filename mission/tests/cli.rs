//! The `mission` binary's survey, convert and info subcommands, end to end.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mission::format;

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mission-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn mission(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mission"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Fails with a non-zero exit and an error line containing `needle`.
fn fails_with(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "expected failure, got success: {err}"
    );
    assert!(err.contains(needle), "stderr {err:?} lacks {needle:?}");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn survey_writes_a_plan_qgc_opens_and_a_picture() {
    let d = scratch("plan");
    let (out, pic) = (d.join("h.plan"), d.join("h.svg"));
    let stdout = ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "8",
        "--out",
        s(&out),
        "--picture",
        s(&pic),
    ]));
    assert!(
        stdout.contains("coverage 100.00 %") || stdout.contains("coverage 99."),
        "{stdout}"
    );
    let p = format::read_any(&out).unwrap();
    assert!(p.mission.len() > 20);
    assert_eq!(
        p.mission.items[1].command,
        mission::item::cmd::DO_CHANGE_SPEED
    );
    // The area is the geofence: one inclusion polygon of the harbour's 6 vertices.
    assert_eq!(p.fence.len(), 6);
    let svg = std::fs::read_to_string(&pic).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polyline") && svg.contains("start"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn survey_from_echosounder_footprint() {
    let d = scratch("footprint");
    let out = d.join("h.waypoints");
    // 5 m deep, 90 degree beam, 20 % overlap: 8 m spacing.
    let stdout = ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--depth",
        "5",
        "--beam",
        "90",
        "--overlap",
        "20",
        "--angle",
        "90",
        "--out",
        s(&out),
    ]));
    assert!(
        stdout.contains("spacing 8.00 m") && stdout.contains("bearing 90 deg"),
        "{stdout}"
    );
    assert!(std::fs::read_to_string(&out)
        .unwrap()
        .starts_with("QGC WPL 110"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn formation_and_split_write_one_file_per_boat() {
    let d = scratch("boats");
    let out = d.join("f.plan");
    let stdout = ok(&mission(&[
        "survey",
        "--area",
        &data("concave.geojson"),
        "--spacing",
        "8",
        "--ships",
        "4",
        "--boat-plans",
        "--out",
        s(&out),
    ]));
    assert!(stdout.contains("leader turn radius 18.0 m"), "{stdout}");
    for i in 1..=4 {
        assert!(format::read_any(d.join(format!("f-boat{i}.plan"))).is_ok());
    }
    let out = d.join("s.geojson");
    ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "10",
        "--ships",
        "2",
        "--split",
        "--out",
        s(&out),
    ]));
    for i in 1..=2 {
        let text = std::fs::read_to_string(d.join(format!("s-boat{i}.geojson"))).unwrap();
        assert!(text.contains("\"role\": \"line\""));
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn convert_and_info() {
    let d = scratch("convert");
    let (w, p2) = (d.join("q.waypoints"), d.join("q.plan"));
    let stdout = ok(&mission(&["convert", &data("survey_qgc.plan"), s(&w)]));
    assert!(stdout.contains("7 mission items"), "{stdout}");
    ok(&mission(&["convert", s(&w), s(&p2)]));
    let a = format::read_any(data("survey_qgc.plan")).unwrap();
    let b = format::read_any(&p2).unwrap();
    assert!(a.mission.same_bits(&b.mission));
    let info = ok(&mission(&[
        "info",
        &data("survey_qgc.plan"),
        "--speed",
        "1",
        "--swath",
        "25",
    ]));
    // Waypoints: the four survey points (home, speed and RTL have no position).
    assert!(info.contains("waypoints       4"), "{info}");
    // 3 legs: 230 m + 22 m + 230 m.
    assert!(info.contains("length          48"), "{info}");
    assert!(info.contains("coverage"), "{info}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_input_fails_with_a_clear_error() {
    let d = scratch("bad");
    let out = d.join("x.plan");
    let o = s(&out);
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "0",
            "--out",
            o,
        ]),
        "spacing must be a positive",
    );
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "-2",
            "--out",
            o,
        ]),
        "spacing",
    );
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "8",
            "--out",
            s(&d.join("x.docx")),
        ]),
        "unknown file format",
    );
    let bow = d.join("bow.geojson");
    std::fs::write(&bow, r#"{"type":"Polygon","coordinates":[[[9.90,57.00],[9.91,57.01],[9.91,57.00],[9.90,57.01],[9.90,57.00]]]}"#).unwrap();
    fails_with(
        &mission(&["survey", "--area", s(&bow), "--spacing", "8", "--out", o]),
        "crosses itself",
    );
    let empty = d.join("empty.geojson");
    std::fs::write(&empty, r#"{"type":"FeatureCollection","features":[]}"#).unwrap();
    fails_with(
        &mission(&["survey", "--area", s(&empty), "--spacing", "8", "--out", o]),
        "no polygon",
    );
    let tiny = d.join("tiny.geojson");
    std::fs::write(
        &tiny,
        r#"{"type":"Polygon","coordinates":[[[9.90,57.00],[9.91,57.01],[9.90,57.00]]]}"#,
    )
    .unwrap();
    fails_with(
        &mission(&["survey", "--area", s(&tiny), "--spacing", "8", "--out", o]),
        "at least 3",
    );
    let lat = d.join("lat.geojson");
    std::fs::write(&lat, r#"{"type":"Polygon","coordinates":[[[9.90,97.00],[9.91,57.01],[9.92,57.00],[9.90,97.00]]]}"#).unwrap();
    fails_with(
        &mission(&["survey", "--area", s(&lat), "--spacing", "8", "--out", o]),
        "latitude 97",
    );
    let cut = d.join("cut.plan");
    let text = std::fs::read_to_string(data("survey_qgc.plan")).unwrap();
    std::fs::write(&cut, &text[..text.len() / 3]).unwrap();
    fails_with(&mission(&["info", s(&cut)]), "invalid JSON at line");
    fails_with(
        &mission(&["convert", s(&cut), s(&d.join("y.plan"))]),
        "invalid JSON",
    );
    fails_with(
        &mission(&["info", s(&d.join("a.xyz"))]),
        "unknown file format",
    );
    fails_with(
        &mission(&["info", s(&d.join("missing.plan"))]),
        "missing.plan",
    );
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "8",
            "--angle",
            "north",
            "--out",
            o,
        ]),
        "--angle",
    );
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--depth",
            "5",
            "--beam",
            "190",
            "--overlap",
            "10",
            "--out",
            o,
        ]),
        "beam angle",
    );
    // Nothing was written by any of the failures.
    assert!(!out.exists());
    std::fs::remove_dir_all(&d).unwrap();
}
