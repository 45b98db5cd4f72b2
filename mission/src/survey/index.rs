//! A uniform grid over an area's boundary edges, so that point-in-area and
//! distance-to-shore queries on coastlines of thousands of vertices look
//! at the few edges nearby instead of all of them.

use super::area::{dist, point_segment_distance, Edge, P2};

/// Edges bucketed by the grid cells they pass through.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EdgeIndex {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl EdgeIndex {
    pub fn new(edges: &[Edge]) -> Self {
        if edges.is_empty() {
            return Self::default();
        }
        let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for e in edges {
            for p in [e.a, e.b] {
                b[0] = b[0].min(p[0]);
                b[1] = b[1].min(p[1]);
                b[2] = b[2].max(p[0]);
                b[3] = b[3].max(p[1]);
            }
        }
        let (w, h) = ((b[2] - b[0]).max(1e-6), (b[3] - b[1]).max(1e-6));
        // About two edges per cell on average, at most 512 cells a side.
        let cell = ((w * h) / (edges.len() as f64 / 2.0).max(1.0))
            .sqrt()
            .max(w.max(h) / 512.0)
            .max(1e-3);
        let nx = ((w / cell).ceil() as usize).max(1);
        let ny = ((h / cell).ceil() as usize).max(1);
        let mut idx = Self {
            x0: b[0],
            y0: b[1],
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        };
        for (k, e) in edges.iter().enumerate() {
            // Walk the edge in steps of at most half a cell and register
            // the cells of each step's bounding box: every cell the edge
            // passes through is among them.
            let n = (dist(e.a, e.b) / (cell / 2.0)).ceil().max(1.0) as usize;
            let mut last = usize::MAX;
            for s in 0..n {
                let (t0, t1) = (s as f64 / n as f64, (s + 1) as f64 / n as f64);
                let p = lerp(e.a, e.b, t0);
                let q = lerp(e.a, e.b, t1);
                let (i0, j0) = idx.cell_of([p[0].min(q[0]), p[1].min(q[1])]);
                let (i1, j1) = idx.cell_of([p[0].max(q[0]), p[1].max(q[1])]);
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        let c = j * nx + i;
                        if c != last && idx.cells[c].last() != Some(&(k as u32)) {
                            idx.cells[c].push(k as u32);
                        }
                        last = c;
                    }
                }
            }
        }
        for c in &mut idx.cells {
            c.sort_unstable();
            c.dedup();
        }
        idx
    }

    fn cell_of(&self, p: P2) -> (usize, usize) {
        let i = ((p[0] - self.x0) / self.cell).floor();
        let j = ((p[1] - self.y0) / self.cell).floor();
        (
            (i.max(0.0) as usize).min(self.nx - 1),
            (j.max(0.0) as usize).min(self.ny - 1),
        )
    }

    /// Even-odd containment: edges crossed by the ray from `p` towards +x.
    pub fn contains(&self, edges: &[Edge], p: P2) -> bool {
        if self.cells.is_empty()
            || p[1] < self.y0
            || p[1] > self.y0 + self.ny as f64 * self.cell
            || p[0] > self.x0 + self.nx as f64 * self.cell
        {
            return false;
        }
        let (i0, j) = self.cell_of(p);
        let mut inside = false;
        for i in i0..self.nx {
            for &k in &self.cells[j * self.nx + i] {
                let e = &edges[k as usize];
                if (e.a[1] > p[1]) != (e.b[1] > p[1]) {
                    let x = e.a[0] + (p[1] - e.a[1]) * (e.b[0] - e.a[0]) / (e.b[1] - e.a[1]);
                    // Count each crossing once: in the cell that holds it.
                    if x > p[0] && self.cell_of([x, p[1]]).0 == i {
                        inside = !inside;
                    }
                }
            }
        }
        inside
    }

    /// Distance from `p` to the nearest edge, or `cap` if none is nearer.
    pub fn distance_within(&self, edges: &[Edge], p: P2, cap: f64) -> f64 {
        if self.cells.is_empty() {
            return cap;
        }
        let (i0, j0) = self.cell_of([p[0] - cap, p[1] - cap]);
        let (i1, j1) = self.cell_of([p[0] + cap, p[1] + cap]);
        let mut best = cap;
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &k in &self.cells[j * self.nx + i] {
                    let e = &edges[k as usize];
                    best = best.min(point_segment_distance(p, e.a, e.b));
                }
            }
        }
        best
    }

    /// Distance from `p` to the nearest edge.
    pub fn distance(&self, edges: &[Edge], p: P2) -> f64 {
        let span = (self.nx.max(self.ny) as f64) * self.cell;
        let mut r = self.cell;
        loop {
            let d = self.distance_within(edges, p, r);
            if d < r {
                return d;
            }
            if r > 4.0 * span + dist(p, [self.x0, self.y0]) {
                return edges
                    .iter()
                    .map(|e| point_segment_distance(p, e.a, e.b))
                    .fold(f64::INFINITY, f64::min);
            }
            r *= 2.0;
        }
    }

    /// Indices of edges that may come within `pad` of the segment `a`-`b`
    /// (a superset).
    pub fn near_segment(&self, a: P2, b: P2, pad: f64, out: &mut Vec<u32>) {
        out.clear();
        if self.cells.is_empty() {
            return;
        }
        let n = (dist(a, b) / (self.cell / 2.0)).ceil().max(1.0) as usize;
        for s in 0..n {
            let p = lerp(a, b, s as f64 / n as f64);
            let q = lerp(a, b, (s + 1) as f64 / n as f64);
            let (i0, j0) = self.cell_of([p[0].min(q[0]) - pad, p[1].min(q[1]) - pad]);
            let (i1, j1) = self.cell_of([p[0].max(q[0]) + pad, p[1].max(q[1]) + pad]);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    out.extend_from_slice(&self.cells[j * self.nx + i]);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

fn lerp(a: P2, b: P2, t: f64) -> P2 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}
