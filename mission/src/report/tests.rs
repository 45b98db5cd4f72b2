//! The report end to end in-process: files, determinism, the atomic
//! directory, the truth section, and the log readers.

use std::fs;
use std::path::{Path, PathBuf};

use fleet_link::dialect::{self, MavMessage};
use fleet_link::tlog::TlogWriter;
use fleet_link::{Addr, RawFrame};

use super::logs::{dedup, load_logs, LogError};
use super::*;
use crate::geo::Geo;
use crate::survey::area::{to_geo, GeoPolygon};

/// The analytic seabed of these tests, at a local point.
fn bed(x: f64, y: f64) -> f64 {
    8.0 + 0.1 * x - 0.05 * y + 0.15 * (std::f64::consts::TAU * y / 25.0).sin()
}

const ORIGIN: Geo = Geo::new(57.05, 9.95, 0.0);

fn frame() -> LocalFrame {
    LocalFrame::new(ORIGIN)
}

/// A square area of `half` m around the origin.
fn area(half: f64) -> GeoArea {
    let f = frame();
    GeoArea {
        polygons: vec![GeoPolygon {
            exterior: [[-half, -half], [half, -half], [half, half], [-half, half]]
                .iter()
                .map(|p| to_geo(&f, *p))
                .collect(),
            holes: vec![],
        }],
    }
}

/// Soundings of `boats` boats on north-south lines 8 m apart over
/// [-w, w]^2, the lines dealt out in turn, a ping every 0.5 m, flat
/// attitude, range = depth - draft.
fn soundings(w: f64, boats: u8, draft: f64) -> Vec<Sounding> {
    let f = frame();
    let mut out = Vec::new();
    let n = (2.0 * w / 8.0).round() as usize;
    let mut time = vec![0u32; usize::from(boats)];
    for line in 0..=n {
        let b = (line % usize::from(boats)) as u8;
        let x = -w + line as f64 * 8.0;
        let mut y = -w;
        while y <= w {
            let g = to_geo(&f, [x, y]);
            let (lat_e7, lon_e7) = g.to_e7();
            let t = &mut time[usize::from(b)];
            *t += 200;
            out.push(Sounding {
                system_id: b + 1,
                time_boot_ms: *t,
                lat_e7,
                lon_e7,
                range_m: (bed(x, y) - draft) as f32,
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: 0.0,
                healthy: true,
            });
            y += 0.5;
        }
    }
    out
}

fn input(s: Vec<Sounding>, area: Option<GeoArea>) -> ReportInput {
    ReportInput {
        soundings: s,
        area,
        swath_m: 8.0,
        draft_m: 0.1,
        boats: vec![],
        fleet: FleetFigures::default(),
        truth: None,
        source: "tests".to_string(),
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(d)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_report_has_its_files_and_the_same_inputs_write_the_same_bytes() {
    let d = tmp();
    let mut inp = input(soundings(40.0, 2, 0.1), Some(area(36.0)));
    let f = frame();
    inp.truth = Some(Box::new(move |g: Geo| {
        let p = crate::survey::area::to_local(&f, g);
        bed(p[0], p[1])
    }));
    let a = d.path().join("a");
    let s = write_report(&inp, &a).unwrap();
    assert_eq!(
        names(&a),
        vec![
            "coverage.svg",
            "depth.asc",
            "depth.svg",
            "depth.xyz.csv",
            "error-histogram.svg",
            "error.svg",
            "index.html",
            "metrics.json",
            "soundings.csv"
        ]
    );
    assert_eq!(s.boats, 2);
    assert!(
        (s.coverage_percent - 100.0).abs() < 1e-9,
        "{}",
        s.coverage_percent
    );
    let rms = s.depth_rms_error_m.unwrap();
    assert!(rms < 0.05, "{rms}");
    assert!((s.origin_lat - 57.05).abs() < 1e-7 && (s.origin_lon - 9.95).abs() < 1e-7);
    assert_eq!(s.cell_m, 2.0);
    let b = d.path().join("b");
    write_report(&inp, &b).unwrap();
    for n in names(&a) {
        assert_eq!(
            fs::read(a.join(&n)).unwrap(),
            fs::read(b.join(&n)).unwrap(),
            "{n} differs"
        );
    }
    let asc = fs::read_to_string(a.join("depth.asc")).unwrap();
    let head: Vec<&str> = asc.lines().take(6).collect();
    assert_eq!(head[0], format!("ncols {}", s.grid_cols));
    assert_eq!(head[5], "NODATA_value -9999");
    assert_eq!(asc.lines().count(), 6 + s.grid_rows);
    // The first row is the northernmost: the padding row, outside the area.
    assert!(asc.lines().nth(6).unwrap().split(' ').all(|v| v == "-9999"));
    let xyz = fs::read_to_string(a.join("depth.xyz.csv")).unwrap();
    assert_eq!(xyz.lines().next(), Some("lat,lon,depth_m"));
    assert_eq!(xyz.lines().count(), 1 + s.sounded_cells);
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(a.join("metrics.json")).unwrap()).unwrap();
    for k in [
        "boats",
        "sim_time_s",
        "wall_time_s",
        "coverage_percent",
        "depth_rms_error_m",
        "depth_max_error_m",
        "depth_p95_error_m",
        "formation_rms_m",
        "min_separation_m",
        "cross_track_rms_m",
        "soundings",
        "soundings_healthy",
        "cell_m",
        "swath_m",
        "draft_m",
        "origin_lat",
        "origin_lon",
        "gap_cells",
        "gap_area_m2",
        "outside_max_m",
        "outside_share",
        "fence_breaches",
        "per_boat",
    ] {
        assert!(m.get(k).is_some(), "metrics.json lacks {k}");
    }
    assert!(m["sim_time_s"].is_null() && m["formation_rms_m"].is_null());
    assert_eq!(m["per_boat"].as_array().unwrap().len(), 2);
    for svg in ["depth.svg", "coverage.svg", "error.svg"] {
        let len = fs::metadata(a.join(svg)).unwrap().len();
        assert!(len < 2_000_000, "{svg}: {len} bytes");
    }
}

#[test]
fn the_figures_of_the_fence_and_the_area_are_in_metrics_and_on_the_page() {
    let d = tmp();
    let mut inp = input(soundings(20.0, 2, 0.1), Some(area(20.0)));
    let boat = |id, max, share, breaches| BoatFigures {
        system_id: id,
        outside_max_m: Some(max),
        outside_share: Some(share),
        fence_breaches: Some(breaches),
        ..BoatFigures::default()
    };
    inp.boats = vec![boat(1, 0.0, 0.0, 0), boat(2, 3.25, 0.0125, 2)];
    inp.fleet.outside_max_m = Some(3.25);
    inp.fleet.outside_share = Some(0.007);
    inp.fleet.fence_breaches = Some(2);
    let out = d.path().join("r");
    let s = write_report(&inp, &out).unwrap();
    assert_eq!(s.outside_max_m, Some(3.25));
    assert_eq!(s.fence_breaches, Some(2));
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["outside_max_m"], 3.25);
    assert_eq!(m["outside_share"], 0.007);
    assert_eq!(m["fence_breaches"], 2);
    let b2 = &m["per_boat"][1];
    assert_eq!(
        (
            b2["outside_max_m"].as_f64(),
            b2["outside_share"].as_f64(),
            b2["fence_breaches"].as_u64()
        ),
        (Some(3.25), Some(0.0125), Some(2))
    );
    assert_eq!(m["per_boat"][0]["outside_max_m"], 0.0);
    let page = fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("<tr><th>farthest outside the area (truth)</th><td>3.25 m</td></tr>"));
    assert!(page.contains("<tr><th>time outside the area (truth)</th><td>0.70 %</td></tr>"));
    assert!(page.contains("<tr><th>fence breaches</th><td>2</td></tr>"));
    assert!(page.contains("<th>farthest outside</th><th>time outside</th><th>fence breaches</th>"));
    assert!(page.contains(
        "<td class=\"n\">3.25 m</td><td class=\"n\">1.25 %</td><td class=\"n\">2</td></tr>"
    ));
    // Not known (a report from logs): null, and a dash on the page.
    let plain = d.path().join("p");
    write_report(&input(soundings(20.0, 1, 0.1), None), &plain).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(plain.join("metrics.json")).unwrap()).unwrap();
    assert!(m["outside_max_m"].is_null() && m["outside_share"].is_null());
    assert!(m["fence_breaches"].is_null());
    let page = fs::read_to_string(plain.join("index.html")).unwrap();
    assert!(page.contains("<tr><th>fence breaches</th><td>—</td></tr>"));
}

#[test]
fn a_report_replaces_a_report_and_refuses_anything_else() {
    let d = tmp();
    let out = d.path().join("r");
    write_report(&input(soundings(20.0, 1, 0.1), None), &out).unwrap();
    let first = fs::read(out.join("depth.asc")).unwrap();
    write_report(&input(soundings(28.0, 1, 0.1), None), &out).unwrap();
    assert_ne!(fs::read(out.join("depth.asc")).unwrap(), first);
    assert_eq!(names(d.path()), vec!["r"]);
    let other = d.path().join("notes");
    fs::create_dir(&other).unwrap();
    fs::write(other.join("todo.txt"), "keep me").unwrap();
    let e = write_report(&input(soundings(20.0, 1, 0.1), None), &other).unwrap_err();
    assert!(e.to_string().contains("not replaced"), "{e}");
    assert_eq!(names(&other), vec!["todo.txt"]);
    // Bad input: nothing written at all.
    let none = d.path().join("none");
    let mut bad = input(soundings(20.0, 1, 0.1), None);
    bad.swath_m = 0.0;
    assert!(matches!(
        write_report(&bad, &none),
        Err(ReportError::Swath(_))
    ));
    let e = write_report(&input(vec![], None), &none).unwrap_err();
    assert!(matches!(e, ReportError::NoSoundings));
    assert_eq!(names(d.path()), vec!["notes", "r"]);
}

#[test]
fn without_an_area_the_grid_is_of_the_soundings_and_says_so() {
    let d = tmp();
    let out = d.path().join("r");
    let s = write_report(&input(soundings(20.0, 1, 0.1), None), &out).unwrap();
    assert_eq!(s.coverage_of, "sounded extent");
    // The origin: the soundings' mean to 1e-4 degree.
    assert!((s.origin_lat - 57.05).abs() < 1e-9 && (s.origin_lon - 9.95).abs() < 1e-9);
    let html = fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("No area was given"));
}

fn frame_of(sys: u8, comp: u8, msg: MavMessage) -> RawFrame {
    RawFrame::encode(Addr::new(sys, comp), 0, &msg)
}

fn water_depth(s: &Sounding) -> MavMessage {
    MavMessage::WATER_DEPTH(dialect::WATER_DEPTH_DATA {
        time_boot_ms: s.time_boot_ms,
        lat: s.lat_e7,
        lng: s.lon_e7,
        distance: s.range_m,
        roll: s.roll_rad,
        pitch: s.pitch_rad,
        yaw: s.yaw_rad,
        healthy: u8::from(s.healthy),
        ..dialect::WATER_DEPTH_DATA::DEFAULT
    })
}

/// A tlog of two boats' soundings, positions, AUTO heartbeats, cross-track,
/// formation and battery messages.
fn write_tlog(path: &Path, s: &[Sounding]) {
    let mut w = TlogWriter::create(path, u64::MAX).unwrap();
    let mut t = 1_700_000_000_000_000u64;
    for x in s {
        t += 100_000;
        let sys = x.system_id;
        let hb = MavMessage::HEARTBEAT(dialect::HEARTBEAT_DATA {
            custom_mode: 10,
            ..dialect::HEARTBEAT_DATA::DEFAULT
        });
        w.write(t, &frame_of(sys, 1, hb)).unwrap();
        w.write(t, &frame_of(sys, 1, water_depth(x))).unwrap();
        let gp = MavMessage::GLOBAL_POSITION_INT(dialect::GLOBAL_POSITION_INT_DATA {
            time_boot_ms: x.time_boot_ms,
            lat: x.lat_e7,
            lon: x.lon_e7,
            ..dialect::GLOBAL_POSITION_INT_DATA::DEFAULT
        });
        w.write(t, &frame_of(sys, 1, gp)).unwrap();
        let nav = MavMessage::NAV_CONTROLLER_OUTPUT(dialect::NAV_CONTROLLER_OUTPUT_DATA {
            xtrack_error: if x.time_boot_ms % 400 == 0 { 0.3 } else { -0.4 },
            ..dialect::NAV_CONTROLLER_OUTPUT_DATA::DEFAULT
        });
        w.write(t, &frame_of(sys, 1, nav)).unwrap();
        let fs = MavMessage::FLEET_FORMATION_STATUS(dialect::FLEET_FORMATION_STATUS_DATA {
            time_boot_ms: x.time_boot_ms,
            error_x: 0.6,
            error_y: 0.8,
            ..dialect::FLEET_FORMATION_STATUS_DATA::DEFAULT
        });
        w.write(t, &frame_of(sys, 1, fs)).unwrap();
        let bat = MavMessage::BATTERY_STATUS(dialect::BATTERY_STATUS_DATA {
            energy_consumed: (x.time_boot_ms / 10) as i32,
            current_consumed: -1,
            ..dialect::BATTERY_STATUS_DATA::DEFAULT
        });
        w.write(t, &frame_of(sys, 1, bat)).unwrap();
        // Boat 2 has a fence and breaches it three times; boat 1 has none
        // enabled (no FENCE_STATUS, as ArduPilot).
        if sys == 2 {
            let fence = MavMessage::FENCE_STATUS(dialect::FENCE_STATUS_DATA {
                breach_count: (x.time_boot_ms / 2000).min(3) as u16,
                ..dialect::FENCE_STATUS_DATA::DEFAULT
            });
            w.write(t, &frame_of(sys, 1, fence)).unwrap();
        }
        // A ground station's heartbeat is no boat's.
        let gcs = MavMessage::HEARTBEAT(dialect::HEARTBEAT_DATA::DEFAULT);
        w.write(t, &frame_of(255, 190, gcs)).unwrap();
    }
    w.flush().unwrap();
}

fn csv(path: &Path, s: &[Sounding]) {
    let mut w = crate::sounding::SoundingWriter::create(path).unwrap();
    for x in s {
        w.write(x).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn a_tlog_gives_the_soundings_of_its_csv_and_the_boats_figures() {
    let d = tmp();
    let s = soundings(20.0, 2, 0.1);
    let tlog = d.path().join("fleet.tlog");
    write_tlog(&tlog, &s);
    let c = d.path().join("fleet.csv");
    csv(&c, &s);
    let (from_tlog, boats, fleet, warnings) = load_logs(std::slice::from_ref(&tlog)).unwrap();
    let (from_csv, _, _, _) = load_logs(std::slice::from_ref(&c)).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(from_tlog, from_csv);
    assert_eq!(from_tlog, dedup(s.clone()).0);
    // Both given: each sounding once.
    let (both, _, _, w) = load_logs(&[c.clone(), tlog.clone()]).unwrap();
    assert_eq!(both, from_csv);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(boats.len(), 2);
    assert_eq!(
        boats.iter().map(|b| b.system_id).collect::<Vec<_>>(),
        vec![1, 2]
    );
    let b = &boats[0];
    assert_eq!(b.track.len(), s.iter().filter(|x| x.system_id == 1).count());
    // Three lines of 40 m, all sailed north, and two moves back south to
    // the next but one line, 16 m east.
    let want = 3.0 * 40.0 + 2.0 * 16.0f64.hypot(40.0);
    assert!(
        (b.distance_m - want).abs() < 0.05,
        "{} vs {want}",
        b.distance_m
    );
    assert!((b.formation_rms_m.unwrap() - 1.0).abs() < 1e-6);
    assert!((b.formation_p95_m.unwrap() - 1.0).abs() < 1e-6);
    let xt = b.cross_track_rms_m.unwrap();
    assert!(xt > 0.3 && xt < 0.4, "{xt}");
    assert!((b.cross_track_max_m.unwrap() - 0.4).abs() < 1e-6);
    let last_ms = s
        .iter()
        .filter(|x| x.system_id == 1)
        .map(|x| x.time_boot_ms)
        .max()
        .unwrap();
    assert!((b.energy_wh.unwrap() - f64::from(last_ms / 10) / 36.0).abs() < 1e-9);
    // The fence: boat 2's highest breach count; boat 1 told none. How far
    // outside is not measured on the boats' own positions.
    assert_eq!(b.fence_breaches, None);
    assert_eq!(boats[1].fence_breaches, Some(3));
    assert_eq!(fleet.fence_breaches, Some(3));
    assert!(boats
        .iter()
        .all(|b| b.outside_max_m.is_none() && b.outside_share.is_none()));
    // Boats 8 m apart at the same time_boot_ms on neighbouring lines.
    let sep = fleet.min_separation_m.unwrap();
    assert!(sep > 7.9 && sep < 40.0, "{sep}");
    assert!(fleet.wall_time_s.unwrap() > 0.0 && fleet.sim_time_s.unwrap() > 0.0);
    // The same grid from either.
    let out_t = d.path().join("rt");
    let out_c = d.path().join("rc");
    write_report(&input(from_tlog, None), &out_t).unwrap();
    write_report(&input(from_csv, None), &out_c).unwrap();
    assert_eq!(
        fs::read(out_t.join("depth.asc")).unwrap(),
        fs::read(out_c.join("depth.asc")).unwrap()
    );
}

#[test]
fn a_cut_tlog_is_read_up_to_the_cut_with_a_warning() {
    let d = tmp();
    let s = soundings(12.0, 1, 0.1);
    let tlog = d.path().join("cut.tlog");
    write_tlog(&tlog, &s);
    let bytes = fs::read(&tlog).unwrap();
    fs::write(&tlog, &bytes[..bytes.len() - 20]).unwrap();
    let (got, _, _, warnings) = load_logs(&[tlog]).unwrap();
    assert!(!got.is_empty() && got.len() <= s.len());
    assert!(
        warnings.iter().any(|w| w.contains("cut short")),
        "{warnings:?}"
    );
}

#[test]
fn bad_logs_are_errors_that_name_the_file() {
    let d = tmp();
    let p = |n: &str| -> PathBuf { d.path().join(n) };
    let e = load_logs(&[p("missing.csv")]).unwrap_err();
    assert!(matches!(e, LogError::Missing(_)) && e.to_string().contains("missing.csv"));
    fs::write(p("x.txt"), "hello").unwrap();
    let e = load_logs(&[p("x.txt")]).unwrap_err();
    assert!(
        matches!(e, LogError::Extension(_)) && e.to_string().contains("x.txt"),
        "{e}"
    );
    fs::write(p("empty.tlog"), "").unwrap();
    let e = load_logs(&[p("empty.tlog")]).unwrap_err();
    assert!(matches!(e, LogError::Empty(_)) && e.to_string().contains("empty.tlog"));
    fs::write(p("empty.csv"), "").unwrap();
    assert!(load_logs(&[p("empty.csv")])
        .unwrap_err()
        .to_string()
        .contains("empty.csv"));
    fs::write(p("junk.tlog"), [0xAAu8; 64]).unwrap();
    let e = load_logs(&[p("junk.tlog")]).unwrap_err();
    assert!(matches!(e, LogError::NotTlog(_)), "{e}");
    fs::write(p("header.csv"), format!("{}\n", crate::sounding::HEADER)).unwrap();
    let e = load_logs(&[p("header.csv")]).unwrap_err();
    assert!(e.to_string().contains("no soundings in LOGS"), "{e}");
}

#[test]
fn duplicates_are_kept_once_and_conflicts_counted() {
    let s = soundings(8.0, 1, 0.1);
    let mut twice = s.clone();
    twice.extend(s.iter().rev().copied());
    let mut changed = s[3];
    changed.range_m += 1.0;
    twice.push(changed);
    let (once, conflicts) = dedup(twice);
    assert_eq!(once, dedup(s).0);
    assert_eq!(conflicts, 1);
}

/// 100 000 soundings, about 60 000 cells: the time a report takes.
/// `cargo test --release -p mission --lib report -- --ignored --nocapture`
#[test]
#[ignore = "a timing, run in release"]
fn a_hundred_thousand_soundings() {
    let d = tmp();
    // Lines 8 m apart over 480 m x 500 m, a ping every 2.4 m: 61 lines,
    // about 100 000 soundings; 2 m cells over 484 x 504 m: 61 000 cells.
    let f = frame();
    let mut s = Vec::new();
    for line in 0..61 {
        let x = -240.0 + 8.0 * f64::from(line);
        for k in 0..1640 {
            let y = -250.0 + 0.305 * f64::from(k);
            let (lat_e7, lon_e7) = to_geo(&f, [x, y]).to_e7();
            s.push(Sounding {
                system_id: 1 + (line % 4) as u8,
                time_boot_ms: (line * 2000 + k) as u32 * 200,
                lat_e7,
                lon_e7,
                range_m: bed(x, y) as f32,
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: 0.0,
                healthy: true,
            });
        }
    }
    let n = s.len();
    let inp = input(s, Some(area(240.0)));
    let t = std::time::Instant::now();
    let c = compute(&inp).unwrap();
    let computed = t.elapsed();
    let out = d.path().join("big");
    let summary = write_report(&inp, &out).unwrap();
    let total = t.elapsed() - computed;
    let bytes: u64 = names(&out)
        .iter()
        .map(|f| fs::metadata(out.join(f)).unwrap().len())
        .sum();
    eprintln!(
        "{n} soundings, {} cells: grid and figures {:.3} s, whole report {:.3} s, {} bytes",
        c.grid.lattice.len(),
        computed.as_secs_f64(),
        total.as_secs_f64(),
        bytes
    );
    assert!(summary.coverage_percent > 99.0);
    for svg in ["depth.svg", "coverage.svg"] {
        let len = fs::metadata(out.join(svg)).unwrap().len();
        assert!(len < 2_000_000, "{svg}: {len} bytes");
    }
}
