//! Planning a 10 km x 1 km fjord area at 5 m spacing, and a harbour
//! outline of a few thousand vertices (piers, a jetty, a breakwater, a
//! moored ship) with inside turns and perimeter passes.

#[path = "../tests/support/coastline.rs"]
mod coastline;

use criterion::{criterion_group, criterion_main, Criterion};
use mission::geo::{Geo, LocalFrame};
use mission::survey::area::{to_geo, GeoArea, GeoPolygon};
use mission::survey::{self, Angle, Params, TurnMode};

/// A fjord reach east-west, 10 km long and about 1 km wide, with a
/// gently wandering shore (12 vertices a side).
fn fjord() -> GeoArea {
    let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
    let n = 12;
    let mut ring = Vec::new();
    for i in 0..=n {
        let x = -5000.0 + 10_000.0 * i as f64 / n as f64;
        ring.push([x, -500.0 + 40.0 * (i as f64 * 1.3).sin()]);
    }
    for i in (0..=n).rev() {
        let x = -5000.0 + 10_000.0 * i as f64 / n as f64;
        ring.push([x, 500.0 + 40.0 * (i as f64 * 0.7).cos()]);
    }
    GeoArea {
        polygons: vec![GeoPolygon {
            exterior: ring.into_iter().map(|p| to_geo(&frame, p)).collect(),
            holes: vec![],
        }],
    }
}

fn bench(c: &mut Criterion) {
    let area = fjord();
    let mut g = c.benchmark_group("fjord_10km_x_1km_5m");
    g.sample_size(10);
    g.bench_function("bearing_90", |b| {
        let p = Params {
            spacing_m: 5.0,
            angle: Angle::Bearing(90.0),
            turns: TurnMode::Outside,
            ..Params::default()
        };
        b.iter(|| survey::survey(&area, &p).unwrap())
    });
    g.bench_function("auto_bearing", |b| {
        let p = Params {
            spacing_m: 5.0,
            angle: Angle::Auto,
            turns: TurnMode::Outside,
            ..Params::default()
        };
        b.iter(|| survey::survey(&area, &p).unwrap())
    });
    g.bench_function("formation_4_bearing_90", |b| {
        let p = Params {
            spacing_m: 5.0,
            angle: Angle::Bearing(90.0),
            ships: 4,
            turns: TurnMode::Outside,
            ..Params::default()
        };
        b.iter(|| survey::survey(&area, &p).unwrap())
    });
    g.finish();

    let harbour = coastline::harbour();
    let name = format!(
        "harbour_{}_vertices_8m_inside",
        coastline::vertex_count(&harbour)
    );
    let mut g = c.benchmark_group(name);
    g.sample_size(10);
    for ships in [1, 4] {
        let p = Params {
            spacing_m: 8.0,
            angle: Angle::Bearing(0.0),
            ships,
            ..Params::default()
        };
        g.bench_function(format!("{ships}_boats_bearing_0"), |b| {
            b.iter(|| survey::survey(&harbour, &p).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
