//! Perimeter (headland) passes: with inside turns the boats turn in a strip
//! along the shore and around every hole; these passes sail that strip so
//! it is sounded too.
//!
//! Level `i` follows the boundary at `max(margin + s/8, s/2) + i s` (s the
//! spacing; the area's inward offset from [`super::offset::inset`]), so
//! the first pass's swath reaches the wall and `levels` passes sound the
//! strip out to the lawnmower's edge. A boat cannot follow a sharp
//! corner, so each ring becomes a path of lines and arcs no tighter than
//! the boat's radius: a sharp corner is sailed round a loop where that
//! fits; an acute one where it does not, the outermost pass dives into,
//! down to the circle that touches both shores; other corners are rounded
//! with a fillet where it fits, consecutive short edges turning the same
//! way as one corner, and where no fillet fits, the two edges are joined by the shortest
//! Dubins path that keeps to the water. A link that cannot be made at all
//! breaks the ring into open chains.

use std::f64::consts::PI;

use super::area::{dist, Area, P2};
use super::clearance::Clearance;
use super::offset;
use super::path::{angle_diff, Piece, Pose};

/// One perimeter pass: links from edge midpoint to edge midpoint. A closed
/// loop can be entered at the start of any link.
#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    pub level: usize,
    pub links: Vec<Vec<Piece>>,
    /// Whether the last link ends where the first starts.
    pub closed: bool,
}

impl Pass {
    pub fn length(&self) -> f64 {
        self.links.iter().flatten().map(Piece::length).sum()
    }
}

/// The perimeter passes of `levels` levels at `spacing`.
pub fn passes(
    area: &Area,
    margin: f64,
    spacing: f64,
    levels: usize,
    radius: f64,
    clear: &Clearance,
) -> Vec<Pass> {
    let mut out = Vec::new();
    for level in 0..levels {
        let d = super::planner::level_distance(margin, spacing, level);
        let polys = offset::inset(area, d);
        for ring in offset::rings(&polys) {
            // A digitised shore wiggles; the pass follows its line, the
            // fillets and corners below take the wiggles out.
            // Within a few decimetres, enough to straighten a digitised
            // wall; on a curve the chords cut in as much, which the levels
            // (abutting, not overlapping) pay for in slivers.
            let ring = offset::simplify_ring(ring, (spacing / 32.0).clamp(0.05, 0.5));
            if ring.len() < 3 {
                continue;
            }
            out.extend(ring_passes(&ring, level, d - margin, radius, clear));
        }
    }
    out
}

fn heading(a: P2, b: P2) -> f64 {
    (b[1] - a[1]).atan2(b[0] - a[0])
}

fn mid(a: P2, b: P2) -> P2 {
    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
}

/// Intersection of the lines through `p` along `u` and through `q` along `v`.
fn meet(p: P2, u: P2, q: P2, v: P2) -> Option<P2> {
    let den = u[0] * v[1] - u[1] * v[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let t = ((q[0] - p[0]) * v[1] - (q[1] - p[1]) * v[0]) / den;
    Some([p[0] + t * u[0], p[1] + t * u[1]])
}

/// The fillet of radius `r` joining edge `a` (ending at the corner
/// group's start) to edge `b`, as line, arc, line from the midpoint of `a`
/// to the midpoint of `b`, if it fits within those half edges.
fn fillet(ring: &[P2], a: usize, b: usize, r: f64) -> Option<Vec<Piece>> {
    let n = ring.len();
    let (a0, a1) = (ring[a % n], ring[(a + 1) % n]);
    let (b0, b1) = (ring[b % n], ring[(b + 1) % n]);
    let (la, lb) = (dist(a0, a1), dist(b0, b1));
    let ua = [(a1[0] - a0[0]) / la, (a1[1] - a0[1]) / la];
    let ub = [(b1[0] - b0[0]) / lb, (b1[1] - b0[1]) / lb];
    let (ma, mb) = (mid(a0, a1), mid(b0, b1));
    let turn = angle_diff(heading(b0, b1), heading(a0, a1));
    if turn.abs() < 1e-9 {
        return (dist(a1, b0) < 1e-9).then(|| vec![Piece::Line { a: ma, b: mb }]);
    }
    if turn.abs() > PI - 0.05 {
        return None;
    }
    let x = meet(a0, ua, b0, ub)?;
    let t = r * (turn.abs() / 2.0).tan();
    let ta = [x[0] - t * ua[0], x[1] - t * ua[1]];
    let tb = [x[0] + t * ub[0], x[1] + t * ub[1]];
    // The tangent points must lie on the half edges next to the corner.
    let sa = (ta[0] - ma[0]) * ua[0] + (ta[1] - ma[1]) * ua[1];
    let sb = (mb[0] - tb[0]) * ub[0] + (mb[1] - tb[1]) * ub[1];
    if sa < -1e-9 || sb < -1e-9 {
        return None;
    }
    let side = turn.signum();
    let h = heading(a0, a1);
    let c = [ta[0] - side * r * h.sin(), ta[1] + side * r * h.cos()];
    let mut pieces = Vec::with_capacity(3);
    if sa > 1e-9 {
        pieces.push(Piece::Line { a: ma, b: ta });
    }
    pieces.push(Piece::Arc {
        c,
        r,
        start: h - side * PI / 2.0,
        sweep: turn,
    });
    if sb > 1e-9 {
        pieces.push(Piece::Line { a: tb, b: mb });
    }
    Some(pieces)
}

/// A sharp corner sailed as a loop: on past the corner, round the other
/// way by a full turn less the corner's, and back onto the next edge. The
/// loop sounds the corner a fillet would cut off (a fillet of radius r
/// leaves about `(r + w/2)^2 (1 - pi/4)` unsounded in a right-angled
/// corner of a strip of width w); it needs `2 r` of room outside the
/// corner, which the caller checks.
fn corner_loop(ring: &[P2], a: usize, r: f64) -> Option<Vec<Piece>> {
    let n = ring.len();
    let (a0, v, b1) = (ring[a % n], ring[(a + 1) % n], ring[(a + 2) % n]);
    let (la, lb) = (dist(a0, v), dist(v, b1));
    if la < 1e-9 || lb < 1e-9 {
        return None;
    }
    let ua = [(v[0] - a0[0]) / la, (v[1] - a0[1]) / la];
    let ub = [(b1[0] - v[0]) / lb, (b1[1] - v[1]) / lb];
    let (ha, hb) = (heading(a0, v), heading(v, b1));
    let turn = angle_diff(hb, ha);
    if turn.abs() > PI - 0.05 {
        return None;
    }
    let side = turn.signum();
    let t = r * (turn.abs() / 2.0).tan();
    let p1 = [v[0] + t * ua[0], v[1] + t * ua[1]];
    let p2 = [v[0] - t * ub[0], v[1] - t * ub[1]];
    // The loop turns away from the corner: its centre is on the other side.
    let c = [p1[0] + side * r * ha.sin(), p1[1] - side * r * ha.cos()];
    let arc = Piece::Arc {
        c,
        r,
        start: ha + side * PI / 2.0,
        sweep: -side * (2.0 * PI - turn.abs()),
    };
    if dist(arc.end().p, p2) > 1e-6 {
        return None;
    }
    Some(vec![
        Piece::Line {
            a: mid(a0, v),
            b: p1,
        },
        arc,
        Piece::Line {
            a: p2,
            b: mid(v, b1),
        },
    ])
}

/// An acute corner the loop does not fit in, sailed deep: along the edge
/// as far as it can, down into the corner to the circle of radius `r`
/// that touches both shores (the ring is `depth` from them), round it and
/// back onto the next edge as early as it can, each leg the shortest
/// Dubins path that keeps to the water. A fillet at half a swath `h` from
/// both shores leaves a wedge unsounded that reaches
/// `(h + r) / sin(theta / 2) - r` from an apex of angle `theta` (some 20 m
/// at 50 degrees and 8 m spacing); the dive's deepest point is
/// `r / sin(theta / 2) - r` from it, within half a swath or little more.
fn corner_dive(ring: &[P2], a: usize, depth: f64, r: f64, clear: &Clearance) -> Option<Vec<Piece>> {
    let n = ring.len();
    let (a0, v, b1) = (ring[a % n], ring[(a + 1) % n], ring[(a + 2) % n]);
    let (la, lb) = (dist(a0, v), dist(v, b1));
    if la < 1e-9 || lb < 1e-9 {
        return None;
    }
    let (ha, hb) = (heading(a0, v), heading(v, b1));
    let turn = angle_diff(hb, ha);
    let half = (PI - turn.abs()) / 2.0;
    if half < 1e-3 {
        return None;
    }
    let ua = [ha.cos(), ha.sin()];
    let ub = [hb.cos(), hb.sin()];
    // From the ring's corner towards the apex of the shore.
    let out = [ua[0] - ub[0], ua[1] - ub[1]];
    let len = out[0].hypot(out[1]);
    let out = [out[0] / len, out[1] / len];
    // The circle's centre keeps the radius plus a sampling step from both
    // shores; its deepest point faces the apex.
    let k = (depth - clear.step - r) / half.sin();
    let deep = [v[0] + (k + r) * out[0], v[1] + (k + r) * out[1]];
    let across = out[1].atan2(out[0]);
    let step = r / 4.0;
    let length = |p: &[Piece]| p.iter().map(Piece::length).sum::<f64>();
    [PI / 2.0, -PI / 2.0]
        .iter()
        .filter_map(|s| {
            let q = Pose::new(deep, across + s);
            // Leave edge a as late as the way down fits.
            let mut t = 0.0;
            let (p1, down) = loop {
                if t > la / 2.0 {
                    return None;
                }
                let p1 = [v[0] - t * ua[0], v[1] - t * ua[1]];
                if let Some(d) = clear.connect(Pose::new(p1, ha), q, r) {
                    break (p1, d);
                }
                t += step;
            };
            // Back onto edge b as early as the way up fits.
            let mut t = 0.0;
            let (p2, up) = loop {
                if t > lb / 2.0 {
                    return None;
                }
                let p2 = [v[0] + t * ub[0], v[1] + t * ub[1]];
                if let Some(u) = clear.connect(q, Pose::new(p2, hb), r) {
                    break (p2, u);
                }
                t += step;
            };
            let mut p = Vec::new();
            if dist(mid(a0, v), p1) > 1e-9 {
                p.push(Piece::Line {
                    a: mid(a0, v),
                    b: p1,
                });
            }
            p.extend(down);
            p.extend(up);
            if dist(p2, mid(v, b1)) > 1e-9 {
                p.push(Piece::Line {
                    a: p2,
                    b: mid(v, b1),
                });
            }
            clear.pieces_ok(&p).then_some(p)
        })
        .min_by(|x, y| length(x).total_cmp(&length(y)))
}

/// One ring as perimeter passes (one closed loop, or open chains where a
/// link cannot be made); the ring is `depth` from the shore.
fn ring_passes(ring: &[P2], level: usize, depth: f64, r: f64, clear: &Clearance) -> Vec<Pass> {
    let n = ring.len();
    // Start on the longest edge, so that corner groups rarely wrap.
    let start = (0..n)
        .max_by(|&i, &j| {
            dist(ring[i], ring[(i + 1) % n]).total_cmp(&dist(ring[j], ring[(j + 1) % n]))
        })
        .unwrap_or(0);
    let ring: Vec<P2> = (0..n).map(|i| ring[(start + i) % n]).collect();
    let turn_at = |v: usize| {
        angle_diff(
            heading(ring[v % n], ring[(v + 1) % n]),
            heading(ring[(v + n - 1) % n], ring[v % n]),
        )
    };
    let pose_of = |e: usize| {
        let (p, q) = (ring[e % n], ring[(e + 1) % n]);
        Pose::new(mid(p, q), heading(p, q))
    };
    let mut links: Vec<Option<Vec<Piece>>> = Vec::new();
    let mut a = 0;
    while a < n {
        // A corner is the vertices a+1..=b between edge a and edge b: the
        // vertices that turn the same way (or wiggle under 9 degrees the
        // other way) across edges shorter than 2 r, the turn under a half
        // circle. The corner is rounded in
        // one arc where its steps are too short for a fillet each, so that
        // it is not cut up into fillets that do not fit.
        let mut made = None;
        let first_turn = turn_at(a + 1);
        // A sharp corner (the offset keeps the area's convex corners
        // sharp, and rounds the others in small steps): a loop if it fits.
        if first_turn.abs() > 1.0 {
            if let Some(p) = corner_loop(&ring, a, r).filter(|p| clear.pieces_ok(p)) {
                made = Some((a + 1, p));
            } else if level == 0 && first_turn.abs() > PI / 2.0 {
                // An acute corner of the shore: the outermost pass dives
                // into it, where the swaths of the fillets would leave a
                // deep wedge unsounded.
                made = corner_dive(&ring, a, depth, r, clear).map(|p| (a + 1, p));
            }
        }
        if made.is_none() {
            let mut last = a + 1;
            let mut total = first_turn;
            while last < n && last < a + 8 {
                let next = turn_at(last + 1);
                let short = dist(ring[last % n], ring[(last + 1) % n]) < 2.0 * r;
                if !short
                    || (next * first_turn < 0.0 && next.abs() > 0.15)
                    || (total + next).abs() > PI - 0.05
                {
                    break;
                }
                total += next;
                last += 1;
            }
            // Narrowest first, but not a fillet that ends on an edge too
            // short for the next one (a corner rounded in steps); then
            // any that fits.
            let edge_len = |e: usize| dist(ring[e % n], ring[(e + 1) % n]);
            let strands =
                |b: usize| b < last && edge_len(b) / 2.0 < r * (turn_at(b + 1).abs() / 2.0).tan();
            for pass in 0..2 {
                for b in a + 1..=last {
                    if pass == 0 && strands(b) {
                        continue;
                    }
                    if let Some(p) = fillet(&ring, a, b, r).filter(|p| clear.pieces_ok(p)) {
                        made = Some((b, p));
                        break;
                    }
                }
                if made.is_some() {
                    break;
                }
            }
        }
        match made {
            Some((b, p)) => {
                links.push(Some(p));
                a = b;
            }
            None => {
                // The shortest Dubins path between the two edges' middles,
                // or on to a later edge's middle across short wiggles.
                let mut link = None;
                let mut skipped = 0.0;
                for k in 1..=8.min(n - a) {
                    if k > 1 {
                        // Cut across short edges only (a boat's width of
                        // wiggle), never across a stretch of shore.
                        skipped += dist(ring[(a + k - 1) % n], ring[(a + k) % n]);
                        if skipped > 2.0 * r {
                            break;
                        }
                    }
                    if let Some(l) = clear.connect(pose_of(a), pose_of(a + k), r) {
                        link = Some((k, l));
                        break;
                    }
                }
                match link {
                    Some((k, l)) => {
                        links.push(Some(l));
                        a += k;
                    }
                    None => {
                        links.push(None);
                        a += 1;
                    }
                }
            }
        }
    }
    // Split at failed links.
    let mut out = Vec::new();
    if links.iter().all(Option::is_some) {
        out.push(Pass {
            level,
            links: links.into_iter().flatten().collect(),
            closed: true,
        });
        return out;
    }
    let first_bad = links.iter().position(Option::is_none).unwrap_or(0);
    let m = links.len();
    let mut cur: Vec<Vec<Piece>> = Vec::new();
    for k in 1..=m {
        match &links[(first_bad + k) % m] {
            Some(p) => cur.push(p.clone()),
            None => {
                if !cur.is_empty() {
                    out.push(Pass {
                        level,
                        links: std::mem::take(&mut cur),
                        closed: false,
                    });
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(Pass {
            level,
            links: cur,
            closed: false,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::area::Polygon;
    use crate::survey::path::{Path, Role};

    #[test]
    fn a_square_gets_one_closed_pass_per_level_and_its_hole_one_more() {
        let a = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [200.0, 0.0], [200.0, 120.0], [0.0, 120.0]],
            holes: vec![vec![
                [90.0, 50.0],
                [110.0, 50.0],
                [110.0, 70.0],
                [90.0, 70.0],
            ]],
        }])
        .unwrap();
        let clear = Clearance {
            area: &a,
            margin: 0.0,
            inside: true,
            offsets: vec![0.0],
            step: 0.5,
        };
        let p = passes(&a, 0.0, 8.0, 2, 5.0, &clear);
        assert_eq!(p.len(), 4, "{p:?}");
        for pass in &p {
            assert!(pass.closed);
            let mut path = Path::default();
            path.extend(pass.links.iter().flatten().copied(), Role::Perimeter);
            assert!(path.min_radius() >= 5.0 - 1e-9);
            let (dp, dh) = path.max_discontinuity();
            assert!(dp < 1e-6 && dh < 1e-6, "{dp} {dh}");
            let (s, e) = (path.start().unwrap(), path.end().unwrap());
            assert!(dist(s.p, e.p) < 1e-6);
        }
        // The outer level-0 pass runs 4 m inside the 200 x 120 m shore,
        // less what its four rounded corners cut.
        let outer = p.iter().filter(|x| x.level == 0).map(Pass::length);
        let longest = outer.fold(0.0, f64::max);
        let want = 2.0 * (192.0 + 112.0) - 4.0 * (2.0 - PI / 2.0) * 5.0;
        assert!((longest - want).abs() < 0.5, "{longest} vs {want}");
    }

    #[test]
    fn the_outer_pass_dives_into_an_acute_corner() {
        // A 50 degree apex at the origin, 200 m deep.
        let half = 25f64.to_radians();
        let (l, w) = (200.0, 200.0 * half.tan());
        let a = Area::new(vec![Polygon {
            exterior: vec![[0.0, 0.0], [l, -w], [l, w]],
            holes: vec![],
        }])
        .unwrap();
        let clear = Clearance {
            area: &a,
            margin: 0.0,
            inside: true,
            offsets: vec![0.0],
            step: 0.5,
        };
        let (spacing, r) = (8.0, 5.0);
        let p = passes(&a, 0.0, spacing, 1, r, &clear);
        assert_eq!(p.len(), 1, "{p:?}");
        let mut path = Path::default();
        path.extend(p[0].links.iter().flatten().copied(), Role::Perimeter);
        assert!(path.min_radius() >= r - 1e-9);
        let (dp, dh) = path.max_discontinuity();
        assert!(dp < 1e-6 && dh < 1e-6, "{dp} {dh}");
        assert!(clear.pieces_ok(&path.pieces.iter().map(|x| x.0).collect::<Vec<_>>()));
        // A fillet would come no closer than (h + r) / sin - r = 16.3 m;
        // the dive reaches the circle that keeps a sampling step from
        // both shores, 8.0 m.
        let nearest = path
            .sample(0.1)
            .iter()
            .map(|q| dist(*q, [0.0, 0.0]))
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < (r + 0.5) / half.sin() - r + 0.1, "{nearest}");
    }
}
