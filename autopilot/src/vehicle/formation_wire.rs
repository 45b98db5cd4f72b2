//! The formation messages of the fleet dialect (`fleet.xml`:
//! FLEET_FORMATION_SLOT, FLEET_VIRTUAL_LEADER, FLEET_FORMATION_STATUS) to
//! and from the plain values of [`crate::formation::messages`], field for
//! field. Where the two differ the choice is made here, once:
//!
//! - strategies and flags carry different numbers on the wire (the
//!   dialect's enums): they are mapped by meaning, not by number;
//! - the plain `formation_id` is 8 bits, the wire's 16: the coordinator
//!   counts formations modulo 256;
//! - the plain status's "at its speed limit" flag travels as the wire's
//!   `speed_limit`: the speed the boat is held to when it is limited,
//!   +infinity (no limit reached) when it is not; its "giving way" flag is
//!   the wire's AVOIDING;
//! - the leader's HOLD state (stopped by the operator) reads as
//!   [`LeaderPhase::Waiting`] in a boat: either way the leader stands still;
//! - the slot's `safety_radius` is sent as NaN: every boat keeps its own
//!   FORM_R_MIN, the coordinator does not override it.

use fleet_link::dialect::{
    FleetFormationFlags, FleetFormationStrategy, FleetLeaderState, FleetOffsetFrame, MavMessage,
    FLEET_FORMATION_SLOT_DATA, FLEET_FORMATION_STATUS_DATA, FLEET_VIRTUAL_LEADER_DATA,
};

use crate::formation::messages::{
    status_flags, FormationStatus, LeaderPhase, SlotAssignment, Strategy, VirtualLeaderState,
};
use crate::formation::OffsetFrame;

/// One formation message, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FormationMessage {
    Slot(SlotAssignment),
    Leader(VirtualLeaderState),
    Status(FormationStatus),
}

/// The formation message `msg` carries, if it is one.
pub fn decode(msg: &MavMessage) -> Option<FormationMessage> {
    Some(match msg {
        MavMessage::FLEET_FORMATION_SLOT(m) => FormationMessage::Slot(SlotAssignment {
            target_system: m.target_system,
            formation_id: m.formation_id as u8,
            strategy: match m.strategy {
                FleetFormationStrategy::FLEET_FORMATION_STRATEGY_FIELD => Strategy::PotentialField,
                FleetFormationStrategy::FLEET_FORMATION_STRATEGY_ECHELON => Strategy::Echelon,
                FleetFormationStrategy::FLEET_FORMATION_STRATEGY_DUCKLING => Strategy::Duckling,
            },
            slot: m.slot,
            offset_x: m.offset_x,
            offset_y: m.offset_y,
            offset_frame: match m.frame {
                FleetOffsetFrame::FLEET_OFFSET_FRAME_NED => OffsetFrame::Ned,
                FleetOffsetFrame::FLEET_OFFSET_FRAME_LEADER => OffsetFrame::Heading,
            },
            leader_system: m.leader_system,
        }),
        MavMessage::FLEET_VIRTUAL_LEADER(m) => FormationMessage::Leader(VirtualLeaderState {
            time_ms: (m.time_usec / 1000) as u32,
            formation_id: m.formation_id as u8,
            lat_e7: m.lat,
            lon_e7: m.lon,
            vn: m.vn,
            ve: m.ve,
            course: m.course,
            turn_rate: m.turn_rate,
            speed_limit: f32::NAN,
            segment: m.seq,
            phase: match m.state {
                FleetLeaderState::FLEET_LEADER_STATE_MOVING => LeaderPhase::Moving,
                FleetLeaderState::FLEET_LEADER_STATE_DONE => LeaderPhase::Done,
                FleetLeaderState::FLEET_LEADER_STATE_WAITING
                | FleetLeaderState::FLEET_LEADER_STATE_HOLD => LeaderPhase::Waiting,
            },
        }),
        MavMessage::FLEET_FORMATION_STATUS(m) => {
            let mut flags = 0;
            if m.flags
                .contains(FleetFormationFlags::FLEET_FORMATION_FLAGS_IN_POSITION)
            {
                flags |= status_flags::IN_POSITION;
            }
            if m.flags
                .contains(FleetFormationFlags::FLEET_FORMATION_FLAGS_AVOIDING)
            {
                flags |= status_flags::BLOCKED;
            }
            if m.flags
                .contains(FleetFormationFlags::FLEET_FORMATION_FLAGS_LEADER_LOST)
            {
                flags |= status_flags::LEADER_LOST;
            }
            let limited = m.speed_limit.is_finite();
            if limited {
                flags |= status_flags::SPEED_LIMITED;
            }
            FormationMessage::Status(FormationStatus {
                formation_id: m.formation_id as u8,
                slot: m.slot,
                error_n: m.error_x,
                error_e: m.error_y,
                speed_demand: if limited { m.speed_limit } else { f32::NAN },
                flags,
            })
        }
        _ => return None,
    })
}

/// FLEET_FORMATION_SLOT for `a`, with the number of slots and the target's
/// component.
pub fn slot_message(a: &SlotAssignment, slot_count: u8, target_component: u8) -> MavMessage {
    MavMessage::FLEET_FORMATION_SLOT(FLEET_FORMATION_SLOT_DATA {
        offset_x: a.offset_x,
        offset_y: a.offset_y,
        safety_radius: f32::NAN,
        formation_id: u16::from(a.formation_id),
        target_system: a.target_system,
        target_component,
        strategy: match a.strategy {
            Strategy::PotentialField => FleetFormationStrategy::FLEET_FORMATION_STRATEGY_FIELD,
            Strategy::Echelon => FleetFormationStrategy::FLEET_FORMATION_STRATEGY_ECHELON,
            Strategy::Duckling => FleetFormationStrategy::FLEET_FORMATION_STRATEGY_DUCKLING,
        },
        slot: a.slot,
        slot_count,
        leader_system: a.leader_system,
        frame: match a.offset_frame {
            OffsetFrame::Ned => FleetOffsetFrame::FLEET_OFFSET_FRAME_NED,
            OffsetFrame::Heading => FleetOffsetFrame::FLEET_OFFSET_FRAME_LEADER,
        },
    })
}

/// FLEET_VIRTUAL_LEADER for `s`, stamped with the fleet time `time_usec`;
/// `hold`: the operator stopped it.
pub fn leader_message(s: &VirtualLeaderState, time_usec: u64, hold: bool) -> MavMessage {
    MavMessage::FLEET_VIRTUAL_LEADER(FLEET_VIRTUAL_LEADER_DATA {
        time_usec,
        lat: s.lat_e7,
        lon: s.lon_e7,
        vn: s.vn,
        ve: s.ve,
        course: s.course,
        turn_rate: s.turn_rate,
        accel: 0.0,
        formation_id: u16::from(s.formation_id),
        seq: s.segment,
        state: match (hold, s.phase) {
            (true, _) => FleetLeaderState::FLEET_LEADER_STATE_HOLD,
            (false, LeaderPhase::Waiting) => FleetLeaderState::FLEET_LEADER_STATE_WAITING,
            (false, LeaderPhase::Moving) => FleetLeaderState::FLEET_LEADER_STATE_MOVING,
            (false, LeaderPhase::Done) => FleetLeaderState::FLEET_LEADER_STATE_DONE,
        },
    })
}

/// FLEET_FORMATION_STATUS for `s` at the boat's `time_boot_ms`.
pub fn status_message(s: &FormationStatus, time_boot_ms: u32) -> MavMessage {
    let mut flags = FleetFormationFlags::empty();
    if s.has(status_flags::IN_POSITION) {
        flags |= FleetFormationFlags::FLEET_FORMATION_FLAGS_IN_POSITION;
    }
    if s.has(status_flags::BLOCKED) {
        flags |= FleetFormationFlags::FLEET_FORMATION_FLAGS_AVOIDING;
    }
    if s.has(status_flags::LEADER_LOST) {
        flags |= FleetFormationFlags::FLEET_FORMATION_FLAGS_LEADER_LOST;
    }
    MavMessage::FLEET_FORMATION_STATUS(FLEET_FORMATION_STATUS_DATA {
        time_boot_ms,
        error_x: s.error_n,
        error_y: s.error_e,
        speed_limit: if s.has(status_flags::SPEED_LIMITED) {
            s.speed_demand
        } else {
            f32::INFINITY
        },
        nearest: f32::NAN,
        formation_id: u16::from(s.formation_id),
        flags,
        slot: s.slot,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_formation_message_round_trips_through_the_wire_types() {
        let a = SlotAssignment {
            target_system: 3,
            formation_id: 7,
            strategy: Strategy::Duckling,
            slot: 2,
            offset_x: -8.0,
            offset_y: 4.0,
            offset_frame: OffsetFrame::Heading,
            leader_system: 2,
        };
        assert_eq!(
            decode(&slot_message(&a, 4, 1)),
            Some(FormationMessage::Slot(a))
        );
        let s = FormationStatus {
            formation_id: 7,
            slot: 2,
            error_n: 0.5,
            error_e: -0.25,
            speed_demand: 1.6,
            flags: status_flags::IN_POSITION | status_flags::SPEED_LIMITED,
        };
        assert_eq!(
            decode(&status_message(&s, 10)),
            Some(FormationMessage::Status(s))
        );
        let free = FormationStatus {
            flags: status_flags::BLOCKED | status_flags::LEADER_LOST,
            ..s
        };
        let Some(FormationMessage::Status(back)) = decode(&status_message(&free, 10)) else {
            panic!("not a status");
        };
        assert_eq!(back.flags, free.flags);
        let l = VirtualLeaderState {
            time_ms: 1500,
            formation_id: 7,
            lat_e7: 570_000_000,
            lon_e7: 100_000_000,
            vn: 1.0,
            ve: 0.5,
            course: 0.4,
            turn_rate: 0.01,
            speed_limit: f32::NAN,
            segment: 3,
            phase: LeaderPhase::Moving,
        };
        let Some(FormationMessage::Leader(back)) = decode(&leader_message(&l, 1_500_000, false))
        else {
            panic!("not a leader state");
        };
        assert_eq!(
            (back.lat_e7, back.segment, back.phase),
            (l.lat_e7, 3, l.phase)
        );
        let Some(FormationMessage::Leader(held)) = decode(&leader_message(&l, 0, true)) else {
            panic!("not a leader state");
        };
        assert_eq!(held.phase, LeaderPhase::Waiting);
    }
}
