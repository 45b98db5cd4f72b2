//! Survey areas: polygons with holes, in WGS84 and in a local metric frame.
//!
//! A [`GeoArea`] is what files hold (latitude/longitude rings). An [`Area`] is
//! the same shape in metres east/north of a [`LocalFrame`] origin, validated:
//! every ring is simple, rings do not cross each other, holes lie inside their
//! exterior and polygons do not overlap. Rings are stored open (the closing
//! vertex is not repeated) and in any orientation; the even-odd rule decides
//! what is inside.

use super::index::EdgeIndex;
use super::validate;
use crate::geo::{Geo, GeoError, LocalFrame, Ned};

/// A point in the local plane: `[east_m, north_m]`.
pub type P2 = [f64; 2];

/// One polygon in WGS84: an exterior ring and its holes (islands, pillars).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeoPolygon {
    pub exterior: Vec<Geo>,
    pub holes: Vec<Vec<Geo>>,
}

/// A survey area in WGS84: one or more polygons.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeoArea {
    pub polygons: Vec<GeoPolygon>,
}

/// Which ring of an area: a polygon's exterior or one of its holes,
/// counted from 0 in the order the file lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct RingId {
    pub polygon: usize,
    pub hole: Option<usize>,
}

impl std::fmt::Display for RingId {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self.hole {
            None => write!(f, "polygon {} exterior", self.polygon),
            Some(h) => write!(f, "polygon {} hole {}", self.polygon, h),
        }
    }
}

/// Where a defect is: in the local plane until the area is mapped back to
/// WGS84, then as latitude and longitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Place {
    Local(P2),
    Geo { lat: f64, lon: f64 },
}

impl From<P2> for Place {
    fn from(p: P2) -> Self {
        Place::Local(p)
    }
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Place::Local(p) => write!(f, "east {:.2} m, north {:.2} m", p[0], p[1]),
            Place::Geo { lat, lon } => write!(f, "lat {lat:.7}, lon {lon:.7}"),
        }
    }
}

/// Why an area was refused. Vertices are counted from 0 in the order the
/// file lists them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AreaError {
    #[error("the area has no polygon")]
    Empty,
    #[error("{ring}: {count} distinct vertices, a ring needs at least 3")]
    TooFewVertices { ring: RingId, count: usize },
    #[error("{ring} encloses no area")]
    ZeroArea { ring: RingId },
    #[error(
        "{ring}, vertex {vertex}: a spike (the boundary runs out and straight back) near {at}"
    )]
    Spike {
        ring: RingId,
        vertex: usize,
        at: Place,
    },
    #[error("{ring}, vertex {vertex} repeats vertex {first}: the ring touches itself near {at}")]
    RepeatedVertex {
        ring: RingId,
        vertex: usize,
        first: usize,
        at: Place,
    },
    #[error(
        "{ring} crosses itself or touches itself: the edge from vertex {edge_a} meets the edge from vertex {edge_b} near {at}"
    )]
    SelfCrossing {
        ring: RingId,
        edge_a: usize,
        edge_b: usize,
        at: Place,
    },
    #[error(
        "{a} touches or crosses {b}: the edge from vertex {edge_a} meets the edge from vertex {edge_b} near {at}"
    )]
    RingsMeet {
        a: RingId,
        edge_a: usize,
        b: RingId,
        edge_b: usize,
        at: Place,
    },
    #[error("{ring} is not inside its exterior (vertex 0 near {at})")]
    HoleOutside { ring: RingId, at: Place },
    #[error("{inner} lies inside {outer}")]
    Nested { inner: RingId, outer: RingId },
    #[error("polygons {a} and {b} overlap")]
    Overlap { a: usize, b: usize },
    #[error("{ring}, vertex {vertex}: {source}")]
    Coordinate {
        ring: RingId,
        vertex: usize,
        source: GeoError,
    },
}

impl AreaError {
    /// The same error with its place mapped by `f`.
    fn map_place(self, f: impl Fn(Place) -> Place) -> Self {
        use AreaError::*;
        match self {
            Spike { ring, vertex, at } => Spike {
                ring,
                vertex,
                at: f(at),
            },
            RepeatedVertex {
                ring,
                vertex,
                first,
                at,
            } => RepeatedVertex {
                ring,
                vertex,
                first,
                at: f(at),
            },
            SelfCrossing {
                ring,
                edge_a,
                edge_b,
                at,
            } => SelfCrossing {
                ring,
                edge_a,
                edge_b,
                at: f(at),
            },
            RingsMeet {
                a,
                edge_a,
                b,
                edge_b,
                at,
            } => RingsMeet {
                a,
                edge_a,
                b,
                edge_b,
                at: f(at),
            },
            HoleOutside { ring, at } => HoleOutside { ring, at: f(at) },
            other => other,
        }
    }
}

/// One polygon in the local plane, metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Polygon {
    pub exterior: Vec<P2>,
    pub holes: Vec<Vec<P2>>,
}

/// A boundary edge and whether it belongs to a hole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub a: P2,
    pub b: P2,
    pub hole: bool,
}

/// A validated area in the local plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Area {
    polygons: Vec<Polygon>,
    edges: Vec<Edge>,
    index: EdgeIndex,
}

impl GeoArea {
    /// The mean of the exterior vertices: a local frame origin that keeps
    /// the area's coordinates small.
    pub fn centroid(&self) -> Option<Geo> {
        let pts: Vec<&Geo> = self.polygons.iter().flat_map(|p| &p.exterior).collect();
        if pts.is_empty() {
            return None;
        }
        let n = pts.len() as f64;
        Some(Geo::new(
            pts.iter().map(|g| g.lat_deg).sum::<f64>() / n,
            pts.iter().map(|g| g.lon_deg).sum::<f64>() / n,
            0.0,
        ))
    }

    /// Into the local plane of `frame`, validated; a defect's place is
    /// given back in latitude and longitude.
    pub fn to_local(&self, frame: &LocalFrame) -> Result<Area, AreaError> {
        let ring = |r: &[Geo], id: RingId| -> Result<Vec<P2>, AreaError> {
            r.iter()
                .enumerate()
                .map(|(vertex, g)| {
                    let g = Geo::checked(g.lat_deg, g.lon_deg, 0.0).map_err(|source| {
                        AreaError::Coordinate {
                            ring: id,
                            vertex,
                            source,
                        }
                    })?;
                    let n = frame.to_ned(g);
                    Ok([n.east, n.north])
                })
                .collect()
        };
        let mut polygons = Vec::new();
        for (pi, p) in self.polygons.iter().enumerate() {
            let id = |hole| RingId { polygon: pi, hole };
            polygons.push(Polygon {
                exterior: ring(&p.exterior, id(None))?,
                holes: p
                    .holes
                    .iter()
                    .enumerate()
                    .map(|(hi, h)| ring(h, id(Some(hi))))
                    .collect::<Result<_, _>>()?,
            });
        }
        Area::new(polygons).map_err(|e| {
            e.map_place(|at| match at {
                Place::Local(p) => {
                    let g = to_geo(frame, p);
                    Place::Geo {
                        lat: g.lat_deg,
                        lon: g.lon_deg,
                    }
                }
                other => other,
            })
        })
    }
}

/// A ring without its closing vertex (GeoJSON and KML repeat the first
/// vertex at the end; this crate stores rings open).
pub fn open_ring(mut r: Vec<Geo>) -> Vec<Geo> {
    if r.len() > 1 && r.first() == r.last() {
        r.pop();
    }
    r
}

impl Area {
    /// Validate polygons given in local metres (see [`validate`]).
    pub fn new(polygons: Vec<Polygon>) -> Result<Self, AreaError> {
        if polygons.is_empty() {
            return Err(AreaError::Empty);
        }
        let mut clean = Vec::with_capacity(polygons.len());
        let mut ids = Vec::new();
        let mut index = Vec::new();
        for (pi, p) in polygons.iter().enumerate() {
            let mut rings = Vec::with_capacity(1 + p.holes.len());
            for (k, r) in std::iter::once(&p.exterior).chain(&p.holes).enumerate() {
                let id = RingId {
                    polygon: pi,
                    hole: k.checked_sub(1),
                };
                let c = validate::clean_ring(r);
                if c.points.len() < 3 {
                    return Err(AreaError::TooFewVertices {
                        ring: id,
                        count: c.points.len(),
                    });
                }
                ids.push(id);
                index.push(c.index);
                rings.push(c.points);
            }
            let mut rings = rings.into_iter();
            let exterior = rings.next().unwrap_or_default();
            clean.push(Polygon {
                exterior,
                holes: rings.collect(),
            });
        }
        validate::check(&clean, &ids, &index)?;
        Ok(Self::from_valid(clean))
    }

    /// An area from polygons known to be valid (cleaned, checked).
    pub(crate) fn from_valid(polygons: Vec<Polygon>) -> Self {
        let mut edges = Vec::new();
        for p in &polygons {
            push_ring_edges(&mut edges, &p.exterior, false);
            for h in &p.holes {
                push_ring_edges(&mut edges, h, true);
            }
        }
        let index = EdgeIndex::new(&edges);
        Self {
            polygons,
            edges,
            index,
        }
    }

    pub fn polygons(&self) -> &[Polygon] {
        &self.polygons
    }

    /// Every boundary edge, exterior and holes.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Water area in m^2 (exteriors minus holes).
    pub fn area_m2(&self) -> f64 {
        self.polygons
            .iter()
            .map(|p| {
                ring_area(&p.exterior).abs()
                    - p.holes.iter().map(|h| ring_area(h).abs()).sum::<f64>()
            })
            .sum()
    }

    /// Whether a point is inside the area (not in a hole).
    pub fn contains(&self, p: P2) -> bool {
        // Polygons do not overlap, so the even-odd rule over all edges is
        // the same as asking each polygon.
        self.index.contains(&self.edges, p)
    }

    /// Distance from a point to the nearest boundary edge, m.
    pub fn boundary_distance(&self, p: P2) -> f64 {
        self.index.distance(&self.edges, p)
    }

    /// Whether a point is at least `d` from every boundary edge.
    pub fn clear_by(&self, p: P2, d: f64) -> bool {
        self.index.distance_within(&self.edges, p, d) >= d
    }

    /// Whether segment `a`-`b` keeps at least `d` from every boundary edge
    /// (holes' edges only, if `holes_only`).
    pub fn segment_clear_by(&self, a: P2, b: P2, d: f64, holes_only: bool) -> bool {
        let mut near = Vec::new();
        self.index.near_segment(a, b, d, &mut near);
        near.iter().all(|&k| {
            let e = &self.edges[k as usize];
            (holes_only && !e.hole) || segment_distance(a, b, e.a, e.b) >= d
        })
    }

    /// Indices into [`Area::edges`] of the edges that may come within
    /// `pad` of segment `a`-`b` (a superset, from the grid).
    pub fn edges_near_segment(&self, a: P2, b: P2, pad: f64, out: &mut Vec<u32>) {
        self.index.near_segment(a, b, pad, out)
    }

    /// `[min_x, min_y, max_x, max_y]` of all vertices.
    pub fn bbox(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for e in &self.edges {
            b[0] = b[0].min(e.a[0]);
            b[1] = b[1].min(e.a[1]);
            b[2] = b[2].max(e.a[0]);
            b[3] = b[3].max(e.a[1]);
        }
        b
    }

    /// The same area rotated by `angle_rad` counter-clockwise about the origin.
    pub fn rotated(&self, angle_rad: f64) -> Area {
        let (s, c) = angle_rad.sin_cos();
        let r = |p: &P2| [c * p[0] - s * p[1], s * p[0] + c * p[1]];
        let polygons: Vec<Polygon> = self
            .polygons
            .iter()
            .map(|p| Polygon {
                exterior: p.exterior.iter().map(r).collect(),
                holes: p.holes.iter().map(|h| h.iter().map(r).collect()).collect(),
            })
            .collect();
        Area::from_valid(polygons)
    }

    /// Back to WGS84 through `frame`.
    pub fn to_geo(&self, frame: &LocalFrame) -> GeoArea {
        let ring = |r: &[P2]| -> Vec<Geo> { r.iter().map(|p| to_geo(frame, *p)).collect() };
        GeoArea {
            polygons: self
                .polygons
                .iter()
                .map(|p| GeoPolygon {
                    exterior: ring(&p.exterior),
                    holes: p.holes.iter().map(|h| ring(h)).collect(),
                })
                .collect(),
        }
    }
}

/// A local point back to WGS84: the point on the ellipsoid (altitude 0)
/// whose NED north/east are `p`. The tangent plane rises above the
/// ellipsoid away from the origin (about 8 m at 10 km), so the `down`
/// component is found by iteration; [`to_local`] then returns `p` exactly
/// (to well under a millimetre at 10 km).
pub fn to_geo(frame: &LocalFrame, p: P2) -> Geo {
    let mut down = 0.0;
    let mut g = frame.origin();
    for _ in 0..5 {
        g = frame.to_geo(Ned {
            north: p[1],
            east: p[0],
            down,
        });
        if g.alt_m.abs() < 1e-6 {
            break;
        }
        // Down is nearly the local normal: move down by the height.
        down += g.alt_m;
    }
    g.alt_m = 0.0;
    g
}

/// A WGS84 point into the local plane (horizontal components).
pub fn to_local(frame: &LocalFrame, g: Geo) -> P2 {
    let n = frame.to_ned(Geo::new(g.lat_deg, g.lon_deg, 0.0));
    [n.east, n.north]
}

fn push_ring_edges(edges: &mut Vec<Edge>, r: &[P2], hole: bool) {
    for i in 0..r.len() {
        edges.push(Edge {
            a: r[i],
            b: r[(i + 1) % r.len()],
            hole,
        });
    }
}

pub fn dist(a: P2, b: P2) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Signed area of a ring (positive counter-clockwise), m^2.
pub fn ring_area(r: &[P2]) -> f64 {
    let mut s = 0.0;
    for i in 0..r.len() {
        let (a, b) = (r[i], r[(i + 1) % r.len()]);
        s += a[0] * b[1] - b[0] * a[1];
    }
    s / 2.0
}

/// Even-odd point in ring.
pub fn point_in_ring(p: P2, r: &[P2]) -> bool {
    let mut inside = false;
    let n = r.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (r[i], r[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

pub fn point_in_polygon(p: P2, poly: &Polygon) -> bool {
    point_in_ring(p, &poly.exterior) && !poly.holes.iter().any(|h| point_in_ring(p, h))
}

/// Distance between two segments (zero when they meet).
pub fn segment_distance(a: P2, b: P2, c: P2, d: P2) -> f64 {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

pub fn point_segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * d[0], a[1] + t * d[1]])
}

fn cross(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether two closed segments intersect (touching counts).
pub fn segments_intersect(p1: P2, p2: P2, q1: P2, q2: P2) -> bool {
    let d1 = cross(q1, q2, p1);
    let d2 = cross(q1, q2, p2);
    let d3 = cross(p1, p2, q1);
    let d4 = cross(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |a: P2, b: P2, p: P2, d: f64| {
        d == 0.0
            && p[0] >= a[0].min(b[0])
            && p[0] <= a[0].max(b[0])
            && p[1] >= a[1].min(b[1])
            && p[1] <= a[1].max(b[1])
    };
    on(q1, q2, p1, d1) || on(q1, q2, p2, d2) || on(p1, p2, q1, d3) || on(p1, p2, q2, d4)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(s: f64) -> Vec<P2> {
        vec![[0.0, 0.0], [s, 0.0], [s, s], [0.0, s]]
    }

    #[test]
    fn area_of_square_with_hole() {
        let a = Area::new(vec![Polygon {
            exterior: square(100.0),
            holes: vec![vec![[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]]],
        }])
        .unwrap();
        assert!((a.area_m2() - 9900.0).abs() < 1e-9);
        assert!(a.contains([50.0, 50.0]));
        assert!(!a.contains([15.0, 15.0]));
        assert!(!a.contains([150.0, 15.0]));
    }

    #[test]
    fn local_plane_round_trip_within_a_millimetre_over_10_km() {
        let frame = LocalFrame::new(Geo::new(57.05, 9.92, 0.0));
        for p in [
            [10_000.0, 0.0],
            [0.0, -10_000.0],
            [7_071.0, 7_071.0],
            [-3.5, 2.25],
        ] {
            let g = to_geo(&frame, p);
            assert_eq!(g.alt_m, 0.0);
            let back = to_local(&frame, g);
            assert!(dist(back, p) < 1e-4, "{p:?} -> {back:?}");
        }
    }

    #[test]
    fn bow_tie_is_refused() {
        let e = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]],
            holes: vec![],
        }]);
        assert!(
            matches!(
                e,
                Err(AreaError::SelfCrossing {
                    edge_a: 0,
                    edge_b: 2,
                    ..
                })
            ),
            "{e:?}"
        );
    }

    #[test]
    fn closing_vertex_and_duplicates_are_dropped() {
        let mut r = square(10.0);
        r.insert(1, [0.0, 0.0]);
        r.push([0.0, 0.0]);
        let a = Area::new(vec![Polygon {
            exterior: r,
            holes: vec![],
        }])
        .unwrap();
        assert_eq!(a.polygons()[0].exterior.len(), 4);
    }

    #[test]
    fn degenerate_rings_are_refused() {
        let e = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [1.0, 0.0]],
            holes: vec![],
        }]);
        assert!(matches!(e, Err(AreaError::TooFewVertices { count: 2, .. })));
        let e = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
            holes: vec![],
        }]);
        // Collinear vertices fold the ring onto itself: a spike at either
        // end, the first named.
        assert!(
            matches!(e, Err(AreaError::Spike { vertex: 0, .. })),
            "{e:?}"
        );
        assert_eq!(Area::new(vec![]), Err(AreaError::Empty));
    }

    #[test]
    fn hole_outside_and_overlap_are_refused() {
        let e = Area::new(vec![Polygon {
            exterior: square(10.0),
            holes: vec![vec![[20.0, 20.0], [30.0, 20.0], [30.0, 30.0]]],
        }]);
        assert!(matches!(e, Err(AreaError::HoleOutside { .. })));
        let inner = Polygon {
            exterior: vec![[2.0, 2.0], [4.0, 2.0], [4.0, 4.0]],
            holes: vec![],
        };
        let outer = Polygon {
            exterior: square(10.0),
            holes: vec![],
        };
        assert!(matches!(
            Area::new(vec![outer, inner]),
            Err(AreaError::Overlap { .. })
        ));
    }
}
