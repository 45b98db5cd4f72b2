//! A harbour outline as coastline files come: a few thousand vertices
//! along digitised quay walls, fourteen finger piers, a jetty with an L
//! head, a rubble breakwater with the harbour mouth, a small marina basin,
//! and a moored ship and a mooring dolphin as holes. Deterministic: the
//! same outline every time.

use mission::geo::{Geo, LocalFrame};
use mission::survey::area::{to_geo, GeoArea, GeoPolygon, P2};

/// A small deterministic jitter in [-1, 1].
fn jitter(k: usize) -> f64 {
    let x = (k as f64 * 12.9898 + 78.233).sin() * 43_758.545_3;
    2.0 * (x - x.floor()) - 1.0
}

/// The corners subdivided into segments of about `step` metres, each
/// inner point moved off the straight line by up to `amp` metres.
fn digitise(corners: &[(P2, f64)], step: f64, seed: usize) -> Vec<P2> {
    let mut out = Vec::new();
    let n = corners.len();
    for i in 0..n {
        let ((a, amp), (b, _)) = (corners[i], corners[(i + 1) % n]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy);
        let m = (l / step).ceil().max(1.0) as usize;
        let (nx, ny) = (-dy / l, dx / l);
        out.push(a);
        for k in 1..m {
            let t = k as f64 / m as f64;
            let j = amp * jitter(seed + out.len());
            out.push([a[0] + t * dx + j * nx, a[1] + t * dy + j * ny]);
        }
    }
    out
}

/// The outline in local metres: exterior (counter-clockwise) and holes.
pub fn harbour_local() -> (Vec<P2>, Vec<Vec<P2>>) {
    let quay = 0.15;
    let rubble = 0.8;
    let mut c: Vec<(P2, f64)> = vec![([0.0, 0.0], quay)];
    // South quay with finger piers to the north.
    for i in 0..14 {
        let x = 100.0 + i as f64 * 90.0;
        let len = 90.0 + 40.0 * ((i * 7) % 3) as f64;
        c.push(([x, 0.0], quay));
        c.push(([x, len], quay));
        c.push(([x + 14.0, len], quay));
        c.push(([x + 14.0, 0.0], quay));
    }
    // East quay with a jetty and its L head.
    c.push(([1500.0, 0.0], quay));
    c.push(([1500.0, 380.0], quay));
    c.push(([1320.0, 380.0], quay));
    c.push(([1320.0, 340.0], quay));
    c.push(([1290.0, 340.0], quay));
    c.push(([1290.0, 420.0], quay));
    c.push(([1500.0, 420.0], quay));
    // North: the breakwater, the mouth (a straight survey limit), the
    // breakwater again.
    c.push(([1500.0, 800.0], rubble));
    c.push(([900.0, 800.0], 0.0));
    c.push(([700.0, 820.0], rubble));
    // West quay with a marina basin.
    c.push(([0.0, 800.0], quay));
    c.push(([0.0, 600.0], quay));
    c.push(([-100.0, 600.0], quay));
    c.push(([-100.0, 500.0], quay));
    c.push(([0.0, 500.0], quay));
    let exterior = digitise(&c, 2.5, 0);
    // A ship moored in the basin, bow to the east, and a dolphin.
    let ship = vec![
        [560.0, 292.0],
        [640.0, 292.0],
        [652.0, 300.0],
        [640.0, 308.0],
        [560.0, 308.0],
    ];
    let dolphin = vec![
        [1000.0, 600.0],
        [1004.0, 600.0],
        [1004.0, 604.0],
        [1000.0, 604.0],
    ];
    (exterior, vec![ship, dolphin])
}

/// The outline in WGS84 around a harbour near Aalborg.
pub fn harbour() -> GeoArea {
    let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
    let (ext, holes) = harbour_local();
    let g = |r: &[P2]| r.iter().map(|p| to_geo(&frame, *p)).collect();
    GeoArea {
        polygons: vec![GeoPolygon {
            exterior: g(&ext),
            holes: holes.iter().map(|h| g(h)).collect(),
        }],
    }
}

/// Vertices of the outline, all rings.
pub fn vertex_count(a: &GeoArea) -> usize {
    a.polygons
        .iter()
        .map(|p| p.exterior.len() + p.holes.iter().map(Vec::len).sum::<usize>())
        .sum()
}
