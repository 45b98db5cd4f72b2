//! Transits that never cross land or holes: a visibility graph over the
//! free space, then Dubins pieces through its corners.
//!
//! The free space is the area shrunk by the margin plus a clearance of at
//! least the turn radius ([`super::offset::inset`]); its corners that turn
//! around an obstacle (the reflex vertices, where a shortest path bends)
//! are the graph's nodes. Because the offset rounds every obstacle corner
//! with the clearance as radius, a path that bends around it can be sailed
//! on that radius. The shortest polyline from the start to the goal is
//! found by A* with edges tested lazily (a segment must keep half the
//! clearance from the real shore); it is then sailed pose to pose with
//! Dubins paths checked by the [`Clearance`], so nothing is accepted that
//! leaves the water.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::area::{dist, Area, Polygon, P2};
use super::clearance::Clearance;
use super::offset;
use super::path::{Piece, Pose};

/// The visibility graph's nodes over an obstacle set.
#[derive(Debug, Clone)]
pub struct Transits {
    /// Obstacle boundary: the area whose edges segments must keep clear of.
    obstacles: Area,
    nodes: Vec<Node>,
    clearance: f64,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    p: P2,
    /// The free-space boundary's neighbours of this vertex, for the
    /// tangency test.
    prev: P2,
    next: P2,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    node: usize,
}

impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

fn cross(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

impl Transits {
    /// The graph for `obstacles` (the area for inside turns; for outside
    /// turns an area whose only inner boundaries are the holes), keeping
    /// `margin + clearance` from them.
    pub fn new(obstacles: Area, margin: f64, clearance: f64) -> Self {
        let free = offset::inset(&obstacles, margin + clearance);
        let mut nodes = Vec::new();
        for poly in &free {
            for (k, ring) in std::iter::once(&poly.exterior)
                .chain(&poly.holes)
                .enumerate()
            {
                // A digitised shore wiggles; its wiggles are not corners a
                // path bends at. Simplified within a quarter of the
                // clearance (segments keep half of it from the real shore).
                let ring = &offset::simplify_ring(ring, clearance / 4.0);
                let n = ring.len();
                // A vertex is reflex for the free space (a corner of an
                // obstacle, where shortest paths bend) when the ring turns
                // away from the free side there.
                let ccw = super::area::ring_area(ring) > 0.0;
                let free_on_left = ccw == (k == 0);
                for i in 0..n {
                    let (a, b, c) = (ring[(i + n - 1) % n], ring[i], ring[(i + 1) % n]);
                    let turn = cross(a, b, c);
                    if (turn < 0.0) == free_on_left && turn != 0.0 {
                        nodes.push(Node {
                            p: b,
                            prev: a,
                            next: c,
                        });
                    }
                }
            }
        }
        Self {
            obstacles,
            nodes,
            clearance,
        }
    }

    /// An obstacle set of only the holes of `area`, inside a box around it.
    pub fn holes_only(area: &Area) -> Area {
        let b = area.bbox();
        let pad = 1000.0 + (b[2] - b[0]).max(b[3] - b[1]);
        let holes: Vec<Vec<P2>> = area
            .polygons()
            .iter()
            .flat_map(|p| p.holes.iter().cloned())
            .collect();
        Area::from_valid(vec![Polygon {
            exterior: vec![
                [b[0] - pad, b[1] - pad],
                [b[2] + pad, b[1] - pad],
                [b[2] + pad, b[3] + pad],
                [b[0] - pad, b[3] + pad],
            ],
            holes,
        }])
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the segment stays `need` from every obstacle edge, with its
    /// middle in the free water.
    fn visible(&self, a: P2, b: P2, need: f64) -> bool {
        self.obstacles.contains(mid(a, b)) && self.obstacles.segment_clear_by(a, b, need, false)
    }

    /// Whether a shortest path from `from` could bend at node `v` on its
    /// way on: the line must touch the obstacle there, not cut into it.
    fn tangent(&self, from: P2, v: &Node) -> bool {
        let s1 = cross(from, v.p, v.prev);
        let s2 = cross(from, v.p, v.next);
        s1 * s2 >= 0.0
    }

    /// The shortest polyline from `a` to `b` through the graph, corners
    /// only (ends excluded).
    pub fn corners(&self, a: P2, b: P2, margin: f64) -> Option<Vec<P2>> {
        let end_need = |p: P2| {
            (margin + self.clearance / 2.0)
                .min(self.obstacles.boundary_distance(p) - 1e-3)
                .max(0.0)
        };
        let need = margin + self.clearance / 2.0;
        let (na, nb) = (end_need(a), end_need(b));
        if self.visible(a, b, na.min(nb).min(need)) {
            return Some(Vec::new());
        }
        // Node indices: graph nodes, then a (start) and b (goal).
        let n = self.nodes.len();
        let pos = |i: usize| match i {
            i if i < n => self.nodes[i].p,
            i if i == n => a,
            _ => b,
        };
        let mut g = vec![f64::INFINITY; n + 2];
        let mut came = vec![usize::MAX; n + 2];
        let mut closed = vec![false; n + 2];
        let mut open = BinaryHeap::new();
        g[n] = 0.0;
        open.push(Open {
            f: dist(a, b),
            node: n,
        });
        while let Some(Open { node: u, .. }) = open.pop() {
            if closed[u] {
                continue;
            }
            if u == n + 1 {
                let mut out = Vec::new();
                let mut k = came[u];
                while k != n {
                    out.push(self.nodes[k].p);
                    k = came[k];
                }
                out.reverse();
                return Some(out);
            }
            closed[u] = true;
            let pu = pos(u);
            let from_need = if u == n { na } else { need };
            // To the goal.
            if self.visible(pu, b, from_need.min(nb)) {
                let gv = g[u] + dist(pu, b);
                if gv < g[n + 1] {
                    g[n + 1] = gv;
                    came[n + 1] = u;
                    open.push(Open { f: gv, node: n + 1 });
                }
            }
            for v in 0..n {
                if closed[v] {
                    continue;
                }
                let pv = self.nodes[v].p;
                let gv = g[u] + dist(pu, pv);
                // The start may lie in the strip between the shore and
                // the free space (a pass end, a perimeter pass), where the
                // way out first crosses the free space's boundary and no
                // corner need be a tangent from it: any visible corner
                // will do from there.
                if gv >= g[v] || (u != n && !self.tangent(pu, &self.nodes[v])) {
                    continue;
                }
                if self.visible(pu, pv, from_need) {
                    g[v] = gv;
                    came[v] = u;
                    open.push(Open {
                        f: gv + dist(pv, b),
                        node: v,
                    });
                }
            }
        }
        None
    }

    /// A transit from `from` to `to`: the graph's polyline sailed as
    /// Dubins pieces of radius `r` that pass `clear`.
    pub fn route(
        &self,
        from: Pose,
        to: Pose,
        r: f64,
        margin: f64,
        clear: &Clearance,
    ) -> Option<Vec<Piece>> {
        let corners = self.corners(from.p, to.p, margin)?;
        let mut pts = vec![from.p];
        pts.extend(&corners);
        pts.push(to.p);
        let mut poses = vec![from];
        for i in 1..pts.len() - 1 {
            let (a, b, c) = (pts[i - 1], pts[i], pts[i + 1]);
            let h_in = (b[1] - a[1]).atan2(b[0] - a[0]);
            let h_out = (c[1] - b[1]).atan2(c[0] - b[0]);
            let h = h_in + super::path::angle_diff(h_out, h_in) / 2.0;
            poses.push(Pose::new(b, h));
        }
        poses.push(to);
        let mut pieces = Vec::new();
        for w in poses.windows(2) {
            pieces.extend(clear.connect(w[0], w[1], r)?);
        }
        Some(pieces)
    }
}

fn mid(a: P2, b: P2) -> P2 {
    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_way_round_a_wall_bends_at_its_end_and_never_crosses_it() {
        // A 200 x 100 m basin with a jetty from the south shore to y = 70.
        let a = Area::new(vec![Polygon {
            exterior: vec![
                [0.0, 0.0],
                [95.0, 0.0],
                [95.0, 70.0],
                [105.0, 70.0],
                [105.0, 0.0],
                [200.0, 0.0],
                [200.0, 100.0],
                [0.0, 100.0],
            ],
            holes: vec![],
        }])
        .unwrap();
        let t = Transits::new(a.clone(), 0.0, 6.0);
        let c = t.corners([50.0, 20.0], [150.0, 20.0], 0.0).unwrap();
        assert!(!c.is_empty());
        for p in &c {
            assert!(p[1] > 70.0, "{p:?}");
        }
        let clear = Clearance {
            area: &a,
            margin: 0.0,
            inside: true,
            offsets: vec![0.0],
            step: 0.25,
        };
        let pieces = t
            .route(
                Pose::new([50.0, 20.0], 0.0),
                Pose::new([150.0, 20.0], 0.0),
                5.0,
                0.0,
                &clear,
            )
            .unwrap();
        assert!(clear.pieces_ok(&pieces));
        // Up to the jetty's end and down again, no shorter than the two
        // straight legs to its corners grown by the clearance.
        let len: f64 = pieces.iter().map(Piece::length).sum();
        assert!(len > 2.0 * 39f64.hypot(56.0) + 10.0, "{len}");
        assert!(pieces.iter().any(|p| p.end().p[1] > 75.0));
        // From the strip between the jetty's wall and the free space (a
        // pass that ends 3 m from the wall), no corner is a tangent; the
        // way round is still found.
        let c = t.corners([92.0, 60.0], [150.0, 20.0], 0.0).unwrap();
        assert!(c.iter().any(|p| p[1] > 70.0), "{c:?}");
        // Open water: no corner at all.
        assert!(t
            .corners([20.0, 90.0], [180.0, 90.0], 0.0)
            .unwrap()
            .is_empty());
    }
}
