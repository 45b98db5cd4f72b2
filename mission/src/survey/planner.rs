//! The lawnmower planner: bands of run lines over an area, cells where the
//! area's shape splits them, turns a boat (or a formation) can sail, and
//! the order that joins it all into one path.
//!
//! Everything happens in a frame rotated so that run lines are along +x;
//! the result is rotated back. The formation is N boats abreast at the line
//! spacing around a virtual leader: one pass of the leader sweeps N
//! adjacent lines, and the leader turns on a radius large enough that the
//! innermost boat still turns at the boat's minimum radius and the
//! boats' speeds stay within the minimum and maximum.

use std::f64::consts::PI;

use super::area::{Area, P2};
use super::dubins;
use super::path::{Path, Piece, Pose, Role};
use super::scan::{intersect, subtract, union, Scanner, Span};

/// Where turns may go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TurnMode {
    /// Run lines span the area; turns are sailed beyond its edge (fig. 3.1a).
    Outside,
    /// Run lines end early enough that every turn stays inside (fig. 3.1b).
    Inside,
}

/// What to do where the spacing between consecutive passes is less than
/// twice the turn radius.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NarrowTurns {
    /// Visit passes in an interleaved order so that consecutive passes are
    /// at least two radii apart.
    Skip,
    /// Keep the order and sail a bulb (omega) turn.
    Bulb,
}

/// The run line direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Angle {
    /// Bearing of the run lines, degrees clockwise from north.
    Bearing(f64),
    /// Search bearings 0..180 in 1 degree steps for the fewest passes, then
    /// the shortest total run length.
    Auto,
}

/// Speeds of the boats, m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speeds {
    /// Survey speed on run lines.
    pub cruise: f64,
    /// Below this a boat drifts out of formation (seed sec. 2.1.3).
    pub min: f64,
    /// The boats' top speed.
    pub max: f64,
}

impl Default for Speeds {
    /// AAUSHIP-sized boats: survey at 1.5 m/s, steer reliably above
    /// 0.5 m/s, at most 2.5 m/s.
    fn default() -> Self {
        Self {
            cruise: 1.5,
            min: 0.5,
            max: 2.5,
        }
    }
}

/// Default minimum turn radius of one boat, m (SPEC section 8: set by the
/// boat's dynamics; a 1.1 m boat at survey speed turns on about 5 m).
pub const DEFAULT_TURN_RADIUS_M: f64 = 5.0;

/// Everything the planner needs besides the area.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Distance between adjacent run lines, m.
    pub spacing_m: f64,
    pub angle: Angle,
    /// Minimum turn radius of one boat, m.
    pub turn_radius_m: f64,
    pub turns: TurnMode,
    pub narrow: NarrowTurns,
    /// Distance kept from the shore and from holes, m.
    pub margin_m: f64,
    /// Boats abreast in the formation (1 for a single boat).
    pub ships: usize,
    pub speeds: Speeds,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            spacing_m: 10.0,
            angle: Angle::Auto,
            turn_radius_m: DEFAULT_TURN_RADIUS_M,
            turns: TurnMode::Outside,
            narrow: NarrowTurns::Skip,
            margin_m: 0.0,
            ships: 1,
            speeds: Speeds::default(),
        }
    }
}

/// Why no plan was made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("line spacing must be a positive number of metres, got {0}")]
    Spacing(f64),
    #[error("turn radius must be a positive number of metres, got {0}")]
    TurnRadius(f64),
    #[error("margin must be zero or a positive number of metres, got {0}")]
    Margin(f64),
    #[error("the number of ships must be 1 to 64, got {0}")]
    Ships(usize),
    #[error("bearing must be a finite number of degrees, got {0}")]
    Bearing(f64),
    #[error(
        "speeds must satisfy 0 < min <= cruise <= max, got min {min}, cruise {cruise}, max {max}"
    )]
    Speeds { min: f64, cruise: f64, max: f64 },
    #[error("nothing to survey: the area is narrower than the margin or the formation")]
    NothingToSurvey,
}

/// The planned survey in the local plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Bearing of the run lines, degrees clockwise from north.
    pub bearing_deg: f64,
    pub spacing_m: f64,
    /// Turn radius of the formation's reference point (the single boat's
    /// radius when there is one boat), m.
    pub leader_radius_m: f64,
    /// Leader speed on run lines and in turns and transits, m/s.
    pub cruise_speed_m_s: f64,
    pub turn_speed_m_s: f64,
    /// Lateral offsets of the boats, m to the left of the leader's heading.
    pub offsets_m: Vec<f64>,
    /// The leader's path (the boat's, for one boat).
    pub leader: Path,
    /// Number of cells the area was decomposed into.
    pub cells: usize,
    /// Passes left out because no turn into them fits (inside turns only).
    pub dropped_passes: usize,
    /// Things the operator should look at (e.g. a transit that could not be
    /// kept inside the area).
    pub warnings: Vec<String>,
}

impl Plan {
    /// Each boat's path: the leader's offset by the boat's slot.
    pub fn boat_paths(&self) -> Vec<Path> {
        self.offsets_m
            .iter()
            .map(|d| self.leader.offset(*d))
            .collect()
    }

    /// Every boat's run lines, as start and end points.
    pub fn run_lines(&self) -> Vec<[P2; 2]> {
        let mut out = Vec::new();
        for d in &self.offsets_m {
            for (p, role) in &self.leader.pieces {
                if *role == Role::Run {
                    let q = p.offset(*d);
                    out.push([q.start().p, q.end().p]);
                }
            }
        }
        out
    }

    /// Smallest turn radius any boat sails, m.
    pub fn min_boat_radius(&self) -> f64 {
        self.boat_paths()
            .iter()
            .map(Path::min_radius)
            .fold(f64::INFINITY, f64::min)
    }
}

impl Params {
    fn validate(&self) -> Result<(), PlanError> {
        if !(self.spacing_m.is_finite() && self.spacing_m > 0.0) {
            return Err(PlanError::Spacing(self.spacing_m));
        }
        if !(self.turn_radius_m.is_finite() && self.turn_radius_m > 0.0) {
            return Err(PlanError::TurnRadius(self.turn_radius_m));
        }
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return Err(PlanError::Margin(self.margin_m));
        }
        if !(1..=64).contains(&self.ships) {
            return Err(PlanError::Ships(self.ships));
        }
        if let Angle::Bearing(b) = self.angle {
            if !b.is_finite() {
                return Err(PlanError::Bearing(b));
            }
        }
        let s = self.speeds;
        if !(s.min > 0.0 && s.min <= s.cruise && s.cruise <= s.max && s.max.is_finite()) {
            return Err(PlanError::Speeds {
                min: s.min,
                cruise: s.cruise,
                max: s.max,
            });
        }
        Ok(())
    }

    /// Half the formation's width: the innermost boat's offset, m.
    fn half_width(&self) -> f64 {
        (self.ships as f64 - 1.0) * self.spacing_m / 2.0
    }

    /// The leader's turn radius and speed in turns. With a rigid formation
    /// turning about one centre, boat i moves at v_l (R_l + d_i) / R_l; the
    /// innermost boat needs R_l - h >= r_min and v >= v_min, the outermost
    /// v <= v_max, which needs R_l >= h (v_max + v_min) / (v_max - v_min).
    pub fn leader_turn(&self) -> (f64, f64) {
        let h = self.half_width();
        let s = self.speeds;
        let mut r = self.turn_radius_m + h;
        if h > 0.0 {
            if s.max > s.min {
                r = r.max(h * (s.max + s.min) / (s.max - s.min));
            } else {
                // Equal limits cannot be kept in any turn of a wide
                // formation; keep the geometry and clamp the speed below.
                r = r.max(h * 1e3);
            }
        }
        let v_low = s.min * r / (r - h);
        let v_high = s.max * r / (r + h);
        let v = s.cruise.max(v_low).min(v_high);
        (r, v)
    }
}

/// A run of the leader: band index and x-interval in the rotated frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pass {
    band: usize,
    span: Span,
}

/// Bands of N lines across the rotated area.
#[derive(Debug, Clone)]
struct Bands {
    y_base: f64,
    width: f64,
    count: usize,
    offsets: Vec<f64>,
}

impl Bands {
    fn new(area: &Area, p: &Params) -> Self {
        let b = area.bbox();
        let (y0, y1) = (b[1] + p.margin_m, b[3] - p.margin_m);
        let width = p.ships as f64 * p.spacing_m;
        let span = (y1 - y0).max(0.0);
        let count = ((span / width) - 1e-9).ceil().max(1.0) as usize;
        let y_base = (y0 + y1) / 2.0 - count as f64 * width / 2.0;
        let h = p.half_width();
        let offsets = (0..p.ships).map(|j| j as f64 * p.spacing_m - h).collect();
        Self {
            y_base,
            width,
            count,
            offsets,
        }
    }

    fn centre(&self, k: usize) -> f64 {
        self.y_base + (k as f64 + 0.5) * self.width
    }
}

/// The x-intervals one pass of band `k` must sail.
fn band_passes(scan: &Scanner, bands: &Bands, k: usize, mode: TurnMode, spacing: f64) -> Vec<Span> {
    let yc = bands.centre(k);
    let (lo, hi) = (yc - bands.width / 2.0, yc + bands.width / 2.0);
    // Where something in the band needs covering: scanlines at the band's
    // edges, at every vertex height within it and on a fine grid.
    let eps = 1e-7;
    let mut heights: Vec<f64> = vec![lo + eps, hi - eps];
    let n = ((bands.width / spacing) * 8.0).ceil() as usize;
    heights.extend((1..n).map(|i| lo + bands.width * i as f64 / n as f64));
    for e in scan.area().edges() {
        for y in [e.a[1], e.a[1] - scan.margin(), e.a[1] + scan.margin()] {
            if y > lo && y < hi {
                heights.push((y - eps).max(lo + eps));
                heights.push((y + eps).min(hi - eps));
            }
        }
    }
    let need = union(heights.iter().flat_map(|&y| scan.free(y)).collect());
    let tracks: Vec<f64> = bands.offsets.iter().map(|d| yc + d).collect();
    let spans = match mode {
        TurnMode::Outside => {
            let blocked = union(tracks.iter().flat_map(|&y| scan.hole_blocked(y)).collect());
            subtract(&need, &blocked)
        }
        TurnMode::Inside => tracks
            .iter()
            .fold(need, |acc, &y| intersect(&acc, &scan.free(y))),
    };
    spans.into_iter().filter(|s| s[1] - s[0] > 1e-3).collect()
}

/// Boustrophedon cells: maximal runs of passes in consecutive bands where
/// each pass overlaps exactly one pass of the next band and vice versa.
fn decompose(per_band: &[Vec<Span>]) -> Vec<Vec<Pass>> {
    let overlaps = |a: &Span, b: &Span| a[0] < b[1] && b[0] < a[1];
    let mut cells: Vec<Vec<Pass>> = Vec::new();
    // For each pass of the previous band, the cell it ends (if still open).
    let mut open: Vec<Option<usize>> = Vec::new();
    for (k, spans) in per_band.iter().enumerate() {
        let mut next_open = vec![None; spans.len()];
        for (i, s) in spans.iter().enumerate() {
            let prev: Vec<usize> = if k == 0 {
                vec![]
            } else {
                (0..per_band[k - 1].len())
                    .filter(|&j| overlaps(&per_band[k - 1][j], s))
                    .collect()
            };
            let continues = match prev.as_slice() {
                [j] => {
                    let forward = spans
                        .iter()
                        .filter(|t| overlaps(&per_band[k - 1][*j], t))
                        .count();
                    if forward == 1 {
                        open[*j]
                    } else {
                        None
                    }
                }
                _ => None,
            };
            let pass = Pass { band: k, span: *s };
            let cell = match continues {
                Some(c) => {
                    cells[c].push(pass);
                    c
                }
                None => {
                    cells.push(vec![pass]);
                    cells.len() - 1
                }
            };
            next_open[i] = Some(cell);
        }
        open = next_open;
    }
    cells
}

/// The order to sail a cell's passes (indices into the cell), so that
/// consecutive passes are at least `jump` bands apart where the cell is
/// wide enough: blocks of 2 * jump passes visited as
/// b+j, b, b+j+1, b+1, ..., b+2j-1, b+j-1.
fn skip_order(n: usize, jump: usize) -> Vec<usize> {
    if jump <= 1 {
        return (0..n).collect();
    }
    let mut out = Vec::with_capacity(n);
    let mut b = 0;
    while b + 2 * jump <= n {
        for i in 0..jump {
            out.push(b + jump + i);
            out.push(b + i);
        }
        b += 2 * jump;
    }
    // The remainder: interleave what can be, then sweep the rest in order.
    let rest = n - b;
    if rest > jump {
        let pairs = rest - jump;
        for i in 0..pairs {
            out.push(b + jump + i);
            out.push(b + i);
        }
        out.extend(b + pairs..b + jump);
    } else {
        out.extend(b..n);
    }
    out
}

struct Builder<'a> {
    scan: Scanner<'a>,
    params: &'a Params,
    bands: Bands,
    radius: f64,
    /// Sampling step for containment checks, m.
    step: f64,
}

impl Builder<'_> {
    fn y(&self, band: usize) -> f64 {
        self.bands.centre(band)
    }

    /// Whether every boat's copy of `pieces` keeps out of holes (and, for
    /// inside turns, inside the free area).
    fn pieces_ok(&self, pieces: &[Piece]) -> bool {
        let inside = self.params.turns == TurnMode::Inside;
        for d in &self.bands.offsets {
            for p in pieces {
                let q = p.offset(*d);
                let mut pts = Vec::new();
                q.sample(self.step, &mut pts);
                pts.push(q.end().p);
                let slack = self.step / 2.0;
                let ok = pts.iter().all(|&pt| {
                    if inside {
                        self.scan.point_free(pt, slack)
                    } else {
                        self.scan.point_clear_of_holes(pt, slack)
                    }
                });
                if !ok {
                    return false;
                }
            }
        }
        true
    }

    /// A Dubins connection that passes the checks, shortest first.
    fn connect(&self, from: Pose, to: Pose) -> Option<Vec<Piece>> {
        dubins::all(from, to, self.radius)
            .into_iter()
            .find(|p| self.pieces_ok(p))
    }

    /// Stand-off points for transits: each hole vertex pushed out of the
    /// hole, and (for inside turns) each exterior vertex pushed into the
    /// area, by the margin plus a turn radius.
    fn via_points(&self) -> Vec<P2> {
        let clearance = self.params.margin_m + self.radius + self.step;
        let mut out = Vec::new();
        let mut ring = |r: &[P2]| {
            for i in 0..r.len() {
                let (a, v, b) = (r[(i + r.len() - 1) % r.len()], r[i], r[(i + 1) % r.len()]);
                let u = |p: P2| {
                    let (dx, dy) = (p[0] - v[0], p[1] - v[1]);
                    let l = dx.hypot(dy).max(1e-12);
                    [dx / l, dy / l]
                };
                let (u1, u2) = (u(a), u(b));
                let mut bis = [u1[0] + u2[0], u1[1] + u2[1]];
                let l = bis[0].hypot(bis[1]);
                if l < 1e-9 {
                    bis = [-u1[1], u1[0]];
                } else {
                    bis = [bis[0] / l, bis[1] / l];
                }
                for sgn in [1.0, -1.0] {
                    let p = [
                        v[0] + sgn * bis[0] * clearance,
                        v[1] + sgn * bis[1] * clearance,
                    ];
                    if self.scan.point_free(p, self.step)
                        || (self.params.turns == TurnMode::Outside
                            && self.scan.point_clear_of_holes(p, self.step))
                    {
                        out.push(p);
                    }
                }
            }
        };
        for poly in self.scan.area().polygons() {
            for h in &poly.holes {
                ring(h);
            }
            if self.params.turns == TurnMode::Inside {
                ring(&poly.exterior);
            }
        }
        out
    }

    /// A transit through one intermediate pose at a stand-off point, for
    /// when no direct Dubins path keeps clear.
    fn connect_via(&self, from: Pose, to: Pose) -> Option<Vec<Piece>> {
        let mut best: Option<(f64, Vec<Piece>)> = None;
        for via in self.via_points() {
            let headings = [
                (to.p[1] - from.p[1]).atan2(to.p[0] - from.p[0]),
                (via[1] - from.p[1]).atan2(via[0] - from.p[0]),
                (to.p[1] - via[1]).atan2(to.p[0] - via[0]),
            ];
            for hd in headings {
                let mid = Pose::new(via, hd);
                let Some(a) = self.connect(from, mid) else {
                    continue;
                };
                let Some(b) = self.connect(mid, to) else {
                    continue;
                };
                let len: f64 = a.iter().chain(&b).map(Piece::length).sum();
                if best.as_ref().is_none_or(|x| len < x.0) {
                    best = Some((len, a.into_iter().chain(b).collect()));
                }
            }
        }
        best.map(|x| x.1)
    }

    /// Pull a pass end at `end_x` (sailing `dir` from `start_x`) back until
    /// a quarter turn either way from it keeps clear, so the boat can leave
    /// a pass that ends at a hole or, for inside turns, at the shore.
    fn room_to_turn(&self, start_x: f64, end_x: f64, y: f64, dir: f64) -> f64 {
        let h = if dir > 0.0 { 0.0 } else { PI };
        let mut shrink = 0.0;
        while dir * (end_x - dir * shrink - start_x) > 1e-3 {
            let p = Pose::new([end_x - dir * shrink, y], h);
            let fits = [1.0, -1.0].iter().any(|side| {
                let c = [
                    p.p[0] - side * self.radius * h.sin(),
                    p.p[1] + side * self.radius * h.cos(),
                ];
                let arc = Piece::Arc {
                    c,
                    r: self.radius,
                    start: h - side * PI / 2.0,
                    sweep: side * PI / 2.0,
                };
                self.pieces_ok(&[arc])
            });
            if fits {
                return end_x - dir * shrink;
            }
            shrink += self.radius / 4.0;
        }
        end_x
    }

    /// Sail one cell from `order`; returns run pieces and turns, and the
    /// number of passes dropped.
    fn sail_cell(
        &self,
        passes: &[Pass],
        order: &[usize],
        first_dir: f64,
        path: &mut Path,
    ) -> usize {
        let mut dropped = 0;
        let mut dir = first_dir;
        let mut cur: Option<(Pass, f64)> = None; // pass and its start x
        let mut pending_turn: Vec<Piece> = Vec::new();
        for &i in order {
            let next = passes[i];
            let Some((p, start_x)) = cur else {
                let (sx, ex) = if dir > 0.0 {
                    (next.span[0], next.span[1])
                } else {
                    (next.span[1], next.span[0])
                };
                // Room to arrive: the same test looking backwards.
                let sx = self.room_to_turn(ex, sx, self.y(next.band), -dir);
                cur = Some((next, sx));
                continue;
            };
            // Try to turn from p (sailing `dir`) into `next` (sailing -dir).
            let end_x = if dir > 0.0 { p.span[1] } else { p.span[0] };
            let next_start = if dir > 0.0 {
                next.span[1]
            } else {
                next.span[0]
            };
            let (yp, yn) = (self.y(p.band), self.y(next.band));
            let h_out = if dir > 0.0 { 0.0 } else { PI };
            let mut fitted = None;
            let mut shrink = 0.0;
            let min_len = 1e-3;
            let other_end = if dir > 0.0 {
                next.span[0]
            } else {
                next.span[1]
            };
            loop {
                let ex = end_x - dir * shrink;
                let nx = next_start - dir * shrink;
                // Both passes must keep some length.
                if dir * (ex - start_x) < min_len || dir * (nx - other_end) < min_len {
                    break;
                }
                let a = Pose::new([ex, yp], h_out);
                let b = Pose::new([nx, yn], h_out + PI);
                if let Some(t) = self.connect(a, b) {
                    fitted = Some((ex, nx, t));
                    break;
                }
                shrink += self.radius / 4.0;
            }
            if fitted.is_none() && self.params.turns == TurnMode::Outside {
                // Nothing keeps clear of the holes: sail the plain turn and
                // let the caller's check report it.
                let a = Pose::new([end_x, yp], h_out);
                let b = Pose::new([next_start, yn], h_out + PI);
                fitted = Some((end_x, next_start, dubins::shortest(a, b, self.radius)));
            }
            match fitted {
                Some((ex, nx, turn)) => {
                    path.extend(pending_turn.drain(..), Role::Turn);
                    path.push(
                        Piece::Line {
                            a: [start_x, yp],
                            b: [ex, yp],
                        },
                        Role::Run,
                    );
                    pending_turn = turn;
                    cur = Some((next, nx));
                    dir = -dir;
                }
                None => dropped += 1,
            }
        }
        if let Some((p, start_x)) = cur {
            path.extend(pending_turn.drain(..), Role::Turn);
            let end_x = if dir > 0.0 { p.span[1] } else { p.span[0] };
            let end_x = self.room_to_turn(start_x, end_x, self.y(p.band), dir);
            path.push(
                Piece::Line {
                    a: [start_x, self.y(p.band)],
                    b: [end_x, self.y(p.band)],
                },
                Role::Run,
            );
        }
        dropped
    }
}

/// Passes of every band for a bearing: the rotation into the planning
/// frame, the rotated area and the bands.
fn layout(area: &Area, params: &Params, bearing_deg: f64) -> (f64, Area, Bands, Vec<Vec<Span>>) {
    // Lines along bearing b have math angle 90 - b; rotate by -(90 - b).
    let rot = -(90.0 - bearing_deg).to_radians();
    let rotated = area.rotated(rot);
    let bands = Bands::new(&rotated, params);
    let scan = Scanner::new(&rotated, params.margin_m);
    let per_band = (0..bands.count)
        .map(|k| band_passes(&scan, &bands, k, params.turns, params.spacing_m))
        .collect();
    (rot, rotated, bands, per_band)
}

/// The bearing with the fewest passes, then the least run length.
pub fn best_bearing(area: &Area, params: &Params) -> f64 {
    let mut best = (usize::MAX, f64::INFINITY, 0.0);
    for deg in 0..180 {
        let b = deg as f64;
        let (_, _, _, per_band) = layout(area, params, b);
        let n: usize = per_band.iter().map(Vec::len).sum();
        let len: f64 = per_band.iter().flatten().map(|s| s[1] - s[0]).sum();
        if n > 0 && (n < best.0 || (n == best.0 && len < best.1 - 1e-6)) {
            best = (n, len, b);
        }
    }
    best.2
}

fn bearing_of(area: &Area, params: &Params) -> f64 {
    match params.angle {
        Angle::Bearing(b) => b.rem_euclid(180.0),
        Angle::Auto => best_bearing(area, params),
    }
}

/// Plan a survey of `area` (local metres).
pub fn plan(area: &Area, params: &Params) -> Result<Plan, PlanError> {
    params.validate()?;
    let bearing = bearing_of(area, params);
    let (rot, rotated, bands, per_band) = layout(area, params, bearing);
    plan_bands(params, bearing, rot, &rotated, bands, &per_band)
}

/// Plans for `boats` boats working independently: the bands are cut into
/// contiguous groups of about equal run length, one group per boat.
pub fn plan_split(area: &Area, params: &Params, boats: usize) -> Result<Vec<Plan>, PlanError> {
    params.validate()?;
    if !(1..=64).contains(&boats) {
        return Err(PlanError::Ships(boats));
    }
    let bearing = bearing_of(area, params);
    let (rot, rotated, bands, per_band) = layout(area, params, bearing);
    let lengths: Vec<f64> = per_band
        .iter()
        .map(|b| b.iter().map(|s| s[1] - s[0]).sum())
        .collect();
    let total: f64 = lengths.iter().sum();
    let mut plans = Vec::with_capacity(boats);
    let mut k0 = 0;
    let mut acc = 0.0;
    for boat in 0..boats {
        let target = total * (boat + 1) as f64 / boats as f64;
        let mut k1 = k0;
        while k1 < per_band.len() && (boat + 1 == boats || acc + lengths[k1] / 2.0 <= target) {
            acc += lengths[k1];
            k1 += 1;
        }
        let mine: Vec<Vec<Span>> = per_band
            .iter()
            .enumerate()
            .map(|(k, s)| {
                if (k0..k1).contains(&k) {
                    s.clone()
                } else {
                    vec![]
                }
            })
            .collect();
        plans.push(plan_bands(
            params,
            bearing,
            rot,
            &rotated,
            bands.clone(),
            &mine,
        )?);
        k0 = k1;
    }
    Ok(plans)
}

fn plan_bands(
    params: &Params,
    bearing: f64,
    rot: f64,
    rotated: &Area,
    bands: Bands,
    per_band: &[Vec<Span>],
) -> Result<Plan, PlanError> {
    let cells = decompose(per_band);
    if cells.is_empty() {
        return Err(PlanError::NothingToSurvey);
    }
    let (radius, turn_speed) = params.leader_turn();
    let b = Builder {
        scan: Scanner::new(rotated, params.margin_m),
        params,
        bands,
        radius,
        step: (params.spacing_m / 8.0).clamp(0.05, 1.0),
    };
    let jump = match params.narrow {
        NarrowTurns::Skip => ((2.0 * radius) / b.bands.width - 1e-9).ceil().max(1.0) as usize,
        NarrowTurns::Bulb => 1,
    };

    // Greedy order over cells: from where we are, the nearest cell entry.
    let mut path = Path::default();
    let mut warnings = Vec::new();
    let mut dropped = 0;
    let mut todo: Vec<usize> = (0..cells.len()).collect();
    let mut here: Option<Pose> = None;
    while !todo.is_empty() {
        // Every (cell, entry) option, nearest first.
        let mut options: Vec<(f64, usize, bool, f64)> = Vec::new();
        for (ti, &c) in todo.iter().enumerate() {
            let cell = &cells[c];
            for from_top in [false, true] {
                let order = cell_order(cell.len(), jump, from_top);
                let first = cell[order[0]];
                for dir in [1.0, -1.0] {
                    let x = if dir > 0.0 {
                        first.span[0]
                    } else {
                        first.span[1]
                    };
                    let p = [x, b.y(first.band)];
                    let cost = match here {
                        None => first.band as f64 * 1e-3 + if dir > 0.0 { 0.0 } else { 1e-6 },
                        Some(h) => (h.p[0] - p[0]).hypot(h.p[1] - p[1]),
                    };
                    options.push((cost, ti, from_top, dir));
                }
            }
        }
        options.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Take the nearest option whose transit is clean; if none is, the
        // nearest with a warning.
        let mut chosen = None;
        'search: for via in [false, true] {
            for &(_, ti, from_top, dir) in &options {
                let c = todo[ti];
                let order = cell_order(cells[c].len(), jump, from_top);
                let mut cell_path = Path::default();
                let d = b.sail_cell(&cells[c], &order, dir, &mut cell_path);
                let transit = match (here, cell_path.start()) {
                    (Some(h), Some(s)) if via => b.connect_via(h, s).map(Some),
                    (Some(h), Some(s)) => b.connect(h, s).map(Some),
                    _ => Some(None),
                };
                if let Some(t) = transit {
                    chosen = Some((ti, cell_path, d, t));
                    break 'search;
                }
            }
        }
        let (ti, cell_path, d, transit) = match chosen {
            Some(x) => x,
            None if params.turns == TurnMode::Inside => {
                // Inside turns promise a path that never leaves the area:
                // leave out a cell that cannot be reached within it.
                let (_, ti, _, _) = options[0];
                let c = todo.remove(ti);
                dropped += cells[c].len();
                warnings.push(format!(
                    "cell {} ({} passes) left out: no turn radius {:.1} m way into it stays inside the area",
                    c + 1,
                    cells[c].len(),
                    radius
                ));
                continue;
            }
            None => {
                let (_, ti, from_top, dir) = options[0];
                let c = todo[ti];
                let order = cell_order(cells[c].len(), jump, from_top);
                let mut cell_path = Path::default();
                let d = b.sail_cell(&cells[c], &order, dir, &mut cell_path);
                warnings.push(format!(
                    "the transit into cell {} could not be kept clear of the holes; check it on the picture",
                    c + 1
                ));
                let t = match (here, cell_path.start()) {
                    (Some(h), Some(s)) => Some(dubins::shortest(h, s, radius)),
                    _ => None,
                };
                (ti, cell_path, d, t)
            }
        };
        todo.remove(ti);
        dropped += d;
        if let Some(t) = transit {
            path.extend(t, Role::Transit);
        }
        here = cell_path.end();
        path.pieces.extend(cell_path.pieces);
    }
    if path.pieces.is_empty() {
        return Err(PlanError::NothingToSurvey);
    }
    Ok(Plan {
        bearing_deg: bearing,
        spacing_m: params.spacing_m,
        leader_radius_m: radius,
        cruise_speed_m_s: params.speeds.cruise,
        turn_speed_m_s: turn_speed,
        offsets_m: b.bands.offsets.clone(),
        leader: path.rotated(-rot),
        cells: cells.len(),
        dropped_passes: dropped,
        warnings,
    })
}

/// A cell's pass order, from its first band or from its last.
fn cell_order(n: usize, jump: usize, from_top: bool) -> Vec<usize> {
    let o = skip_order(n, jump);
    if from_top {
        o.into_iter().map(|i| n - 1 - i).collect()
    } else {
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skip_order_keeps_consecutive_passes_apart() {
        let o = skip_order(12, 3);
        let mut seen = o.clone();
        seen.sort();
        assert_eq!(seen, (0..12).collect::<Vec<_>>());
        for w in o.windows(2) {
            assert!(w[0].abs_diff(w[1]) >= 3, "{o:?}");
        }
        assert_eq!(skip_order(4, 1), vec![0, 1, 2, 3]);
        let o = skip_order(7, 2);
        let mut seen = o.clone();
        seen.sort();
        assert_eq!(seen, (0..7).collect::<Vec<_>>());
    }

    #[test]
    fn leader_turn_respects_inner_boat() {
        let p = Params {
            spacing_m: 8.0,
            ships: 4,
            ..Params::default()
        };
        let (r, v) = p.leader_turn();
        let h = 12.0;
        assert!(r - h >= p.turn_radius_m - 1e-9);
        assert!(v * (r - h) / r >= p.speeds.min - 1e-9);
        assert!(v * (r + h) / r <= p.speeds.max + 1e-9);
    }
}
