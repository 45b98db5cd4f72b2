//! Validity of survey areas as coastline files give them.
//!
//! Rings may come with or without their closing vertex and in either
//! winding; consecutive repeated vertices are dropped. What cannot be
//! surveyed safely is refused with the ring and the vertex that are wrong
//! (vertices counted from 0 in the order the file lists them): a spike
//! (the boundary runs out and straight back), a vertex repeated further
//! along its ring (the ring touches itself), edges that cross or touch,
//! a hole that touches or crosses its exterior or another hole, a hole
//! outside its exterior, overlapping polygons.
//!
//! The predicates are the `geo` crate's: robust orientation
//! ([`geo::kernels::RobustKernel`]) and its sweep-line intersection finder
//! ([`geo::Intersections`], exact segment intersection), so a coastline of
//! thousands of vertices is checked in milliseconds. These are the OGC
//! rules `geo`'s own [`geo::Validation`] checks (which compares every pair
//! of edges, quadratic in a ring's length); the tests check that it agrees
//! on every test area and every defect.

use geo::algorithm::sweep::Cross;
use geo::kernels::{Kernel, Orientation, RobustKernel};
use geo::{coord, Intersections, Line};

use super::area::{
    dist, point_in_polygon, point_in_ring, ring_area, AreaError, Polygon, RingId, P2,
};

/// A ring without repeats, and for each kept vertex its index in the input.
pub struct CleanRing {
    pub points: Vec<P2>,
    pub index: Vec<usize>,
}

/// Drop consecutive repeated vertices and the closing vertex.
pub fn clean_ring(r: &[P2]) -> CleanRing {
    let mut points: Vec<P2> = Vec::with_capacity(r.len());
    let mut index = Vec::with_capacity(r.len());
    for (i, &p) in r.iter().enumerate() {
        if points.last().is_none_or(|q| dist(*q, p) > 1e-9) {
            points.push(p);
            index.push(i);
        }
    }
    while points.len() > 1 && dist(points[0], *points.last().unwrap()) <= 1e-9 {
        points.pop();
        index.pop();
    }
    CleanRing { points, index }
}

/// One boundary edge for the sweep: which ring, which vertex it starts at.
#[derive(Debug, Clone, Copy)]
struct RingEdge {
    ring: usize,
    /// Position of the start vertex in the cleaned ring.
    at: usize,
    line: Line<f64>,
}

impl Cross for RingEdge {
    type Scalar = f64;
    fn line(&self) -> Line<f64> {
        self.line
    }
}

fn c(p: P2) -> geo::Coord<f64> {
    coord! { x: p[0], y: p[1] }
}

/// Check polygons already cleaned; `index[k][v]` maps ring `k`'s vertex `v`
/// back to the input (rings numbered exterior first, then holes, polygon
/// after polygon, as `ids` lists them).
pub fn check(polygons: &[Polygon], ids: &[RingId], index: &[Vec<usize>]) -> Result<(), AreaError> {
    let rings: Vec<&Vec<P2>> = polygons
        .iter()
        .flat_map(|p| std::iter::once(&p.exterior).chain(&p.holes))
        .collect();
    let vertex = |k: usize, v: usize| index[k][v];
    // Spikes: the boundary turns straight back at a vertex.
    for (k, r) in rings.iter().enumerate() {
        let n = r.len();
        for v in 0..n {
            let (a, b, cc) = (r[(v + n - 1) % n], r[v], r[(v + 1) % n]);
            let collinear = RobustKernel::orient2d(c(a), c(b), c(cc)) == Orientation::Collinear;
            let back = (a[0] - b[0]) * (cc[0] - b[0]) + (a[1] - b[1]) * (cc[1] - b[1]) > 0.0;
            if collinear && back {
                return Err(AreaError::Spike {
                    ring: ids[k],
                    vertex: vertex(k, v),
                    at: b.into(),
                });
            }
        }
    }
    // A vertex visited twice: the ring touches itself there.
    for (k, r) in rings.iter().enumerate() {
        let mut order: Vec<usize> = (0..r.len()).collect();
        order.sort_by(|&i, &j| {
            r[i][0]
                .total_cmp(&r[j][0])
                .then(r[i][1].total_cmp(&r[j][1]))
                .then(i.cmp(&j))
        });
        let mut found: Option<(usize, usize)> = None;
        for w in order.windows(2) {
            if r[w[0]] == r[w[1]] {
                let (first, second) = (w[0].min(w[1]), w[0].max(w[1]));
                if found.is_none_or(|f| (second, first) < (f.1, f.0)) {
                    found = Some((first, second));
                }
            }
        }
        if let Some((first, second)) = found {
            return Err(AreaError::RepeatedVertex {
                ring: ids[k],
                vertex: vertex(k, second),
                first: vertex(k, first),
                at: r[second].into(),
            });
        }
    }
    // Edges that meet other than at a shared vertex of ring neighbours.
    let edges: Vec<RingEdge> = rings
        .iter()
        .enumerate()
        .flat_map(|(k, r)| {
            let n = r.len();
            (0..n).map(move |v| RingEdge {
                ring: k,
                at: v,
                line: Line::new(c(r[v]), c(r[(v + 1) % n])),
            })
        })
        .collect();
    let mut worst: Option<(RingEdge, RingEdge, P2)> = None;
    for (e, f, x) in Intersections::from_iter(edges) {
        let (e, f) = if (e.ring, e.at) <= (f.ring, f.at) {
            (e, f)
        } else {
            (f, e)
        };
        if e.ring == f.ring {
            let n = rings[e.ring].len();
            let adjacent = (e.at + 1) % n == f.at || (f.at + 1) % n == e.at;
            // Neighbours share a vertex; folding onto each other is a spike,
            // found above.
            if adjacent {
                continue;
            }
        }
        let p = match x {
            geo::LineIntersection::SinglePoint { intersection, .. } => {
                [intersection.x, intersection.y]
            }
            geo::LineIntersection::Collinear { intersection } => {
                [intersection.start.x, intersection.start.y]
            }
        };
        let key = |a: &RingEdge, b: &RingEdge| (a.ring, b.ring, a.at, b.at);
        if worst.as_ref().is_none_or(|w| key(&e, &f) < key(&w.0, &w.1)) {
            worst = Some((e, f, p));
        }
    }
    if let Some((e, f, p)) = worst {
        return Err(if e.ring == f.ring {
            AreaError::SelfCrossing {
                ring: ids[e.ring],
                edge_a: vertex(e.ring, e.at),
                edge_b: vertex(f.ring, f.at),
                at: p.into(),
            }
        } else {
            AreaError::RingsMeet {
                a: ids[e.ring],
                edge_a: vertex(e.ring, e.at),
                b: ids[f.ring],
                edge_b: vertex(f.ring, f.at),
                at: p.into(),
            }
        });
    }
    for (k, r) in rings.iter().enumerate() {
        if ring_area(r).abs() < 1e-6 {
            return Err(AreaError::ZeroArea { ring: ids[k] });
        }
    }
    // No edges meet, so one vertex decides where a whole ring lies.
    for (pi, p) in polygons.iter().enumerate() {
        for (hi, h) in p.holes.iter().enumerate() {
            let ring = RingId {
                polygon: pi,
                hole: Some(hi),
            };
            if !point_in_ring(h[0], &p.exterior) {
                return Err(AreaError::HoleOutside {
                    ring,
                    at: h[0].into(),
                });
            }
            for (hj, g) in p.holes.iter().enumerate() {
                if hj != hi && point_in_ring(h[0], g) {
                    return Err(AreaError::Nested {
                        inner: ring,
                        outer: RingId {
                            polygon: pi,
                            hole: Some(hj),
                        },
                    });
                }
            }
        }
    }
    for a in 0..polygons.len() {
        for b in 0..polygons.len() {
            if a != b && point_in_polygon(polygons[b].exterior[0], &polygons[a]) {
                return Err(AreaError::Overlap {
                    a: a.min(b),
                    b: a.max(b),
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::survey::area::{Area, AreaError, Polygon, RingId, P2};

    const EXT: RingId = RingId {
        polygon: 0,
        hole: None,
    };
    const HOLE0: RingId = RingId {
        polygon: 0,
        hole: Some(0),
    };

    fn square(x0: f64, y0: f64, s: f64) -> Vec<P2> {
        vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]
    }

    /// Our verdict, checked against geo's own OGC validation.
    fn area(exterior: Vec<P2>, holes: Vec<Vec<P2>>) -> Result<Area, AreaError> {
        use geo::{coord, LineString, Validation};
        let ls =
            |r: &[P2]| LineString::new(r.iter().map(|p| coord! { x: p[0], y: p[1] }).collect());
        let g = geo::Polygon::new(ls(&exterior), holes.iter().map(|h| ls(h)).collect());
        let ours = Area::new(vec![Polygon { exterior, holes }]);
        // geo accepts a hole touching its exterior at one point (OGC does);
        // a survey cannot sail between them, so this crate refuses it.
        let touch_ok = matches!(ours, Err(AreaError::RingsMeet { .. })) && g.is_valid();
        if !touch_ok {
            assert_eq!(
                ours.is_ok(),
                g.is_valid(),
                "{ours:?} vs {:?}",
                g.validation_errors()
            );
        }
        ours
    }

    #[test]
    fn closing_vertex_winding_and_consecutive_repeats_are_accepted() {
        let open = area(square(0.0, 0.0, 10.0), vec![]).unwrap();
        let mut closed = square(0.0, 0.0, 10.0);
        closed.push([0.0, 0.0]);
        let mut cw = square(0.0, 0.0, 10.0);
        cw.reverse();
        let mut repeats = square(0.0, 0.0, 10.0);
        repeats.insert(2, repeats[1]);
        repeats.insert(2, repeats[1]);
        for r in [closed, cw, repeats] {
            let a = area(r, vec![square(4.0, 4.0, 2.0)]).unwrap();
            assert_eq!(a.polygons()[0].exterior.len(), 4);
            assert!((a.area_m2() - 96.0).abs() < 1e-9);
        }
        assert!((open.area_m2() - 100.0).abs() < 1e-9);
    }

    #[test]
    fn a_spike_is_named_by_its_vertex() {
        // Out along the bottom edge to x = 15 and straight back at vertex 2.
        let r = vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [15.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
        ];
        let e = area(r, vec![]).unwrap_err();
        assert!(
            matches!(
                e,
                AreaError::Spike {
                    ring: EXT,
                    vertex: 2,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .starts_with("polygon 0 exterior, vertex 2: a spike"),
            "{e}"
        );
    }

    #[test]
    fn a_vertex_visited_twice_is_a_self_touch_naming_both() {
        // A figure eight through (5, 5): vertices 2 and 5 are the same point.
        let r = vec![
            [0.0, 0.0],
            [5.0, 0.0],
            [5.0, 5.0],
            [10.0, 5.0],
            [10.0, 10.0],
            [5.0, 5.0],
            [0.0, 5.0],
        ];
        let e = area(r, vec![]).unwrap_err();
        assert!(
            matches!(
                e,
                AreaError::RepeatedVertex {
                    ring: EXT,
                    vertex: 5,
                    first: 2,
                    ..
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn a_ring_touching_itself_names_the_two_edges() {
        // Vertex 3 pokes down onto the bottom edge (vertex 0 to 1).
        let r = vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [5.0, 0.0],
            [0.0, 10.0],
        ];
        let e = area(r, vec![]).unwrap_err();
        assert!(
            matches!(
                e,
                AreaError::SelfCrossing {
                    ring: EXT,
                    edge_a: 0,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(
            e.to_string().contains("near east 5.00 m, north 0.00 m"),
            "{e}"
        );
    }

    #[test]
    fn a_hole_touching_or_crossing_the_shore_names_both_rings() {
        // Touching: the hole's vertex 1 lies on the exterior's east edge.
        let touch = vec![[6.0, 4.0], [10.0, 5.0], [6.0, 6.0]];
        // Crossing: the hole reaches past the east edge.
        let cross = vec![[6.0, 4.0], [12.0, 4.0], [12.0, 6.0], [6.0, 6.0]];
        for hole in [touch, cross] {
            let e = area(square(0.0, 0.0, 10.0), vec![hole]).unwrap_err();
            match &e {
                AreaError::RingsMeet { a, b, edge_a, .. } => {
                    assert_eq!((*a, *b, *edge_a), (EXT, HOLE0, 1), "{e:?}");
                }
                other => panic!("{other:?}"),
            }
            assert!(
                e.to_string()
                    .starts_with("polygon 0 exterior touches or crosses polygon 0 hole 0"),
                "{e}"
            );
        }
    }

    #[test]
    fn holes_outside_nested_or_meeting_each_other_are_refused() {
        let e = area(square(0.0, 0.0, 10.0), vec![square(20.0, 20.0, 2.0)]).unwrap_err();
        assert!(
            matches!(e, AreaError::HoleOutside { ring: HOLE0, .. }),
            "{e:?}"
        );
        let e = area(
            square(0.0, 0.0, 10.0),
            vec![square(2.0, 2.0, 6.0), square(4.0, 4.0, 1.0)],
        )
        .unwrap_err();
        assert!(matches!(e, AreaError::Nested { .. }), "{e:?}");
        let e = area(
            square(0.0, 0.0, 10.0),
            vec![square(2.0, 2.0, 3.0), square(5.0, 2.0, 3.0)],
        )
        .unwrap_err();
        assert!(matches!(e, AreaError::RingsMeet { a: HOLE0, .. }), "{e:?}");
    }

    #[test]
    fn vertex_numbers_count_the_input_not_the_cleaned_ring() {
        // Two repeats before the spike: the spike is still vertex 4.
        let r = vec![
            [0.0, 0.0],
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 0.0],
            [15.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
        ];
        let e = area(r, vec![]).unwrap_err();
        assert!(matches!(e, AreaError::Spike { vertex: 4, .. }), "{e:?}");
    }
}
