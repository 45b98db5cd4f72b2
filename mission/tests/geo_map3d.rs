//! `mission::geo` against an independent implementation (the `map_3d`
//! crate): the local NED frame must agree to well under the 1 cm the
//! navigation needs, anywhere within 10 km of the origin, both ways.

use map_3d::{geodetic2ned, ned2geodetic, Ellipsoid};
use mission::geo::{Geo, LocalFrame, Ned};

const ORIGINS: [Geo; 4] = [
    Geo::new(57.05, 9.92, 0.0),    // Aalborg harbour
    Geo::new(0.1, -0.1, 30.0),     // near the equator and Greenwich
    Geo::new(-45.9, 170.5, -10.0), // southern hemisphere
    Geo::new(64.1, 179.95, 5.0),   // next to the antimeridian
];

/// Points on rings of 0.1, 1, 5 and 10 km around the origin, every 30 degrees,
/// at a few heights.
fn offsets() -> impl Iterator<Item = Ned> {
    [100.0, 1_000.0, 5_000.0, 10_000.0]
        .into_iter()
        .flat_map(|r: f64| {
            (0..12).flat_map(move |k| {
                let a = f64::from(k) * 30f64.to_radians();
                [-20.0, 0.0, 15.0].into_iter().map(move |down| Ned {
                    north: r * a.cos(),
                    east: r * a.sin(),
                    down,
                })
            })
        })
}

#[test]
fn geodetic_to_ned_agrees_with_map_3d_within_a_millimetre() {
    for o in ORIGINS {
        let frame = LocalFrame::new(o);
        for n in offsets() {
            // A geodetic point from the reference, back to NED by ours.
            let (lat, lon, alt) = ned2geodetic(
                n.north,
                n.east,
                n.down,
                o.lat_deg.to_radians(),
                o.lon_deg.to_radians(),
                o.alt_m,
                Ellipsoid::WGS84,
            );
            let g = Geo::new(lat.to_degrees(), lon.to_degrees(), alt);
            let ours = frame.to_ned(g);
            let err = ((ours.north - n.north).powi(2)
                + (ours.east - n.east).powi(2)
                + (ours.down - n.down).powi(2))
            .sqrt();
            assert!(
                err < 1e-3,
                "origin {o:?}, offset {n:?}: ours {ours:?}, error {err} m"
            );
        }
    }
}

#[test]
fn ned_to_geodetic_agrees_with_map_3d_within_a_millimetre() {
    for o in ORIGINS {
        let frame = LocalFrame::new(o);
        for n in offsets() {
            let g = frame.to_geo(n);
            // Our geodetic point, back to NED by the reference.
            let (rn, re, rd) = geodetic2ned(
                g.lat_deg.to_radians(),
                g.lon_deg.to_radians(),
                g.alt_m,
                o.lat_deg.to_radians(),
                o.lon_deg.to_radians(),
                o.alt_m,
                Ellipsoid::WGS84,
            );
            let err =
                ((rn - n.north).powi(2) + (re - n.east).powi(2) + (rd - n.down).powi(2)).sqrt();
            assert!(
                err < 1e-3,
                "origin {o:?}, offset {n:?}: reference ({rn}, {re}, {rd}), error {err} m"
            );
        }
    }
}
