//! The three formation messages, as plain values: what the fleet dialect will
//! carry between the coordinator (which runs the [`super::VirtualLeader`])
//! and the boats. Fields, types and units are the ones the wire will use, so
//! that wiring them to MAVLink messages is a conversion field for field:
//! positions as `int32` degE7, speeds in m/s and angles in rad as `float`,
//! small enumerations as `uint8`, times as `uint32` ms.
//!
//! - [`SlotAssignment`]: coordinator -> one boat (addressed, and heard by
//!   every boat of the formation, which keeps everyone's slot for the
//!   inter-agent term of the field).
//! - [`VirtualLeaderState`]: coordinator -> broadcast, at 5-10 Hz.
//! - [`FormationStatus`]: each boat -> broadcast, at 5 Hz.

use mission::geo::Geo;

use super::geometry::{Offset, OffsetFrame};

/// How a boat keeps its place (`uint8` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// A fixed offset from the leader (ArduPilot's FOLLOW): no field terms.
    Echelon = 0,
    /// Follow the leader's track at a distance behind it (the offset's `x`
    /// is minus that distance); the leader is normally the boat ahead.
    Duckling = 1,
    /// The seed's potential field around the leader (normally the virtual
    /// leader): slot attraction, inter-agent, collision and obstacle terms.
    PotentialField = 2,
}

impl Strategy {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Strategy::Echelon,
            1 => Strategy::Duckling,
            2 => Strategy::PotentialField,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Echelon => "echelon",
            Strategy::Duckling => "duckling",
            Strategy::PotentialField => "potential field",
        }
    }
}

/// A boat's place in a formation.
///
/// Wire fields: `target_system` (uint8), `formation_id` (uint8), `strategy`
/// (uint8, [`Strategy`]), `slot` (uint8), `offset_x`, `offset_y` (float, m),
/// `offset_frame` (uint8, [`OffsetFrame`]: 0 NED, 1 the leader's course),
/// `leader_system` (uint8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotAssignment {
    /// The boat this slot is for.
    pub target_system: u8,
    pub formation_id: u8,
    pub strategy: Strategy,
    /// Index of the slot in the formation (0-based; for a report).
    pub slot: u8,
    /// Offset from the leader: north/east m (frame 0), or forward/starboard
    /// m of the leader's course (frame 1).
    pub offset_x: f32,
    pub offset_y: f32,
    pub offset_frame: OffsetFrame,
    /// System id of the leader: the coordinator for a virtual leader, or
    /// the boat ahead for duckling and echelon.
    pub leader_system: u8,
}

impl SlotAssignment {
    pub fn offset(&self) -> Offset {
        Offset {
            x: f64::from(self.offset_x),
            y: f64::from(self.offset_y),
            frame: self.offset_frame,
        }
    }
}

/// What the virtual leader is doing (`uint8` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LeaderPhase {
    /// Stopped at a waypoint until the formation is in place (algorithm 2).
    Waiting = 0,
    /// Moving along its path.
    Moving = 1,
    /// Past its last waypoint, stopped.
    Done = 2,
}

impl LeaderPhase {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => LeaderPhase::Waiting,
            1 => LeaderPhase::Moving,
            2 => LeaderPhase::Done,
            _ => return None,
        })
    }
}

/// The virtual leader's state, broadcast at 5-10 Hz.
///
/// Wire fields: `time_ms` (uint32, the coordinator's clock), `formation_id`
/// (uint8), `lat`, `lon` (int32 degE7), `vn`, `ve` (float m/s), `course`
/// (float rad, 0..2 pi from north), `turn_rate` (float rad/s, positive to
/// starboard), `speed_limit` (float m/s: the most any boat of the formation
/// may need), `segment` (uint16: the waypoint it is heading for), `phase`
/// (uint8, [`LeaderPhase`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualLeaderState {
    pub time_ms: u32,
    pub formation_id: u8,
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub vn: f32,
    pub ve: f32,
    pub course: f32,
    pub turn_rate: f32,
    pub speed_limit: f32,
    pub segment: u16,
    pub phase: LeaderPhase,
}

impl VirtualLeaderState {
    pub fn geo(&self) -> Geo {
        Geo::from_e7(self.lat_e7, self.lon_e7, 0.0)
    }
}

/// Bits of [`FormationStatus::flags`] (`uint8` on the wire).
pub mod status_flags {
    /// The slot error is within FORM_IN_POS.
    pub const IN_POSITION: u8 = 1;
    /// A collision or obstacle term is acting: the boat is giving way.
    pub const BLOCKED: u8 = 2;
    /// The boat cannot give the speed its slot needs (it is at its limit):
    /// the leader should slow down.
    pub const SPEED_LIMITED: u8 = 4;
    /// The leader has not been heard for FOLL_TIMEOUT: the boat keeps station.
    pub const LEADER_LOST: u8 = 8;
}

/// A boat's view of its place, broadcast at 5 Hz.
///
/// Wire fields: `formation_id`, `slot` (uint8), `error_n`, `error_e` (float
/// m: slot minus position), `speed_demand` (float m/s), `flags` (uint8,
/// [`status_flags`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationStatus {
    pub formation_id: u8,
    pub slot: u8,
    pub error_n: f32,
    pub error_e: f32,
    pub speed_demand: f32,
    pub flags: u8,
}

impl FormationStatus {
    pub fn error_m(&self) -> f64 {
        f64::from(self.error_n).hypot(f64::from(self.error_e))
    }

    pub fn has(&self, flag: u8) -> bool {
        self.flags & flag != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enumerations_round_trip_their_wire_numbers() {
        for s in [
            Strategy::Echelon,
            Strategy::Duckling,
            Strategy::PotentialField,
        ] {
            assert_eq!(Strategy::from_u8(s as u8), Some(s));
        }
        assert_eq!(Strategy::from_u8(3), None);
        for p in [LeaderPhase::Waiting, LeaderPhase::Moving, LeaderPhase::Done] {
            assert_eq!(LeaderPhase::from_u8(p as u8), Some(p));
        }
        assert_eq!(OffsetFrame::from_u8(1), Some(OffsetFrame::Heading));
    }

    #[test]
    fn status_error_is_the_norm_of_its_components() {
        let s = FormationStatus {
            formation_id: 1,
            slot: 0,
            error_n: 3.0,
            error_e: -4.0,
            speed_demand: 1.5,
            flags: status_flags::IN_POSITION | status_flags::SPEED_LIMITED,
        };
        assert_eq!(s.error_m(), 5.0);
        assert!(s.has(status_flags::SPEED_LIMITED));
        assert!(!s.has(status_flags::BLOCKED));
    }
}
