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
//! reported, so that the leader can slow down.

use nalgebra::Vector2;

use super::field::{self, Circle, FieldGains, FieldInput, FieldOutput, Member, Repulsor};
use super::geometry::{LeaderMotion, Offset};
use super::messages::Strategy;
use super::trail::Trail;

/// The settings of the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawConfig {
    /// FOLL_POS_P, 1/s.
    pub pos_p: f64,
    /// FORM_SPD_MAX, m/s.
    pub speed_max: f64,
    pub gains: FieldGains,
}

/// What the law needs besides its settings.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<'a> {
    /// The boat's position and velocity over ground.
    pub p: Vector2<f64>,
    pub v: Vector2<f64>,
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

/// The desired velocity now; `scratch` holds the field's circles (kept for
/// the caller to read, and reused).
pub fn follow(cfg: &LawConfig, input: &LawInput<'_>, scratch: &mut Vec<Circle>) -> LawOutput {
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
                scratch,
            );
            let ff = no_closing(slot_vel, input.p, scratch);
            (f.reference(input.p), ff, Some(f), f.active > 0)
        }
        _ => {
            scratch.clear();
            (slot, slot_vel, None, false)
        }
    };
    let raw = ff + cfg.pos_p * (reference - input.p);
    let (velocity, speed_limited) = limit(raw, cfg.speed_max);
    LawOutput {
        velocity,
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
                &mut Vec::new(),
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
            &mut Vec::new(),
        );
        // 1 m/s + 0.2 * 2 m.
        assert!((o.velocity.x - 1.4).abs() < 1e-12);
        let far = follow(
            &cfg(),
            &input(Vector2::new(-50.0, 8.0), Strategy::Echelon, &[]),
            &mut Vec::new(),
        );
        assert!((far.velocity.norm() - 1.7).abs() < 1e-12);
        assert!(far.speed_limited);
    }

    #[test]
    fn the_field_never_feeds_forward_into_an_intruder() {
        // A stopped boat 2 m ahead of the slot, inside the safety radius.
        let rep = [Repulsor {
            pos: Vector2::new(2.0, 8.0),
            extra_radius: 0.0,
            kind: RepulsorKind::Agent,
        }];
        let o = follow(
            &cfg(),
            &input(Vector2::new(0.0, 8.0), Strategy::PotentialField, &rep),
            &mut Vec::new(),
        );
        assert!(o.blocked);
        assert!(o.velocity.x < 0.0, "backs off: {}", o.velocity);
        // Echelon has no field: it sails on.
        let e = follow(
            &cfg(),
            &input(Vector2::new(0.0, 8.0), Strategy::Echelon, &rep),
            &mut Vec::new(),
        );
        assert!(e.velocity.x > 0.9);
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
        let o = follow(&cfg(), &i, &mut Vec::new());
        assert!(
            (o.slot - Vector2::new(-5.0, 0.0)).norm() < 1e-9,
            "{}",
            o.slot
        );
        assert!((o.velocity - Vector2::new(1.0, 0.0)).norm() < 1e-9);
    }
}
