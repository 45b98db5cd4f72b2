//! The lawnmower planner: bands of run lines over an area, cells where the
//! area's shape splits them, turns a boat (or a formation) can sail, and
//! the order that joins it all into one path.
//!
//! Everything happens in a frame rotated so that run lines are along +x;
//! the result is rotated back. The formation is N boats abreast at the line
//! spacing around a virtual leader, each at a FIXED offset in the plane
//! (the contract with the coordinator): slot k of n, port to starboard
//! looking along the plan's first leg, is `(k - (n-1)/2) * spacing` metres
//! to starboard of the leader, measured across the first leg. Every
//! boat's path is the leader's path translated by its offset: one pass of
//! the leader sweeps N adjacent lines, every boat turns on the leader's
//! radius (the boat's own), the boats keep their separation through the
//! turns, and no boat waits.

use std::f64::consts::PI;

use super::area::{Area, P2};
use super::clearance::Clearance;
use super::dubins;
use super::headland;
use super::path::{Path, Piece, Pose, Role};
use super::route::{self, Task};
use super::scan::{intersect, subtract, union, Scanner, Span};
pub use super::strategy::{Estimate, Strategy};
use super::transit::Transits;

/// Pieces of run line shorter than this that no pass reached are left to
/// the neighbouring swaths, m.
const MIN_LEFTOVER_M: f64 = 1.0;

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
    /// With inside turns, sail perimeter passes along the shore and around
    /// every hole so that the strip where the boats turn is sounded too.
    pub perimeter: bool,
    pub narrow: NarrowTurns,
    /// Distance kept from the shore and from holes, m.
    pub margin_m: f64,
    /// Boats in the fleet (1 for a single boat).
    pub ships: usize,
    pub speeds: Speeds,
    /// How the fleet shares the work.
    pub strategy: Strategy,
}

/// Default distance kept from the shore and from holes, m: the closed
/// loop's tracking error on truth is some 0.3-0.5 m.
pub const DEFAULT_MARGIN_M: f64 = 1.5;

impl Default for Params {
    fn default() -> Self {
        Self {
            spacing_m: 10.0,
            angle: Angle::Auto,
            turn_radius_m: DEFAULT_TURN_RADIUS_M,
            turns: TurnMode::Inside,
            perimeter: true,
            narrow: NarrowTurns::Skip,
            margin_m: DEFAULT_MARGIN_M,
            ships: 1,
            speeds: Speeds::default(),
            strategy: Strategy::Auto,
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
    #[error("{0}")]
    Strategy(String),
}

/// The planned survey in the local plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Bearing of the run lines, degrees clockwise from north.
    pub bearing_deg: f64,
    pub spacing_m: f64,
    /// Turn radius of the formation's reference point: the boat's own
    /// turn radius, since every boat sails a translated copy, m.
    pub leader_radius_m: f64,
    /// Leader speed on run lines and in turns and transits, m/s.
    pub cruise_speed_m_s: f64,
    pub turn_speed_m_s: f64,
    /// The fixed offsets of the formation's slots (one per boat in
    /// formation), m to the left of the first leg's heading (port to
    /// starboard: slot k is `(k - (n-1)/2) * spacing` to starboard).
    pub offsets_m: Vec<f64>,
    /// Boats 1..=in_formation (fleet order) sail in formation; the others
    /// sail their own part from the start. 0 for a partition.
    pub in_formation: usize,
    /// The leader's path: the formation's lawnmower (for one boat, the
    /// boat's whole path; empty for a partition).
    pub leader: Path,
    /// Each boat's whole path: a boat in formation its slot's translated
    /// copy of the leader's path, then what it sails on its own
    /// (perimeter passes, pieces of run line the formation could not
    /// reach); another boat only its own part.
    pub boats: Vec<Path>,
    /// Perimeter levels sailed (0 when left out or with outside turns).
    pub perimeter_levels: usize,
    /// Number of cells the area was decomposed into.
    pub cells: usize,
    /// Passes the formation's lawnmower left out because no turn into them
    /// fits (inside turns only); the boats sail them on their own.
    pub dropped_passes: usize,
    /// Pieces of the boats' own work no way into which keeps to the water
    /// (each also a warning).
    pub left_out: usize,
    /// Their length, m: the water the plan leaves out.
    pub left_out_m: f64,
    /// The strategy this plan is of.
    pub strategy: Strategy,
    /// Things the operator should look at (e.g. a transit that could not be
    /// kept inside the area).
    pub warnings: Vec<String>,
}

impl Plan {
    /// Each boat's whole path.
    pub fn boat_paths(&self) -> Vec<Path> {
        self.boats.clone()
    }

    /// Whether a boat sails anything on its own (beyond its slot in the
    /// formation), so that the leader's plan alone does not cover the area.
    pub fn boats_sail_alone(&self) -> bool {
        self.boats.len() > 1 && (0..self.boats.len()).any(|j| !self.own_part(j).pieces.is_empty())
    }

    /// What boat `j` (fleet order, from 0) sails on its own: after the
    /// formation for a boat in formation, its whole path for another.
    pub fn own_part(&self, j: usize) -> Path {
        let Some(b) = self.boats.get(j) else {
            return Path::default();
        };
        if j < self.in_formation {
            Path {
                pieces: b.pieces[self.leader.pieces.len().min(b.pieces.len())..].to_vec(),
            }
        } else {
            b.clone()
        }
    }

    /// Each boat's time, s: the formation's then its own part for a boat
    /// in formation, its own part for another.
    pub fn boat_times_s(&self) -> Vec<f64> {
        let lead = self.duration_s(&self.leader, self.in_formation > 1);
        (0..self.boats.len())
            .map(|j| {
                let own = self.duration_s(&self.own_part(j), false);
                if j < self.in_formation {
                    lead + own
                } else {
                    own
                }
            })
            .collect()
    }

    /// Every boat's straight run lines, as start and end points.
    pub fn run_lines(&self) -> Vec<[P2; 2]> {
        let mut out = Vec::new();
        for b in &self.boats {
            for (p, role) in &b.pieces {
                if *role == Role::Run {
                    out.push([p.start().p, p.end().p]);
                }
            }
        }
        out
    }

    /// Smallest turn radius any boat sails, m.
    pub fn min_boat_radius(&self) -> f64 {
        self.boats
            .iter()
            .map(Path::min_radius)
            .fold(f64::INFINITY, f64::min)
    }

    /// Time to sail a boat's path, s: sounding at the cruise speed, turns
    /// and transits at the turn speed (the leader's, in a formation; a boat
    /// on its own sails them at the cruise speed).
    pub fn duration_s(&self, path: &Path, in_formation: bool) -> f64 {
        path.pieces
            .iter()
            .map(|(p, role)| {
                let v = if role.sounds() || !in_formation {
                    self.cruise_speed_m_s
                } else {
                    self.turn_speed_m_s
                };
                p.length() / v
            })
            .sum()
    }

    /// The survey's duration: the longest of the boats' times, s.
    pub fn survey_time_s(&self) -> f64 {
        self.boat_times_s().into_iter().fold(0.0, f64::max)
    }
}

impl Params {
    /// Whether the parameters make sense, with the first that does not.
    pub fn validate(&self) -> Result<(), PlanError> {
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

    /// The leader's turn radius and speed in turns. Every boat sails a
    /// translated copy of the leader's path, so every boat turns on the
    /// leader's radius at the leader's speed: the boat's own radius, at
    /// the survey speed.
    pub fn leader_turn(&self) -> (f64, f64) {
        (self.turn_radius_m, self.speeds.cruise)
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

/// Heights at which a strip `[lo, hi]` must be looked at to see all it
/// needs: its edges, every vertex height within it (and the margin above
/// and below) and a fine grid.
fn strip_heights(scan: &Scanner, lo: f64, hi: f64, spacing: f64) -> Vec<f64> {
    let eps = 1e-7;
    let mut heights: Vec<f64> = vec![lo + eps, hi - eps];
    let n = (((hi - lo) / spacing) * 8.0).ceil() as usize;
    heights.extend((1..n).map(|i| lo + (hi - lo) * i as f64 / n as f64));
    // Only vertices where the boundary turns back in x (a local extreme)
    // can stick out between the grid's scanlines; a digitised wall along
    // the lines has hundreds of vertices that cannot.
    let edges = scan.area().edges();
    for (k, e) in edges.iter().enumerate() {
        let v = e.b;
        if v[1] <= lo - scan.margin() || v[1] >= hi + scan.margin() {
            continue;
        }
        let extreme = match edges.get(k + 1) {
            Some(f) if f.a == v => (v[0] - e.a[0]) * (f.b[0] - v[0]) <= 0.0,
            _ => true,
        };
        if !extreme {
            continue;
        }
        for y in [v[1], v[1] - scan.margin(), v[1] + scan.margin()] {
            if y > lo && y < hi {
                heights.push((y - eps).max(lo + eps));
                heights.push((y + eps).min(hi - eps));
            }
        }
    }
    heights
}

/// What the strip `[lo, hi]` needs sailed: the union of its scanlines'
/// intervals in the region to cover.
fn strip_need(cover: &Scanner, lo: f64, hi: f64, spacing: f64) -> Vec<Span> {
    union(
        strip_heights(cover, lo, hi, spacing)
            .iter()
            .flat_map(|&y| cover.free(y))
            .collect(),
    )
}

/// Where a boat may sail along the line at `y`.
fn sailable(water: &Scanner, y: f64, mode: TurnMode) -> Vec<Span> {
    match mode {
        TurnMode::Inside => water.free(y),
        TurnMode::Outside => subtract(
            &[[f64::NEG_INFINITY, f64::INFINITY]],
            &water.hole_blocked(y),
        ),
    }
}

/// The x-intervals one pass of band `k` must sail: what the band needs of
/// the region to cover (`cover`: the area less the margin and the
/// perimeter strip), where every boat's track can sail (`water`).
fn band_passes(
    cover: &Scanner,
    water: &Scanner,
    bands: &Bands,
    k: usize,
    mode: TurnMode,
    spacing: f64,
) -> Vec<Span> {
    let yc = bands.centre(k);
    let (lo, hi) = (yc - bands.width / 2.0, yc + bands.width / 2.0);
    let need = strip_need(cover, lo, hi, spacing);
    let tracks: Vec<f64> = bands.offsets.iter().map(|d| yc + d).collect();
    let spans = match mode {
        TurnMode::Outside => {
            let blocked = union(tracks.iter().flat_map(|&y| water.hole_blocked(y)).collect());
            subtract(&need, &blocked)
        }
        TurnMode::Inside => tracks
            .iter()
            .fold(need, |acc, &y| intersect(&acc, &water.free(y))),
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
    params: &'a Params,
    bands: Bands,
    radius: f64,
    /// Every boat of the formation keeps to the water.
    clear: Clearance<'a>,
    /// The formation's transits round obstacles.
    transits: Transits,
}

impl Builder<'_> {
    fn y(&self, band: usize) -> f64 {
        self.bands.centre(band)
    }

    fn pieces_ok(&self, pieces: &[Piece]) -> bool {
        self.clear.pieces_ok(pieces)
    }

    /// A Dubins connection that passes the checks, shortest first.
    fn connect(&self, from: Pose, to: Pose) -> Option<Vec<Piece>> {
        self.clear.connect(from, to, self.radius)
    }

    /// A transit through the visibility graph, for when no direct Dubins
    /// path keeps clear.
    fn connect_via(&self, from: Pose, to: Pose) -> Option<Vec<Piece>> {
        self.transits
            .route(from, to, self.radius, self.params.margin_m, &self.clear)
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

    /// Pull the end of a cell's last pass back from `end_x` until the
    /// boat can turn round there: a quarter turn may fit where a half turn
    /// does not (a pass that runs into a narrow corner), and a boat that
    /// cannot turn round cannot leave for the next cell either. `end_x`
    /// when it can nowhere on the pass.
    fn room_to_turn_round(&self, start_x: f64, end_x: f64, y: f64, dir: f64) -> f64 {
        let h = if dir > 0.0 { 0.0 } else { PI };
        let mut shrink = 0.0;
        while dir * (end_x - dir * shrink - start_x) > 1e-3 {
            let x = end_x - dir * shrink;
            if self.clear.can_turn_round(Pose::new([x, y], h), self.radius) {
                return x;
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
            let end_x = self.room_to_turn_round(start_x, end_x, self.y(p.band), dir);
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

/// How many bands apart consecutive passes of a cell are visited.
fn jump(narrow: NarrowTurns, radius: f64, band_width: f64) -> usize {
    match narrow {
        NarrowTurns::Skip => ((2.0 * radius) / band_width - 1e-9).ceil().max(1.0) as usize,
        NarrowTurns::Bulb => 1,
    }
}

/// How far beyond a pass end the turn into the next pass reaches, m: the
/// farthest point of the leader's U-turn (every boat's copy is the same
/// turn translated across the lines, so it reaches as far).
pub fn turn_extent(params: &Params) -> f64 {
    let (r, _) = params.leader_turn();
    let w = params.ships as f64 * params.spacing_m;
    let j = jump(params.narrow, r, w) as f64;
    let turn = dubins::shortest(Pose::new([0.0, 0.0], 0.0), Pose::new([0.0, j * w], PI), r);
    let mut far: f64 = 0.0;
    let mut pts = Vec::new();
    for p in &turn {
        pts.clear();
        p.sample(0.05, &mut pts);
        pts.push(p.end().p);
        far = pts.iter().map(|p| p[0]).fold(far, f64::max);
    }
    far
}

/// Distance of perimeter level `level` from the shore, m: the first at
/// `max(margin + s/8, s/2)`, so that its swath reaches the wall, then one
/// spacing further each.
pub fn level_distance(margin: f64, spacing: f64, level: usize) -> f64 {
    (margin + spacing / 8.0).max(spacing / 2.0) + level as f64 * spacing
}

/// How far from the shore the lawnmower starts with `levels` perimeter
/// levels, m: the inner edge of the last level's swath (the margin with
/// none).
pub fn cover_margin(margin: f64, spacing: f64, levels: usize) -> f64 {
    if levels == 0 {
        margin
    } else {
        level_distance(margin, spacing, levels - 1) + spacing / 2.0
    }
}

/// Perimeter levels for the parameters: with inside turns, the fewest
/// passes that sound the strip the turns need (at least one); none
/// otherwise.
pub fn perimeter_levels(params: &Params) -> usize {
    if params.turns != TurnMode::Inside || !params.perimeter {
        return 0;
    }
    let need = params.margin_m + turn_extent(params) + 0.25;
    (1..64)
        .find(|&n| cover_margin(params.margin_m, params.spacing_m, n) >= need)
        .unwrap_or(64)
}

/// An area rotated into the planning frame and its passes.
struct Layout {
    /// The rotation into the planning frame, rad.
    rot: f64,
    rotated: Area,
    bands: Bands,
    per_band: Vec<Vec<Span>>,
    /// Perimeter levels; the lawnmower covers the area less their strip.
    levels: usize,
}

impl Layout {
    /// What the lawnmower covers: the area less the margin and the
    /// perimeter strip.
    fn cover_margin(&self, params: &Params) -> f64 {
        cover_margin(params.margin_m, params.spacing_m, self.levels)
    }
}

/// Passes of every band for a bearing.
fn layout(area: &Area, params: &Params, bearing_deg: f64, levels: usize) -> Layout {
    // Lines along bearing b have math angle 90 - b; rotate by -(90 - b).
    let rot = -(90.0 - bearing_deg).to_radians();
    let rotated = area.rotated(rot);
    let bands = Bands::new(&rotated, params);
    let cover = Scanner::new(
        &rotated,
        cover_margin(params.margin_m, params.spacing_m, levels),
    );
    let water = Scanner::new(&rotated, params.margin_m);
    let per_band = (0..bands.count)
        .map(|k| band_passes(&cover, &water, &bands, k, params.turns, params.spacing_m))
        .collect();
    Layout {
        rot,
        rotated,
        bands,
        per_band,
        levels,
    }
}

/// The bearing with the fewest passes, then the least run length.
pub fn best_bearing(area: &Area, params: &Params) -> f64 {
    let levels = perimeter_levels(params);
    let mut best = (usize::MAX, f64::INFINITY, 0.0);
    for deg in 0..180 {
        let b = deg as f64;
        let l = layout(area, params, b, levels);
        let n: usize = l.per_band.iter().map(Vec::len).sum();
        let len: f64 = l.per_band.iter().flatten().map(|s| s[1] - s[0]).sum();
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

/// The perimeter passes of a layout, in its planning frame.
fn perimeter_passes(l: &Layout, params: &Params) -> Vec<headland::Pass> {
    if l.levels == 0 {
        return Vec::new();
    }
    let clear = Clearance {
        area: &l.rotated,
        margin: params.margin_m,
        inside: true,
        offsets: vec![0.0],
        step: step(params),
    };
    headland::passes(
        &l.rotated,
        params.margin_m,
        params.spacing_m,
        l.levels,
        params.turn_radius_m,
        &clear,
    )
}

/// Sampling step for clearance checks, m.
fn step(params: &Params) -> f64 {
    (params.spacing_m / 8.0).clamp(0.05, 1.0)
}

/// Plan a survey of `area` (local metres): the plan of `params.strategy`
/// (for [`Strategy::Auto`], the fastest of the estimates).
pub fn plan(area: &Area, params: &Params) -> Result<Plan, PlanError> {
    super::strategy::choose(area, params).map(|(p, _)| p)
}

/// The plan of one strategy (not [`Strategy::Auto`]) at one bearing with
/// `levels` perimeter levels.
pub fn plan_with(
    area: &Area,
    params: &Params,
    strategy: Strategy,
    bearing_deg: f64,
    levels: usize,
) -> Result<Plan, PlanError> {
    params.validate()?;
    let n = params.ships;
    let bearing = bearing_deg.rem_euclid(180.0);
    match strategy {
        Strategy::Formation => formation_plan(area, params, n, 0, bearing, levels),
        Strategy::Mix { in_formation: k } if (1..n).contains(&k) => {
            formation_plan(area, params, k, n - k, bearing, levels)
        }
        Strategy::Mix { in_formation: k } => Err(PlanError::Strategy(format!(
            "mix:{k}: a mix needs 1 to {} boats in formation of the {n}",
            n.saturating_sub(1)
        ))),
        Strategy::Split => {
            let plans = split_plans(area, params, n, bearing, levels)?;
            let mut p = combine(plans);
            p.strategy = Strategy::Split;
            Ok(p)
        }
        Strategy::Auto => Err(PlanError::Strategy(
            "plan_with needs one strategy, not auto".to_string(),
        )),
    }
}

/// `k` boats in formation sweep the bands; the perimeter passes and
/// leftovers are shared among them after the formation (`others` 0), or
/// among `others` more boats from the start.
fn formation_plan(
    area: &Area,
    params: &Params,
    k: usize,
    others: usize,
    bearing: f64,
    levels: usize,
) -> Result<Plan, PlanError> {
    let p = Params {
        ships: k,
        ..params.clone()
    };
    let l = layout(area, &p, bearing, levels);
    let perimeter = perimeter_passes(&l, &p);
    let m = lawnmower(&p, &l, &l.per_band, 0..l.bands.count, perimeter)?;
    assemble(&p, bearing, &l, m, others)
}

/// Plans for `boats` boats working independently: the bands are cut into
/// contiguous groups of about equal run length, one group per boat; each
/// boat sails the perimeter passes that start in its group.
pub fn plan_split(area: &Area, params: &Params, boats: usize) -> Result<Vec<Plan>, PlanError> {
    params.validate()?;
    let single = Params {
        ships: 1,
        ..params.clone()
    };
    let bearing = bearing_of(area, &single);
    split_plans(area, params, boats, bearing, perimeter_levels(&single))
}

fn split_plans(
    area: &Area,
    params: &Params,
    boats: usize,
    bearing: f64,
    levels: usize,
) -> Result<Vec<Plan>, PlanError> {
    if !(1..=64).contains(&boats) {
        return Err(PlanError::Ships(boats));
    }
    let params = &Params {
        ships: 1,
        ..params.clone()
    };
    let l = layout(area, params, bearing, levels);
    let mut perimeter = perimeter_passes(&l, params);
    let lengths: Vec<f64> = l
        .per_band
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
        while k1 < l.per_band.len() && (boat + 1 == boats || acc + lengths[k1] / 2.0 <= target) {
            acc += lengths[k1];
            k1 += 1;
        }
        let mine: Vec<Vec<Span>> = l
            .per_band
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
        // Perimeter passes by the band their start lies in.
        let top = if boat + 1 == boats {
            f64::INFINITY
        } else {
            l.bands.y_base + k1 as f64 * l.bands.width
        };
        let (own, rest): (Vec<_>, Vec<_>) = perimeter.into_iter().partition(|p| {
            p.links
                .first()
                .and_then(|x| x.first())
                .is_some_and(|x| x.start().p[1] < top)
        });
        perimeter = rest;
        let m = lawnmower(params, &l, &mine, k0..k1, own)?;
        plans.push(assemble(params, bearing, &l, m, 0)?);
        k0 = k1;
    }
    Ok(plans)
}

/// One plan of a partition: every boat on its own from the start.
fn combine(plans: Vec<Plan>) -> Plan {
    let mut it = plans.into_iter();
    let mut out = it.next().expect("a partition has a boat");
    out.in_formation = 0;
    out.offsets_m.clear();
    out.leader = Path::default();
    out.warnings = out
        .warnings
        .iter()
        .map(|w| format!("boat 1: {w}"))
        .collect();
    for (i, p) in it.enumerate() {
        out.boats.extend(p.boats);
        out.cells += p.cells;
        out.dropped_passes += p.dropped_passes;
        out.left_out += p.left_out;
        out.left_out_m += p.left_out_m;
        out.warnings
            .extend(p.warnings.iter().map(|w| format!("boat {}: {w}", i + 2)));
    }
    out
}

/// The run spans the leader's path sails in each band.
fn runs_per_band(path: &Path, bands: &Bands) -> Vec<Vec<Span>> {
    let mut out = vec![Vec::new(); bands.count];
    for (p, role) in &path.pieces {
        if *role != Role::Run {
            continue;
        }
        let (a, b) = (p.start().p, p.end().p);
        let k = ((a[1] - bands.y_base) / bands.width - 0.5).round();
        if k >= 0.0 && (k as usize) < bands.count {
            out[k as usize].push([a[0].min(b[0]), a[0].max(b[0])]);
        }
    }
    out.into_iter().map(union).collect()
}

/// For each boat, the pieces of its track in `bands` that its strip needs
/// and it can sail, but that the leader's runs do not sail.
fn leftovers(
    l: &Layout,
    params: &Params,
    bands: std::ops::Range<usize>,
    runs: &[Vec<Span>],
) -> Vec<Vec<Task>> {
    let cover = Scanner::new(&l.rotated, l.cover_margin(params));
    // With outside turns nothing keeps the pieces' ends off the holes:
    // keep room to turn there (the passes end up to a quarter radius
    // further back than a radius, see `Builder::room_to_turn`).
    let room = match params.turns {
        TurnMode::Inside => 0.0,
        TurnMode::Outside => 1.5 * params.turn_radius_m,
    };
    let water = Scanner::new(&l.rotated, params.margin_m + room);
    let s = params.spacing_m;
    let mut out = vec![Vec::new(); l.bands.offsets.len()];
    for k in bands {
        for (j, d) in l.bands.offsets.iter().enumerate() {
            let y = l.bands.centre(k) + d;
            let need = strip_need(&cover, y - s / 2.0, y + s / 2.0, s);
            let can = intersect(&need, &sailable(&water, y, params.turns));
            for span in subtract(&can, &runs[k]) {
                if span[1] - span[0] >= MIN_LEFTOVER_M {
                    out[j].push(Task::Run {
                        a: [span[0], y],
                        b: [span[1], y],
                    });
                }
            }
        }
    }
    out
}

/// The formation's lawnmower (in the planning frame) and the own work it
/// leaves: pieces of run line it could not reach, perimeter passes.
struct Lawnmower {
    path: Path,
    tasks: Vec<Task>,
    cells: usize,
    dropped: usize,
    warnings: Vec<String>,
}

fn lawnmower(
    params: &Params,
    l: &Layout,
    per_band: &[Vec<Span>],
    band_range: std::ops::Range<usize>,
    perimeter: Vec<headland::Pass>,
) -> Result<Lawnmower, PlanError> {
    let cells = decompose(per_band);
    if cells.is_empty() && perimeter.is_empty() {
        return Err(PlanError::NothingToSurvey);
    }
    let (radius, _) = params.leader_turn();
    let inside = params.turns == TurnMode::Inside;
    let obstacles = if inside {
        l.rotated.clone()
    } else {
        Transits::holes_only(&l.rotated)
    };
    let clear = Clearance {
        area: &l.rotated,
        margin: params.margin_m,
        inside,
        offsets: l.bands.offsets.clone(),
        step: step(params),
    };
    let b = Builder {
        params,
        bands: l.bands.clone(),
        radius,
        clear,
        transits: Transits::new(obstacles.clone(), params.margin_m, radius + 0.5),
    };
    let jump = jump(params.narrow, radius, b.bands.width);

    // Greedy order over cells: from where we are, the nearest cell entry.
    let mut path = Path::default();
    let mut warnings = Vec::new();
    let mut dropped = 0;
    let mut todo: Vec<usize> = (0..cells.len()).collect();
    let mut here: Option<Pose> = None;
    // Each cell sailed from each corner, once: (path, passes dropped).
    let mut sailed: Vec<Option<(Path, usize)>> = vec![None; 4 * cells.len()];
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
        // Take the nearest option whose transit is clean, directly or
        // through the visibility graph (the nearest few only); if none
        // is, the nearest with a warning.
        let mut chosen = None;
        'search: for via in [false, true] {
            for &(_, ti, from_top, dir) in options.iter().take(if via { 3 } else { 24 }) {
                let c = todo[ti];
                let key = c * 4 + 2 * from_top as usize + (dir > 0.0) as usize;
                let (cell_path, d) = sailed[key]
                    .get_or_insert_with(|| {
                        let order = cell_order(cells[c].len(), jump, from_top);
                        let mut p = Path::default();
                        let d = b.sail_cell(&cells[c], &order, dir, &mut p);
                        (p, d)
                    })
                    .clone();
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
            None if inside => {
                // Inside turns promise a path that never leaves the area:
                // leave out a cell that cannot be reached within it (its
                // passes become the boats' own pieces of run line).
                // Not a warning: the boats sail what it needs one by one
                // (see `leftovers`), which the plan's summary says.
                let (_, ti, _, _) = options[0];
                let c = todo.remove(ti);
                dropped += cells[c].len();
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

    // What the boats sail on its own.
    let runs = runs_per_band(&path, &b.bands);
    let mut tasks: Vec<Task> = leftovers(l, params, band_range, &runs)
        .into_iter()
        .flatten()
        .collect();
    tasks.extend(perimeter.into_iter().map(Task::Perimeter));
    if path.pieces.is_empty() && tasks.is_empty() {
        return Err(PlanError::NothingToSurvey);
    }
    Ok(Lawnmower {
        path,
        tasks,
        cells: cells.len(),
        dropped,
        warnings,
    })
}

/// The plan of a lawnmower of `params.ships` boats in formation: each a
/// translated copy of the leader's path; the own work shared among them
/// after the formation (`others` 0), or among `others` more boats from
/// the start.
fn assemble(
    params: &Params,
    bearing: f64,
    l: &Layout,
    m: Lawnmower,
    others: usize,
) -> Result<Plan, PlanError> {
    let k = params.ships;
    let inside = params.turns == TurnMode::Inside;
    let obstacles = if inside {
        l.rotated.clone()
    } else {
        Transits::holes_only(&l.rotated)
    };
    let single = Clearance {
        area: &l.rotated,
        margin: params.margin_m,
        inside,
        offsets: vec![0.0],
        step: step(params),
    };
    let transits = Transits::new(obstacles, params.margin_m, params.turn_radius_m + 0.5);
    let Lawnmower {
        path,
        tasks,
        cells,
        dropped,
        mut warnings,
    } = m;
    // Slot j (port to starboard looking along the first leg) lies
    // (j - (k-1)/2) spacing to starboard, i.e. its negative to the left;
    // the first leg is along +x or -x, so left is +y or -y.
    let offsets: Vec<f64> = (0..k)
        .map(|j| ((k as f64 - 1.0) / 2.0 - j as f64) * params.spacing_m)
        .collect();
    let left = path.start().map_or(1.0, |s| s.heading.cos().signum());
    let formation: Vec<Path> = if path.pieces.is_empty() {
        vec![Path::default(); k]
    } else {
        offsets
            .iter()
            .map(|d| path.translated([0.0, d * left]))
            .collect()
    };
    let crew: Vec<(Option<Pose>, f64)> = if others == 0 {
        formation.iter().map(|f| (f.end(), f.length())).collect()
    } else {
        vec![(path.start(), 0.0); others]
    };
    // A ring longer than half a boat's share is cut, so that the boats
    // share it rather than one sailing it all.
    let tasks = if crew.len() > 1 {
        let own: f64 = tasks.iter().map(Task::length).sum();
        route::cut_long(tasks, own / crew.len() as f64 / 2.0)
    } else {
        tasks
    };
    let (own, left) = route::share(
        &crew,
        tasks,
        params.turn_radius_m,
        params.margin_m,
        &single,
        &transits,
    );
    let mut left_out_m = 0.0;
    for (task, why) in &left {
        left_out_m += task.length();
        let p = task.somewhere();
        let (sn, cs) = (-l.rot).sin_cos();
        let back = [cs * p[0] - sn * p[1], sn * p[0] + cs * p[1]];
        let what = match task {
            Task::Run { a, b } => format!("a {:.0} m piece of run line", (b[0] - a[0]).abs()),
            Task::Perimeter(_) => "a perimeter pass".to_string(),
        };
        let reason = match why {
            route::Why::NoWayIn if inside => "no way into it stays in the water",
            route::Why::NoWayIn => "no way into it keeps clear of the holes",
            route::Why::NoWayOut => "it runs into a corner too narrow to turn round in",
        };
        warnings.push(format!(
            "{what} near east {:.0} m, north {:.0} m left out: {reason}",
            back[0], back[1],
        ));
    }
    let mut boats: Vec<Path> = Vec::with_capacity(k + others);
    if others == 0 {
        for (mut f, o) in formation.into_iter().zip(own) {
            f.pieces.extend(o.pieces);
            boats.push(f);
        }
    } else {
        boats.extend(formation);
        boats.extend(own);
    }
    if boats.iter().all(|p| p.pieces.is_empty()) {
        return Err(PlanError::NothingToSurvey);
    }
    let leader = if k == 1 && others == 0 {
        boats[0].clone()
    } else {
        path
    };
    let in_formation = if leader.pieces.is_empty() { 0 } else { k };
    let (radius, turn_speed) = params.leader_turn();
    Ok(Plan {
        bearing_deg: bearing,
        spacing_m: params.spacing_m,
        leader_radius_m: radius,
        cruise_speed_m_s: params.speeds.cruise,
        turn_speed_m_s: turn_speed,
        offsets_m: if in_formation == 0 { vec![] } else { offsets },
        in_formation,
        leader: leader.rotated(-l.rot),
        boats: boats.into_iter().map(|p| p.rotated(-l.rot)).collect(),
        perimeter_levels: l.levels,
        cells,
        dropped_passes: dropped,
        left_out: left.len(),
        left_out_m,
        strategy: if others == 0 {
            Strategy::Formation
        } else {
            Strategy::Mix { in_formation: k }
        },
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
    fn every_boat_turns_on_the_boats_own_radius() {
        let p = Params {
            spacing_m: 8.0,
            ships: 4,
            ..Params::default()
        };
        assert_eq!(p.leader_turn(), (p.turn_radius_m, p.speeds.cruise));
    }

    #[test]
    fn perimeter_levels_reach_the_wall_then_a_spacing_apart() {
        // max(margin + s/8, s/2) + i s.
        assert_eq!(level_distance(1.5, 10.0, 0), 5.0);
        assert_eq!(level_distance(1.5, 10.0, 2), 25.0);
        assert_eq!(level_distance(2.0, 4.0, 0), 2.5);
        assert_eq!(cover_margin(1.5, 10.0, 1), 10.0);
        assert_eq!(cover_margin(1.5, 10.0, 0), 1.5);
    }
}
