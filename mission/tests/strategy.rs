//! The fleet's strategies on the built-in harbour and three test basins
//! (sitl/areas): translated formations, corners a boat can sail, plans
//! inside the area by the margin, and the fleet's speed-up.

use mission::format;
use mission::survey::area::{dist, GeoArea};
use mission::survey::path::{Path, Role};
use mission::survey::{self, Params, Strategy};

fn area(name: &str) -> GeoArea {
    let path = format!("{}/../sitl/areas/{name}", env!("CARGO_MANIFEST_DIR"));
    format::read_any(path).unwrap().area.unwrap()
}

/// `sitl survey`'s line spacing: an 8 m swath less 15 % overlap.
const SPACING_M: f64 = 6.8;

fn params(ships: usize, strategy: Strategy) -> Params {
    Params {
        spacing_m: SPACING_M,
        ships,
        strategy,
        ..Params::default()
    }
}

const BASINS: [&str; 3] = [
    "concave-pier.geojson",
    "channel.geojson",
    "corner30.geojson",
];

/// Every piece no tighter than the turn radius, joined with a continuous
/// position and heading.
fn assert_sailable(path: &Path, r: f64, what: &str) {
    assert!(
        path.min_radius() >= r - 1e-9,
        "{what}: radius {}",
        path.min_radius()
    );
    for (p, _) in &path.pieces {
        assert!(p.curvature() <= 1.0 / r + 1e-9, "{what}: {p:?}");
    }
    let (dp, dh) = path.max_discontinuity();
    assert!(dp < 1e-6 && dh < 1e-6, "{what}: jump {dp} m, {dh} rad");
}

/// Every point of the path (every 0.1 m) in the water, the margin from the
/// shore and from every hole.
fn assert_inside_by_margin(s: &survey::Survey, path: &Path, what: &str) {
    for pt in path.sample(0.1) {
        assert!(s.area.contains(pt), "{what}: {pt:?} out of the area");
        let d = s.area.boundary_distance(pt);
        assert!(
            d >= s.margin_m - 1e-6,
            "{what}: {pt:?} {d:.2} m from the shore"
        );
    }
}

#[test]
fn translated_formation_keeps_its_separation_through_every_turn() {
    let p = params(4, Strategy::Formation);
    let s = survey::survey(&area("harbour.geojson"), &p).unwrap();
    let plan = &s.plan;
    assert_eq!(plan.in_formation, 4);
    assert_eq!(plan.leader_radius_m, p.turn_radius_m);
    let n = plan.leader.pieces.len();
    let copies: Vec<Path> = plan
        .boats
        .iter()
        .map(|b| Path {
            pieces: b.pieces[..n].to_vec(),
        })
        .collect();
    // The leader's first leg is along the first run line.
    assert_eq!(plan.leader.pieces[0].1, Role::Run);
    let first = plan.leader.pieces[0].0;
    let h = first.start().heading;
    let left = [-h.sin(), h.cos()];
    for (j, c) in copies.iter().enumerate() {
        // Slot j: (j - 3/2) spacing to starboard of the leader, measured
        // across the first leg, the same offset all the way.
        let lateral = (j as f64 - 1.5) * SPACING_M;
        assert!((plan.offsets_m[j] + lateral).abs() < 1e-9);
        let v = [-lateral * left[0], -lateral * left[1]];
        for ((a, _), (b, _)) in plan.leader.pieces.iter().zip(&c.pieces) {
            let (pa, pb) = (a.start().p, b.start().p);
            assert!(dist([pa[0] + v[0], pa[1] + v[1]], pb) < 1e-6);
            assert!((a.length() - b.length()).abs() < 1e-9);
        }
    }
    // At every moment (the same distance along, at the same speed) the
    // boats keep at least a spacing apart, turns included.
    let total = plan.leader.length();
    let mut t = 0.0;
    let mut turns = 0;
    while t <= total {
        let at: Vec<[f64; 2]> = copies.iter().map(|c| at_distance(c, t)).collect();
        for i in 0..at.len() {
            for j in i + 1..at.len() {
                let d = dist(at[i], at[j]);
                assert!(d >= SPACING_M - 1e-6, "{d} m apart at {t} m");
            }
        }
        t += 0.5;
        turns += 1;
    }
    assert!(turns > 1000);
    for (j, b) in plan.boats.iter().enumerate() {
        assert_sailable(b, p.turn_radius_m, &format!("boat {}", j + 1));
        assert_inside_by_margin(&s, b, &format!("boat {}", j + 1));
    }
}

fn at_distance(path: &Path, mut t: f64) -> [f64; 2] {
    for (p, _) in &path.pieces {
        if t <= p.length() {
            return p.at(t).p;
        }
        t -= p.length();
    }
    path.end().unwrap().p
}

#[test]
fn perimeter_corners_are_rounded_to_the_turn_radius() {
    for name in ["corner30.geojson", "concave-pier.geojson"] {
        let p = params(1, Strategy::Formation);
        let s = survey::survey(&area(name), &p).unwrap();
        let mut perimeter = Path::default();
        let mut arcs = 0;
        for (piece, role) in &s.plan.boats[0].pieces {
            if *role == Role::Perimeter {
                perimeter.push(*piece, *role);
                if piece.curvature() > 0.0 {
                    arcs += 1;
                }
            }
        }
        assert!(perimeter.length() > 300.0, "{name}");
        // Each corner of the shore and of the pier is an arc.
        assert!(arcs >= 4, "{name}: {arcs} arcs");
        assert!(perimeter.min_radius() >= p.turn_radius_m - 1e-9, "{name}");
        assert_sailable(&s.plan.boats[0], p.turn_radius_m, name);
        assert_inside_by_margin(&s, &s.plan.boats[0], name);
    }
}

#[test]
fn auto_plans_the_best_of_its_estimates() {
    let s = survey::survey(&area("harbour.geojson"), &params(4, Strategy::Auto)).unwrap();
    let names: Vec<String> = s.estimates.iter().map(|e| e.strategy.to_string()).collect();
    assert_eq!(names, ["formation", "split", "mix:1", "mix:2", "mix:3"]);
    let best = s
        .estimates
        .iter()
        .fold(None, |b: Option<&survey::Estimate>, e| match b {
            Some(x) if !e.better_than(x) => Some(x),
            _ => Some(e),
        })
        .unwrap();
    assert_eq!(s.plan.strategy, best.strategy);
    assert!((s.plan.survey_time_s() - best.time_s).abs() < 1e-6);
    assert_eq!(s.plan.bearing_deg, best.bearing_deg);
    for e in &s.estimates {
        assert!(
            e.time_s >= best.time_s || e.left_out_m > best.left_out_m,
            "{e:?}"
        );
    }
    // The fleet's time is its slowest boat's.
    let slowest = s.plan.boat_times_s().into_iter().fold(0.0, f64::max);
    assert!((slowest - s.plan.survey_time_s()).abs() < 1e-9);
}

#[test]
fn on_the_harbour_four_boats_are_3_4_and_eight_6_times_faster_than_one() {
    let a = area("harbour.geojson");
    let one = survey::survey(&a, &params(1, Strategy::Auto)).unwrap();
    let four = survey::survey(&a, &params(4, Strategy::Auto)).unwrap();
    let eight = survey::survey(&a, &params(8, Strategy::Auto)).unwrap();
    let t1 = one.plan.survey_time_s();
    let (r4, r8) = (
        t1 / four.plan.survey_time_s(),
        t1 / eight.plan.survey_time_s(),
    );
    assert!(r4 >= 3.4, "4 boats {r4:.2} times faster");
    assert!(r8 >= 6.0, "8 boats {r8:.2} times faster");
    for s in [&one, &four, &eight] {
        // At most slivers of run line at the walls no way into which
        // keeps the margin (the swaths beside them sound them).
        assert!(s.plan.left_out_m <= 10.0, "{:?}", s.plan.warnings);
        assert!(s.coverage(0.5).fraction() >= 0.995);
    }
}

#[test]
fn eight_boats_plan_every_test_basin_inside_by_the_margin() {
    for name in BASINS {
        let p = params(8, Strategy::Auto);
        let s = survey::survey(&area(name), &p)
            .unwrap_or_else(|e| panic!("{name}: 8 boats refused: {e}"));
        assert_eq!(s.plan.boats.len(), 8, "{name}");
        assert!(s.coverage(0.5).fraction() >= 0.99, "{name}");
        for (j, b) in s.plan.boats.iter().enumerate() {
            let what = format!("{name}, boat {}", j + 1);
            assert_sailable(b, p.turn_radius_m, &what);
            assert_inside_by_margin(&s, b, &what);
        }
        // Every strategy estimated plans, each inside by the margin.
        for strategy in [
            Strategy::Formation,
            Strategy::Split,
            Strategy::Mix { in_formation: 4 },
        ] {
            let s = survey::survey(&area(name), &params(8, strategy))
                .unwrap_or_else(|e| panic!("{name}, {strategy}: {e}"));
            for (j, b) in s.plan.boats.iter().enumerate() {
                let what = format!("{name}, {strategy}, boat {}", j + 1);
                assert_sailable(b, p.turn_radius_m, &what);
                assert_inside_by_margin(&s, b, &what);
            }
        }
    }
}
