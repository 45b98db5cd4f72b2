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
//! ([`geo::kernels::RobustKernel`]), its sweep-line intersection finder
//! ([`geo::Intersections`]) and, as a last gate, its OGC validation
//! ([`geo::Validation`]).

use geo::algorithm::sweep::Cross;
use geo::kernels::{Kernel, Orientation, RobustKernel};
use geo::{coord, Intersections, Line, LineString, Validation};

use super::area::{dist, point_in_polygon, point_in_ring, ring_area, AreaError, Polygon, RingId, P2};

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
    // The OGC rules as geo checks them, in case a case slipped past the
    // checks above that say where.
    for (pi, p) in polygons.iter().enumerate() {
        let ls = |r: &[P2]| LineString::new(r.iter().map(|&q| c(q)).collect());
        let g = geo::Polygon::new(ls(&p.exterior), p.holes.iter().map(|h| ls(h)).collect());
        if let Err(e) = g.check_validation() {
            return Err(AreaError::Invalid {
                polygon: pi,
                reason: e.to_string(),
            });
        }
    }
    Ok(())
}
