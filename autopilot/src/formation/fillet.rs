//! The virtual leader's path: the mission's legs joined by tangent arcs
//! (fillets), parameterised by arc length, so that the leader sails a path
//! with a curvature it and its boats can follow, and never a corner.
//!
//! A fillet at a waypoint is as large as the legs either side allow (each
//! leg lends half its length to each of its inner ends, all of it to the
//! path's first and last waypoint), and no larger than a cap. A planner's
//! arc arrives as chords whose vertices lie on the arc: their fillets
//! rebuild it, a little inside it. Where a fillet is tighter than the
//! boats can turn at cruise speed, the leader slows for it (see
//! [`super::virtual_leader`]); it never leaves the path.

use nalgebra::Vector2;

use crate::control::angle;

type V2 = Vector2<f64>;

/// Turns smaller than this are sailed straight, rad.
const STRAIGHT_RAD: f64 = 1e-6;

/// One piece of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Line {
        from: V2,
        dir: V2,
    },
    /// `sign` +1 turns to starboard (course increasing), -1 to port.
    Arc {
        centre: V2,
        radius: f64,
        /// The angle of the start point seen from the centre, rad.
        phi0: f64,
        /// The course at the start, rad.
        course0: f64,
        sign: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    /// Arc length at its start, m.
    s0: f64,
    len: f64,
    shape: Shape,
}

/// Where the path is at an arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub pos: V2,
    /// Course, rad from north.
    pub course: f64,
    /// Signed curvature, 1/m, positive turning to starboard.
    pub curvature: f64,
}

/// An arc of the path, for speed planning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcAhead {
    /// Arc length where it starts and ends, m.
    pub s0: f64,
    pub s1: f64,
    pub radius: f64,
    /// Turns to starboard.
    pub starboard: bool,
}

/// Waypoints joined by tangent arcs.
#[derive(Debug, Clone, PartialEq)]
pub struct FilletPath {
    pieces: Vec<Piece>,
    /// Per waypoint, the arc length at which it counts as passed: 0 for the
    /// first, the middle of its fillet (or the corner) for the others, the
    /// end for the last.
    passed: Vec<f64>,
    total: f64,
}

impl FilletPath {
    /// The path through `wps` (at least two, consecutive ones distinct),
    /// with fillets of at most `max_radius_m`.
    pub fn new(wps: &[V2], max_radius_m: f64) -> Self {
        let n = wps.len();
        assert!(n >= 2, "a path needs two waypoints");
        let legs: Vec<V2> = wps.windows(2).map(|w| w[1] - w[0]).collect();
        let len: Vec<f64> = legs.iter().map(|l| l.norm()).collect();
        // Tangent length and radius of the fillet at each inner waypoint.
        let mut tangent = vec![0.0; n];
        let mut radius = vec![f64::INFINITY; n];
        let mut turn = vec![0.0; n];
        for k in 1..n - 1 {
            let (a, b) = (legs[k - 1], legs[k]);
            let th = angle::diff(b.y.atan2(b.x), a.y.atan2(a.x));
            turn[k] = th;
            if th.abs() < STRAIGHT_RAD {
                continue;
            }
            let avail_in = if k == 1 { len[0] } else { len[k - 1] / 2.0 };
            let avail_out = if k + 2 == n { len[k] } else { len[k] / 2.0 };
            let half = (th.abs() / 2.0).tan();
            let r = (avail_in.min(avail_out) / half).min(max_radius_m);
            radius[k] = r;
            tangent[k] = r * half;
        }
        let mut pieces = Vec::with_capacity(2 * n);
        let mut passed = vec![0.0; n];
        let mut s = 0.0;
        let push = |pieces: &mut Vec<Piece>, s: &mut f64, len: f64, shape: Shape| {
            if len > 1e-9 {
                pieces.push(Piece { s0: *s, len, shape });
                *s += len;
            }
        };
        for k in 0..n - 1 {
            let dir = legs[k] / len[k];
            let from = wps[k] + dir * tangent[k];
            let line = len[k] - tangent[k] - tangent[k + 1];
            push(
                &mut pieces,
                &mut s,
                line.max(0.0),
                Shape::Line { from, dir },
            );
            let k1 = k + 1;
            if k1 == n - 1 {
                passed[k1] = s;
                break;
            }
            if !radius[k1].is_finite() {
                passed[k1] = s;
                continue;
            }
            let r = radius[k1];
            let sign = turn[k1].signum();
            let start = wps[k1] - dir * tangent[k1];
            let course0 = dir.y.atan2(dir.x);
            let starboard = Vector2::new(-course0.sin(), course0.cos());
            let centre = start + sign * r * starboard;
            let d = start - centre;
            let arc = r * turn[k1].abs();
            passed[k1] = s + arc / 2.0;
            push(
                &mut pieces,
                &mut s,
                arc,
                Shape::Arc {
                    centre,
                    radius: r,
                    phi0: d.y.atan2(d.x),
                    course0,
                    sign,
                },
            );
        }
        passed[n - 1] = s;
        Self {
            pieces,
            passed,
            total: s,
        }
    }

    /// Its length, m.
    pub fn length(&self) -> f64 {
        self.total
    }

    /// The arc length at which waypoint `k` counts as passed.
    pub fn passed_at(&self, k: usize) -> f64 {
        self.passed[k.min(self.passed.len() - 1)]
    }

    /// How many waypoints are passed at arc length `s` (at least one: the
    /// first).
    pub fn passed_count(&self, s: f64) -> usize {
        1 + self.passed[1..].iter().take_while(|p| **p <= s).count()
    }

    fn piece_at(&self, s: f64) -> Option<&Piece> {
        let i = self.pieces.partition_point(|p| p.s0 + p.len < s);
        self.pieces.get(i).or(self.pieces.last())
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> PathPoint {
        let s = s.clamp(0.0, self.total);
        let Some(p) = self.piece_at(s) else {
            // A path of one point: nowhere to go.
            return PathPoint {
                pos: Vector2::zeros(),
                course: 0.0,
                curvature: 0.0,
            };
        };
        let u = (s - p.s0).clamp(0.0, p.len);
        match p.shape {
            Shape::Line { from, dir } => PathPoint {
                pos: from + dir * u,
                course: dir.y.atan2(dir.x),
                curvature: 0.0,
            },
            Shape::Arc {
                centre,
                radius,
                phi0,
                course0,
                sign,
            } => {
                let phi = phi0 + sign * u / radius;
                PathPoint {
                    pos: centre + radius * Vector2::new(phi.cos(), phi.sin()),
                    course: angle::wrap_pi(course0 + sign * u / radius),
                    curvature: sign / radius,
                }
            }
        }
    }

    /// The arcs that end after `s` and start before `s + horizon`, in order.
    pub fn arcs_ahead(&self, s: f64, horizon: f64) -> impl Iterator<Item = ArcAhead> + '_ {
        let i = self.pieces.partition_point(|p| p.s0 + p.len < s);
        self.pieces[i..]
            .iter()
            .take_while(move |p| p.s0 <= s + horizon)
            .filter_map(|p| match p.shape {
                Shape::Arc { radius, sign, .. } => Some(ArcAhead {
                    s0: p.s0,
                    s1: p.s0 + p.len,
                    radius,
                    starboard: sign > 0.0,
                }),
                Shape::Line { .. } => None,
            })
    }

    /// The arc length of the point of the path nearest `p`, m.
    pub fn nearest(&self, p: V2) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for piece in &self.pieces {
            let u = match piece.shape {
                Shape::Line { from, dir } => (p - from).dot(&dir).clamp(0.0, piece.len),
                Shape::Arc {
                    centre,
                    radius,
                    phi0,
                    sign,
                    ..
                } => {
                    let d = p - centre;
                    let a = angle::diff(d.y.atan2(d.x), phi0) * sign;
                    (a * radius).clamp(0.0, piece.len)
                }
            };
            let s = piece.s0 + u;
            let d = (self.at(s).pos - p).norm();
            if d < best.0 {
                best = (d, s);
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> V2 {
        Vector2::new(x, y)
    }

    #[test]
    fn a_right_angle_gets_a_tangent_quarter_circle() {
        // North 100 m, then east 100 m: a fillet of 10 m to starboard.
        let p = FilletPath::new(&[v(0.0, 0.0), v(100.0, 0.0), v(100.0, 100.0)], 10.0);
        let arc = std::f64::consts::FRAC_PI_2 * 10.0;
        assert!((p.length() - (180.0 + arc)).abs() < 1e-9, "{}", p.length());
        let a = p.at(90.0);
        assert!((a.pos - v(90.0, 0.0)).norm() < 1e-9);
        assert_eq!(a.curvature, 0.0);
        let mid = p.at(90.0 + arc / 2.0);
        assert!((mid.curvature - 0.1).abs() < 1e-12);
        let c = v(90.0, 10.0);
        assert!(((mid.pos - c).norm() - 10.0).abs() < 1e-9);
        assert!((mid.course - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        let out = p.at(90.0 + arc);
        assert!((out.pos - v(100.0, 10.0)).norm() < 1e-9, "{}", out.pos);
        assert!((p.at(p.length()).pos - v(100.0, 100.0)).norm() < 1e-9);
        // The corner counts as passed in the middle of its fillet.
        assert!((p.passed_at(1) - (90.0 + arc / 2.0)).abs() < 1e-9);
        assert_eq!(p.passed_count(0.0), 1);
        assert_eq!(p.passed_count(100.0), 2);
        assert_eq!(p.passed_count(p.length()), 3);
        let arcs: Vec<ArcAhead> = p.arcs_ahead(0.0, 1000.0).collect();
        assert_eq!(arcs.len(), 1);
        assert!(arcs[0].starboard);
        assert!((p.nearest(v(95.0, 5.0)) - (90.0 + arc / 2.0)).abs() < 1e-6);
        assert!((p.nearest(v(50.0, -3.0)) - 50.0).abs() < 1e-9);
    }

    #[test]
    fn short_legs_shrink_the_fillet_and_a_port_turn_goes_the_other_way() {
        // A zigzag of 4 m legs: each leg lends 2 m to each corner.
        let p = FilletPath::new(
            &[v(0.0, 0.0), v(4.0, 0.0), v(4.0, -4.0), v(8.0, -4.0)],
            50.0,
        );
        let arcs: Vec<ArcAhead> = p.arcs_ahead(0.0, 100.0).collect();
        assert_eq!(arcs.len(), 2);
        assert!(!arcs[0].starboard && arcs[1].starboard);
        // The first corner: 4 m in (the first leg lends all of it), 2 m out.
        assert!((arcs[0].radius - 2.0).abs() < 1e-9, "{:?}", arcs[0]);
        let end = p.at(p.length());
        assert!((end.pos - v(8.0, -4.0)).norm() < 1e-9, "{}", end.pos);
        // Course is continuous along the whole path.
        let mut last = p.at(0.0).course;
        let mut s = 0.0;
        while s < p.length() {
            s += 0.01;
            let c = p.at(s).course;
            assert!(angle::diff(c, last).abs() < 0.01, "at {s}");
            last = c;
        }
    }

    #[test]
    fn a_chopped_arc_is_rebuilt_close_to_the_arc() {
        // A U-turn of radius 5 m as a planner sends it: chords with a
        // sagitta of 0.2 m.
        let r: f64 = 5.0;
        let step = 2.0 * (1.0 - 0.2 / r).acos();
        let k = (std::f64::consts::PI / step).ceil() as usize;
        let mut wps = vec![v(-50.0, 0.0)];
        for i in 0..=k {
            let a = std::f64::consts::PI * i as f64 / k as f64;
            wps.push(v(r * a.sin(), r - r * a.cos()));
        }
        wps.push(v(-50.0, 2.0 * r));
        let p = FilletPath::new(&wps, 15.0);
        let mut s = 0.0;
        while s < p.length() {
            let q = p.at(s);
            if q.pos.x > 0.0 {
                let d = (q.pos - v(0.0, r)).norm();
                // Never outside the planned arc, never far inside it.
                assert!(d <= r + 1e-9 && d > r - 0.25, "{d} at {s}");
            }
            s += 0.05;
        }
    }
}
