//! Property tests over random star-shaped (often concave) polygons.

use mission::geo::{Geo, LocalFrame};
use mission::survey::area::{to_geo, GeoArea, GeoPolygon, P2};
use mission::survey::{self, Angle, Params, TurnMode};
use proptest::prelude::*;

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
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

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
        let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
        let area = star(&frame, &radii, &jitter);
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
            prop_assert!(s.plan.dropped_passes + s.plan.left_out > 0, "{:?}", s.plan.warnings);
        }
        // Perimeter passes sound the turning strip; only the tips of the
        // stars' spikes, too narrow to turn in, may stay unsounded.
        let c = s.coverage(0.5);
        prop_assert!(c.fraction() >= 0.98, "coverage {}", c.fraction());
        for pt in s.plan.leader.sample(0.1) {
            prop_assert!(s.area.contains(pt) || s.area.boundary_distance(pt) < 1e-6, "{pt:?}");
        }
    }
}
