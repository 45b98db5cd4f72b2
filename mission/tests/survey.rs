//! Survey planning on real-shaped areas: coverage, spacing, turn radius,
//! inside turns with perimeter passes, formations, transits, bad input.

#[path = "support/coastline.rs"]
mod coastline;

use mission::format;
use mission::survey::area::AreaError;
use mission::survey::area::{GeoArea, P2};
use mission::survey::path::{Path, Piece, Role};
use mission::survey::{
    self, Angle, NarrowTurns, Params, PlanError, Strategy, SurveyError, TurnMode,
};

fn area(name: &str) -> GeoArea {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    format::read_any(path).unwrap().area.unwrap()
}

/// Coverage sampled on a 0.5 m grid.
const CELL_M: f64 = 0.5;

/// The distinct cross-track positions of every run line, sorted.
/// Every run line lies on the grid of tracks: its cross-track position is
/// a whole number of spacings from the first one's.
fn assert_spacing_exact(s: &survey::Survey) {
    let b = s.plan.bearing_deg.to_radians();
    let normal = [b.cos(), -b.sin()];
    let offs: Vec<f64> = s
        .plan
        .run_lines()
        .iter()
        .map(|[a, _]| a[0] * normal[0] + a[1] * normal[1])
        .collect();
    assert!(offs.len() >= 2, "{offs:?}");
    for o in &offs {
        let k = (o - offs[0]) / s.plan.spacing_m;
        assert!(
            (k - k.round()).abs() < 1e-6,
            "a run line {} m off the grid of {} m",
            (k - k.round()) * s.plan.spacing_m,
            s.plan.spacing_m
        );
    }
}

fn assert_sailable(path: &Path, radius: f64) {
    assert!(
        path.min_radius() >= radius - 1e-9,
        "{} < {radius}",
        path.min_radius()
    );
    let (dp, dh) = path.max_discontinuity();
    assert!(dp < 1e-6 && dh < 1e-6, "jump {dp} m, {dh} rad");
}

/// Every point of the path is inside the area (sampled every 0.1 m).
fn assert_inside(s: &survey::Survey, path: &Path) {
    for (piece, role) in &path.pieces {
        let mut pts = Vec::new();
        piece.sample(0.1, &mut pts);
        pts.push(piece.end().p);
        for p in pts {
            // On the shore line itself counts as inside.
            let ok = s.area.contains(p) || s.area.boundary_distance(p) < 1e-6;
            assert!(ok, "{p:?} of {role:?} {piece:?} is outside the area");
        }
    }
}

/// No point of the path is in a hole (sampled every 0.1 m).
fn assert_clear_of_holes(s: &survey::Survey, path: &Path) {
    for (piece, role) in &path.pieces {
        let mut pts = Vec::new();
        piece.sample(0.1, &mut pts);
        for p in pts {
            for poly in s.area.polygons() {
                for h in &poly.holes {
                    let inside = mission::survey::area::point_in_ring(p, h);
                    assert!(!inside, "{p:?} of {role:?} {piece:?} is in a hole");
                }
            }
        }
    }
}

/// The formation planner at no margin (the tests of the margin set one).
fn params(spacing: f64) -> Params {
    Params {
        spacing_m: spacing,
        margin_m: 0.0,
        strategy: Strategy::Formation,
        ..Params::default()
    }
}

fn outside(spacing: f64) -> Params {
    Params {
        turns: TurnMode::Outside,
        ..params(spacing)
    }
}

/// Plan, and check what every plan must be: covered to 99.5 %, run lines
/// on the spacing's grid, every boat's path sailable at the radius, no
/// warning; with inside turns every boat's whole path in the water, with
/// outside turns out of every hole.
fn check_full_coverage(name: &str, p: &Params) -> survey::Survey {
    let s = survey::survey(&area(name), p).unwrap();
    let c = s.coverage(CELL_M);
    assert!(
        c.fraction() >= 0.995,
        "{name}, {} boats, {:?} turns: coverage {:.4} of {:.0} m2 (bearing {}, {} cells)",
        p.ships,
        p.turns,
        c.fraction(),
        c.area_m2,
        s.plan.bearing_deg,
        s.plan.cells
    );
    assert_spacing_exact(&s);
    assert_eq!(s.plan.boats.len(), p.ships);
    for path in s.plan.boat_paths() {
        assert_sailable(&path, p.turn_radius_m);
        match p.turns {
            TurnMode::Inside => assert_inside(&s, &path),
            TurnMode::Outside => assert_clear_of_holes(&s, &path),
        }
    }
    assert!(s.plan.warnings.is_empty(), "{:?}", s.plan.warnings);
    s
}

const AREAS: [(&str, f64); 4] = [
    ("harbour.geojson", 8.0),
    ("concave.geojson", 8.0),
    ("pillars.geojson", 8.0),
    ("basin.kml", 8.0),
];

#[test]
fn inside_turns_cover_every_test_area_with_one_boat() {
    for (name, spacing) in AREAS {
        for r in [3.0, 5.0] {
            let s = check_full_coverage(
                name,
                &Params {
                    turn_radius_m: r,
                    ..params(spacing)
                },
            );
            assert!(s.plan.perimeter_levels >= 1);
            let perimeter = s
                .plan
                .leader
                .pieces
                .iter()
                .filter(|(_, r)| *r == Role::Perimeter);
            assert!(perimeter.count() > 0, "{name}: no perimeter pass");
        }
    }
}

#[test]
fn inside_turns_cover_every_test_area_with_a_formation_of_four() {
    for (name, spacing) in AREAS {
        let p = Params {
            ships: 4,
            turn_radius_m: 3.0,
            ..params(spacing)
        };
        let s = check_full_coverage(name, &p);
        // Every boat's copy of the leader's turn reaches the leader's 3 m
        // past a pass end: one perimeter level, or up to two more where
        // they make the plan faster.
        assert!((1..=3).contains(&s.plan.perimeter_levels), "{name}");
        assert!(s.plan.boats_sail_alone());
        assert!(s.plan.min_boat_radius() >= p.turn_radius_m - 1e-9);
    }
}

#[test]
fn without_perimeter_passes_the_walls_are_not_sounded() {
    let (mut missed_with, mut missed_without) = (0.0, 0.0);
    for (name, spacing) in AREAS {
        let with = survey::survey(&area(name), &params(spacing)).unwrap();
        let without = survey::survey(
            &area(name),
            &Params {
                perimeter: false,
                // At the same bearing: the comparison is of the walls.
                angle: Angle::Bearing(with.plan.bearing_deg),
                ..params(spacing)
            },
        )
        .unwrap();
        assert_eq!(without.plan.perimeter_levels, 0);
        assert!(!without
            .plan
            .leader
            .pieces
            .iter()
            .any(|(_, r)| *r == Role::Perimeter));
        let (a, b) = (with.coverage(CELL_M), without.coverage(CELL_M));
        assert!(
            a.fraction() >= b.fraction(),
            "{name}: {} without, {} with",
            b.fraction(),
            a.fraction()
        );
        missed_with += a.area_m2 - a.covered_m2;
        missed_without += b.area_m2 - b.covered_m2;
    }
    // Over the four areas the perimeter passes sound most of what the
    // lawnmower alone misses along the walls.
    assert!(
        missed_with < 0.5 * missed_without,
        "{missed_with} m2 missed with, {missed_without} m2 without"
    );
}

#[test]
fn outside_turns_cover_every_test_area_with_one_boat() {
    for name in ["harbour.geojson", "concave.geojson"] {
        check_full_coverage(name, &outside(10.0));
    }
}

#[test]
fn concave_marina_is_split_into_cells() {
    let s90 = check_full_coverage(
        "concave.geojson",
        &Params {
            angle: Angle::Bearing(90.0),
            ..outside(10.0)
        },
    );
    assert!(s90.plan.cells >= 3, "{}", s90.plan.cells);
}

#[test]
fn area_with_pillars_is_covered_at_any_bearing_and_the_path_avoids_them() {
    for bearing in [
        Angle::Auto,
        Angle::Bearing(90.0),
        Angle::Bearing(0.0),
        Angle::Bearing(30.0),
    ] {
        for turns in [TurnMode::Inside, TurnMode::Outside] {
            let p = Params {
                angle: bearing,
                turns,
                ..params(8.0)
            };
            // check_full_coverage keeps every boat out of the pillars.
            check_full_coverage("pillars.geojson", &p);
        }
    }
}

#[test]
fn transits_between_cells_go_round_the_pillars() {
    // Lines across the pillars split the area into cells; the transits
    // between them are sailed and never enter a pillar or leave the water.
    let p = Params {
        angle: Angle::Bearing(90.0),
        ..params(8.0)
    };
    let s = check_full_coverage("pillars.geojson", &p);
    assert!(s.plan.cells >= 4, "{}", s.plan.cells);
    let transits: Vec<Piece> = s
        .plan
        .leader
        .pieces
        .iter()
        .filter(|(_, r)| *r == Role::Transit)
        .map(|(p, _)| *p)
        .collect();
    assert!(transits.len() > 10);
    let mut t = Path::default();
    t.extend(transits, Role::Transit);
    assert_inside(&s, &t);
    assert_clear_of_holes(&s, &t);
}

#[test]
fn narrow_spacing_skips_lines_or_bulbs() {
    // 4 m spacing with a 5 m radius: consecutive lines must be 10 m apart
    // (skip) or joined by bulb turns; either way no arc is tighter than 5 m.
    for narrow in [NarrowTurns::Skip, NarrowTurns::Bulb] {
        let p = Params {
            narrow,
            ..outside(4.0)
        };
        let s = check_full_coverage("harbour.geojson", &p);
        let runs: Vec<&Piece> = s
            .plan
            .leader
            .pieces
            .iter()
            .filter(|(_, r)| *r == Role::Run)
            .map(|(p, _)| p)
            .collect();
        let b = s.plan.bearing_deg.to_radians();
        let n = [b.cos(), -b.sin()];
        let off = |p: &Piece| {
            let a: P2 = p.start().p;
            a[0] * n[0] + a[1] * n[1]
        };
        let gaps: Vec<f64> = runs
            .windows(2)
            .map(|w| (off(w[1]) - off(w[0])).abs())
            .collect();
        let small = gaps.iter().filter(|g| **g < 9.999).count();
        match narrow {
            // Only the last few passes of a cell may need a bulb.
            NarrowTurns::Skip => assert!(small * 5 < gaps.len(), "{gaps:?}"),
            NarrowTurns::Bulb => assert!(small * 2 > gaps.len(), "{gaps:?}"),
        }
    }
}

#[test]
fn inside_turns_with_margin_keep_the_margin() {
    let p = Params {
        turns: TurnMode::Inside,
        margin_m: 6.0,
        ..params(10.0)
    };
    let s = survey::survey(&area("harbour.geojson"), &p).unwrap();
    assert!(s.plan.warnings.is_empty(), "{:?}", s.plan.warnings);
    for pt in s.plan.leader.sample(0.1) {
        assert!(s.area.contains(pt));
        assert!(s.area.boundary_distance(pt) >= 6.0 - 1e-6, "{pt:?}");
    }
    // The coverage is of the water less the margin.
    assert!(s.coverage(CELL_M).fraction() >= 0.995);
}

#[test]
fn formation_of_four_covers_and_respects_the_inner_radius() {
    let p = Params {
        ships: 4,
        ..outside(8.0)
    };
    for name in ["harbour.geojson", "concave.geojson"] {
        let s = check_full_coverage(name, &p);
        // Slots port to starboard: m to the left of the first leg.
        assert_eq!(s.plan.offsets_m, vec![12.0, 4.0, -4.0, -12.0]);
        assert_eq!(s.plan.in_formation, 4);
        assert!(s.plan.min_boat_radius() >= p.turn_radius_m - 1e-9);
        // Translated copies: every boat turns on the leader's radius, the
        // boat's own, at the leader's speed.
        assert_eq!(s.plan.leader_radius_m, p.turn_radius_m);
        assert_eq!(s.plan.turn_speed_m_s, p.speeds.cruise);
    }
}

#[test]
fn split_among_boats_covers_the_area_together() {
    let a = area("harbour.geojson");
    let plans = survey::split(&a, &params(10.0), 3).unwrap();
    for s in &plans {
        assert!(s.plan.warnings.is_empty(), "{:?}", s.plan.warnings);
        assert_inside(s, &s.plan.leader);
    }
    assert_eq!(plans.len(), 3);
    let paths: Vec<Path> = plans.iter().map(|s| s.plan.leader.clone()).collect();
    let c = mission::survey::coverage::coverage(&plans[0].area, 0.0, &paths, 5.0, CELL_M);
    assert!(c.fraction() >= 0.995, "{}", c.fraction());
    let lengths: Vec<f64> = paths
        .iter()
        .map(|p| {
            p.pieces
                .iter()
                .filter(|(_, r)| *r == Role::Run)
                .map(|(p, _)| p.length())
                .sum()
        })
        .collect();
    let (lo, hi) = (
        lengths.iter().cloned().fold(f64::MAX, f64::min),
        lengths.iter().cloned().fold(0.0, f64::max),
    );
    assert!(hi / lo < 1.5, "{lengths:?}");
}

#[test]
fn plan_file_round_trips_and_waypoints_respect_the_radius() {
    let s = survey::survey(&area("harbour.geojson"), &outside(10.0)).unwrap();
    let file = s.plan_file(None, survey::DEFAULT_CHORD_TOLERANCE_M);
    let text = format::plan::to_string(&file).unwrap();
    let back = format::plan::from_str(&text).unwrap();
    assert!(back.mission.same_bits(&file.mission));
    assert!(back.fence.same_bits(&file.fence));
    // Three consecutive waypoints never lie on a circle tighter than the
    // radius (less the chord tolerance's effect).
    let frame = s.frame;
    let pts: Vec<P2> = file
        .mission
        .items
        .iter()
        .skip(1)
        .filter(|i| i.command == mission::item::cmd::NAV_WAYPOINT)
        .map(|i| mission::survey::area::to_local(&frame, i.global_position().unwrap()))
        .collect();
    for w in pts.windows(3) {
        let (a, b, c) = (w[0], w[1], w[2]);
        let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        let la = (b[0] - c[0]).hypot(b[1] - c[1]);
        let lb = (a[0] - c[0]).hypot(a[1] - c[1]);
        let lc = (a[0] - b[0]).hypot(a[1] - b[1]);
        if cross.abs() > 1e-9 {
            let r = la * lb * lc / (2.0 * cross.abs());
            assert!(r >= 5.0 * 0.98, "waypoints {a:?} {b:?} {c:?} on radius {r}");
        }
    }
}

#[test]
fn bad_input_gets_its_error() {
    let a = area("harbour.geojson");
    for (p, want) in [
        (params(0.0), PlanError::Spacing(0.0)),
        (params(-3.0), PlanError::Spacing(-3.0)),
        (
            Params {
                turn_radius_m: 0.0,
                ..params(10.0)
            },
            PlanError::TurnRadius(0.0),
        ),
        (
            Params {
                margin_m: -1.0,
                ..params(10.0)
            },
            PlanError::Margin(-1.0),
        ),
        (
            Params {
                ships: 0,
                ..params(10.0)
            },
            PlanError::Ships(0),
        ),
    ] {
        assert_eq!(survey::survey(&a, &p).unwrap_err(), SurveyError::Plan(want));
    }
    // A margin wider than the harbour leaves nothing.
    let e = survey::survey(
        &a,
        &Params {
            margin_m: 500.0,
            ..params(10.0)
        },
    )
    .unwrap_err();
    assert_eq!(e, SurveyError::Plan(PlanError::NothingToSurvey));
    // Self-intersecting and empty areas.
    let mut bow = a.clone();
    let ring = &mut bow.polygons[0].exterior;
    ring.swap(1, 2);
    let e = survey::survey(&bow, &params(10.0)).unwrap_err();
    assert!(
        matches!(e, SurveyError::Area(AreaError::SelfCrossing { .. })),
        "{e}"
    );
    let e = survey::survey(&GeoArea::default(), &params(10.0)).unwrap_err();
    assert!(matches!(e, SurveyError::Area(AreaError::Empty)), "{e}");
}

#[test]
fn a_coastline_of_thousands_of_vertices_with_piers_is_covered() {
    let a = coastline::harbour();
    let n = coastline::vertex_count(&a);
    assert!((3000..6000).contains(&n), "{n} vertices");
    for ships in [1, 4] {
        let p = Params {
            spacing_m: 8.0,
            angle: Angle::Bearing(0.0),
            ships,
            ..params(8.0)
        };
        let t = std::time::Instant::now();
        let s = survey::survey(&a, &p).unwrap();
        eprintln!("{ships} boats: planned in {:?}", t.elapsed());
        let c = s.coverage(CELL_M);
        assert!(
            c.fraction() >= 0.995,
            "{ships} boats: coverage {:.4} of {:.0} m2",
            c.fraction(),
            c.area_m2
        );
        assert!(s.plan.warnings.is_empty(), "{:?}", s.plan.warnings);
        for path in s.plan.boat_paths() {
            assert_sailable(&path, p.turn_radius_m);
            assert_inside(&s, &path);
            assert_clear_of_holes(&s, &path);
        }
    }
}
