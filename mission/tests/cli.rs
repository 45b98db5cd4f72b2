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
    // Every boat sails a translated copy of the leader's path: the
    // leader turns on the boat's own radius.
    assert!(stdout.contains("leader turn radius 5.0 m"), "{stdout}");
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

/// A GeoJSON polygon from rings of (lon, lat) offsets in 1e-4 degrees
/// from 9.92 E, 57.05 N (about 6 m east, 11 m north each).
fn polygon_file(d: &Path, name: &str, rings: &[&[(f64, f64)]]) -> PathBuf {
    let ring = |r: &[(f64, f64)]| {
        let pts: Vec<String> = r
            .iter()
            .map(|(x, y)| format!("[{:.7},{:.7}]", 9.92 + x * 1e-4, 57.05 + y * 1e-4))
            .collect();
        format!("[{}]", pts.join(","))
    };
    let rings: Vec<String> = rings.iter().map(|r| ring(r)).collect();
    let p = d.join(name);
    std::fs::write(
        &p,
        format!(
            r#"{{"type":"Polygon","coordinates":[{}]}}"#,
            rings.join(",")
        ),
    )
    .unwrap();
    p
}

#[test]
fn bad_areas_get_an_error_naming_ring_vertex_and_place() {
    let d = scratch("bad-areas");
    let out = d.join("x.plan");
    let run = |area: &Path| {
        mission(&[
            "survey",
            "--area",
            s(area),
            "--spacing",
            "8",
            "--out",
            s(&out),
        ])
    };
    let shore: &[(f64, f64)] = &[(0.0, 0.0), (40.0, 0.0), (40.0, 20.0), (0.0, 20.0)];
    // A spike: out along the south shore and straight back at vertex 2.
    let spike = polygon_file(
        &d,
        "spike.geojson",
        &[&[
            (0.0, 0.0),
            (30.0, 0.0),
            (40.0, 0.0),
            (30.0, 0.0),
            (30.0, 20.0),
            (0.0, 20.0),
        ]],
    );
    fails_with(&run(&spike), "polygon 0 exterior, vertex 2: a spike");
    fails_with(&run(&spike), "near lat 57.0500000, lon 9.9240000");
    // A vertex repeated further along the ring: the ring touches itself.
    let eight = polygon_file(
        &d,
        "eight.geojson",
        &[&[
            (0.0, 0.0),
            (20.0, 0.0),
            (20.0, 10.0),
            (40.0, 10.0),
            (40.0, 20.0),
            (20.0, 10.0),
            (0.0, 10.0),
        ]],
    );
    fails_with(
        &run(&eight),
        "polygon 0 exterior, vertex 5 repeats vertex 2",
    );
    // A vertex on another edge: self-touching.
    let touch = polygon_file(
        &d,
        "touch.geojson",
        &[&[
            (0.0, 0.0),
            (40.0, 0.0),
            (40.0, 20.0),
            (20.0, 0.0),
            (0.0, 20.0),
        ]],
    );
    fails_with(
        &run(&touch),
        "polygon 0 exterior crosses itself or touches itself: the edge from vertex 0 meets the edge from vertex 2",
    );
    // A hole touching the shore, and one crossing it.
    let hole_touch = polygon_file(
        &d,
        "hole-touch.geojson",
        &[shore, &[(30.0, 8.0), (40.0, 10.0), (30.0, 12.0)]],
    );
    fails_with(
        &run(&hole_touch),
        "polygon 0 exterior touches or crosses polygon 0 hole 0: the edge from vertex 1 meets the edge from vertex 0",
    );
    let hole_cross = polygon_file(
        &d,
        "hole-cross.geojson",
        &[
            shore,
            &[(30.0, 8.0), (45.0, 8.0), (45.0, 12.0), (30.0, 12.0)],
        ],
    );
    fails_with(
        &run(&hole_cross),
        "polygon 0 exterior touches or crosses polygon 0 hole 0",
    );
    let hole_out = polygon_file(
        &d,
        "hole-out.geojson",
        &[shore, &[(50.0, 8.0), (55.0, 8.0), (55.0, 12.0)]],
    );
    fails_with(
        &run(&hole_out),
        "polygon 0 hole 0 is not inside its exterior",
    );
    // Repeats and a missing closing vertex, clockwise: accepted.
    let fine = polygon_file(
        &d,
        "fine.geojson",
        &[&[
            (0.0, 0.0),
            (0.0, 20.0),
            (0.0, 20.0),
            (40.0, 20.0),
            (40.0, 0.0),
        ]],
    );
    ok(&run(&fine));
    assert!(out.exists());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_saved_plan_is_written_whole_and_leaves_no_temporary_file() {
    let d = scratch("atomic");
    let out = d.join("h.plan");
    std::fs::write(&out, "the old plan").unwrap();
    // A refused plan leaves the old file as it was.
    fails_with(
        &mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "0",
            "--out",
            s(&out),
        ]),
        "spacing",
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "the old plan");
    ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "8",
        "--out",
        s(&out),
    ]));
    assert!(format::read_any(&out).is_ok());
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["h.plan".to_string()]);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn inside_turns_are_the_default_with_perimeter_passes_and_a_qgc_comparison() {
    let d = scratch("default");
    let out = d.join("p.plan");
    let stdout = ok(&mission(&[
        "survey",
        "--area",
        &data("pillars.geojson"),
        "--spacing",
        "8",
        "--turn-radius",
        "3",
        "--ships",
        "4",
        "--compare-qgc",
        "--out",
        s(&out),
    ]));
    // The translated formation turns on the boat's 3 m: its turn needs a
    // single level, and the search tries up to two more.
    let levels: usize = stdout
        .split(" perimeter levels")
        .next()
        .and_then(|h| h.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no perimeter levels in {stdout}"));
    assert!((1..=3).contains(&levels), "{stdout}");
    // The formation's plan and, since the boats also sail on their own,
    // each boat's whole plan.
    for i in 1..=4 {
        assert!(format::read_any(d.join(format!("p-boat{i}.plan"))).is_ok());
    }
    let line = |name: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no {name} row in {stdout}"))
            .to_string()
    };
    let coverage = |l: &str| -> f64 {
        let rest = &l[l.find("coverage").unwrap() + 8..];
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    let ours = line("this plan");
    assert!(coverage(&ours) >= 99.5, "{ours}");
    assert!(ours.contains("over land or holes     0 m"), "{ours}");
    let qgc = line("QGC Survey pattern");
    assert!(
        coverage(&qgc) > 0.0 && !qgc.contains("over land or holes     0 m"),
        "{qgc}"
    );
    let no_perimeter = ok(&mission(&[
        "survey",
        "--area",
        &data("pillars.geojson"),
        "--spacing",
        "8",
        "--no-perimeter",
        "--out",
        s(&out),
    ]));
    assert!(
        no_perimeter.contains("0 perimeter levels"),
        "{no_perimeter}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn strategy_is_chosen_from_estimates_printed_as_a_table() {
    let d = scratch("strategy");
    let out = d.join("h.plan");
    let stdout = ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "20",
        "--ships",
        "3",
        "--out",
        s(&out),
    ]));
    // The choice, then one row per strategy estimated.
    let chosen = stdout
        .lines()
        .find(|l| l.starts_with("strategy ") && l.contains("chosen of 4 estimated"))
        .unwrap_or_else(|| panic!("no choice in {stdout}"))
        .to_string();
    let rows: Vec<(String, f64)> = stdout
        .lines()
        .filter(|l| {
            ["formation ", "split ", "mix:"]
                .iter()
                .any(|p| l.starts_with(p))
                && !l.contains("bearing ")
        })
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f[0].to_string(), f[3].parse().unwrap())
        })
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(names, ["formation", "split", "mix:1", "mix:2"], "{stdout}");
    // Nothing is left out here, so the fastest is chosen.
    let fastest = rows.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert!(
        chosen.starts_with(&format!("strategy {} chosen", fastest.0)),
        "{chosen} vs {fastest:?}"
    );
    // --split is --strategy split: one plan per boat.
    let split = ok(&mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "20",
        "--ships",
        "2",
        "--split",
        "--out",
        s(&out),
    ]));
    assert!(
        split.contains("strategy split chosen of 1 estimated"),
        "{split}"
    );
    for i in 1..=2 {
        assert!(format::read_any(d.join(format!("h-boat{i}.plan"))).is_ok());
    }
    for (bad, want) in [
        ("swarm", "expected auto, formation, split, mix or mix:K"),
        ("mix:0", "whole number of at least 1"),
        ("mix:3", "a mix keeps 1 to 2 of the 3 boats in formation"),
    ] {
        let o = mission(&[
            "survey",
            "--area",
            &data("harbour.geojson"),
            "--spacing",
            "20",
            "--ships",
            "3",
            "--strategy",
            bad,
            "--out",
            s(&out),
        ]);
        assert!(!o.status.success(), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{bad}: {err}");
    }
    let o = mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "20",
        "--ships",
        "3",
        "--split",
        "--strategy",
        "mix",
        "--out",
        s(&out),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--split is --strategy split"));
    let o = mission(&[
        "survey",
        "--area",
        &data("harbour.geojson"),
        "--spacing",
        "20",
        "--speed",
        "0",
        "--out",
        s(&out),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--speed must be a positive number"));
    std::fs::remove_dir_all(&d).unwrap();
}
