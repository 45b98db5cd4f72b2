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
            margin_m: 0.0,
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
        margin_m: 0.0,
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

/// Ten vertices at an 8.4 m spacing: whole runs and pieces of run line
/// were left out as unreachable, 78.6 % sounded.
#[test]
fn a_ten_point_star_has_every_run_reached() {
    inside_turns(
        &[
            79.64773941169756,
            174.65054290805,
            196.53816129526962,
            74.11983030364436,
            177.45797795832814,
            142.4209538682617,
            65.36178961664484,
            94.12634715759275,
            159.16982873632878,
            147.61635018993042,
        ],
        &[
            0.41842255275358353,
            0.10436182041348534,
            0.5332367375406747,
            0.8720929005787027,
            0.6714611743568765,
            0.5816662826459181,
            0.5781909491193641,
            0.501883630516341,
            0.793759222563275,
            0.6339540925171872,
        ],
        8.42740381557267,
        139.66014110963613,
    )
    .unwrap();
}

/// A perimeter pass was left out as unreachable (94.8 %).
#[test]
fn a_five_point_star_has_every_perimeter_pass_reached() {
    inside_turns(
        &[
            100.19832422602003,
            182.18892787443878,
            64.54440254782159,
            138.14385501271587,
            99.08629278063734,
        ],
        &[
            0.6667247730535046,
            0.06509860122682537,
            0.9913359536783453,
            0.5057451492382821,
            0.5879252472474007,
        ],
        8.863920896110479,
        162.3622613513332,
    )
    .unwrap();
}

/// A perimeter pass was left out as unreachable (96.97 %).
#[test]
fn a_six_point_star_has_every_perimeter_pass_reached() {
    inside_turns(
        &[
            105.2154288023902,
            86.39260402062231,
            165.9904324571857,
            71.06031726954244,
            188.5702419322528,
            98.13060320122526,
        ],
        &[
            0.5177169471425216,
            0.9985174325111436,
            0.7895745747650149,
            0.7991272364106281,
            0.1885513757295088,
            0.6313609703520777,
        ],
        8.474832589946857,
        95.88453723597367,
    )
    .unwrap();
}

/// A gap outside every corner with no warning (96.4 %) at a 19.4 m spacing.
#[test]
fn a_nine_point_star_at_a_wide_spacing_has_no_silent_gap() {
    inside_turns(
        &[
            81.8798658925446,
            161.9518332719317,
            73.24076684163018,
            87.1367077126271,
            97.35824522526315,
            65.63008815567252,
            138.54443212539348,
            60.70475972840898,
            178.46700418508186,
        ],
        &[
            0.33633367783233115,
            0.20703738454063558,
            0.6910571145428438,
            0.9438399440591534,
            0.037115610195126346,
            0.9087798191732029,
            0.3259753121277072,
            0.6357879918140051,
            0.914815788105816,
        ],
        19.403137514811785,
        28.304182331771422,
    )
    .unwrap();
}

/// Acute corners (50 to 60 degrees) at an 8 m spacing: wedges about 40 m
/// deep stayed unsounded, with no warning.
#[test]
fn acute_corners_are_sounded_within_their_reach() {
    inside_turns(
        &[
            174.34150107412782,
            60.0,
            157.51056125654634,
            155.8138961512306,
            175.57815553126667,
        ],
        &[
            0.7429334628213758,
            0.1403833659736934,
            0.1438361388761807,
            0.7133833375274469,
            0.6805724601376892,
        ],
        8.0,
        95.88453723597367,
    )
    .unwrap();
}
