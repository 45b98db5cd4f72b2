//! Slots, offsets and a leader's motion in the boat's local NED frame
//! (x north, y east, m; angles from north, positive to starboard).
//!
//! A slot is the leader's position plus an offset, fixed in NED or turning
//! with the leader's course. A turning slot moves faster than the leader
//! on the outside of a turn and slower on the inside:
//! `v_slot = v_leader + omega * perp(R(course) o)`, with `perp(v) = (-v_e, v_n)`;
//! this is the speed demand "from the leader's speed and turn radius".

use nalgebra::Vector2;

/// The frame of an offset, numbered as FOLL_OFS_TYPE numbers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OffsetFrame {
    /// `x` north, `y` east: the slot does not turn with the leader.
    Ned = 0,
    /// `x` forward, `y` to starboard of the leader's course (or heading).
    Heading = 1,
}

impl OffsetFrame {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(OffsetFrame::Ned),
            1 => Some(OffsetFrame::Heading),
            _ => None,
        }
    }
}

/// An offset from a leader, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offset {
    pub x: f64,
    pub y: f64,
    pub frame: OffsetFrame,
}

impl Offset {
    pub const ZERO: Offset = Offset {
        x: 0.0,
        y: 0.0,
        frame: OffsetFrame::Ned,
    };

    pub fn ned(x: f64, y: f64) -> Self {
        Self {
            x,
            y,
            frame: OffsetFrame::Ned,
        }
    }

    pub fn heading(forward: f64, starboard: f64) -> Self {
        Self {
            x: forward,
            y: starboard,
            frame: OffsetFrame::Heading,
        }
    }

    /// The offset as a NED vector when the leader steers `course` (rad).
    pub fn to_ned(&self, course: f64) -> Vector2<f64> {
        let v = Vector2::new(self.x, self.y);
        match self.frame {
            OffsetFrame::Ned => v,
            OffsetFrame::Heading => rotate(v, course),
        }
    }

    /// The offset that a NED separation `d` (slot minus leader) is in
    /// `frame`, for a leader steering `course`.
    pub fn from_ned(d: Vector2<f64>, frame: OffsetFrame, course: f64) -> Self {
        let v = match frame {
            OffsetFrame::Ned => d,
            OffsetFrame::Heading => rotate(d, -course),
        };
        Self {
            x: v.x,
            y: v.y,
            frame,
        }
    }

    /// Distance to starboard of the leader's track (the lateral part), m.
    pub fn lateral(&self) -> f64 {
        match self.frame {
            OffsetFrame::Heading => self.y,
            OffsetFrame::Ned => 0.0,
        }
    }
}

/// `v` turned by `angle` rad (from north towards east).
pub fn rotate(v: Vector2<f64>, angle: f64) -> Vector2<f64> {
    let (s, c) = angle.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// `v` turned a quarter turn to starboard: the direction a point at `v`
/// from a centre moves when it turns about it to starboard.
pub fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// A leader's motion at one instant, in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderMotion {
    /// Time of validity, s (the follower's clock).
    pub t: f64,
    pub pos: Vector2<f64>,
    /// Velocity over ground, m/s.
    pub vel: Vector2<f64>,
    /// Course or heading, rad: what heading-frame offsets turn with.
    pub course: f64,
    /// Turn rate, rad/s (positive to starboard).
    pub turn_rate: f64,
    /// Acceleration over ground when the source gives it, m/s^2.
    pub accel: Vector2<f64>,
}

impl LeaderMotion {
    /// Carried to `now` with its velocity, turn rate and acceleration (a
    /// constant-turn model: the velocity turns with the course). The age is
    /// clamped to `max_age_s`, past which the caller calls the leader lost.
    pub fn extrapolate(&self, now: f64, max_age_s: f64) -> LeaderMotion {
        let dt = (now - self.t).clamp(0.0, max_age_s.max(0.0));
        let half = rotate(self.vel, 0.5 * self.turn_rate * dt);
        LeaderMotion {
            t: now,
            pos: self.pos + half * dt + 0.5 * self.accel * dt * dt,
            vel: rotate(self.vel, self.turn_rate * dt) + self.accel * dt,
            course: self.course + self.turn_rate * dt,
            turn_rate: self.turn_rate,
            accel: self.accel,
        }
    }

    /// The slot `o` from this leader: its position and velocity.
    pub fn slot(&self, o: &Offset) -> (Vector2<f64>, Vector2<f64>) {
        let d = o.to_ned(self.course);
        let vel = match o.frame {
            OffsetFrame::Ned => self.vel,
            OffsetFrame::Heading => self.vel + self.turn_rate * perp(d),
        };
        (self.pos + d, vel)
    }

    pub fn speed(&self) -> f64 {
        self.vel.norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn heading_offsets_turn_with_the_course() {
        let o = Offset::heading(0.0, 8.0);
        // Leader heading east: 8 m to starboard is south.
        let d = o.to_ned(FRAC_PI_2);
        assert!((d - Vector2::new(-8.0, 0.0)).norm() < 1e-12);
        let back = Offset::from_ned(d, OffsetFrame::Heading, FRAC_PI_2);
        assert!((back.x - 0.0).abs() < 1e-12 && (back.y - 8.0).abs() < 1e-12);
        assert_eq!(Offset::ned(3.0, 4.0).to_ned(1.0), Vector2::new(3.0, 4.0));
    }

    #[test]
    fn the_outer_slot_of_a_turn_is_faster_by_the_radius_ratio() {
        // Leader north at 1 m/s turning to starboard on a 20 m radius.
        let l = LeaderMotion {
            t: 0.0,
            pos: Vector2::zeros(),
            vel: Vector2::new(1.0, 0.0),
            course: 0.0,
            turn_rate: 1.0 / 20.0,
            accel: Vector2::zeros(),
        };
        // 10 m to port is outside: radius 30 m, speed 1.5 m/s.
        let (_, v_out) = l.slot(&Offset::heading(0.0, -10.0));
        assert!((v_out.norm() - 1.5).abs() < 1e-12, "{v_out}");
        // 10 m to starboard is inside: 10 m, 0.5 m/s.
        let (_, v_in) = l.slot(&Offset::heading(0.0, 10.0));
        assert!((v_in.norm() - 0.5).abs() < 1e-12);
        // A NED offset moves with the leader.
        let (_, v_ned) = l.slot(&Offset::ned(0.0, 10.0));
        assert_eq!(v_ned, l.vel);
    }

    #[test]
    fn extrapolation_follows_the_turn() {
        // A quarter circle of radius 10 m at 1 m/s takes 5 pi s.
        let l = LeaderMotion {
            t: 0.0,
            pos: Vector2::zeros(),
            vel: Vector2::new(1.0, 0.0),
            course: 0.0,
            turn_rate: 0.1,
            accel: Vector2::zeros(),
        };
        let mut m = l;
        let dt = 0.1;
        for _ in 0..((5.0 * std::f64::consts::PI) / dt).round() as usize {
            m = m.extrapolate(m.t + dt, 1.0);
        }
        // Ends 10 m north and 10 m east, heading east.
        assert!(
            (m.pos - Vector2::new(10.0, 10.0)).norm() < 0.05,
            "{}",
            m.pos
        );
        assert!((m.course - FRAC_PI_2).abs() < 0.02);
        // The age is clamped.
        let far = l.extrapolate(100.0, 3.0);
        assert!((far.t - 100.0).abs() < 1e-12);
        assert!(far.pos.norm() < 3.0 + 1e-9);
    }
}
