//! Dubins paths: the shortest path between two poses for a vehicle that
//! moves forward only and turns no tighter than a radius (Dubins 1957;
//! the six words LSL, RSR, LSR, RSL, RLR, LRL).
//!
//! Each candidate is built piece by piece and kept only if it really ends
//! at the goal pose, so a numerical corner case can give a longer path but
//! never a wrong one.

use std::f64::consts::{PI, TAU};

use super::path::{angle_diff, Piece, Pose};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seg {
    L,
    S,
    R,
}

fn m2pi(a: f64) -> f64 {
    a.rem_euclid(TAU)
}

/// The six words' normalised segment lengths (t, p, q), where arc lengths
/// are angles and the straight length is in units of the radius.
fn candidates(d: f64, a: f64, b: f64) -> Vec<([Seg; 3], [f64; 3])> {
    use Seg::*;
    let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
    let cab = (a - b).cos();
    let mut out = Vec::new();
    // LSL
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let t1 = (cb - ca).atan2(d + sa - sb);
        out.push(([L, S, L], [m2pi(t1 - a), p2.sqrt(), m2pi(b - t1)]));
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let t1 = (ca - cb).atan2(d - sa + sb);
        out.push(([R, S, R], [m2pi(a - t1), p2.sqrt(), m2pi(t1 - b)]));
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let t0 = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        out.push(([L, S, R], [m2pi(t0 - a), p, m2pi(t0 - m2pi(b))]));
    }
    // RSL
    let p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let t0 = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        out.push(([R, S, L], [m2pi(a - t0), p, m2pi(b - t0)]));
    }
    // RLR
    let c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if c.abs() <= 1.0 {
        let phi = (ca - cb).atan2(d - sa + sb);
        let p = m2pi(TAU - c.acos());
        let t = m2pi(a - phi + m2pi(p / 2.0));
        out.push(([R, L, R], [t, p, m2pi(a - b - t + m2pi(p))]));
    }
    // LRL
    let c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if c.abs() <= 1.0 {
        let phi = (ca - cb).atan2(d + sa - sb);
        let p = m2pi(TAU - c.acos());
        let t = m2pi(-a - phi + p / 2.0);
        out.push(([L, R, L], [t, p, m2pi(m2pi(b) - a - t + m2pi(p))]));
    }
    out
}

fn build(from: Pose, r: f64, word: [Seg; 3], len: [f64; 3]) -> Vec<Piece> {
    let mut pose = from;
    let mut pieces = Vec::with_capacity(3);
    for (seg, l) in word.into_iter().zip(len) {
        let piece = match seg {
            Seg::S => {
                let d = l * r;
                Piece::Line {
                    a: pose.p,
                    b: [
                        pose.p[0] + d * pose.heading.cos(),
                        pose.p[1] + d * pose.heading.sin(),
                    ],
                }
            }
            Seg::L | Seg::R => {
                let s = if seg == Seg::L { 1.0 } else { -1.0 };
                let h = pose.heading;
                let c = [pose.p[0] - s * r * h.sin(), pose.p[1] + s * r * h.cos()];
                Piece::Arc {
                    c,
                    r,
                    start: h - s * PI / 2.0,
                    sweep: s * l,
                }
            }
        };
        if piece.length() > 1e-9 {
            pose = piece.end();
            pieces.push(piece);
        }
    }
    pieces
}

/// The shortest forward path from `from` to `to` with turns of radius `r`.
pub fn shortest(from: Pose, to: Pose, r: f64) -> Vec<Piece> {
    all(from, to, r).into_iter().next().unwrap_or_default()
}

/// Every valid Dubins path from `from` to `to`, shortest first.
pub fn all(from: Pose, to: Pose, r: f64) -> Vec<Vec<Piece>> {
    let (dx, dy) = (to.p[0] - from.p[0], to.p[1] - from.p[1]);
    let d = dx.hypot(dy) / r;
    let theta = if d > 0.0 { m2pi(dy.atan2(dx)) } else { 0.0 };
    let a = m2pi(from.heading - theta);
    let b = m2pi(to.heading - theta);
    let tol = 1e-6 * r.max(1.0);
    let mut out: Vec<(f64, Vec<Piece>)> = candidates(d, a, b)
        .into_iter()
        .filter(|(_, len)| len.iter().all(|l| l.is_finite()))
        .map(|(w, len)| build(from, r, w, len))
        .filter(|pieces| {
            let end = pieces.last().map(|p| p.end()).unwrap_or(from);
            (end.p[0] - to.p[0]).hypot(end.p[1] - to.p[1]) < tol
                && angle_diff(end.heading, to.heading).abs() < 1e-6
        })
        .map(|p| (p.iter().map(Piece::length).sum(), p))
        .collect();
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out.into_iter().map(|(_, p)| p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn len(p: &[Piece]) -> f64 {
        p.iter().map(Piece::length).sum()
    }

    #[test]
    fn u_turn_at_twice_the_radius_is_a_half_circle() {
        let p = shortest(Pose::new([0.0, 0.0], 0.0), Pose::new([0.0, 10.0], PI), 5.0);
        assert!((len(&p) - 5.0 * PI).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn straight_ahead_is_a_line() {
        let p = shortest(
            Pose::new([0.0, 0.0], 0.3),
            Pose::new(
                [30f64.cos() * 0.0 + 10.0 * 0.3f64.cos(), 10.0 * 0.3f64.sin()],
                0.3,
            ),
            5.0,
        );
        assert!((len(&p) - 10.0).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn narrow_u_turn_is_a_bulb() {
        // Lines 4 m apart with a 5 m radius: no arc-line-arc fits, the
        // shortest path is an omega (RLR/LRL) longer than the half circle.
        let p = shortest(Pose::new([0.0, 0.0], 0.0), Pose::new([0.0, 4.0], PI), 5.0);
        assert_eq!(p.len(), 3);
        assert!(p
            .iter()
            .all(|x| matches!(x, Piece::Arc { r, .. } if (*r - 5.0).abs() < 1e-12)));
        assert!(len(&p) > 5.0 * PI);
    }

    #[test]
    fn random_poses_always_connect_with_continuous_heading() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let a = Pose::new(
                [rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0)],
                rng.gen_range(-PI..PI),
            );
            let b = Pose::new(
                [rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0)],
                rng.gen_range(-PI..PI),
            );
            let r = rng.gen_range(1.0..20.0);
            let p = shortest(a, b, r);
            assert!(!p.is_empty(), "{a:?} {b:?} {r}");
            // Never shorter than the straight distance, joints continuous.
            assert!(len(&p) + 1e-9 >= (a.p[0] - b.p[0]).hypot(a.p[1] - b.p[1]));
            for w in p.windows(2) {
                let (e, s) = (w[0].end(), w[1].start());
                assert!((e.p[0] - s.p[0]).hypot(e.p[1] - s.p[1]) < 1e-9);
                assert!(angle_diff(e.heading, s.heading).abs() < 1e-9);
            }
        }
    }
}
