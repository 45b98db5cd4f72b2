//! The seed's potential field around a virtual leader (sec. 7.1, SPEC
//! section 9), for one agent `i`:
//!
//! ```text
//! F_vl  = K_vl (d_i - d_i0) = K_vl (p_i0 - p_i)                       (7.2-7.3)
//! F_ij  = K_ij (d_ij - d_ij0) = K_ij ((p_j - p_j0) - (p_i - p_i0))    (7.4-7.6)
//! F_ca  = (K_ca r / |d_ij| - K_ca) d_ji / |d_ji|      if |d_ij| < r   (7.7, 7.17)
//! F_oa  = (K_oa / |d_ki| - K_oa / r) d_ki / |d_ki|    if |d_ki| < r   (7.9)
//! r     = r_min + K_r |p_dot|                                         (7.11)
//! F_max = F_min + K_F |p_dot|                                         (7.13)
//! F_i   = min(|F~|, F_max) F~ / |F~|                                  (7.12)
//! p_i,r = p_i + F_i                                                    (7.14)
//! ```
//!
//! `F` is a displacement, m: `K_vl`, `K_ij` are plain numbers, `K_ca` is in
//! m and `K_oa` in m^2. The repulsions point away from the intruder.
//!
//! Local minima between two repulsors that are too close for the agent to
//! pass between (closer than the sum of their radii, the seed's `2 r`) are
//! removed by clustering them into one ([`cluster`], algorithm 1, eq.
//! 7.15-7.16), repeated until no two are that close.
//!
//! Three choices of ours, where the seed leaves it open:
//! - The speed in eq. 7.11 is the speed at which the agent closes on each
//!   repulsor (its velocity relative to it, towards it), not the agent's
//!   own speed: the radius is braking room, and two boats sailing abreast
//!   at 1.5 m/s need none, while one closing head-on needs it all. With
//!   the agent's own speed, a line abreast 8 m apart at 1.5 m/s would sit
//!   inside each other's radius for any `K_r` above 3 s.
//! - The attractive terms (`F_vl + F_ij`) are limited to `F_max` before the
//!   repulsions are added, and the sum is limited again (7.12). Eq. 7.12
//!   alone limits only the sum, so a slot 50 m away would pull with 50 m
//!   worth through any intruder; limited first, a repulsion always wins
//!   inside the safety radius.
//! - Clusters of unequal radii merge into the smallest circle holding both,
//!   radius `(|p_a - p_b| + r_a + r_b) / 2`, which is eq. 7.16 for equal
//!   radii; a pair is not merged when the agent is already between them
//!   (closer to the segment joining their centres than `r_min`): the
//!   cluster's centre would push it the wrong way.

use nalgebra::Vector2;

/// The gains and radii of the field (the FORM_* parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldGains {
    pub k_vl: f64,
    pub k_ij: f64,
    /// m.
    pub k_ca: f64,
    /// m^2.
    pub k_oa: f64,
    /// Safety radius at rest, m.
    pub r_min: f64,
    /// Growth of the safety radius with the speed of closing, s.
    pub k_r: f64,
    /// Limit of the field at rest, m, and its growth with speed, s.
    pub f_min: f64,
    pub k_f: f64,
    /// Cluster repulsors that are too close to pass between (algorithm 1).
    pub cluster: bool,
}

impl Default for FieldGains {
    fn default() -> Self {
        Self {
            k_vl: 1.0,
            k_ij: 0.2,
            k_ca: 15.0,
            k_oa: 60.0,
            r_min: 3.0,
            k_r: 2.0,
            f_min: 6.0,
            k_f: 2.0,
            cluster: true,
        }
    }
}

impl FieldGains {
    /// The safety radius when closing at `speed` m/s (eq. 7.11); opening
    /// counts as zero.
    pub fn safety_radius(&self, speed: f64) -> f64 {
        self.r_min + self.k_r * speed.max(0.0)
    }

    /// The limit of the field at speed `speed` m/s (eq. 7.13).
    pub fn f_max(&self, speed: f64) -> f64 {
        self.f_min + self.k_f * speed.abs()
    }
}

/// What repels: another agent (eq. 7.7) or an obstacle (eq. 7.9).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RepulsorKind {
    Agent,
    Obstacle,
}

/// Something to keep clear of: its centre and velocity, and how much it
/// adds to the agent's safety radius (an obstacle's own size, or the
/// uncertainty of a position not heard for a while), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repulsor {
    pub pos: Vector2<f64>,
    pub vel: Vector2<f64>,
    pub extra_radius: f64,
    pub kind: RepulsorKind,
}

/// Another member of the formation, for the inter-agent term: where it is
/// and where its slot is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Member {
    pub pos: Vector2<f64>,
    pub slot: Vector2<f64>,
}

/// A circle of the clustered field: a repulsor or a merged group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub c: Vector2<f64>,
    pub r: f64,
    pub kind: RepulsorKind,
    /// How many repulsors it holds.
    pub members: usize,
    /// Their mean velocity, m/s.
    pub vel: Vector2<f64>,
}

impl Circle {
    /// A repulsor as a circle of radius `r` (plus its extra radius).
    pub fn of(k: &Repulsor, r: f64) -> Self {
        Self {
            c: k.pos,
            r: r + k.extra_radius.max(0.0),
            kind: k.kind,
            members: 1,
            vel: k.vel,
        }
    }
}

/// The field for one agent at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldInput<'a> {
    /// The agent's position and velocity over ground.
    pub p: Vector2<f64>,
    pub v: Vector2<f64>,
    /// Its desired position `p_i0`.
    pub slot: Vector2<f64>,
    pub members: &'a [Member],
    pub repulsors: &'a [Repulsor],
}

/// The terms and the result.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldOutput {
    pub f_vl: Vector2<f64>,
    pub f_ij: Vector2<f64>,
    pub f_ca: Vector2<f64>,
    pub f_oa: Vector2<f64>,
    /// `F~` (attraction limited, repulsions added) and `F_i` (7.12).
    pub raw: Vector2<f64>,
    pub force: Vector2<f64>,
    /// The largest safety radius (7.11) used, and the field limit (7.13), m.
    pub r: f64,
    pub f_max: f64,
    /// Circles whose radius the agent is inside (repulsions acting).
    pub active: usize,
    /// Circles after clustering, and the largest number of repulsors one holds.
    pub circles: usize,
    pub largest_cluster: usize,
    /// Smallest distance from the agent to a circle's edge, m (negative:
    /// inside it); infinite without repulsors.
    pub clearance_m: f64,
}

impl FieldOutput {
    /// The reference point for the boat's own guidance (7.14).
    pub fn reference(&self, p: Vector2<f64>) -> Vector2<f64> {
        p + self.force
    }
}

fn limit(v: Vector2<f64>, max: f64) -> Vector2<f64> {
    let n = v.norm();
    if n > max && n > 0.0 {
        v * (max / n)
    } else {
        v
    }
}

/// Merges, until none is left, every pair of circles closer than the sum of
/// their radii into the smallest circle holding both (algorithm 1), except
/// a pair `agent` is already between (within `between_m` of the segment
/// joining them).
pub fn cluster(circles: &mut Vec<Circle>, agent: Vector2<f64>, between_m: f64) {
    loop {
        let mut merged = false;
        'outer: for a in 0..circles.len() {
            for b in (a + 1)..circles.len() {
                let (ca, cb) = (circles[a], circles[b]);
                let d = (cb.c - ca.c).norm();
                if d >= ca.r + cb.r {
                    continue;
                }
                if segment_distance(agent, ca.c, cb.c) < between_m {
                    continue;
                }
                let m = merge(ca, cb, d);
                circles[a] = m;
                circles.swap_remove(b);
                merged = true;
                break 'outer;
            }
        }
        if !merged {
            return;
        }
    }
}

/// Distance from `p` to the segment `a`-`b`.
fn segment_distance(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 1e-18 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

fn merge(a: Circle, b: Circle, d: f64) -> Circle {
    let kind = if a.kind == RepulsorKind::Agent || b.kind == RepulsorKind::Agent {
        RepulsorKind::Agent
    } else {
        RepulsorKind::Obstacle
    };
    let members = a.members + b.members;
    let vel = (a.vel * a.members as f64 + b.vel * b.members as f64) / members.max(1) as f64;
    // One inside the other: the larger one.
    if d + b.r <= a.r {
        return Circle {
            members,
            kind,
            vel,
            ..a
        };
    }
    if d + a.r <= b.r {
        return Circle {
            members,
            kind,
            vel,
            ..b
        };
    }
    let r = 0.5 * (d + a.r + b.r);
    let c = if d > 1e-12 {
        a.c + (b.c - a.c) * ((r - a.r) / d)
    } else {
        a.c
    };
    Circle {
        c,
        r,
        kind,
        members,
        vel,
    }
}

/// Evaluates the field; `scratch` is reused between calls (no allocation
/// once it has grown).
pub fn evaluate(g: &FieldGains, input: &FieldInput<'_>, scratch: &mut Vec<Circle>) -> FieldOutput {
    let speed = input.v.norm();
    let f_max = g.f_max(speed);
    let mut r = g.r_min;
    let e_i = input.slot - input.p;
    let f_vl = g.k_vl * e_i;
    let mut f_ij = Vector2::zeros();
    for m in input.members {
        // d_ij - d_ij0 = (p_j - p_i) - (p_j0 - p_i0) = e_i - e_j.
        f_ij += g.k_ij * (e_i - (m.slot - m.pos));
    }
    scratch.clear();
    for k in input.repulsors {
        let towards = k.pos - input.p;
        let closing = if towards.norm() > 1e-9 {
            (input.v - k.vel).dot(&(towards / towards.norm()))
        } else {
            0.0
        };
        let rk = g.safety_radius(closing);
        r = r.max(rk);
        scratch.push(Circle::of(k, rk));
    }
    if g.cluster {
        cluster(scratch, input.p, g.r_min);
    }
    let (mut f_ca, mut f_oa) = (Vector2::zeros(), Vector2::zeros());
    let mut active = 0;
    let mut clearance = f64::INFINITY;
    let mut largest = 0;
    for c in scratch.iter() {
        largest = largest.max(c.members);
        let away = input.p - c.c;
        let d = away.norm();
        clearance = clearance.min(d - c.r);
        if d >= c.r {
            continue;
        }
        active += 1;
        // At the very centre there is no direction: push along the slot's
        // opposite, or north.
        let n = if d > 1e-9 {
            away / d
        } else if e_i.norm() > 1e-9 {
            -e_i / e_i.norm()
        } else {
            Vector2::new(1.0, 0.0)
        };
        let d = d.max(1e-3);
        match c.kind {
            RepulsorKind::Agent => f_ca += (g.k_ca * c.r / d - g.k_ca) * n,
            RepulsorKind::Obstacle => f_oa += (g.k_oa / d - g.k_oa / c.r) * n,
        }
    }
    let raw = limit(f_vl + f_ij, f_max) + f_ca + f_oa;
    FieldOutput {
        f_vl,
        f_ij,
        f_ca,
        f_oa,
        raw,
        force: limit(raw, f_max),
        r,
        f_max,
        active,
        circles: scratch.len(),
        largest_cluster: largest,
        clearance_m: clearance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> FieldGains {
        FieldGains::default()
    }

    fn at(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    #[test]
    fn alone_the_field_points_at_the_slot_and_is_limited() {
        let g = gains();
        let mut s = Vec::new();
        let near = evaluate(
            &g,
            &FieldInput {
                p: at(0.0, 0.0),
                v: Vector2::zeros(),
                slot: at(2.0, 1.0),
                members: &[],
                repulsors: &[],
            },
            &mut s,
        );
        assert_eq!(near.force, at(2.0, 1.0) * g.k_vl);
        assert_eq!(near.reference(at(0.0, 0.0)), at(2.0, 1.0));
        let far = evaluate(
            &g,
            &FieldInput {
                p: at(0.0, 0.0),
                v: at(1.0, 0.0),
                slot: at(100.0, 0.0),
                members: &[],
                repulsors: &[],
            },
            &mut s,
        );
        // F_max = F_min + K_F |v| = 6 + 2 * 1 = 8 m.
        assert!((far.force.norm() - 8.0).abs() < 1e-12);
        assert_eq!(far.f_max, 8.0);
        assert_eq!(far.r, g.r_min, "nothing to close on");
        assert!(far.clearance_m.is_infinite());
    }

    #[test]
    fn the_inter_agent_term_pulls_towards_the_formation_not_the_slot() {
        // j lags 2 m behind its slot; i is on its own: F_ij pulls i back
        // by K_ij * 2 m, so the formation keeps its shape.
        let g = gains();
        let out = evaluate(
            &g,
            &FieldInput {
                p: at(0.0, 0.0),
                v: Vector2::zeros(),
                slot: at(0.0, 0.0),
                members: &[Member {
                    pos: at(-2.0, 8.0),
                    slot: at(0.0, 8.0),
                }],
                repulsors: &[],
            },
            &mut Vec::new(),
        );
        assert!((out.f_ij - at(-2.0 * g.k_ij, 0.0)).norm() < 1e-12);
        assert_eq!(out.f_vl, Vector2::zeros());
    }

    #[test]
    fn repulsions_are_zero_at_the_radius_grow_inside_and_point_away() {
        let g = gains();
        let r = g.r_min;
        let f = |d: f64, kind| {
            evaluate(
                &g,
                &FieldInput {
                    p: at(0.0, 0.0),
                    v: Vector2::zeros(),
                    slot: at(0.0, 0.0),
                    members: &[],
                    repulsors: &[Repulsor {
                        pos: at(d, 0.0),
                        vel: Vector2::zeros(),
                        extra_radius: 0.0,
                        kind,
                    }],
                },
                &mut Vec::new(),
            )
        };
        for kind in [RepulsorKind::Agent, RepulsorKind::Obstacle] {
            assert_eq!(f(r + 0.01, kind).raw, Vector2::zeros());
            assert_eq!(f(r + 0.01, kind).active, 0);
            let half = f(r / 2.0, kind);
            assert!(half.raw.x < 0.0, "pushed south, away from the intruder");
            assert!(half.raw.y.abs() < 1e-12);
            assert_eq!(half.active, 1);
            assert!((half.clearance_m + r / 2.0).abs() < 1e-12);
        }
        // Eq. 7.7 at half the radius: K_ca (r / (r/2) - 1) = K_ca.
        assert!((f(r / 2.0, RepulsorKind::Agent).f_ca.norm() - g.k_ca).abs() < 1e-9);
        // Eq. 7.9: K_oa (2/r - 1/r) = K_oa / r.
        assert!((f(r / 2.0, RepulsorKind::Obstacle).f_oa.norm() - g.k_oa / r).abs() < 1e-9);
    }

    #[test]
    fn the_safety_radius_grows_with_the_speed_of_closing_only() {
        let g = gains();
        let f = |v: Vector2<f64>, other: Vector2<f64>| {
            evaluate(
                &g,
                &FieldInput {
                    p: at(0.0, 0.0),
                    v,
                    slot: at(0.0, 0.0),
                    members: &[],
                    repulsors: &[Repulsor {
                        pos: at(0.0, 8.0),
                        vel: other,
                        extra_radius: 0.0,
                        kind: RepulsorKind::Agent,
                    }],
                },
                &mut Vec::new(),
            )
        };
        // Abreast at the same speed: r_min; closing at 1.5 m/s: r_min + 3 m.
        assert_eq!(f(at(1.5, 0.0), at(1.5, 0.0)).r, g.r_min);
        assert!((f(at(0.0, 1.5), Vector2::zeros()).r - (g.r_min + 3.0)).abs() < 1e-12);
        assert_eq!(f(at(0.0, -1.5), Vector2::zeros()).r, g.r_min);
    }

    #[test]
    fn inside_the_radius_the_repulsion_beats_any_attraction() {
        // Slot 100 m beyond an agent 1 m ahead: the raw attraction is
        // limited to F_max first, so the sum points back.
        let g = gains();
        let out = evaluate(
            &g,
            &FieldInput {
                p: at(0.0, 0.0),
                v: Vector2::zeros(),
                slot: at(100.0, 0.0),
                members: &[],
                repulsors: &[Repulsor {
                    pos: at(1.0, 0.0),
                    vel: Vector2::zeros(),
                    extra_radius: 0.0,
                    kind: RepulsorKind::Agent,
                }],
            },
            &mut Vec::new(),
        );
        assert!(out.force.x < 0.0, "{:?}", out.force);
        assert!(out.force.norm() <= out.f_max + 1e-12);
    }

    #[test]
    fn algorithm_1_merges_close_pairs_into_one_circle_until_none_is_close() {
        let c = |n: f64, e: f64| Circle {
            c: at(n, e),
            r: 3.0,
            kind: RepulsorKind::Agent,
            members: 1,
            vel: Vector2::zeros(),
        };
        // Two agents 4 m apart (< 2r = 6 m): one circle at the midpoint,
        // radius 4/2 + 3 = 5 m (eq. 7.15-7.16).
        let mut v = vec![c(10.0, -2.0), c(10.0, 2.0)];
        cluster(&mut v, at(0.0, 0.0), 3.0);
        assert_eq!(v.len(), 1);
        assert!((v[0].c - at(10.0, 0.0)).norm() < 1e-12);
        assert!((v[0].r - 5.0).abs() < 1e-12);
        assert_eq!(v[0].members, 2);
        // A third one 7 m from the pair's centre is close to the merged
        // circle (7 < 5 + 3): it joins on the next pass.
        let mut v = vec![c(10.0, -2.0), c(10.0, 2.0), c(10.0, 7.0)];
        cluster(&mut v, at(0.0, 0.0), 3.0);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].members, 3);
        // Far apart: untouched.
        let mut v = vec![c(0.0, 0.0), c(0.0, 20.0)];
        cluster(&mut v, at(-10.0, 0.0), 3.0);
        assert_eq!(v.len(), 2);
        // The agent between the two: not merged around it.
        let mut v = vec![c(0.0, -2.5), c(0.0, 2.5)];
        cluster(&mut v, at(0.0, 0.0), 3.0);
        assert_eq!(v.len(), 2);
        // In front of the pair, even inside the merged circle: merged.
        let mut v = vec![c(0.0, -2.5), c(0.0, 2.5)];
        cluster(&mut v, at(-4.0, 0.0), 3.0);
        assert_eq!(v.len(), 1);
    }
}
