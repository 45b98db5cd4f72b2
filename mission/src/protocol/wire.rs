//! Conversions between [`MissionItem`] and the MAVLink messages that carry it.
//!
//! `MISSION_ITEM_INT` carries an item exactly; the deprecated float
//! `MISSION_ITEM` (sent by old scripts after a plain `MISSION_REQUEST`) carries
//! latitude/longitude in degrees and local positions in metres, so it is
//! converted with rounding to the integer encoding the store keeps.

use fleet_link::dialect::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
};
use fleet_link::Addr;
use num_traits::FromPrimitive;

use crate::item::{frame, MissionItem, MissionType};

/// Why an item cannot be put on the wire.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("item {seq}: frame {frame} is not a MAV_FRAME this dialect knows")]
    Frame { seq: u16, frame: u8 },
    #[error("item {seq}: command {command} is not a MAV_CMD this dialect knows")]
    Command { seq: u16, command: u16 },
}

/// The wire enum of a mission type.
pub fn wire_type(t: MissionType) -> MavMissionType {
    match t {
        MissionType::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
        MissionType::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
        MissionType::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
    }
}

/// The mission type of a wire enum; `None` for `MAV_MISSION_TYPE_ALL`.
pub fn from_wire_type(t: MavMissionType) -> Option<MissionType> {
    MissionType::from_u8(t as u8)
}

/// Index 0..3 of a mission type, for per-type arrays.
pub(crate) fn idx(t: MissionType) -> usize {
    t as usize
}

/// All mission types in index order.
pub const ALL_TYPES: [MissionType; 3] =
    [MissionType::Mission, MissionType::Fence, MissionType::Rally];

/// A `MAV_MISSION_RESULT` from its number (0..=15), for messages built by hand.
pub fn result_from_u8(v: u8) -> Option<MavMissionResult> {
    MavMissionResult::from_u8(v)
}

/// The item carried by a `MISSION_ITEM_INT`, bit for bit.
pub fn item_from_int(m: &MISSION_ITEM_INT_DATA, mission_type: MissionType) -> MissionItem {
    MissionItem {
        seq: m.seq,
        frame: m.frame as u8,
        command: m.command as u16,
        current: m.current,
        autocontinue: m.autocontinue,
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: m.x,
        y: m.y,
        z: m.z,
        mission_type,
    }
}

/// Why a float `MISSION_ITEM` cannot be stored in the integer encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloatItemError {
    /// x (latitude) is not finite or does not fit: `INVALID_PARAM5_X`.
    X,
    /// y (longitude) is not finite or does not fit: `INVALID_PARAM6_Y`.
    Y,
}

impl FloatItemError {
    pub fn result(self) -> MavMissionResult {
        match self {
            Self::X => MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
            Self::Y => MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
        }
    }
}

/// Scale of the integer x/y fields for a frame: 1e7 for global frames
/// (degrees), 1e4 for local ones (metres), 1 for the rest (MAV_FRAME_MISSION:
/// x/y are plain numbers).
fn xy_scale(frame_no: u8) -> f64 {
    if frame::is_global(frame_no) {
        1e7
    } else if frame_no == frame::MISSION {
        1.0
    } else {
        1e4
    }
}

fn scaled(v: f32, scale: f64) -> Option<i32> {
    let s = (v as f64 * scale).round();
    (s.is_finite() && s >= i32::MIN as f64 && s <= i32::MAX as f64).then_some(s as i32)
}

/// The item carried by a float `MISSION_ITEM`, x/y rounded to the integer
/// encoding (degrees * 1e7 in global frames, metres * 1e4 in local ones).
pub fn item_from_float(
    m: &MISSION_ITEM_DATA,
    mission_type: MissionType,
) -> Result<MissionItem, FloatItemError> {
    let f = m.frame as u8;
    let scale = xy_scale(f);
    Ok(MissionItem {
        seq: m.seq,
        frame: f,
        command: m.command as u16,
        current: m.current,
        autocontinue: m.autocontinue,
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: scaled(m.x, scale).ok_or(FloatItemError::X)?,
        y: scaled(m.y, scale).ok_or(FloatItemError::Y)?,
        z: m.z,
        mission_type,
    })
}

fn wire_frame(it: &MissionItem) -> Result<MavFrame, EncodeError> {
    MavFrame::from_u8(it.frame).ok_or(EncodeError::Frame {
        seq: it.seq,
        frame: it.frame,
    })
}

fn wire_cmd(it: &MissionItem) -> Result<MavCmd, EncodeError> {
    MavCmd::from_u16(it.command).ok_or(EncodeError::Command {
        seq: it.seq,
        command: it.command,
    })
}

/// Whether the dialect can carry this item (its frame and command are known).
pub fn check_encodable(it: &MissionItem) -> Result<(), EncodeError> {
    wire_frame(it)?;
    wire_cmd(it)?;
    Ok(())
}

/// A `MISSION_ITEM_INT` carrying `it` exactly, addressed to `target`.
pub fn int_msg(it: &MissionItem, target: Addr) -> Result<MISSION_ITEM_INT_DATA, EncodeError> {
    Ok(MISSION_ITEM_INT_DATA {
        param1: it.param1,
        param2: it.param2,
        param3: it.param3,
        param4: it.param4,
        x: it.x,
        y: it.y,
        z: it.z,
        seq: it.seq,
        command: wire_cmd(it)?,
        target_system: target.system_id,
        target_component: target.component_id,
        frame: wire_frame(it)?,
        current: it.current,
        autocontinue: it.autocontinue,
        mission_type: wire_type(it.mission_type),
    })
}

/// A float `MISSION_ITEM` carrying `it` (x/y scaled back to degrees or metres).
pub fn float_msg(it: &MissionItem, target: Addr) -> Result<MISSION_ITEM_DATA, EncodeError> {
    let scale = xy_scale(it.frame);
    Ok(MISSION_ITEM_DATA {
        param1: it.param1,
        param2: it.param2,
        param3: it.param3,
        param4: it.param4,
        x: (it.x as f64 / scale) as f32,
        y: (it.y as f64 / scale) as f32,
        z: it.z,
        seq: it.seq,
        command: wire_cmd(it)?,
        target_system: target.system_id,
        target_component: target.component_id,
        frame: wire_frame(it)?,
        current: it.current,
        autocontinue: it.autocontinue,
        mission_type: wire_type(it.mission_type),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;
    use crate::item::cmd;

    #[test]
    fn int_round_trip_is_exact_including_nan() {
        let mut it = MissionItem::waypoint(4, Geo::new(57.0123456, 9.9876543, 2.5));
        it.frame = frame::GLOBAL_RELATIVE_ALT_INT;
        it.param2 = -0.0;
        let m = int_msg(&it, Addr::new(1, 1)).unwrap();
        assert!(item_from_int(&m, MissionType::Mission).same_bits(&it));
    }

    #[test]
    fn float_item_rounds_to_e7() {
        let it = MissionItem::waypoint(1, Geo::new(57.05, 9.92, 0.0));
        let f = float_msg(&it, Addr::new(1, 1)).unwrap();
        let back = item_from_float(&f, MissionType::Mission).unwrap();
        // f32 degrees carry about 7 significant digits: within 1e-5 degrees.
        assert!((back.x - it.x).abs() < 100, "{} vs {}", back.x, it.x);
        assert!((back.y - it.y).abs() < 100);
    }

    #[test]
    fn float_item_with_infinite_latitude_is_param5() {
        let it = MissionItem::waypoint(1, Geo::new(57.05, 9.92, 0.0));
        let mut f = float_msg(&it, Addr::new(1, 1)).unwrap();
        f.x = f32::INFINITY;
        assert_eq!(
            item_from_float(&f, MissionType::Mission),
            Err(FloatItemError::X)
        );
        f.x = 1.0;
        f.y = f32::NAN;
        assert_eq!(
            item_from_float(&f, MissionType::Mission),
            Err(FloatItemError::Y)
        );
    }

    #[test]
    fn unknown_numbers_cannot_be_encoded() {
        let mut it = MissionItem::command(2, cmd::DO_CHANGE_SPEED, [0.0; 4]);
        it.frame = 77;
        assert_eq!(
            int_msg(&it, Addr::new(1, 1)).unwrap_err(),
            EncodeError::Frame { seq: 2, frame: 77 }
        );
        it.frame = frame::MISSION;
        it.command = 65000;
        assert!(matches!(
            check_encodable(&it),
            Err(EncodeError::Command { command: 65000, .. })
        ));
    }
}
