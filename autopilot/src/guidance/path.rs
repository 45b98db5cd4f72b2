//! Following a mission's path as a path, not waypoint by waypoint.
//!
//! The waypoints (a few behind the boat, the line being sailed and those
//! ahead) are a polyline. Each corner of it is replaced by a fillet, an arc
//! tangent to both legs, sailed INSIDE the corner:
//!
//! - a chopped arc (the planner's turns, vertices a chord apart) becomes
//!   arcs tangent to the chords at their midpoints: the planned circle, a
//!   sagitta inside it;
//! - a sharp corner gets the largest fillet that cuts at most
//!   `corner_cut_m` inside the vertex, but never a radius below the one the
//!   boat turns on at [`TURN_SPEED_MIN_M_S`]: an acute corner is cut more;
//! - fillets never overlap: a fillet spans at most half of each leg.
//!
//! On that smooth path the boat steers by LOS: the desired course is the
//! path's tangent at the nearest point, corrected by `-atan(e / Delta)` for
//! the cross-track error `e`, and the heading is led by the turn rate the
//! path's curvature asks for (`U kappa`, evaluated one reference time
//! constant ahead so that the turn starts when the path's does) times the
//! heading reference's lag, as the velocity target does. On a straight this
//! is exactly the line LOS.
//!
//! Speed: on a fillet of radius `R` the boat sails at most
//! `TURN_RATE_SHARE * r_max * R` (r_max the heading reference's rate limit,
//! ATC_STR_RAT_MAX), and it slows before it at the speed reference's
//! deceleration (ATC_ACCEL_MAX), so that it arrives at the corner at the
//! speed it can turn at.

use nalgebra::Vector2;

use crate::control::angle;

/// Most waypoints a path target carries ahead of the line's start
/// (the line's end included).
pub const MAX_AHEAD: usize = 8;
/// Most waypoints behind the line's start guidance remembers.
pub const MAX_BEHIND: usize = 3;

/// Share of the heading reference's rate limit a fillet may ask for: the
/// rest is left for the cross-track correction and a current.
pub const TURN_RATE_SHARE: f64 = 0.75;
/// The slowest a boat is asked to sail round a corner, m/s: it sets the
/// smallest fillet radius, `TURN_SPEED_MIN_M_S / (TURN_RATE_SHARE r_max)`.
pub const TURN_SPEED_MIN_M_S: f64 = 0.6;
/// Share of the speed reference's acceleration limit the slowdown before a
/// corner plans with.
pub const DECEL_SHARE: f64 = 0.8;
/// Corners turning less than this are straight, rad.
const STRAIGHT_RAD: f64 = 1e-3;

/// A line behind the one being sailed that heads more than this away from
/// it is not one the boat can be on, rad ([`SmoothPath::nearest_ahead_of`]).
pub const BEHIND_TURN_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// A corner turning more than this is a reversal: not filleted, rad.
pub const REVERSAL_RAD: f64 = 170.0 * std::f64::consts::PI / 180.0;

/// The part of the polyline `pts` around its segment `cur` (from `pts[cur]`
/// to `pts[cur + 1]`) that has no reversal in it: the indices of its first
/// and last points.
pub fn reversal_bounds(pts: &[Vector2<f64>], cur: usize) -> (usize, usize) {
    let n = pts.len();
    let (mut lo, mut hi) = (0, n.saturating_sub(1));
    for i in 1..n.saturating_sub(1) {
        let (a, b) = (pts[i] - pts[i - 1], pts[i + 1] - pts[i]);
        if a.norm() < 1e-3 || b.norm() < 1e-3 {
            continue;
        }
        let turn = (a.x * b.y - a.y * b.x).atan2(a.dot(&b)).abs();
        if turn > REVERSAL_RAD {
            if i <= cur {
                lo = lo.max(i);
            } else {
                hi = hi.min(i);
            }
        }
    }
    (lo, hi.max(lo))
}

/// What the smooth path needs from the boat's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathLimits {
    /// Largest cut inside a sharp corner, m.
    pub corner_cut_m: f64,
    /// Yaw-rate limit of the heading reference, rad/s.
    pub rate_max: f64,
    /// Acceleration limit of the speed reference, m/s^2.
    pub accel_max: f64,
}

impl PathLimits {
    /// The smallest fillet radius, m.
    pub fn radius_min_m(&self) -> f64 {
        TURN_SPEED_MIN_M_S / (TURN_RATE_SHARE * self.rate_max.max(1e-3))
    }

    /// The fastest a fillet of radius `r` m is sailed, m/s.
    pub fn turn_speed(&self, r: f64) -> f64 {
        (TURN_RATE_SHARE * self.rate_max * r).max(TURN_SPEED_MIN_M_S)
    }
}

/// One piece of the smooth path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// From `a` along the unit vector `t`.
    Line { a: Vector2<f64>, t: Vector2<f64> },
    /// Round `c` at radius `r`, starting at angle `phi0` (from north, of the
    /// start point seen from the centre), turning `sign` (+1 to starboard).
    Arc {
        c: Vector2<f64>,
        r: f64,
        phi0: f64,
        sign: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    shape: Shape,
    /// Arc length at its start along the smooth path, m.
    s0: f64,
    len: f64,
    /// Path angle at its start, rad.
    psi0: f64,
    /// Signed curvature, 1/m (positive turning to starboard).
    kappa: f64,
    /// Fastest speed on it, m/s (infinite on a line).
    v_max: f64,
    /// Index of the polyline segment it lies on (a fillet: the segment it
    /// leaves).
    seg: usize,
}

/// The nearest point of the smooth path to the boat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Arc length of the nearest point, m.
    pub s: f64,
    /// Cross-track error, m, positive to starboard of the path.
    pub xtrack_m: f64,
    /// Path angle there, rad.
    pub psi_p: f64,
}

/// The smooth path through a polyline.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothPath {
    pieces: Vec<Piece>,
}

impl SmoothPath {
    /// Fillets the corners of `pts` (north, east m; consecutive duplicates
    /// are dropped). At least two distinct points are needed; with fewer
    /// the path is empty.
    pub fn new(pts: &[Vector2<f64>], lim: &PathLimits) -> Self {
        let mut p: Vec<Vector2<f64>> = Vec::with_capacity(pts.len());
        for &q in pts {
            if p.last()
                .is_none_or(|l: &Vector2<f64>| (q - l).norm() > 1e-3)
            {
                p.push(q);
            }
        }
        let n = p.len();
        let mut pieces = Vec::with_capacity(2 * n);
        if n < 2 {
            return Self { pieces };
        }
        let seg_len: Vec<f64> = p.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        let seg_dir: Vec<Vector2<f64>> = p.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
        let seg_psi: Vec<f64> = seg_dir.iter().map(|d| d.y.atan2(d.x)).collect();
        // Tangent distance and radius of each vertex's fillet.
        let r_min = lim.radius_min_m();
        let mut fillet = vec![(0.0f64, 0.0f64, 0.0f64); n];
        for i in 1..n - 1 {
            let theta = angle::diff(seg_psi[i], seg_psi[i - 1]);
            if theta.abs() < STRAIGHT_RAD {
                continue;
            }
            let half = 0.5 * theta.abs();
            let tan_h = half.tan();
            let r_fit = 0.5 * seg_len[i - 1].min(seg_len[i]) / tan_h;
            let r_cut = lim.corner_cut_m / (1.0 / half.cos() - 1.0);
            let r = r_fit.min(r_cut.max(r_min));
            fillet[i] = (r * tan_h, r, theta);
        }
        let mut s = 0.0;
        let v_line = f64::INFINITY;
        for k in 0..n - 1 {
            // The straight part of segment k.
            let start = fillet[k].0;
            let end = seg_len[k] - fillet[k + 1].0;
            if end - start > 1e-9 {
                pieces.push(Piece {
                    shape: Shape::Line {
                        a: p[k] + seg_dir[k] * start,
                        t: seg_dir[k],
                    },
                    s0: s,
                    len: end - start,
                    psi0: seg_psi[k],
                    kappa: 0.0,
                    v_max: v_line,
                    seg: k,
                });
                s += end - start;
            }
            // The fillet at its end vertex.
            let (d, r, theta) = fillet[k + 1];
            if d > 0.0 {
                let sign = theta.signum();
                let t1 = p[k + 1] - seg_dir[k] * d;
                let n_stbd = Vector2::new(-seg_dir[k].y, seg_dir[k].x);
                let c = t1 + n_stbd * (sign * r);
                let rel = t1 - c;
                let len = r * theta.abs();
                pieces.push(Piece {
                    shape: Shape::Arc {
                        c,
                        r,
                        phi0: rel.y.atan2(rel.x),
                        sign,
                    },
                    s0: s,
                    len,
                    psi0: seg_psi[k],
                    kappa: sign / r,
                    v_max: lim.turn_speed(r),
                    seg: k,
                });
                s += len;
            }
        }
        Self { pieces }
    }

    /// Length of the smooth path, m.
    pub fn length(&self) -> f64 {
        self.pieces.last().map_or(0.0, |p| p.s0 + p.len)
    }

    /// The smallest fillet radius on the path, m (infinite for none).
    pub fn min_radius_m(&self) -> f64 {
        self.pieces
            .iter()
            .filter(|p| p.kappa != 0.0)
            .map(|p| 1.0 / p.kappa.abs())
            .fold(f64::INFINITY, f64::min)
    }

    /// The nearest point to `pos` on the pieces of polyline segments up to
    /// `last_seg`. The first piece extends backwards and the last one
    /// forwards, as lines along their ends' tangents.
    pub fn nearest(&self, pos: Vector2<f64>, last_seg: usize) -> Option<Nearest> {
        self.nearest_where(pos, last_seg, |_| true)
    }

    /// [`Self::nearest`], leaving out the straight parts of the segments
    /// before `seg` that head more than [`BEHIND_TURN_RAD`] away from it
    /// (a line sailed the other way, or the hop across to it: a boat a
    /// swath off it is on its next line, not back on it); the fillets and
    /// the chords of a turn are kept.
    pub fn nearest_ahead_of(
        &self,
        pos: Vector2<f64>,
        seg: usize,
        last_seg: usize,
    ) -> Option<Nearest> {
        let psi = self.pieces.iter().find(|p| p.seg == seg).map(|p| p.psi0);
        self.nearest_where(pos, last_seg, |pc| {
            let Some(psi) = psi else {
                return true;
            };
            pc.seg >= seg
                || matches!(pc.shape, Shape::Arc { .. })
                || angle::diff(pc.psi0, psi).abs() <= BEHIND_TURN_RAD
        })
    }

    fn nearest_where(
        &self,
        pos: Vector2<f64>,
        last_seg: usize,
        keep: impl Fn(&Piece) -> bool,
    ) -> Option<Nearest> {
        let count = self.pieces.len();
        let mut best: Option<(f64, Nearest)> = None;
        for (i, pc) in self.pieces.iter().enumerate() {
            if pc.seg > last_seg && best.is_some() {
                break;
            }
            if !keep(pc) {
                continue;
            }
            let (first, last) = (i == 0, i + 1 == count);
            let (l, e) = match pc.shape {
                Shape::Line { a, t } => {
                    let rel = pos - a;
                    let mut l = rel.dot(&t);
                    if !first {
                        l = l.max(0.0);
                    }
                    if !last {
                        l = l.min(pc.len);
                    }
                    let q = a + t * l;
                    let d = pos - q;
                    let side = t.x * d.y - t.y * d.x;
                    (l, d.norm().copysign(side))
                }
                Shape::Arc { c, r, phi0, sign } => {
                    let rel = pos - c;
                    let phi = rel.y.atan2(rel.x);
                    let sweep = pc.len / r;
                    let mut delta = angle::diff(phi, phi0) * sign;
                    // Outside the arc's sweep: the nearer end.
                    if !(0.0..=sweep).contains(&delta) {
                        let to_start = delta.abs();
                        let to_end = angle::diff(phi, phi0 + sign * sweep).abs();
                        delta = if to_start <= to_end { 0.0 } else { sweep };
                    }
                    let q_phi = phi0 + sign * delta;
                    let q = c + Vector2::new(q_phi.cos(), q_phi.sin()) * r;
                    let d = pos - q;
                    let psi = pc.psi0 + sign * delta;
                    let side = psi.cos() * d.y - psi.sin() * d.x;
                    (delta * r, d.norm().copysign(side))
                }
            };
            if best.as_ref().is_none_or(|(b, _)| e.abs() < *b - 1e-9) {
                best = Some((
                    e.abs(),
                    Nearest {
                        s: pc.s0 + l,
                        xtrack_m: e,
                        psi_p: angle::wrap_pi(pc.psi0 + pc.kappa * l.max(0.0).min(pc.len)),
                    },
                ));
            }
        }
        best.map(|(_, n)| n)
    }

    /// Arc length where the pieces of polyline segment `seg` end (its
    /// straight part and the fillet at its end vertex), m; `None` when it
    /// has none.
    pub fn segment_end(&self, seg: usize) -> Option<f64> {
        self.pieces
            .iter()
            .rev()
            .find(|p| p.seg == seg)
            .map(|p| p.s0 + p.len)
    }

    fn piece_at(&self, s: f64) -> Option<&Piece> {
        self.pieces
            .iter()
            .find(|p| s < p.s0 + p.len)
            .or(self.pieces.last())
    }

    /// Signed curvature at arc length `s`, 1/m (0 beyond the ends).
    pub fn curvature(&self, s: f64) -> f64 {
        if s < 0.0 || s > self.length() {
            return 0.0;
        }
        self.piece_at(s).map_or(0.0, |p| p.kappa)
    }

    /// The fastest the boat at arc length `s` may sail so that, slowing at
    /// `decel` m/s^2, it meets every piece ahead at that piece's speed, m/s
    /// (infinite for no limit).
    pub fn speed_limit(&self, s: f64, decel: f64) -> f64 {
        let mut v = f64::INFINITY;
        for p in &self.pieces {
            if p.v_max.is_infinite() || p.s0 + p.len < s {
                continue;
            }
            let ahead = (p.s0 - s).max(0.0);
            v = v.min((p.v_max * p.v_max + 2.0 * decel * ahead).sqrt());
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn v(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    fn lim() -> PathLimits {
        PathLimits {
            corner_cut_m: 1.0,
            rate_max: 15f64.to_radians(),
            accel_max: 0.1,
        }
    }

    #[test]
    fn a_straight_polyline_is_one_line() {
        let p = SmoothPath::new(&[v(0.0, 0.0), v(10.0, 0.0), v(20.0, 0.0)], &lim());
        assert!((p.length() - 20.0).abs() < 1e-9);
        let n = p.nearest(v(5.0, 2.0), 9).unwrap();
        assert!((n.s - 5.0).abs() < 1e-9 && (n.xtrack_m - 2.0).abs() < 1e-9);
        assert!(n.psi_p.abs() < 1e-12);
        assert_eq!(p.speed_limit(0.0, 0.1), f64::INFINITY);
        // Beyond the ends the first and last pieces go on.
        let n = p.nearest(v(-4.0, -1.0), 9).unwrap();
        assert!((n.s + 4.0).abs() < 1e-9 && (n.xtrack_m + 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_right_angle_is_cut_by_the_corner_cut_and_slowed_for() {
        // A boat that turns fast enough for the 1 m cut's radius.
        let l = PathLimits {
            rate_max: 30f64.to_radians(),
            ..lim()
        };
        let p = SmoothPath::new(&[v(0.0, 0.0), v(40.0, 0.0), v(40.0, 40.0)], &l);
        // Radius r with r (sqrt 2 - 1) = 1 m.
        let r = 1.0 / (2f64.sqrt() - 1.0);
        assert!(r > l.radius_min_m());
        assert!((p.min_radius_m() - r).abs() < 1e-9);
        // With the default rate limit that radius is too small: the boat
        // turns on its smallest radius and cuts more.
        let slow = SmoothPath::new(&[v(0.0, 0.0), v(40.0, 0.0), v(40.0, 40.0)], &lim());
        assert!((slow.min_radius_m() - lim().radius_min_m()).abs() < 1e-9);
        assert!(lim().radius_min_m() > r);
        // The fillet's middle is 1 m inside the vertex.
        let n = p.nearest(v(40.0, 0.0), 9).unwrap();
        assert!((n.xtrack_m.abs() - 1.0).abs() < 1e-9, "{n:?}");
        assert!(
            n.xtrack_m < 0.0,
            "the vertex is to port of a starboard fillet"
        );
        assert!((angle::diff(n.psi_p, FRAC_PI_2 / 2.0)).abs() < 1e-9);
        // The fillet starts r before the vertex (tangent distance r tan 45).
        assert!((p.curvature(40.0 - r + 0.5) - 1.0 / r).abs() < 1e-9);
        assert_eq!(p.curvature(40.0 - r - 0.5), 0.0);
        // Slows to the turn speed at the fillet, and before it by the decel.
        let v_turn = l.turn_speed(r);
        assert!((p.speed_limit(40.0 - r, 0.1) - v_turn).abs() < 1e-9);
        let ahead = p.speed_limit(40.0 - r - 5.0, 0.1);
        assert!((ahead - (v_turn * v_turn + 1.0).sqrt()).abs() < 1e-9);
        assert_eq!(p.speed_limit(60.0, 0.1), f64::INFINITY, "after it");
    }

    #[test]
    fn an_acute_corner_keeps_the_smallest_radius() {
        let l = lim();
        let b = 150f64.to_radians();
        let p = SmoothPath::new(
            &[
                v(0.0, 0.0),
                v(40.0, 0.0),
                v(40.0 + 40.0 * b.cos(), 40.0 * b.sin()),
            ],
            &l,
        );
        assert!((p.min_radius_m() - l.radius_min_m()).abs() < 1e-9);
        assert!((l.turn_speed(l.radius_min_m()) - TURN_SPEED_MIN_M_S).abs() < 1e-9);
    }

    #[test]
    fn a_reversal_cuts_the_path() {
        let pts = [v(0.0, 0.0), v(20.0, 0.0), v(0.0, 0.0), v(0.0, 10.0)];
        // Sailing to the reversal: the path ends there.
        assert_eq!(reversal_bounds(&pts, 0), (0, 1));
        // Sailing back from it: the path starts there.
        assert_eq!(reversal_bounds(&pts, 1), (1, 3));
        // A right angle is no reversal.
        assert_eq!(reversal_bounds(&pts[1..], 1), (0, 2));
    }

    #[test]
    fn a_chopped_arc_becomes_the_circle_inside_its_chords() {
        let r = 5.0;
        let n = 6;
        let mut pts = vec![v(0.0, 0.0)];
        for i in 0..=n {
            let a = PI * i as f64 / n as f64;
            pts.push(v(20.0 + r * a.sin(), r - r * a.cos()));
        }
        pts.push(v(0.0, 2.0 * r));
        let p = SmoothPath::new(&pts, &lim());
        // Interior fillets: tangent at chord midpoints, radius r cos(step / 2).
        let inner = r * (PI / n as f64 / 2.0).cos();
        let k = p.curvature(20.0 + 0.5 * PI * inner);
        assert!((k - 1.0 / inner).abs() < 1e-6, "{k}");
        // A point on the circle is a sagitta outside the smooth path, to port.
        let at = v(20.0 + r, r);
        let near = p.nearest(at, 99).unwrap();
        assert!(near.xtrack_m < 0.0 && near.xtrack_m > -0.25, "{near:?}");
    }
}
