//! Scanlines: the x-intervals of a horizontal line that lie in the area,
//! kept a margin away from the shore, or blocked by holes.
//!
//! The margin is applied exactly, without offsetting polygons: a point is
//! free when it is inside the area and at least `margin` from every
//! boundary edge, and the points of a horizontal line within `margin` of a
//! segment form one interval (a capsule is convex), so a free scanline is
//! the inside intervals minus one interval per edge. Holes thereby grow by
//! the margin and the exterior shrinks by it, with round corners where the
//! true offset has them.

use super::area::{Area, Edge};

/// An x-interval `[x0, x1]`.
pub type Span = [f64; 2];

/// Scanline queries on an area (usually rotated so run lines are along x).
/// Edges are bucketed by height (each in every bucket its height range,
/// grown by the margin, meets), so a scanline looks at the edges near it.
#[derive(Debug, Clone)]
pub struct Scanner<'a> {
    area: &'a Area,
    margin: f64,
    y0: f64,
    bucket: f64,
    buckets: Vec<Vec<u32>>,
}

impl<'a> Scanner<'a> {
    pub fn new(area: &'a Area, margin: f64) -> Self {
        let b = area.bbox();
        let (y0, y1) = (b[1] - margin - 1.0, b[3] + margin + 1.0);
        let n = ((area.edges().len() as f64).sqrt() * 2.0).clamp(1.0, 4096.0) as usize;
        let bucket = (y1 - y0) / n as f64;
        let mut buckets = vec![Vec::new(); n];
        for (k, e) in area.edges().iter().enumerate() {
            let lo = e.a[1].min(e.b[1]) - margin;
            let hi = e.a[1].max(e.b[1]) + margin;
            let i0 = (((lo - y0) / bucket).floor().max(0.0) as usize).min(n - 1);
            let i1 = (((hi - y0) / bucket).floor().max(0.0) as usize).min(n - 1);
            for list in &mut buckets[i0..=i1] {
                list.push(k as u32);
            }
        }
        Self {
            area,
            margin,
            y0,
            bucket,
            buckets,
        }
    }

    /// The edges whose height range (grown by the margin) may hold `y`.
    fn near(&self, y: f64) -> impl Iterator<Item = &Edge> {
        let i = ((y - self.y0) / self.bucket).floor();
        let list: &[u32] = if i >= 0.0 && (i as usize) < self.buckets.len() {
            &self.buckets[i as usize]
        } else {
            &[]
        };
        list.iter().map(|&k| &self.area.edges()[k as usize])
    }

    pub fn area(&self) -> &Area {
        self.area
    }

    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Intervals of the line at height `y` that are inside the area and at
    /// least the margin from its boundary, sorted.
    pub fn free(&self, y: f64) -> Vec<Span> {
        let inside = inside_spans(self.near(y), y);
        if self.margin <= 0.0 {
            return inside;
        }
        let near: Vec<Span> = self
            .near(y)
            .filter_map(|e| capsule_span(e, y, self.margin))
            .collect();
        subtract(&inside, &union(near))
    }

    /// Intervals of the line at height `y` that are inside a hole or within
    /// the margin of a hole's edge: where a boat may never be.
    pub fn hole_blocked(&self, y: f64) -> Vec<Span> {
        let mut spans = Vec::new();
        for p in self.area.polygons() {
            for h in &p.holes {
                let edges: Vec<Edge> = (0..h.len())
                    .map(|i| Edge {
                        a: h[i],
                        b: h[(i + 1) % h.len()],
                        hole: true,
                    })
                    .collect();
                spans.extend(inside_spans(edges.iter(), y));
                if self.margin > 0.0 {
                    spans.extend(edges.iter().filter_map(|e| capsule_span(e, y, self.margin)));
                }
            }
        }
        union(spans)
    }

    /// Whether a point is free (inside, and the margin from the boundary)
    /// with `slack` metres to spare.
    pub fn point_free(&self, p: [f64; 2], slack: f64) -> bool {
        self.area.contains(p) && self.area.boundary_distance(p) >= self.margin + slack
    }

    /// Whether a point is clear of the holes grown by the margin, with slack.
    pub fn point_clear_of_holes(&self, p: [f64; 2], slack: f64) -> bool {
        for poly in self.area.polygons() {
            for h in &poly.holes {
                if super::area::point_in_ring(p, h) {
                    return false;
                }
                for i in 0..h.len() {
                    let d = super::area::point_segment_distance(p, h[i], h[(i + 1) % h.len()]);
                    if d < self.margin + slack {
                        return false;
                    }
                }
            }
        }
        true
    }
}

/// Even-odd inside intervals of the line at `y` for a set of edges.
fn inside_spans<'e>(edges: impl Iterator<Item = &'e Edge>, y: f64) -> Vec<Span> {
    let mut xs: Vec<f64> = edges
        .filter(|e| (e.a[1] > y) != (e.b[1] > y))
        .map(|e| e.a[0] + (y - e.a[1]) * (e.b[0] - e.a[0]) / (e.b[1] - e.a[1]))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.chunks_exact(2)
        .map(|c| [c[0], c[1]])
        .filter(|s| s[1] > s[0])
        .collect()
}

/// The x-interval where the line at `y` is closer than `m` to the edge.
fn capsule_span(e: &Edge, y: f64, m: f64) -> Option<Span> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in [e.a, e.b] {
        let dy = y - p[1];
        if dy.abs() < m {
            let w = (m * m - dy * dy).sqrt();
            lo = lo.min(p[0] - w);
            hi = hi.max(p[0] + w);
        }
    }
    let (dx, dyy) = (e.b[0] - e.a[0], e.b[1] - e.a[1]);
    let l = dx.hypot(dyy);
    if l > 0.0 {
        let (ux, uy) = (dx / l, dyy / l);
        // Along-track s(x) = (x - ax) ux + (y - ay) uy in [0, l];
        // cross-track n(x) = -(x - ax) uy + (y - ay) ux in (-m, m).
        let mut span = [f64::NEG_INFINITY, f64::INFINITY];
        let mut ok = true;
        for (coef, c0, a, b) in [
            (ux, (y - e.a[1]) * uy, 0.0, l),
            (-uy, (y - e.a[1]) * ux, -m, m),
        ] {
            // a <= coef * (x - ax) + c0 <= b
            if coef.abs() < 1e-12 {
                if c0 < a || c0 > b {
                    ok = false;
                }
            } else {
                let (t0, t1) = ((a - c0) / coef, (b - c0) / coef);
                span[0] = span[0].max(e.a[0] + t0.min(t1));
                span[1] = span[1].min(e.a[0] + t0.max(t1));
            }
        }
        if ok && span[0] < span[1] {
            lo = lo.min(span[0]);
            hi = hi.max(span[1]);
        }
    }
    (lo < hi).then_some([lo, hi])
}

/// Sorted, merged union of intervals.
pub fn union(mut spans: Vec<Span>) -> Vec<Span> {
    spans.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let mut out: Vec<Span> = Vec::with_capacity(spans.len());
    for s in spans {
        match out.last_mut() {
            Some(last) if s[0] <= last[1] => last[1] = last[1].max(s[1]),
            _ => out.push(s),
        }
    }
    out
}

/// `a` minus `b` (both sorted and disjoint).
pub fn subtract(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut out = Vec::new();
    for s in a {
        let mut lo = s[0];
        for c in b {
            if c[1] <= lo || c[0] >= s[1] {
                continue;
            }
            if c[0] > lo {
                out.push([lo, c[0]]);
            }
            lo = lo.max(c[1]);
        }
        if lo < s[1] {
            out.push([lo, s[1]]);
        }
    }
    out
}

/// Intersection of two sorted, disjoint interval lists.
pub fn intersect(a: &[Span], b: &[Span]) -> Vec<Span> {
    let mut out = Vec::new();
    for s in a {
        for c in b {
            let (lo, hi) = (s[0].max(c[0]), s[1].min(c[1]));
            if lo < hi {
                out.push([lo, hi]);
            }
        }
    }
    union(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::Polygon;

    fn square_with_hole() -> Area {
        Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]],
            holes: vec![vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]]],
        }])
        .unwrap()
    }

    #[test]
    fn free_spans_without_and_with_margin() {
        let a = square_with_hole();
        let s = Scanner::new(&a, 0.0);
        assert_eq!(s.free(50.0), vec![[0.0, 40.0], [60.0, 100.0]]);
        assert_eq!(s.free(10.0), vec![[0.0, 100.0]]);
        let s = Scanner::new(&a, 5.0);
        let f = s.free(50.0);
        assert_eq!(f.len(), 2);
        assert!(
            (f[0][0] - 5.0).abs() < 1e-9 && (f[0][1] - 35.0).abs() < 1e-9,
            "{f:?}"
        );
        // Just above the hole's top edge the rounded corner narrows the gap:
        // at y = 62 the corner (40, 60) keeps x within sqrt(25 - 4) of 40 blocked.
        let f = s.free(62.0);
        let w = 21f64.sqrt();
        assert!((f[0][1] - (40.0 - w)).abs() < 1e-9, "{f:?}");
        assert!(s.free(2.0).is_empty());
    }

    #[test]
    fn hole_blocked_grows_by_margin() {
        let a = square_with_hole();
        let s = Scanner::new(&a, 3.0);
        assert_eq!(s.hole_blocked(50.0), vec![[37.0, 63.0]]);
        assert!(s.hole_blocked(10.0).is_empty());
        assert!(!s.point_clear_of_holes([38.0, 50.0], 0.0));
        assert!(s.point_clear_of_holes([36.0, 50.0], 0.0));
    }

    #[test]
    fn interval_algebra() {
        assert_eq!(
            union(vec![[3.0, 4.0], [0.0, 2.0], [1.0, 3.5]]),
            vec![[0.0, 4.0]]
        );
        assert_eq!(
            subtract(&[[0.0, 10.0]], &[[2.0, 3.0], [5.0, 12.0]]),
            vec![[0.0, 2.0], [3.0, 5.0]]
        );
        assert_eq!(
            intersect(&[[0.0, 10.0]], &[[2.0, 3.0], [5.0, 12.0]]),
            vec![[2.0, 3.0], [5.0, 10.0]]
        );
    }
}
