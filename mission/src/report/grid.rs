//! The depth grid of a survey report: reduced soundings in a local metric
//! frame, a lattice of cells a quarter swath wide, a depth per sounded cell
//! from a weighted plane fit, and the coverage and gaps of the area.
//!
//! A cell is *sounded* when a healthy sounding lies within half a swath of
//! its centre (the footprint of one ping reaches it). Its depth is the
//! value at the centre of a weighted least-squares plane
//! `z = a + b dx + c dy` through the reduced depths within one swath of the
//! centre (so both neighbouring lines, a swath apart, take part), weights
//! Gaussian in distance with sigma a quarter swath, and the slopes ridge
//! regularised (`RIDGE` times the total weight added to the two slope
//! terms of the normal equations, in coordinates scaled by the swath;
//! well under a centimetre where the soundings span two dimensions).
//!
//! Where the near soundings lie on one line in effect (their spread across
//! the weakest direction under `WEAK_SPREAD` swaths: a cell beside a gap or
//! beyond the last line, or on a line whose neighbours weigh next to
//! nothing), the near window cannot tell the slope across, and a plane
//! through them would be flat or tipped by noise: a cell 3 m beside a line
//! on a slope of 0.1 would be 0.3 m off. There the slopes come from a
//! plane fit of a wider window (`WIDE_REACH`, `WIDE_SIGMA`: the lines on
//! either side), and the depth is the near soundings' weighted mean
//! carried to the centre along those slopes. When the wider window is one
//! line too (a lone line), its ridge takes the slope across to zero: the
//! weighted mean across the line, a line fit along it.
//!
//! The error of the fit is its curvature: a plane through two lines a
//! swath apart misses a bottom of curvature `k` by up to `k s^2 / 8` midway
//! between them: 76 mm for sand waves 0.15 m high and 25 m long with their
//! crests along lines 8 m apart, on a crest or in a trough (35 mm RMS over
//! the cells in the tests, which measure it on analytic seabeds).
//!
//! Soundings are bucketed in a grid of squares one swath wide (counting
//! sort into one array), so a cell looks at the 9 buckets around it (25 for
//! the wider window).

use crate::geo::Geo;
use crate::geo::LocalFrame;
use crate::sounding::Sounding;
use crate::survey::area::{to_geo, to_local, Area, P2};

/// Ridge term on the slopes, relative to the total weight.
pub const RIDGE: f64 = 1e-3;

/// Below this spread (standard deviation, swaths) of the near soundings
/// across their weakest direction, the near window cannot tell a slope.
pub const WEAK_SPREAD: f64 = 0.15;
/// The window the slopes then come from: reach and sigma, swaths.
pub const WIDE_REACH: f64 = 2.0;
pub const WIDE_SIGMA: f64 = 0.5;

/// The most cells a grid may have (a swath far too small for the area).
pub const MAX_CELLS: usize = 20_000_000;

/// One reduced sounding in the local frame: east, north, depth (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// The lattice: `cols` by `rows` cells of `cell` metres, the lower left
/// corner at (`xll`, `yll`), both multiples of `cell`. Row 0 is the
/// southernmost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    pub xll: f64,
    pub yll: f64,
    pub cell: f64,
    pub cols: usize,
    pub rows: usize,
}

impl Lattice {
    /// The lattice over `bbox` (`[min_x, min_y, max_x, max_y]`), padded by
    /// one cell, its lines on multiples of `cell`.
    pub fn over(bbox: [f64; 4], cell: f64) -> Result<Self, String> {
        let x0 = (bbox[0] / cell).floor() - 1.0;
        let y0 = (bbox[1] / cell).floor() - 1.0;
        let x1 = (bbox[2] / cell).ceil() + 1.0;
        let y1 = (bbox[3] / cell).ceil() + 1.0;
        let cols = (x1 - x0).max(1.0);
        let rows = (y1 - y0).max(1.0);
        if cols * rows > MAX_CELLS as f64 {
            return Err(format!(
                "a grid of {cols} x {rows} cells of {cell} m: more than {MAX_CELLS} cells \
                 (is the swath right?)"
            ));
        }
        Ok(Self {
            xll: x0 * cell,
            yll: y0 * cell,
            cell,
            cols: cols as usize,
            rows: rows as usize,
        })
    }

    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Centre of cell (`col`, `row`).
    pub fn centre(&self, col: usize, row: usize) -> P2 {
        [
            self.xll + (col as f64 + 0.5) * self.cell,
            self.yll + (row as f64 + 0.5) * self.cell,
        ]
    }

    /// Centre of the cell of index `i` (`row * cols + col`).
    pub fn centre_of(&self, i: usize) -> P2 {
        self.centre(i % self.cols, i / self.cols)
    }
}

/// Points bucketed by squares of `size` metres over a lattice's extent.
struct Buckets {
    x0: f64,
    y0: f64,
    size: f64,
    nx: usize,
    ny: usize,
    /// `start[b]..start[b + 1]` are bucket b's points in `pts`.
    start: Vec<u32>,
    pts: Vec<Point>,
}

impl Buckets {
    fn new(points: &[Point], lat: &Lattice, size: f64) -> Self {
        // Soundings up to the widest window's reach beyond the lattice count.
        let margin = WIDE_REACH * size;
        let x0 = lat.xll - margin;
        let y0 = lat.yll - margin;
        let nx = ((lat.cols as f64 * lat.cell + 2.0 * margin) / size).ceil() as usize + 1;
        let ny = ((lat.rows as f64 * lat.cell + 2.0 * margin) / size).ceil() as usize + 1;
        let key = |p: &Point| -> Option<usize> {
            let bx = ((p.x - x0) / size).floor();
            let by = ((p.y - y0) / size).floor();
            (bx >= 0.0 && by >= 0.0 && (bx as usize) < nx && (by as usize) < ny)
                .then(|| by as usize * nx + bx as usize)
        };
        let mut count = vec![0u32; nx * ny + 1];
        for p in points {
            if let Some(k) = key(p) {
                count[k + 1] += 1;
            }
        }
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let start = count.clone();
        let mut fill = count;
        let mut pts = vec![
            Point {
                x: 0.0,
                y: 0.0,
                z: 0.0
            };
            start[nx * ny] as usize
        ];
        for p in points {
            if let Some(k) = key(p) {
                pts[fill[k] as usize] = *p;
                fill[k] += 1;
            }
        }
        Self {
            x0,
            y0,
            size,
            nx,
            ny,
            start,
            pts,
        }
    }

    /// Calls `f` with every point of the buckets within `reach` of `c`
    /// (a square of them; the caller checks the distance).
    fn around(&self, c: P2, reach: f64, mut f: impl FnMut(&Point)) {
        let span = (reach / self.size).ceil() as isize;
        let bx = ((c[0] - self.x0) / self.size).floor() as isize;
        let by = ((c[1] - self.y0) / self.size).floor() as isize;
        for y in by - span..=by + span {
            if y < 0 || y as usize >= self.ny {
                continue;
            }
            let x_lo = (bx - span).max(0) as usize;
            let x_hi = (bx + span).min(self.nx as isize - 1);
            if x_hi < 0 || x_lo as isize > x_hi {
                continue;
            }
            // Buckets of a row are consecutive: one slice for the row.
            let row = y as usize * self.nx;
            let (a, b) = (self.start[row + x_lo], self.start[row + x_hi as usize + 1]);
            for p in &self.pts[a as usize..b as usize] {
                f(p);
            }
        }
    }
}

/// What the grid holds per cell.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthGrid {
    pub lattice: Lattice,
    /// Per cell (row-major, row 0 south): the depth, when sounded.
    pub depth: Vec<Option<f64>>,
    /// Per cell: the centre lies inside the area (or, with no area, inside
    /// the soundings' extent).
    pub inside: Vec<bool>,
}

/// Weighted sums of the normal equations of a plane in (1, u, v), with
/// u, v the offsets from the centre in swaths.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    s: f64,
    su: f64,
    sv: f64,
    suu: f64,
    suv: f64,
    svv: f64,
    sz: f64,
    suz: f64,
    svz: f64,
    /// A sounding within half a swath.
    sounded: bool,
}

impl Sums {
    fn gather(b: &Buckets, c: P2, swath: f64, reach: f64, sigma: f64) -> Self {
        let half2 = (swath / 2.0) * (swath / 2.0);
        let reach2 = reach * reach;
        let k = -1.0 / (2.0 * sigma * sigma);
        let mut m = Sums::default();
        b.around(c, reach, |p| {
            let dx = p.x - c[0];
            let dy = p.y - c[1];
            let d2 = dx * dx + dy * dy;
            if d2 > reach2 {
                return;
            }
            m.sounded |= d2 <= half2;
            let w = (k * d2).exp();
            let (u, v) = (dx / swath, dy / swath);
            m.s += w;
            m.su += w * u;
            m.sv += w * v;
            m.suu += w * u * u;
            m.suv += w * u * v;
            m.svv += w * v * v;
            m.sz += w * p.z;
            m.suz += w * u * p.z;
            m.svz += w * v * p.z;
        });
        m
    }

    /// The smallest weighted variance of the positions along any
    /// direction, swaths squared: how well the soundings tell a slope.
    fn weakest_variance(&self) -> f64 {
        let (mu, mv) = (self.su / self.s, self.sv / self.s);
        let a = self.suu / self.s - mu * mu;
        let b = self.suv / self.s - mu * mv;
        let d = self.svv / self.s - mv * mv;
        let half_tr = (a + d) / 2.0;
        half_tr - (half_tr * half_tr - (a * d - b * b)).max(0.0).sqrt()
    }

    /// The ridge-regularised plane (a, b, c); None when singular.
    fn plane(&self) -> Option<[f64; 3]> {
        let r = RIDGE * self.s;
        let m = [
            [self.s, self.su, self.sv],
            [self.su, self.suu + r, self.suv],
            [self.sv, self.suv, self.svv + r],
        ];
        solve3(m, [self.sz, self.suz, self.svz]).filter(|x| x.iter().all(|v| v.is_finite()))
    }
}

/// The depth at `c` (see the module docs); `None` when no sounding lies
/// within half a swath.
fn fit_at(b: &Buckets, c: P2, swath: f64) -> Option<f64> {
    let near = Sums::gather(b, c, swath, swath, swath / 4.0);
    if !near.sounded || near.s <= 0.0 {
        return None;
    }
    if near.weakest_variance() >= WEAK_SPREAD * WEAK_SPREAD {
        return Some(near.plane().map_or(near.sz / near.s, |x| x[0]));
    }
    // One line, in effect: the slopes from the wider window, the level
    // from the near soundings carried to the centre along them.
    let wide = Sums::gather(b, c, swath, WIDE_REACH * swath, WIDE_SIGMA * swath);
    let (gu, gv) = wide.plane().map_or((0.0, 0.0), |x| (x[1], x[2]));
    Some((near.sz - gu * near.su - gv * near.sv) / near.s)
}

/// Solves a symmetric 3 x 3 system by Cramer's rule; `None` when singular.
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    let scale = m[0][0] * m[1][1] * m[2][2];
    if d.is_nan() || d.abs() <= 1e-12 * scale.abs() {
        return None;
    }
    let mut out = [0.0; 3];
    for (j, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for i in 0..3 {
            a[i][j] = r[i];
        }
        *o = det(a) / d;
    }
    Some(out)
}

/// The origin of the report's frame: the area's centroid, else the mean of
/// the healthy soundings rounded to 1e-4 degree (the same soundings always
/// give the same grid).
pub fn origin(area: Option<&crate::survey::area::GeoArea>, soundings: &[Sounding]) -> Option<Geo> {
    if let Some(c) = area.and_then(|a| a.centroid()) {
        return Some(c);
    }
    let healthy: Vec<&Sounding> = soundings.iter().filter(|s| s.healthy).collect();
    if healthy.is_empty() {
        return None;
    }
    let n = healthy.len() as f64;
    // Integer sums: exact and independent of order.
    let lat: i64 = healthy.iter().map(|s| i64::from(s.lat_e7)).sum();
    let lon: i64 = healthy.iter().map(|s| i64::from(s.lon_e7)).sum();
    let round = |sum: i64| ((sum as f64 / n) * 1e-3).round() * 1e-4;
    Some(Geo::new(round(lat), round(lon), 0.0))
}

/// The healthy soundings reduced into `frame`.
pub fn reduce(frame: &LocalFrame, soundings: &[Sounding], draft_m: f64) -> Vec<Point> {
    soundings
        .iter()
        .filter(|s| s.healthy)
        .filter_map(|s| {
            let z = s.depth_m(draft_m);
            let g = Geo::checked(s.lat_deg(), s.lon_deg(), 0.0).ok()?;
            let p = to_local(frame, g);
            z.is_finite().then_some(Point {
                x: p[0],
                y: p[1],
                z,
            })
        })
        .collect()
}

fn bbox_of(points: &[Point]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in points {
        b[0] = b[0].min(p.x);
        b[1] = b[1].min(p.y);
        b[2] = b[2].max(p.x);
        b[3] = b[3].max(p.y);
    }
    b
}

/// Builds the grid of `points` over the area (or over the points' extent).
pub fn build(points: &[Point], area: Option<&Area>, swath: f64) -> Result<DepthGrid, String> {
    let cell = swath / 4.0;
    let sounded_box = bbox_of(points);
    let bbox = match area {
        Some(a) => a.bbox(),
        None => sounded_box,
    };
    if !bbox.iter().all(|v| v.is_finite()) {
        return Err("no healthy soundings to grid".into());
    }
    let lattice = Lattice::over(bbox, cell)?;
    let buckets = Buckets::new(points, &lattice, swath);
    let n = lattice.len();
    let mut depth = Vec::with_capacity(n);
    let mut inside = Vec::with_capacity(n);
    for i in 0..n {
        let c = lattice.centre_of(i);
        let is_in = match area {
            Some(a) => a.contains(c),
            None => {
                c[0] >= sounded_box[0]
                    && c[0] <= sounded_box[2]
                    && c[1] >= sounded_box[1]
                    && c[1] <= sounded_box[3]
            }
        };
        inside.push(is_in);
        depth.push(fit_at(&buckets, c, swath));
    }
    Ok(DepthGrid {
        lattice,
        depth,
        inside,
    })
}

impl DepthGrid {
    /// The depth a cell shows: sounded, and inside the area when there is
    /// one (outside it the grid is NODATA).
    pub fn shown(&self, i: usize, has_area: bool) -> Option<f64> {
        if has_area && !self.inside[i] {
            None
        } else {
            self.depth[i]
        }
    }
}

/// Coverage of the area's cells and its gaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    pub inside_cells: usize,
    pub sounded_cells: usize,
    /// Cells inside, unsounded.
    pub gap: Vec<bool>,
    pub gap_cells: usize,
    /// The largest connected gap (4-neighbours): its cells.
    pub largest: Vec<usize>,
}

impl Coverage {
    pub fn percent(&self) -> f64 {
        if self.inside_cells == 0 {
            0.0
        } else {
            100.0 * self.sounded_cells as f64 / self.inside_cells as f64
        }
    }
}

pub fn coverage(g: &DepthGrid) -> Coverage {
    let n = g.lattice.len();
    let gap: Vec<bool> = (0..n)
        .map(|i| g.inside[i] && g.depth[i].is_none())
        .collect();
    let inside_cells = g.inside.iter().filter(|&&b| b).count();
    let gap_cells = gap.iter().filter(|&&b| b).count();
    // Connected components, flood fill with an explicit stack.
    let (cols, rows) = (g.lattice.cols, g.lattice.rows);
    let mut seen = vec![false; n];
    let mut largest: Vec<usize> = Vec::new();
    let mut stack = Vec::new();
    for s in 0..n {
        if !gap[s] || seen[s] {
            continue;
        }
        let mut comp = Vec::new();
        seen[s] = true;
        stack.push(s);
        while let Some(i) = stack.pop() {
            comp.push(i);
            let (c, r) = (i % cols, i / cols);
            let mut visit = |j: usize| {
                if gap[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < cols {
                visit(i + 1);
            }
            if r > 0 {
                visit(i - cols);
            }
            if r + 1 < rows {
                visit(i + cols);
            }
        }
        if comp.len() > largest.len() {
            largest = comp;
        }
    }
    largest.sort_unstable();
    Coverage {
        inside_cells,
        sounded_cells: inside_cells - gap_cells,
        gap,
        gap_cells,
        largest,
    }
}

/// The mean centre of some cells, in WGS84.
pub fn cells_centre(l: &Lattice, frame: &LocalFrame, cells: &[usize]) -> Option<Geo> {
    if cells.is_empty() {
        return None;
    }
    let (mut x, mut y) = (0.0, 0.0);
    for &i in cells {
        let c = l.centre_of(i);
        x += c[0];
        y += c[1];
    }
    let n = cells.len() as f64;
    Some(to_geo(frame, [x / n, y / n]))
}

/// The grid's errors against a true depth.
#[derive(Debug, Clone, PartialEq)]
pub struct Errors {
    /// Per cell: grid minus truth, for the cells shown.
    pub per_cell: Vec<Option<f64>>,
    pub count: usize,
    pub rms: f64,
    pub max_abs: f64,
    pub p95_abs: f64,
    pub mean: f64,
}

pub fn errors(
    g: &DepthGrid,
    frame: &LocalFrame,
    has_area: bool,
    truth: &dyn Fn(Geo) -> f64,
) -> Errors {
    let per_cell: Vec<Option<f64>> = (0..g.lattice.len())
        .map(|i| {
            let d = g.shown(i, has_area)?;
            let t = truth(to_geo(frame, g.lattice.centre_of(i)));
            t.is_finite().then_some(d - t)
        })
        .collect();
    let e: Vec<f64> = per_cell.iter().flatten().copied().collect();
    let count = e.len();
    if count == 0 {
        return Errors {
            per_cell,
            count,
            rms: f64::NAN,
            max_abs: f64::NAN,
            p95_abs: f64::NAN,
            mean: f64::NAN,
        };
    }
    let n = count as f64;
    let mut abs: Vec<f64> = e.iter().map(|v| v.abs()).collect();
    abs.sort_by(f64::total_cmp);
    Errors {
        rms: (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
        max_abs: abs[count - 1],
        p95_abs: percentile(&abs, 0.95),
        mean: e.iter().sum::<f64>() / n,
        count,
        per_cell,
    }
}

/// The `q` quantile of sorted values (nearest rank).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A smooth seabed: a plane of slope 0.15 east and 0.05 north, a broad
    /// hump, and sand waves 0.15 m high, 25 m long, crests across the
    /// lines and oblique.
    fn seabed(x: f64, y: f64) -> f64 {
        let k = std::f64::consts::TAU / 25.0;
        12.0 + 0.15 * x
            + 0.05 * y
            + 2.0 * (-((x - 20.0).powi(2) + (y + 30.0).powi(2)) / (2.0 * 60.0f64.powi(2))).exp()
            + 0.15 * (k * y).sin()
            + 0.15 * (k * (0.6 * x + 0.8 * y)).cos()
    }

    /// The worst case for lines north-south: sand waves with their crests
    /// along the lines, on the steepest slope.
    fn ridged(x: f64, y: f64) -> f64 {
        let k = std::f64::consts::TAU / 25.0;
        10.0 + 0.15 * x + 0.15 * (k * x).sin() + 0.02 * y
    }

    /// Lines north-south `spacing` apart over [-w, w] x [-h, h], a ping
    /// every 0.4 m, positions jittered by 0.1 m, depth noise 0.02 m.
    fn lines(spacing: f64, w: f64, h: f64, skip: Option<usize>, seed: u64) -> Vec<Point> {
        lines_over(seabed, spacing, w, h, skip, seed)
    }

    fn lines_over(
        bed: fn(f64, f64) -> f64,
        spacing: f64,
        w: f64,
        h: f64,
        skip: Option<usize>,
        seed: u64,
    ) -> Vec<Point> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::new();
        let n = (2.0 * w / spacing).round() as usize;
        for line in 0..=n {
            if Some(line) == skip {
                continue;
            }
            let x0 = -w + line as f64 * spacing;
            let mut y = -h;
            while y <= h {
                let x = x0 + rng.gen_range(-0.1..0.1);
                let yy = y + rng.gen_range(-0.1..0.1);
                let noise: f64 =
                    (0..4).map(|_| rng.gen_range(-0.02..0.02)).sum::<f64>() / 4.0 * 3.0;
                pts.push(Point {
                    x,
                    y: yy,
                    z: bed(x, yy) + noise,
                });
                y += 0.4;
            }
        }
        pts
    }

    fn square(half: f64) -> Area {
        Area::new(vec![crate::survey::area::Polygon {
            exterior: vec![[-half, -half], [half, -half], [half, half], [-half, half]],
            holes: vec![],
        }])
        .unwrap()
    }

    /// RMS and max |error| of a grid against `bed`, over the cells shown.
    fn grid_error(g: &DepthGrid, bed: fn(f64, f64) -> f64) -> (usize, f64, f64) {
        let mut e = Vec::new();
        for i in 0..g.lattice.len() {
            if let Some(d) = g.shown(i, true) {
                let c = g.lattice.centre_of(i);
                e.push(d - bed(c[0], c[1]));
            }
        }
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        let max = e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (e.len(), rms, max)
    }

    #[test]
    fn the_grid_matches_a_smooth_seabed_to_centimetres() {
        let area = square(116.0);
        // The worst orientation first: crests along the lines, where the
        // plane between two lines cannot see the wave's curvature.
        let g = build(
            &lines_over(ridged, 8.0, 120.0, 120.0, None, 3),
            Some(&area),
            8.0,
        )
        .unwrap();
        let (n, rms, max) = grid_error(&g, ridged);
        eprintln!("grid vs crests along the lines: {n} cells, RMS {rms:.4} m, max {max:.4} m");
        assert!(rms < 0.06, "RMS {rms}");
        assert!(max < 0.1, "max {max}");
        let pts = lines(8.0, 120.0, 120.0, None, 1);
        let g = build(&pts, Some(&area), 8.0).unwrap();
        assert_eq!(g.lattice.cell, 2.0);
        let (n, rms, max) = grid_error(&g, seabed);
        eprintln!("grid vs seabed: {n} cells, RMS {rms:.4} m, max {max:.4} m");
        assert!(n > 13_000, "{n}");
        assert!(rms < 0.05, "RMS {rms}");
        assert!(max < 0.15, "max {max}");
        let c = coverage(&g);
        assert_eq!(c.gap_cells, 0);
        assert!((c.percent() - 100.0).abs() < 1e-9);
    }

    #[test]
    fn a_missing_line_is_a_gap_of_its_length() {
        // Lines 8 m apart, the one at x = 0 not sailed: the strip where no
        // sounding is within 4 m is a gap along the whole line.
        let pts = lines(8.0, 40.0, 40.0, Some(5), 2);
        let area = square(36.0);
        let g = build(&pts, Some(&area), 8.0).unwrap();
        let c = coverage(&g);
        assert!(c.gap_cells > 0);
        // 4 of the 36 cells of a row (centres at |x| = 1, 3 m) are more than
        // half a swath from both neighbours.
        assert!(
            (c.percent() - 100.0 * 32.0 / 36.0).abs() < 0.5,
            "{}",
            c.percent()
        );
        // Every gap cell lies on the missing line's strip and the gaps are
        // one component running the length of the area.
        for (i, &gap) in c.gap.iter().enumerate() {
            if gap {
                let p = g.lattice.centre_of(i);
                assert!(p[0].abs() < 4.0, "gap at {p:?}");
            }
        }
        assert_eq!(c.largest.len(), c.gap_cells);
        // The cells beside the gap are sounded by one line: their depth
        // follows the slope across from the lines beyond (0.15 here), not
        // the flat level of the one line.
        let (n, rms, max) = grid_error(&g, seabed);
        eprintln!("grid beside a gap: {n} cells, RMS {rms:.4} m, max {max:.4} m");
        assert!(rms < 0.05 && max < 0.15, "RMS {rms}, max {max}");
        let ys: Vec<f64> = c
            .largest
            .iter()
            .map(|&i| g.lattice.centre_of(i)[1])
            .collect();
        let span = ys.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
            - ys.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        assert!(span > 68.0, "gap spans {span} m");
        // Without the gap, full coverage.
        let full = build(&lines(8.0, 40.0, 40.0, None, 2), Some(&area), 8.0).unwrap();
        assert_eq!(coverage(&full).gap_cells, 0);
    }

    #[test]
    fn the_lattice_is_on_multiples_of_the_cell_and_padded() {
        let l = Lattice::over([-3.1, 5.2, 10.9, 7.0], 2.0).unwrap();
        assert_eq!((l.xll, l.yll), (-6.0, 2.0));
        assert_eq!((l.cols, l.rows), (10, 4));
        assert!(Lattice::over([0.0, 0.0, 1e6, 1e6], 0.1).is_err());
    }

    #[test]
    fn soundings_on_one_line_give_the_line_not_a_tipped_plane() {
        let pts: Vec<Point> = (0..100)
            .map(|k| Point {
                x: 0.0,
                y: k as f64 * 0.4,
                z: 5.0 + 0.1 * k as f64 * 0.4 + if k % 2 == 0 { 0.01 } else { -0.01 },
            })
            .collect();
        let g = build(&pts, None, 8.0).unwrap();
        for i in 0..g.lattice.len() {
            if let Some(d) = g.depth[i] {
                let c = g.lattice.centre_of(i);
                let truth = 5.0 + 0.1 * c[1];
                assert!((d - truth).abs() < 0.03, "{c:?}: {d} vs {truth}");
            }
        }
    }
}
