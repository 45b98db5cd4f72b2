//! From a leader, an offset and a strategy to the velocity over ground the
//! boat should sail now. One law for the three strategies, ArduPilot's
//! FOLLOW law (`v = v_target + FOLL_POS_P * (reference - position)`,
//! Rover `mode_follow.cpp`) with the reference each strategy chooses:
//!
//! - echelon: the slot, fed forward with the slot's velocity (which in a
//!   turn is the leader's speed scaled by the slot's radius);
//! - duckling: the point of the leader's trail the offset's distance
//!   behind it, fed forward with the leader's speed along the trail;
//! - potential field: `p_i,r = p_i + F_i` (eq. 7.14), fed forward with the
//!   slot's velocity less any part of it that closes on a repulsor the boat
//!   is inside the radius of (the field alone decides how to get out).
//!
//! The result is limited to the boat's top speed; a limited demand is
//! reported, so that the leader can slow down. In the potential field,
//! a barrier comes last: the speed at which the demand closes on any
//! repulsor is limited to what the boat can still brake away before
//! [`BARRIER_MARGIN_M`] outside its safety radius at rest,
//! `sqrt(2 a (d - r_min - margin))`, and to nothing inside. The seed's
//! repulsion is zero at the radius and balances the attraction somewhere
//! inside it, and an under-actuated boat at 1.7 m/s needs metres to stop;
//! the barrier keeps both outside `r_min`, so that no two boats come
//! closer than the safety radius even when a slot lies beyond another.
//! The barrier sees what the field sees: the repulsors at their radius at
//! rest and, when clustering is on, the clusters of algorithm 1 that the
//! boat is outside of (on top of their members, never instead), and the demand is
//! the velocity nearest to the field's that breaks none of the limits
//! (a small quadratic programme, solved exactly in the plane). Without
//! clustering, a pocket between two close boats is then a true local
//! minimum, as in the seed's fig. 7.4.

use nalgebra::Vector2;

use super::field::{self, Circle, FieldGains, FieldInput, FieldOutput, Member, Repulsor};
use super::geometry::{LeaderMotion, Offset};
use super::messages::Strategy;
use super::trail::Trail;
use crate::failsafe::fence::Wall;

/// The barrier acts from this far outside `r_min` (plus a repulsor's
/// extra radius), m: each boat's estimate of its position is off by up to
/// a metre or more at times (the seed's GPS noise, 3 m^2 per axis, through
/// the EKF), the two errors add, and a boat stopping coasts on a little.
/// At 2 m, two of 200 seeded batch runs came within 2.7 and 2.95 m.
pub const BARRIER_MARGIN_M: f64 = 3.0;

/// A boat on its own keeps clear of the others without closing on a wall
/// of its fence faster than it can brake before this distance from it
/// (nor faster than its own plan does), m. The barrier acts on the demand
/// and the boat lags it (its heading by 20-40 degrees in a sharp avoiding
/// turn): at 1 m, 3 of 15 seeded surveys of basins with 8 boats breached
/// the fence while keeping clear, at 2 m none of them did.
pub const WALL_MARGIN_M: f64 = 2.0;

/// The settings of the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawConfig {
    /// FOLL_POS_P, 1/s.
    pub pos_p: f64,
    /// FORM_SPD_MAX, m/s.
    pub speed_max: f64,
    /// The deceleration the barrier counts on, m/s^2.
    pub brake_m_s2: f64,
    pub gains: FieldGains,
}

/// What the law needs besides its settings.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<'a> {
    /// The boat's position and velocity over ground, and its heading, rad.
    pub p: Vector2<f64>,
    pub v: Vector2<f64>,
    pub heading: f64,
    /// The leader, carried forward to now.
    pub leader: LeaderMotion,
    pub offset: Offset,
    pub strategy: Strategy,
    /// The leader's track (duckling).
    pub trail: Option<&'a Trail>,
    /// The other members of the formation and what to keep clear of
    /// (potential field).
    pub members: &'a [Member],
    pub repulsors: &'a [Repulsor],
}

/// The law's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Desired velocity over ground, m/s, within the speed limit.
    pub velocity: Vector2<f64>,
    /// The rate at which that velocity turns with the leader, rad/s: fed
    /// forward to the heading loop, which otherwise lags a turn.
    pub turn_rate: f64,
    /// The most the boat may sail ahead along its present heading while it
    /// turns to `velocity`, m/s: an under-actuated boat goes where it
    /// points, and the barrier's limits hold for that too (infinite when
    /// nothing limits it).
    pub speed_cap: f64,
    /// The point the boat should be at and how it moves.
    pub slot: Vector2<f64>,
    pub slot_vel: Vector2<f64>,
    /// The reference the position gain acts on (`p_i,r` for the field).
    pub reference: Vector2<f64>,
    /// Slot minus position, m.
    pub error: Vector2<f64>,
    /// The demand before the limit was more than the boat's top speed.
    pub speed_limited: bool,
    /// A repulsion is acting (the boat gives way).
    pub blocked: bool,
    pub field: Option<FieldOutput>,
}

fn limit(v: Vector2<f64>, max: f64) -> (Vector2<f64>, bool) {
    let n = v.norm();
    if n > max && n > 0.0 {
        (v * (max / n), true)
    } else {
        (v, false)
    }
}

/// Removes from `v` what closes on any circle `p` is inside.
fn no_closing(v: Vector2<f64>, p: Vector2<f64>, circles: &[Circle]) -> Vector2<f64> {
    let mut v = v;
    for c in circles {
        let away = p - c.c;
        let d = away.norm();
        if d >= c.r || d < 1e-9 {
            continue;
        }
        let n = away / d;
        let closing = v.dot(&n);
        if closing < 0.0 {
            v -= closing * n;
        }
    }
    v
}

/// Working space of the law, reused from step to step (no allocation once
/// grown).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// The field's circles after clustering (speed-dependent radii).
    pub circles: Vec<Circle>,
    /// The barrier's circles (radii at rest): every repulsor's, and the
    /// clusters the boat is outside of.
    pub barrier: Vec<Circle>,
    clustered: Vec<Circle>,
    constraints: Vec<(Vector2<f64>, f64)>,
}

/// Satisfies `v . n >= b` within a millimetre per second.
fn feasible(v: Vector2<f64>, cons: &[(Vector2<f64>, f64)]) -> bool {
    cons.iter().all(|(n, b)| v.dot(n) >= b - 1e-6)
}

/// How much `v` breaks the worst of the constraints, m/s (0: none).
fn violation(v: Vector2<f64>, cons: &[(Vector2<f64>, f64)]) -> f64 {
    cons.iter().map(|(n, b)| b - v.dot(n)).fold(0.0, f64::max)
}

/// The velocity nearest to `v` with `v . n >= b` for every constraint
/// (unit `n`): `v` itself, its projection on one constraint's line, or
/// the crossing of two. When no velocity meets them all (boxed in by boats
/// closing from several sides) it is the candidate, standing still
/// included, that breaks the worst of them least.
pub fn nearest_feasible(v: Vector2<f64>, cons: &[(Vector2<f64>, f64)]) -> Vector2<f64> {
    if feasible(v, cons) {
        return v;
    }
    let mut best: Option<(f64, Vector2<f64>)> = None;
    let mut least_bad = (violation(Vector2::zeros(), cons), Vector2::zeros());
    let mut consider = |c: Vector2<f64>| {
        if feasible(c, cons) {
            let d = (c - v).norm_squared();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, c));
            }
        } else {
            let bad = violation(c, cons);
            if bad < least_bad.0 {
                least_bad = (bad, c);
            }
        }
    };
    for (n, b) in cons {
        consider(v + (b - v.dot(n)) * n);
    }
    for i in 0..cons.len() {
        for j in (i + 1)..cons.len() {
            let ((n1, b1), (n2, b2)) = (cons[i], cons[j]);
            let det = n1.x * n2.y - n1.y * n2.x;
            if det.abs() < 1e-9 {
                continue;
            }
            consider(Vector2::new(
                (b1 * n2.y - b2 * n1.y) / det,
                (n1.x * b2 - n2.x * b1) / det,
            ));
        }
    }
    best.map_or(least_bad.1, |(_, c)| c)
}

/// The fastest a boat may sail along `heading` without breaking any of
/// the constraints, m/s (0 when pointing at a circle it may not close on).
fn cap_along(heading: f64, cons: &[(Vector2<f64>, f64)]) -> f64 {
    let h = Vector2::new(heading.cos(), heading.sin());
    let mut cap = f64::INFINITY;
    for (n, b) in cons {
        let k = h.dot(n);
        if k < -1e-9 {
            // s k >= b  <=>  s <= b / k  (k < 0).
            cap = cap.min((b / k).max(0.0));
        } else if k.abs() <= 1e-9 && *b > 0.0 {
            cap = 0.0;
        }
    }
    cap
}

/// The barrier: the demand nearest to `v` that closes on no circle faster
/// than the boat can still brake away outside its radius at rest plus the
/// margin, and the speed cap along the boat's heading.
fn barrier(
    cfg: &LawConfig,
    p: Vector2<f64>,
    heading: f64,
    v: Vector2<f64>,
    (repulsors, walls): (&[Repulsor], &Walls<'_>),
    s: &mut Scratch,
) -> (Vector2<f64>, f64) {
    let g = &cfg.gains;
    s.barrier.clear();
    s.barrier
        .extend(repulsors.iter().map(|k| Circle::of(k, g.r_min)));
    if g.cluster {
        // The clusters come on top of the boats and obstacles they hold,
        // never instead of them: a boat already inside a cluster's circle
        // (come between its members another way, or caught as it merged)
        // learns from the cluster only which way its centre is, and that
        // can be straight at the member beside it. Outside a cluster the
        // members' own circles lie within it and change nothing.
        s.clustered.clear();
        s.clustered.extend_from_slice(&s.barrier);
        field::cluster(&mut s.clustered, p, g.r_min);
        for c in &s.clustered {
            if c.members > 1 && (p - c.c).norm() > c.r {
                s.barrier.push(*c);
            }
        }
    }
    s.constraints.clear();
    for c in &s.barrier {
        let away = p - c.c;
        let d = away.norm();
        if d < 1e-9 {
            continue;
        }
        let n = away / d;
        let room = d - c.r - BARRIER_MARGIN_M;
        let allowed = (2.0 * cfg.brake_m_s2 * room.max(0.0)).sqrt();
        // Closing -(v - v_c) . n <= allowed  <=>  v . n >= v_c . n - allowed.
        let b = c.vel.dot(&n) - allowed;
        // A constraint no demand within the speed limit can break is left out.
        if b > -cfg.speed_max - 1e-9 {
            s.constraints.push((n, b));
        }
    }
    // A wall stands still: closing -v . n <= allowed, or as fast as the
    // boat's own plan closes on it (which its fence has passed), so that
    // keeping clear never pushes a boat onto a quay, nor holds one that
    // its plan takes along it.
    for w in walls.near {
        let room = w.clearance_m - WALL_MARGIN_M;
        let allowed = (2.0 * cfg.brake_m_s2 * room.max(0.0)).sqrt();
        let b = (-allowed).min(walls.planned.dot(&w.inward));
        if b > -cfg.speed_max - 1e-9 {
            s.constraints.push((w.inward, b));
        }
    }
    // Never faster than the boat may sail, whatever the barrier asks.
    let v = limit(nearest_feasible(v, &s.constraints), cfg.speed_max).0;
    (v, cap_along(heading, &s.constraints))
}

/// The walls of the fence near a boat, and the velocity its own plan asks
/// for (guidance's, before any keeping clear).
#[derive(Debug, Clone, Copy)]
pub struct Walls<'a> {
    pub near: &'a [Wall],
    pub planned: Vector2<f64>,
}

impl Walls<'_> {
    /// No wall: a formation's slots lie in the water already.
    pub const NONE: Walls<'static> = Walls {
        near: &[],
        planned: Vector2::new(0.0, 0.0),
    };
}

/// The barrier alone, for a boat sailing on its own (not in a formation):
/// the velocity nearest to `v` that keeps clear of every repulsor, and
/// the speed cap along `heading` (see [`follow`] for the rule).
pub fn keep_clear(
    cfg: &LawConfig,
    p: Vector2<f64>,
    heading: f64,
    v: Vector2<f64>,
    obstacles: (&[Repulsor], &Walls<'_>),
    scratch: &mut Scratch,
) -> (Vector2<f64>, f64) {
    barrier(cfg, p, heading, v, obstacles, scratch)
}

/// The desired velocity now; `scratch` holds the field's and the
/// barrier's circles (kept for the caller to read, and reused).
pub fn follow(cfg: &LawConfig, input: &LawInput<'_>, scratch: &mut Scratch) -> LawOutput {
    let (slot, slot_vel) = match (input.strategy, input.trail) {
        (Strategy::Duckling, Some(trail)) => {
            let behind = (-input.offset.x).max(0.0);
            match trail.point_behind(input.leader.pos, behind) {
                Some(tp) => (tp.pos, tp.tangent * input.leader.speed()),
                None => input.leader.slot(&input.offset),
            }
        }
        _ => input.leader.slot(&input.offset),
    };
    let error = slot - input.p;
    let (reference, ff, fo, blocked) = match input.strategy {
        Strategy::PotentialField => {
            let f = field::evaluate(
                &cfg.gains,
                &FieldInput {
                    p: input.p,
                    v: input.v,
                    slot,
                    members: input.members,
                    repulsors: input.repulsors,
                },
                &mut scratch.circles,
            );
            let ff = no_closing(slot_vel, input.p, &scratch.circles);
            (f.reference(input.p), ff, Some(f), f.active > 0)
        }
        _ => {
            scratch.circles.clear();
            (slot, slot_vel, None, false)
        }
    };
    let raw = ff + cfg.pos_p * (reference - input.p);
    let (velocity, speed_limited) = limit(raw, cfg.speed_max);
    // The barrier keeps every strategy's demand clear of the other boats.
    let (velocity, speed_cap) = barrier(
        cfg,
        input.p,
        input.heading,
        velocity,
        (input.repulsors, &Walls::NONE),
        scratch,
    );
    let turn_rate = match input.strategy {
        Strategy::Duckling => 0.0,
        _ => input.leader.turn_rate,
    };
    LawOutput {
        velocity,
        turn_rate,
        speed_cap,
        slot,
        slot_vel,
        reference,
        error,
        speed_limited,
        blocked,
        field: fo,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::field::RepulsorKind;

    fn cfg() -> LawConfig {
        LawConfig {
            pos_p: 0.2,
            speed_max: 1.7,
            brake_m_s2: 0.15,
            gains: FieldGains::default(),
        }
    }

    fn leader_north(speed: f64) -> LeaderMotion {
        LeaderMotion {
            t: 0.0,
            pos: Vector2::zeros(),
            vel: Vector2::new(speed, 0.0),
            course: 0.0,
            turn_rate: 0.0,
            accel: Vector2::zeros(),
        }
    }

    fn input<'a>(p: Vector2<f64>, strategy: Strategy, repulsors: &'a [Repulsor]) -> LawInput<'a> {
        LawInput {
            p,
            v: Vector2::new(1.0, 0.0),
            heading: 0.0,
            leader: leader_north(1.0),
            offset: Offset::heading(0.0, 8.0),
            strategy,
            trail: None,
            members: &[],
            repulsors,
        }
    }

    #[test]
    fn in_the_slot_the_boat_sails_the_leaders_velocity() {
        for s in [Strategy::Echelon, Strategy::PotentialField] {
            let o = follow(
                &cfg(),
                &input(Vector2::new(0.0, 8.0), s, &[]),
                &mut Scratch::default(),
            );
            assert!(
                (o.velocity - Vector2::new(1.0, 0.0)).norm() < 1e-12,
                "{s:?}"
            );
            assert!(o.error.norm() < 1e-12);
            assert!(!o.speed_limited && !o.blocked);
        }
    }

    #[test]
    fn behind_the_slot_it_speeds_up_within_its_limit() {
        let o = follow(
            &cfg(),
            &input(Vector2::new(-2.0, 8.0), Strategy::Echelon, &[]),
            &mut Scratch::default(),
        );
        // 1 m/s + 0.2 * 2 m.
        assert!((o.velocity.x - 1.4).abs() < 1e-12);
        let far = follow(
            &cfg(),
            &input(Vector2::new(-50.0, 8.0), Strategy::Echelon, &[]),
            &mut Scratch::default(),
        );
        assert!((far.velocity.norm() - 1.7).abs() < 1e-12);
        assert!(far.speed_limited);
    }

    #[test]
    fn the_field_never_feeds_forward_into_an_intruder() {
        // A stopped boat 2 m ahead of the slot, inside the safety radius.
        let rep = [Repulsor {
            pos: Vector2::new(2.0, 8.0),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        }];
        let o = follow(
            &cfg(),
            &input(Vector2::new(0.0, 8.0), Strategy::PotentialField, &rep),
            &mut Scratch::default(),
        );
        assert!(o.blocked);
        assert!(o.velocity.x < 0.0, "backs off: {}", o.velocity);
        // A slot beyond a stopped boat 3.5 m ahead (inside the barrier):
        // nothing that closes on it, whatever the field says.
        let rep = [Repulsor {
            pos: Vector2::new(3.5, 8.0),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Obstacle,
        }];
        let mut i = input(Vector2::new(0.0, 8.0), Strategy::PotentialField, &rep);
        i.offset = Offset::heading(50.0, 8.0);
        let o = follow(&cfg(), &i, &mut Scratch::default());
        assert!(o.velocity.x <= 1e-12, "{}", o.velocity);
        // Echelon has no field, but the barrier holds for it too.
        let e = follow(
            &cfg(),
            &input(Vector2::new(0.0, 8.0), Strategy::Echelon, &rep),
            &mut Scratch::default(),
        );
        assert!(e.velocity.x <= 1e-12, "{}", e.velocity);
    }

    #[test]
    fn the_barrier_stops_in_a_pocket_and_slides_round_a_single_circle() {
        let c = |n: f64, e: f64| Repulsor {
            pos: Vector2::new(n, e),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        };
        let mut cfg = cfg();
        cfg.gains.cluster = false;
        let g = cfg.gains;
        let d0 = g.r_min + BARRIER_MARGIN_M;
        // In the mouth of a pocket between two boats 3 m apart, wanting to
        // go straight through: nothing is allowed.
        let pair = [c(0.0, -1.5), c(0.0, 1.5)];
        let p = Vector2::new(-(d0 * d0 - 2.25f64).sqrt(), 0.0);
        let (v, _) = barrier(
            &cfg,
            p,
            0.0,
            Vector2::new(1.0, 0.1),
            (&pair, &Walls::NONE),
            &mut Scratch::default(),
        );
        assert!(v.norm() < 1e-6, "{v}");
        // Clustered, the pair is one circle: the part along its edge stays.
        cfg.gains.cluster = true;
        let p = Vector2::new(-(1.5 + g.r_min + BARRIER_MARGIN_M), 0.0);
        let mut s = Scratch::default();
        let (v, cap) = barrier(
            &cfg,
            p,
            0.0,
            Vector2::new(1.0, 0.3),
            (&pair, &Walls::NONE),
            &mut s,
        );
        // Pointing at the circle: no speed ahead until it has turned.
        assert_eq!(cap, 0.0);
        assert_eq!(s.barrier.len(), 3);
        assert_eq!(s.barrier.iter().filter(|c| c.members == 2).count(), 1);
        assert!(v.x.abs() < 1e-6 && (v.y - 0.3).abs() < 1e-6, "{v}");
        // Far away: untouched.
        let (v, cap) = barrier(
            &cfg,
            Vector2::new(-40.0, 0.0),
            0.0,
            Vector2::new(1.5, 0.0),
            (&pair, &Walls::NONE),
            &mut s,
        );
        assert!(cap.is_infinite());
        assert_eq!(v, Vector2::new(1.5, 0.0));
    }

    #[test]
    fn a_boat_inside_a_cluster_still_keeps_off_the_boat_beside_it() {
        let c = |n: f64, e: f64| Repulsor {
            pos: Vector2::new(n, e),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        };
        let cfg = cfg();
        assert!(cfg.gains.cluster);
        // Two boats 5 m apart merge into one circle of 5.5 m round (0, 2.5);
        // this boat is inside it, 4.1 m from the first, and wants to go
        // at it. Seen through the cluster alone the way out is away from
        // its centre, and that still closes on the first boat (in 1000
        // seeded runs three came to 2.3 m that way).
        let pair = [c(0.0, 0.0), c(0.0, 5.0)];
        let p = Vector2::new(-4.0, -1.0);
        let mut s = Scratch::default();
        let (v, _) = barrier(
            &cfg,
            p,
            0.0,
            Vector2::new(1.0, 0.25),
            (&pair, &Walls::NONE),
            &mut s,
        );
        let towards_first = (Vector2::zeros() - p).normalize();
        assert!(
            v.dot(&towards_first) <= 1e-6,
            "closes on the first boat: {v}"
        );
        // The cluster it is inside is not among the barrier's circles; the
        // boats' own are.
        assert_eq!(s.barrier.len(), 2);
        assert!(s.barrier.iter().all(|c| c.members == 1));
    }

    #[test]
    fn echelon_and_duckling_keep_clear_of_a_boat_on_the_way_to_their_slot() {
        // Echelon and duckling have no field, but the barrier holds for
        // them as for the potential field: a boat stopped 4 m ahead, on
        // the straight way to the slot 20 m ahead, is not closed on (a
        // duckling line forming from abreast crossed boats 0.16 m apart
        // before).
        let rep = [Repulsor {
            pos: Vector2::new(4.0, 8.0),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        }];
        for s in [Strategy::Echelon, Strategy::Duckling] {
            let mut i = input(Vector2::new(0.0, 8.0), s, &rep);
            i.offset = Offset::heading(20.0, 8.0);
            let o = follow(&cfg(), &i, &mut Scratch::default());
            // 4 m off, 3 m safety radius: a closing speed the brake can
            // still stop within what is left of the margin, at most.
            let room = (4.0 - cfg().gains.r_min - BARRIER_MARGIN_M).max(0.0);
            let allowed = (2.0 * cfg().brake_m_s2 * room).sqrt();
            assert!(
                o.velocity.x <= allowed + 1e-9,
                "{s:?} closes at {}",
                o.velocity
            );
            assert!(o.speed_cap.is_finite(), "{s:?}");
            // Without the boat it would have gone straight for the slot.
            let free = follow(
                &cfg(),
                &LawInput {
                    repulsors: &[],
                    ..i
                },
                &mut Scratch::default(),
            );
            assert!(free.velocity.x > 1.6, "{s:?}: {}", free.velocity);
        }
    }

    #[test]
    fn nearest_feasible_solves_the_small_programme() {
        // v . (1, 0) >= 1 and v . (0, 1) >= 2: from the origin, (1, 2).
        let cons = [(Vector2::new(1.0, 0.0), 1.0), (Vector2::new(0.0, 1.0), 2.0)];
        let v = nearest_feasible(Vector2::zeros(), &cons);
        assert!((v - Vector2::new(1.0, 2.0)).norm() < 1e-12);
        // Only one binds: the projection on it.
        let v = nearest_feasible(Vector2::new(0.0, 5.0), &cons);
        assert!((v - Vector2::new(1.0, 5.0)).norm() < 1e-12);
        assert_eq!(
            nearest_feasible(Vector2::new(3.0, 3.0), &cons),
            Vector2::new(3.0, 3.0)
        );
        // Boxed in from both sides: the least bad, here standing still.
        let boxed = [
            (Vector2::new(1.0, 0.0), 0.5),
            (Vector2::new(-1.0, 0.0), 0.5),
        ];
        let v = nearest_feasible(Vector2::new(2.0, 0.0), &boxed);
        assert!(v.x.abs() < 1e-12, "{v}");
    }

    #[test]
    fn duckling_aims_at_the_trail_behind_the_leader() {
        let mut trail = Trail::new(
            Vector2::new(-20.0, 0.0),
            Vector2::new(-10.0, 0.0),
            0.5,
            100.0,
        );
        for k in 1..=20 {
            trail.push(Vector2::new(-10.0 + 0.5 * k as f64, 0.0));
        }
        let mut i = input(Vector2::new(-5.0, 0.0), Strategy::Duckling, &[]);
        i.offset = Offset::heading(-5.0, 0.0);
        i.trail = Some(&trail);
        let o = follow(&cfg(), &i, &mut Scratch::default());
        assert!(
            (o.slot - Vector2::new(-5.0, 0.0)).norm() < 1e-9,
            "{}",
            o.slot
        );
        assert!((o.velocity - Vector2::new(1.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn keeping_clear_never_closes_on_a_wall_faster_than_the_boat_can_stop() {
        // Sailing north 2.5 m west of a quay, giving way to a boat ahead by
        // a turn to starboard (COLREG rule 14): at the quay.
        let rep = [Repulsor {
            pos: Vector2::new(15.0, 0.0),
            vel: Vector2::zeros(),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        }];
        let planned = Vector2::new(1.5, 0.0);
        let turn = 20f64.to_radians();
        let wanted = 1.5 * Vector2::new(turn.cos(), turn.sin());
        let p = Vector2::zeros();
        let (free, _) = keep_clear(
            &cfg(),
            p,
            0.0,
            wanted,
            (&rep, &Walls::NONE),
            &mut Scratch::default(),
        );
        assert!((free - wanted).norm() < 1e-9, "no wall: as wanted, {free}");
        let quay = [Wall {
            inward: Vector2::new(0.0, -1.0),
            clearance_m: 2.5,
        }];
        let walls = Walls {
            near: &quay,
            planned,
        };
        let (kept, _) = keep_clear(
            &cfg(),
            p,
            0.0,
            wanted,
            (&rep, &walls),
            &mut Scratch::default(),
        );
        let allowed = (2.0 * cfg().brake_m_s2 * (2.5 - WALL_MARGIN_M)).sqrt();
        assert!(
            kept.y <= allowed + 1e-9,
            "{kept} closes on the quay faster than {allowed}"
        );
        // Within the margin it does not close on it at all...
        let close = [Wall {
            clearance_m: 1.0,
            ..quay[0]
        }];
        let walls = Walls {
            near: &close,
            planned,
        };
        let (kept, _) = keep_clear(
            &cfg(),
            p,
            0.0,
            wanted,
            (&rep, &walls),
            &mut Scratch::default(),
        );
        assert!(kept.y <= 1e-9 && kept.x > 1.0, "along the quay: {kept}");
        // ...unless its own plan does (a pass along the quay, a corner): it
        // is never held back from its plan by the wall.
        let along = Vector2::new(1.0, 0.4);
        let walls = Walls {
            near: &close,
            planned: along,
        };
        let (kept, _) = keep_clear(
            &cfg(),
            p,
            0.0,
            along,
            (&[], &walls),
            &mut Scratch::default(),
        );
        assert!((kept - along).norm() < 1e-9, "{kept}");
    }
}
