//! Plan file formats: round trips keep every item, real files read, bad
//! files get their error.

use mission::format::{self, plan, waypoints, FormatError, PlanFile};
use mission::geo::Geo;
use mission::item::{cmd, frame, MissionItem, MissionPlan, MissionType};

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A mission as a vehicle stores it, with NaN yaw, a command item, a local
/// frame item and odd parameter values.
fn sample_mission() -> MissionPlan {
    let home = Geo::new(57.0512345, 9.9212345, 3.25);
    let mut items = vec![
        MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, 1.7, -1.0, 0.0]),
        MissionItem::waypoint(0, Geo::new(57.0513001, 9.9213999, 0.0)),
        MissionItem::waypoint(0, Geo::new(-33.9, -179.9999999, 1.5)),
        MissionItem::command(0, cmd::DO_JUMP, [1.0, 3.0, 0.0, 0.0]),
    ];
    let mut odd = MissionItem::waypoint(0, Geo::new(89.9999999, 179.9999999, -0.1));
    odd.param1 = 0.1;
    odd.param2 = 1.0 / 3.0;
    odd.param3 = f32::NAN;
    odd.autocontinue = 0;
    items.push(odd);
    let mut local = MissionItem::waypoint(0, Geo::default());
    local.frame = frame::LOCAL_NED;
    local.x = -123_456;
    local.y = 98_765;
    items.push(local);
    PlanFile::with_home(home, items)
}

fn fence_and_rally() -> (MissionPlan, MissionPlan) {
    let area = mission::survey::area::GeoArea {
        polygons: vec![mission::survey::area::GeoPolygon {
            exterior: vec![
                Geo::new(57.05, 9.91, 0.0),
                Geo::new(57.05, 9.92, 0.0),
                Geo::new(57.06, 9.92, 0.0),
                Geo::new(57.06, 9.91, 0.0),
            ],
            holes: vec![vec![
                Geo::new(57.055, 9.915, 0.0),
                Geo::new(57.055, 9.916, 0.0),
                Geo::new(57.056, 9.916, 0.0),
            ]],
        }],
    };
    let mut fence = format::fence_from_area(&area);
    let (x, y) = Geo::new(57.052, 9.912, 0.0).to_e7();
    fence.items.push(MissionItem {
        seq: 0,
        frame: frame::GLOBAL,
        command: cmd::NAV_FENCE_CIRCLE_EXCLUSION,
        current: 0,
        autocontinue: 1,
        param1: 12.5,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: 0.0,
        mission_type: MissionType::Fence,
    });
    fence.renumber();
    let (x, y) = Geo::new(57.049, 9.909, 0.0).to_e7();
    let mut rally = MissionPlan::new(vec![MissionItem {
        seq: 0,
        frame: frame::GLOBAL_RELATIVE_ALT,
        command: cmd::NAV_RALLY_POINT,
        current: 0,
        autocontinue: 1,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: 0.0,
        mission_type: MissionType::Rally,
    }]);
    rally.renumber();
    (fence, rally)
}

#[test]
fn plan_round_trip_keeps_every_item_bit_for_bit() {
    let (fence, rally) = fence_and_rally();
    let p = PlanFile {
        mission: sample_mission(),
        fence,
        rally,
        ..PlanFile::default()
    };
    let text = plan::to_string(&p).unwrap();
    let back = plan::from_str(&text).unwrap();
    assert!(back.mission.same_bits(&p.mission), "{:#?}", back.mission);
    assert!(back.fence.same_bits(&p.fence), "{:#?}", back.fence);
    assert!(back.rally.same_bits(&p.rally), "{:#?}", back.rally);
    // NaN parameters are written as null, as QGC does.
    assert!(text.contains("null"));
    // The area comes back from the fence, hole included.
    let area = back.area.clone().unwrap();
    assert_eq!(area.polygons.len(), 1);
    assert_eq!(area.polygons[0].holes.len(), 1);
    // And a second trip is textually stable.
    assert_eq!(plan::to_string(&back).unwrap(), text);
}

#[test]
fn waypoints_round_trip_keeps_every_item_bit_for_bit() {
    let mut m = sample_mission();
    m.items[0].current = 1;
    let p = PlanFile {
        mission: m,
        ..PlanFile::default()
    };
    let text = waypoints::to_string(&p).unwrap();
    assert!(text.starts_with("QGC WPL 110\n"));
    let back = waypoints::from_str(&text).unwrap();
    assert!(back.mission.same_bits(&p.mission), "{text}");
}

#[test]
fn plan_to_waypoints_and_back_to_plan() {
    let p = PlanFile {
        mission: sample_mission(),
        ..PlanFile::default()
    };
    let w = waypoints::from_str(&waypoints::to_string(&p).unwrap()).unwrap();
    let back = plan::from_str(&plan::to_string(&w).unwrap()).unwrap();
    assert!(back.mission.same_bits(&p.mission));
}

#[test]
fn reads_a_qgc_plan_with_a_survey_item() {
    let p = format::read_any(data("survey_qgc.plan")).unwrap();
    // Home, the speed change, the four saved survey items, RTL.
    assert_eq!(p.mission.len(), 7);
    let home = p.home().unwrap();
    assert!((home.lat_deg - 57.0498).abs() < 1e-9 && (home.lon_deg - 9.9098).abs() < 1e-9);
    assert_eq!(p.mission.items[0].frame, frame::GLOBAL);
    assert_eq!(p.mission.items[1].command, cmd::DO_CHANGE_SPEED);
    assert_eq!(p.mission.items[1].param2, 1.5);
    let wp = &p.mission.items[2];
    assert_eq!(
        (wp.command, wp.frame),
        (cmd::NAV_WAYPOINT, frame::GLOBAL_RELATIVE_ALT)
    );
    assert_eq!((wp.x, wp.y), (570_501_000, 99_101_000));
    assert!(wp.param4.is_nan());
    assert_eq!(p.mission.items[6].command, cmd::NAV_RETURN_TO_LAUNCH);
    assert_eq!(
        p.mission.items.iter().map(|i| i.seq).collect::<Vec<_>>(),
        (0..7).collect::<Vec<u16>>()
    );
    // Fence: the exclusion triangle and the inclusion circle.
    assert_eq!(p.fence.len(), 4);
    assert_eq!(p.fence.items[3].command, cmd::NAV_FENCE_CIRCLE_INCLUSION);
    assert_eq!(p.fence.items[3].param1, 450.0);
    assert_eq!(p.rally.len(), 1);
    // The survey polygon is the area.
    assert_eq!(p.area.unwrap().polygons[0].exterior.len(), 4);
    assert_eq!(p.cruise_speed_m_s, Some(1.5));
}

#[test]
fn qgc_plan_survives_our_round_trip() {
    let p = format::read_any(data("survey_qgc.plan")).unwrap();
    let back = plan::from_str(&plan::to_string(&p).unwrap()).unwrap();
    assert!(back.mission.same_bits(&p.mission));
    assert!(back.fence.same_bits(&p.fence));
    assert!(back.rally.same_bits(&p.rally));
}

#[test]
fn write_any_and_read_any_by_extension() {
    let dir = std::env::temp_dir().join(format!("mission-format-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = PlanFile {
        mission: sample_mission(),
        ..PlanFile::default()
    };
    for name in ["a.plan", "a.waypoints"] {
        let path = dir.join(name);
        format::write_any(&path, &p).unwrap();
        let back = format::read_any(&path).unwrap();
        assert!(back.mission.same_bits(&p.mission), "{name}");
    }
    let err = format::write_any(dir.join("a.docx"), &p).unwrap_err();
    assert!(matches!(err, FormatError::UnknownFormat(_)), "{err}");
    assert!(!dir.join("a.docx").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_plan_files_get_their_error() {
    let cut = std::fs::read_to_string(data("survey_qgc.plan")).unwrap();
    let truncated = &cut[..cut.len() / 2];
    match plan::from_str(truncated) {
        Err(FormatError::Json { line, .. }) => assert!(line > 1),
        other => panic!("{other:?}"),
    }
    let e = plan::from_str("{\"fileType\": \"Plan\", \"mission\": {\"items\": []}}").unwrap_err();
    assert!(e.to_string().contains("plannedHomePosition"), "{e}");
    let e = plan::from_str("{\"fileType\": \"Mission\"}").unwrap_err();
    assert!(e.to_string().contains("fileType"), "{e}");
    let bad_lat = r#"{"fileType":"Plan","mission":{"plannedHomePosition":[95,9,0],"items":[]}}"#;
    let e = plan::from_str(bad_lat).unwrap_err();
    assert!(e.to_string().contains("latitude 95"), "{e}");
    let bad_item = r#"{"fileType":"Plan","mission":{"plannedHomePosition":[57,9,0],
        "items":[{"type":"SimpleItem","command":16,"frame":3,"params":[0,0,0]}]}}"#;
    let e = plan::from_str(bad_item).unwrap_err();
    assert!(
        e.to_string().contains("mission.items[0]") && e.to_string().contains("7"),
        "{e}"
    );
    let old_survey = r#"{"fileType":"Plan","mission":{"plannedHomePosition":[57,9,0],
        "items":[{"type":"ComplexItem","complexItemType":"survey","polygon":[]}]}}"#;
    let e = plan::from_str(old_survey).unwrap_err();
    assert!(
        e.to_string().contains("TransectStyleComplexItem.Items"),
        "{e}"
    );
}

#[test]
fn bad_waypoints_files_get_their_error() {
    let e = waypoints::from_str("QGC WPL 120\n").unwrap_err();
    assert!(e.to_string().contains("QGC WPL 110"), "{e}");
    let e = waypoints::from_str("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t57\t9\n").unwrap_err();
    assert!(
        e.to_string().contains("line 2") && e.to_string().contains("12 fields"),
        "{e}"
    );
    let e = waypoints::from_str("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t91\t9\t0\t1\n").unwrap_err();
    assert!(e.to_string().contains("latitude 91"), "{e}");
    let e = waypoints::from_str("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t57\t9\t0\t1\n").unwrap_err();
    assert!(e.to_string().contains("out of order"), "{e}");
    let e =
        waypoints::from_str("QGC WPL 110\n0\t1\t0\t16\tabc\t0\t0\t0\t57\t9\t0\t1\n").unwrap_err();
    assert!(e.to_string().contains("param1"), "{e}");
}

#[test]
fn reads_mavproxy_style_waypoints() {
    // As `wp save` writes it: %f formatting, home on line 0 with current=1.
    let text = "QGC WPL 110\n\
        0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t57.049800\t9.909800\t2.500000\t1\n\
        1\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t57.050100\t9.910100\t0.000000\t1\n\
        2\t0\t3\t20\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1\n";
    let p = waypoints::from_str(text).unwrap();
    assert_eq!(p.mission.len(), 3);
    assert_eq!(p.mission.items[1].x, 570_501_000);
    assert_eq!(p.mission.items[2].command, cmd::NAV_RETURN_TO_LAUNCH);
    assert_eq!(p.home().unwrap().alt_m, 2.5);
}

#[test]
fn reads_geojson_and_kml_areas() {
    let g = format::read_any(data("pillars.geojson")).unwrap();
    let a = g.area.unwrap();
    assert_eq!(a.polygons.len(), 1);
    assert_eq!(a.polygons[0].holes.len(), 3);
    let k = format::read_any(data("basin.kml")).unwrap();
    let a = k.area.unwrap();
    assert_eq!(a.polygons[0].exterior.len(), 4);
    assert_eq!(a.polygons[0].holes.len(), 1);
    assert!((a.polygons[0].holes[0][0].lat_deg - 57.041).abs() < 1e-12);
}

#[test]
fn geojson_and_kml_write_what_they_read() {
    let g = format::read_any(data("pillars.geojson")).unwrap();
    let text = format::render(format::Format::GeoJson, &g).unwrap();
    let back = format::parse(format::Format::GeoJson, &text).unwrap();
    assert_eq!(back.area, g.area);
    let text = format::render(format::Format::Kml, &g).unwrap();
    let back = format::parse(format::Format::Kml, &text).unwrap();
    assert_eq!(back.area, g.area);
}

#[test]
fn bad_area_files_get_their_error() {
    let e = format::parse(format::Format::GeoJson, "{\"type\": \"Polygon\"}").unwrap_err();
    assert!(e.to_string().contains("coordinates"), "{e}");
    let e = format::parse(
        format::Format::GeoJson,
        r#"{"type":"Polygon","coordinates":[[[9,95],[9.1,57],[9.2,57]]]}"#,
    )
    .unwrap_err();
    assert!(e.to_string().contains("latitude 95"), "{e}");
    let e = format::parse(format::Format::Kml, "<kml><Polygon><outerBoundaryIs>").unwrap_err();
    assert!(matches!(e, FormatError::Xml(_)), "{e}");
    let e = format::parse(
        format::Format::Kml,
        "<kml><Polygon><outerBoundaryIs><LinearRing><coordinates>9,57 x,y</coordinates></LinearRing></outerBoundaryIs></Polygon></kml>",
    )
    .unwrap_err();
    assert!(e.to_string().contains("x,y"), "{e}");
}

// Found by fuzzing (fuzz/seeds/waypoints_file/regress-nan-home-altitude):
// a home altitude of `nan` read from a waypoints file was written to a
// .plan as `null`, which the .plan reader refuses. The writer now refuses it
// with a clear error instead of writing a file that cannot be read back.
#[test]
fn a_home_that_is_not_a_position_is_refused_by_the_plan_writer() {
    let p = waypoints::from_str("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t5\t05\t9.\tnan\t1\n").unwrap();
    assert!(p.mission.items[0].z.is_nan());
    let e = plan::to_string(&p).unwrap_err().to_string();
    assert!(e.contains("home") && e.contains("not a position"), "{e}");
}

// Found by fuzzing (fuzz/seeds/plan_file/regress-empty-survey-polygon and
// fuzz/seeds/geojson_file/regress-empty-ring): a Survey item with
// `"polygon": []`, or a GeoJSON polygon whose ring is empty, was read as an
// area with an empty ring, which the KML writer wrote and the KML reader
// refuses. Both readers now refuse an empty ring, as the KML reader does;
// a ring of one or two vertices is still left to the area validation,
// which names its place.
#[test]
fn an_empty_area_ring_is_refused_by_every_reader() {
    let text = std::fs::read_to_string(data("survey_qgc.plan")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let k = v["mission"]["items"]
        .as_array()
        .unwrap()
        .iter()
        .position(|i| i["complexItemType"] == "survey")
        .unwrap();
    v["mission"]["items"][k]["polygon"] = serde_json::json!([]);
    let e = plan::from_str(&v.to_string()).unwrap_err().to_string();
    assert!(e.contains("without its area"), "{e}");
    let e = format::parse(
        format::Format::GeoJson,
        r#"{"type": "Polygon", "coordinates": [[]]}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("empty ring"), "{e}");
    let kml = "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>\
               </coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></kml>";
    assert!(format::parse(format::Format::Kml, kml).is_err());
}

// Found by fuzzing (fuzz/seeds/waypoints_file/regress-autocontinue-101): a
// waypoints file with autocontinue 101 was taken as it was, and a .plan
// (a boolean there) brought it back as 1. MAVLink's autocontinue is 0 or 1.
#[test]
fn a_waypoints_autocontinue_other_than_0_or_1_is_refused() {
    let text = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t57.05\t9.92\t0\t101\n";
    let e = waypoints::from_str(text).unwrap_err().to_string();
    assert!(e.contains("autocontinue"), "{e}");
}

// Found by fuzzing (fuzz/seeds/kml_file/regress-empty-hole): an empty KML
// innerBoundaryIs ring was kept as a hole, which the GeoJSON writer wrote
// and its reader refuses.
#[test]
fn an_empty_kml_hole_is_refused() {
    let kml = "<kml><Placemark><Polygon><outerBoundaryIs><LinearRing><coordinates>\
               9.9,57.0,0 9.91,57.0,0 9.91,57.01,0</coordinates></LinearRing>\
               </outerBoundaryIs><innerBoundaryIs><LinearRing><coordinates> \
               </coordinates></LinearRing></innerBoundaryIs></Polygon></Placemark></kml>";
    let e = format::parse(format::Format::Kml, kml)
        .unwrap_err()
        .to_string();
    assert!(e.contains("innerBoundaryIs"), "{e}");
}

// Found by fuzzing (fuzz/seeds/plan_file/regress-huge-circle): a fence
// circle radius of 6.7e76 m is a finite number but not a float32 (the
// item's param1): written back it became null, which the reader refuses.
#[test]
fn a_fence_radius_a_float32_cannot_hold_is_refused() {
    let text = std::fs::read_to_string(data("survey_qgc.plan")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for r in [6.7e76, 1e-50] {
        v["geoFence"]["circles"] = serde_json::json!([{"circle": {"center": [57.05, 9.92],
            "radius": r}, "inclusion": true, "version": 1}]);
        let e = plan::from_str(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("radius"), "{e}");
    }
}
