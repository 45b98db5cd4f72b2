//! Paths in the local plane: straight pieces and circular arcs joined with
//! a continuous heading (G1), which is what a boat with a minimum turn
//! radius can follow.
//!
//! Headings are radians counter-clockwise from +x (east).

use std::f64::consts::{PI, TAU};

use super::area::P2;

/// A position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub p: P2,
    /// Radians counter-clockwise from +x.
    pub heading: f64,
}

impl Pose {
    pub fn new(p: P2, heading: f64) -> Self {
        Self { p, heading }
    }
}

/// One piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    Line {
        a: P2,
        b: P2,
    },
    /// An arc about `c` of radius `r`, starting at angle `start` (radians,
    /// of the start point as seen from the centre) and turning `sweep`
    /// radians: positive counter-clockwise (a left turn).
    Arc {
        c: P2,
        r: f64,
        start: f64,
        sweep: f64,
    },
}

impl Piece {
    pub fn length(&self) -> f64 {
        match *self {
            Piece::Line { a, b } => (b[0] - a[0]).hypot(b[1] - a[1]),
            Piece::Arc { r, sweep, .. } => r * sweep.abs(),
        }
    }

    /// Point and heading at distance `s` from the start (clamped).
    pub fn at(&self, s: f64) -> Pose {
        match *self {
            Piece::Line { a, b } => {
                let l = self.length();
                let t = if l > 0.0 {
                    (s / l).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                Pose::new(
                    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
                    (b[1] - a[1]).atan2(b[0] - a[0]),
                )
            }
            Piece::Arc { c, r, start, sweep } => {
                let phi = start + sweep.signum() * (s / r).clamp(0.0, sweep.abs());
                let heading = phi + sweep.signum() * PI / 2.0;
                Pose::new([c[0] + r * phi.cos(), c[1] + r * phi.sin()], heading)
            }
        }
    }

    pub fn start(&self) -> Pose {
        self.at(0.0)
    }

    /// The arc of radius `r` from `p` turning `sweep` (positive: left).
    pub fn turn_from(p: Pose, r: f64, sweep: f64) -> Piece {
        let side = sweep.signum();
        let h = p.heading;
        Piece::Arc {
            c: [p.p[0] - side * r * h.sin(), p.p[1] + side * r * h.cos()],
            r,
            start: h - side * PI / 2.0,
            sweep,
        }
    }

    /// The arc of radius `r` turning `sweep` (positive: left) that ends
    /// at `p`.
    pub fn turn_into(p: Pose, r: f64, sweep: f64) -> Piece {
        let side = sweep.signum();
        let h = p.heading;
        Piece::Arc {
            c: [p.p[0] - side * r * h.sin(), p.p[1] + side * r * h.cos()],
            r,
            start: h - side * PI / 2.0 - sweep,
            sweep,
        }
    }

    pub fn end(&self) -> Pose {
        self.at(self.length())
    }

    /// The parallel piece `d` metres to the left (negative: right). An arc
    /// turning left gets radius `r - d`; its caller keeps `d < r`.
    pub fn offset(&self, d: f64) -> Piece {
        match *self {
            Piece::Line { a, b } => {
                let h = (b[1] - a[1]).atan2(b[0] - a[0]);
                let (nx, ny) = (-h.sin() * d, h.cos() * d);
                Piece::Line {
                    a: [a[0] + nx, a[1] + ny],
                    b: [b[0] + nx, b[1] + ny],
                }
            }
            Piece::Arc { c, r, start, sweep } => Piece::Arc {
                c,
                r: r - sweep.signum() * d,
                start,
                sweep,
            },
        }
    }

    /// The same piece moved by `v` (a translated copy: same shape, same
    /// curvature).
    pub fn translated(&self, v: P2) -> Piece {
        let mv = |p: P2| [p[0] + v[0], p[1] + v[1]];
        match *self {
            Piece::Line { a, b } => Piece::Line { a: mv(a), b: mv(b) },
            Piece::Arc { c, r, start, sweep } => Piece::Arc {
                c: mv(c),
                r,
                start,
                sweep,
            },
        }
    }

    /// Curvature, 1/m (0 on a straight piece).
    pub fn curvature(&self) -> f64 {
        match *self {
            Piece::Line { .. } => 0.0,
            Piece::Arc { r, .. } => 1.0 / r,
        }
    }

    /// Rotate counter-clockwise by `angle` about the origin.
    pub fn rotated(&self, angle: f64) -> Piece {
        let rot = |p: P2| {
            let (s, c) = angle.sin_cos();
            [c * p[0] - s * p[1], s * p[0] + c * p[1]]
        };
        match *self {
            Piece::Line { a, b } => Piece::Line {
                a: rot(a),
                b: rot(b),
            },
            Piece::Arc { c, r, start, sweep } => Piece::Arc {
                c: rot(c),
                r,
                start: start + angle,
                sweep,
            },
        }
    }

    /// Points along the piece, the start included and the end excluded, at
    /// most `step` metres apart.
    pub fn sample(&self, step: f64, out: &mut Vec<P2>) {
        let l = self.length();
        let n = (l / step).ceil().max(1.0) as usize;
        for i in 0..n {
            out.push(self.at(l * i as f64 / n as f64).p);
        }
    }
}

/// What a piece of a survey path is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A run line: the echosounder's data.
    Run,
    /// A turn between run lines of one cell.
    Turn,
    /// A transit between cells.
    Transit,
    /// A perimeter (headland) pass along the shore or around a hole:
    /// sounding, like a run line, but curved.
    Perimeter,
}

impl Role {
    /// Whether the echosounder's data from this piece is part of the survey
    /// proper (run lines and perimeter passes, sailed at survey speed).
    pub fn sounds(self) -> bool {
        matches!(self, Role::Run | Role::Perimeter)
    }
}

/// A sequence of pieces, each with its role.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Path {
    pub pieces: Vec<(Piece, Role)>,
}

impl Path {
    pub fn push(&mut self, piece: Piece, role: Role) {
        if piece.length() > 1e-9 {
            self.pieces.push((piece, role));
        }
    }

    pub fn extend(&mut self, pieces: impl IntoIterator<Item = Piece>, role: Role) {
        for p in pieces {
            self.push(p, role);
        }
    }

    pub fn length(&self) -> f64 {
        self.pieces.iter().map(|(p, _)| p.length()).sum()
    }

    pub fn start(&self) -> Option<Pose> {
        self.pieces.first().map(|(p, _)| p.start())
    }

    pub fn end(&self) -> Option<Pose> {
        self.pieces.last().map(|(p, _)| p.end())
    }

    /// The parallel path `d` metres to the left.
    pub fn offset(&self, d: f64) -> Path {
        Path {
            pieces: self.pieces.iter().map(|(p, r)| (p.offset(d), *r)).collect(),
        }
    }

    /// The path moved by `v`: what a boat in a slot of a formation of
    /// translated copies sails.
    pub fn translated(&self, v: P2) -> Path {
        Path {
            pieces: self
                .pieces
                .iter()
                .map(|(p, r)| (p.translated(v), *r))
                .collect(),
        }
    }

    pub fn rotated(&self, angle: f64) -> Path {
        Path {
            pieces: self
                .pieces
                .iter()
                .map(|(p, r)| (p.rotated(angle), *r))
                .collect(),
        }
    }

    /// The smallest arc radius, m (infinite for a path of straight pieces).
    pub fn min_radius(&self) -> f64 {
        self.pieces
            .iter()
            .filter_map(|(p, _)| match p {
                Piece::Arc { r, .. } => Some(*r),
                Piece::Line { .. } => None,
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The largest jump in position or heading between consecutive pieces
    /// (m, rad): zero for a path a boat can follow.
    pub fn max_discontinuity(&self) -> (f64, f64) {
        let mut worst = (0.0f64, 0.0f64);
        for w in self.pieces.windows(2) {
            let (a, b) = (w[0].0.end(), w[1].0.start());
            let dp = (a.p[0] - b.p[0]).hypot(a.p[1] - b.p[1]);
            let dh = angle_diff(a.heading, b.heading).abs();
            worst = (worst.0.max(dp), worst.1.max(dh));
        }
        worst
    }

    /// Points along the whole path at most `step` apart, ends included.
    pub fn sample(&self, step: f64) -> Vec<P2> {
        let mut out = Vec::new();
        for (p, _) in &self.pieces {
            p.sample(step, &mut out);
        }
        if let Some(e) = self.end() {
            out.push(e.p);
        }
        out
    }

    /// Waypoints that reproduce the path: the ends of straight pieces and
    /// points on arcs spaced so that the chord strays at most `chord_tol_m`
    /// from the arc. Consecutive duplicates are dropped.
    pub fn waypoints(&self, chord_tol_m: f64) -> Vec<P2> {
        let mut out: Vec<P2> = Vec::new();
        let push = |p: P2, out: &mut Vec<P2>| {
            if out
                .last()
                .is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > 1e-6)
            {
                out.push(p);
            }
        };
        for (piece, _) in &self.pieces {
            push(piece.start().p, &mut out);
            if let Piece::Arc { r, sweep, .. } = *piece {
                // Sagitta r (1 - cos(step / 2)) <= tolerance.
                let step = 2.0 * (1.0 - (chord_tol_m / r).min(1.0)).acos();
                let n = (sweep.abs() / step.max(1e-3)).ceil() as usize;
                for i in 1..n {
                    push(piece.at(piece.length() * i as f64 / n as f64).p, &mut out);
                }
            }
        }
        if let Some(e) = self.end() {
            push(e.p, &mut out);
        }
        out
    }
}

/// `a - b` wrapped to (-pi, pi].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    if d > PI {
        d - TAU
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_at_and_offset() {
        // A left half turn of radius 5 about the origin, starting at (0, -5)
        // heading east.
        let arc = Piece::Arc {
            c: [0.0, 0.0],
            r: 5.0,
            start: -PI / 2.0,
            sweep: PI,
        };
        let s = arc.start();
        assert!((s.p[0]).abs() < 1e-12 && (s.p[1] + 5.0).abs() < 1e-12);
        assert!(angle_diff(s.heading, 0.0).abs() < 1e-12);
        let e = arc.end();
        assert!((e.p[1] - 5.0).abs() < 1e-12 && angle_diff(e.heading, PI).abs() < 1e-12);
        assert!((arc.length() - 5.0 * PI).abs() < 1e-12);
        // 2 m to the left is the inside of a left turn.
        let Piece::Arc { r, .. } = arc.offset(2.0) else {
            panic!()
        };
        assert_eq!(r, 3.0);
    }

    #[test]
    fn waypoints_keep_the_chord_within_tolerance() {
        let arc = Piece::Arc {
            c: [0.0, 0.0],
            r: 10.0,
            start: 0.0,
            sweep: -PI,
        };
        let mut p = Path::default();
        p.push(arc, Role::Turn);
        let w = p.waypoints(0.1);
        for pair in w.windows(2) {
            let mid = [
                (pair[0][0] + pair[1][0]) / 2.0,
                (pair[0][1] + pair[1][1]) / 2.0,
            ];
            let sag = 10.0 - mid[0].hypot(mid[1]);
            assert!(sag <= 0.1 + 1e-9, "{sag}");
        }
        assert!(w.len() >= 8);
    }
}
