//! Inward offsets of an area, through the `geo` crate's buffer (polygon
//! offsetting on `i_overlay`): the area shrunk by a distance, its holes
//! grown by it, with round joins where the offset turns around a corner.
//!
//! These are the rings the perimeter passes sail and the free space the
//! transits plan in.

use geo::algorithm::buffer::{BufferStyle, LineJoin};
use geo::{coord, Buffer, LineString, MultiPolygon};

use super::area::{dist, Area, Polygon, P2};

/// Largest angle of one segment of a round join, rad (about 6 degrees).
const JOIN_STEP_RAD: f64 = 0.1;

fn ring_to_geo(r: &[P2]) -> LineString<f64> {
    let mut pts: Vec<geo::Coord<f64>> = r.iter().map(|p| coord! { x: p[0], y: p[1] }).collect();
    if let Some(&first) = pts.first() {
        pts.push(first);
    }
    LineString::new(pts)
}

fn ring_from_geo(ls: &LineString<f64>) -> Vec<P2> {
    let mut out: Vec<P2> = Vec::with_capacity(ls.0.len());
    for c in &ls.0 {
        let p = [c.x, c.y];
        if out.last().is_none_or(|q| dist(*q, p) > 1e-9) {
            out.push(p);
        }
    }
    while out.len() > 1 && dist(out[0], *out.last().unwrap()) <= 1e-9 {
        out.pop();
    }
    out
}

/// The area as a `geo` multipolygon.
pub fn to_geo(area: &Area) -> MultiPolygon<f64> {
    MultiPolygon::new(
        area.polygons()
            .iter()
            .map(|p| {
                geo::Polygon::new(
                    ring_to_geo(&p.exterior),
                    p.holes.iter().map(|h| ring_to_geo(h)).collect(),
                )
            })
            .collect(),
    )
}

fn from_geo(mp: &MultiPolygon<f64>) -> Vec<Polygon> {
    mp.0.iter()
        .map(|p| Polygon {
            exterior: ring_from_geo(p.exterior()),
            holes: p.interiors().iter().map(ring_from_geo).collect(),
        })
        .filter(|p| p.exterior.len() >= 3)
        .map(|mut p| {
            p.holes.retain(|h| h.len() >= 3);
            p
        })
        .collect()
}

/// The points of the area at least `d` from its boundary, as polygons
/// (empty when nothing is left). `d` = 0 gives the area itself.
pub fn inset(area: &Area, d: f64) -> Vec<Polygon> {
    if d <= 0.0 {
        return area.polygons().to_vec();
    }
    let style = BufferStyle::new(-d).line_join(LineJoin::Round(JOIN_STEP_RAD));
    from_geo(&to_geo(area).buffer_with_style(style))
}

/// A ring simplified by Ramer-Douglas-Peucker (geo's `Simplify`) within
/// `tol` metres, kept as a ring of at least three vertices.
pub fn simplify_ring(r: &[P2], tol: f64) -> Vec<P2> {
    use geo::Simplify;
    let s = ring_from_geo(&ring_to_geo(r).simplify(tol));
    if s.len() >= 3 {
        s
    } else {
        r.to_vec()
    }
}

/// Every ring (exteriors and holes) of polygons.
pub fn rings(polygons: &[Polygon]) -> impl Iterator<Item = &Vec<P2>> {
    polygons
        .iter()
        .flat_map(|p| std::iter::once(&p.exterior).chain(&p.holes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::ring_area;

    #[test]
    fn inset_of_a_square_with_a_hole() {
        let a = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
            holes: vec![vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]]],
        }])
        .unwrap();
        let p = inset(&a, 5.0);
        assert_eq!(p.len(), 1);
        // Exterior 90 x 90; the hole grows to 30 x 30 with round corners.
        assert!((ring_area(&p[0].exterior).abs() - 8100.0).abs() < 1.0);
        let hole = ring_area(&p[0].holes[0]).abs();
        let want = 20.0 * 20.0 + 4.0 * 20.0 * 5.0 + std::f64::consts::PI * 25.0;
        assert!((hole - want).abs() < 2.0, "{hole} vs {want}");
        // Every vertex of the offset is 5 m from the shore.
        for r in rings(&p) {
            for q in r {
                assert!((a.boundary_distance(*q) - 5.0).abs() < 0.05, "{q:?}");
            }
        }
        assert!(inset(&a, 60.0).is_empty());
    }
}
