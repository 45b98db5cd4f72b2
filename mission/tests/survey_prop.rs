//! Property tests over random star-shaped (often concave) polygons.

use mission::geo::{Geo, LocalFrame};
use mission::survey::area::{dist, to_geo, GeoArea, GeoPolygon, P2};
use mission::survey::{self, coverage, Angle, Params, TurnMode};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};

/// Fixed seed: the same cases on every run and every machine; a failure
/// prints its input, to be pinned in a unit test.
fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x5eed_0016),
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..ProptestConfig::default()
    }
}

/// How far from a corner of interior angle `theta` (rad) ground may stay
/// unsounded: the perimeter pass at half a swath `h` from both edges,
/// rounded at the turning radius `r`, reaches no closer than
/// (h + r) / sin(theta / 2) to the corner, and the passes that end in the
/// corner stop short by a turn's diameter more (or are left out, with a
/// warning, where no turn fits).
fn corner_reach(h: f64, r: f64, theta: f64) -> f64 {
    (h + 3.0 * r) / (theta / 2.0).sin()
}

/// Interior angles of a ring of either winding, rad.
fn interior_angles(ring: &[P2]) -> Vec<f64> {
    let n = ring.len();
    let ccw: Vec<f64> = (0..n)
        .map(|i| {
            let (a, v, b) = (ring[(i + n - 1) % n], ring[i], ring[(i + 1) % n]);
            let ang = |p: P2| (p[1] - v[1]).atan2(p[0] - v[0]);
            // From the next vertex round to the previous one, counter-clockwise.
            (ang(a) - ang(b)).rem_euclid(std::f64::consts::TAU)
        })
        .collect();
    // A simple ring's interior angles sum to (n - 2) pi; measured on the
    // wrong side they sum to (n + 2) pi.
    let sum: f64 = ccw.iter().sum();
    if sum > n as f64 * std::f64::consts::PI {
        ccw.iter().map(|t| std::f64::consts::TAU - t).collect()
    } else {
        ccw
    }
}

/// A simple polygon: vertices at increasing angles around a centre, each
/// at its own radius (star-shaped, so never self-intersecting).
fn star(frame: &LocalFrame, radii: &[f64], jitter: &[f64]) -> GeoArea {
    let n = radii.len();
    let ring: Vec<Geo> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * (i as f64 + 0.8 * jitter[i]) / n as f64;
            let p: P2 = [radii[i] * a.cos(), radii[i] * a.sin()];
            to_geo(frame, p)
        })
        .collect();
    GeoArea {
        polygons: vec![GeoPolygon {
            exterior: ring,
            holes: vec![],
        }],
    }
}

fn polygon() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    (5usize..11).prop_flat_map(|n| {
        (
            prop::collection::vec(60.0f64..200.0, n),
            prop::collection::vec(0.0f64..1.0, n),
        )
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn outside_turns_cover_every_random_polygon(
        (radii, jitter) in polygon(),
        spacing in 6.0f64..20.0,
        bearing in prop::option::of(0.0f64..180.0),
    ) {
        let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
        let area = star(&frame, &radii, &jitter);
        let p = Params {
            spacing_m: spacing,
            angle: bearing.map(Angle::Bearing).unwrap_or(Angle::Auto),
            turns: TurnMode::Outside,
            ..Params::default()
        };
        let s = survey::survey(&area, &p).unwrap();
        let c = s.coverage(0.5);
        prop_assert!(c.fraction() >= 0.995, "coverage {} bearing {}", c.fraction(), s.plan.bearing_deg);
        prop_assert!(s.plan.leader.min_radius() >= p.turn_radius_m - 1e-9);
        let (dp, dh) = s.plan.leader.max_discontinuity();
        prop_assert!(dp < 1e-6 && dh < 1e-6);
        prop_assert!(s.plan.warnings.is_empty());
    }

    #[test]
    fn inside_turns_stay_inside_every_random_polygon(
        (radii, jitter) in polygon(),
        spacing in 8.0f64..20.0,
        bearing in 0.0f64..180.0,
    ) {
        inside_turns(&radii, &jitter, spacing, bearing)?;
    }
}

/// Inside turns on one star polygon: within the area, at the turning
/// radius, and sounding everything but the tips of sharp corners.
fn inside_turns(
    radii: &[f64],
    jitter: &[f64],
    spacing: f64,
    bearing: f64,
) -> Result<(), TestCaseError> {
    let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
    let area = star(&frame, radii, jitter);
    let p = Params {
        spacing_m: spacing,
        angle: Angle::Bearing(bearing),
        turns: TurnMode::Inside,
        ..Params::default()
    };
    let s = survey::survey(&area, &p).unwrap();
    prop_assert!(s.plan.leader.min_radius() >= p.turn_radius_m - 1e-9);
    // Parts that cannot be reached within the area are left out and
    // said so; whatever is sailed stays inside.
    if !s.plan.warnings.is_empty() {
        prop_assert!(
            s.plan.dropped_passes + s.plan.left_out > 0,
            "{:?}",
            s.plan.warnings
        );
    }
    // Perimeter passes sound the turning strip: ground stays unsounded
    // only in corners, no farther from the corner than the rounded
    // perimeter pass reaches (the tips of spikes too narrow to turn in).
    let h = p.spacing_m / 2.0;
    let ring = &s.area.polygons()[0].exterior;
    let angles = interior_angles(ring);
    let cell = 0.5;
    let gaps = coverage::gaps(&s.area, s.margin_m, &s.plan.boat_paths(), h, cell);
    for g in &gaps {
        // A cell centred on the boundary is as far from the perimeter pass
        // as its swath reaches, and falls either side by rounding.
        if s.area.boundary_distance(*g) < cell {
            continue;
        }
        let in_a_corner = ring.iter().zip(&angles).any(|(v, &theta)| {
            theta < std::f64::consts::PI
                && dist(*g, *v) <= corner_reach(h, p.turn_radius_m, theta) + cell
        });
        prop_assert!(
            in_a_corner,
            "unsounded {g:?} is in no corner; ring {ring:?}"
        );
    }
    let c = s.coverage(cell);
    prop_assert!(c.fraction() >= 0.97, "coverage {}", c.fraction());
    for pt in s.plan.leader.sample(0.1) {
        prop_assert!(
            s.area.contains(pt) || s.area.boundary_distance(pt) < 1e-6,
            "{pt:?}"
        );
    }
    Ok(())
}

/// A seven-point star with one spike 188 m long at an 18.9 m spacing: the
/// spike's tip (35 degrees) is too narrow to turn in, so 2.7 % of the area
/// stays unsounded, all of it in that tip (found by the property above on
/// another seed).
#[test]
fn a_narrow_spike_is_unsounded_only_in_its_tip() {
    let mut radii = [60.0; 7];
    radii[4] = 187.71785605069516;
    inside_turns(&radii, &[0.0; 7], 18.879876613272955, 0.0).unwrap();
}
