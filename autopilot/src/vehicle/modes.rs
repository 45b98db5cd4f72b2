//! ArduPilot Rover mode numbers, as carried in HEARTBEAT `custom_mode` and
//! DO_SET_MODE param 2. Clients (QGC's ArduRover plugin, MAVProxy, pymavlink's
//! `mode_mapping`, MAVSDK's ArduPilot quirks) all decode these numbers, so they
//! are fixed by the profile, not by us.

use fleet_link::dialect::MavModeFlag;

pub const MANUAL: u32 = 0;
pub const ACRO: u32 = 1;
pub const STEERING: u32 = 3;
pub const HOLD: u32 = 4;
pub const LOITER: u32 = 5;
pub const FOLLOW: u32 = 6;
pub const SIMPLE: u32 = 7;
pub const DOCK: u32 = 8;
pub const CIRCLE: u32 = 9;
pub const AUTO: u32 = 10;
pub const RTL: u32 = 11;
pub const SMART_RTL: u32 = 12;
pub const GUIDED: u32 = 15;

/// Every Rover mode number, in numeric order.
pub const ALL: &[u32] = &[
    MANUAL, ACRO, STEERING, HOLD, LOITER, FOLLOW, SIMPLE, DOCK, CIRCLE, AUTO, RTL, SMART_RTL,
    GUIDED,
];

/// The name ArduPilot and MAVProxy show for a Rover mode number.
pub fn name(mode: u32) -> Option<&'static str> {
    Some(match mode {
        MANUAL => "MANUAL",
        ACRO => "ACRO",
        STEERING => "STEERING",
        HOLD => "HOLD",
        LOITER => "LOITER",
        FOLLOW => "FOLLOW",
        SIMPLE => "SIMPLE",
        DOCK => "DOCK",
        CIRCLE => "CIRCLE",
        AUTO => "AUTO",
        RTL => "RTL",
        SMART_RTL => "SMART_RTL",
        GUIDED => "GUIDED",
        _ => return None,
    })
}

/// True for modes in which the pilot's sticks drive the boat directly.
pub fn has_manual_input(mode: u32) -> bool {
    matches!(mode, MANUAL | ACRO | STEERING | SIMPLE)
}

/// True for modes in which the autopilot chooses where to go (ArduPilot's
/// `Mode::is_autopilot_mode`): they set `MAV_MODE_FLAG_GUIDED_ENABLED`.
pub fn is_autopilot_mode(mode: u32) -> bool {
    matches!(
        mode,
        AUTO | GUIDED | RTL | SMART_RTL | LOITER | FOLLOW | CIRCLE | DOCK
    )
}

/// HEARTBEAT `base_mode` as ArduPilot Rover computes it
/// (`GCS_MAVLINK_Rover::base_mode`): custom mode always enabled, manual input
/// in the stick modes, guided in the autopilot modes, armed when armed.
/// Clients decode the mode from `custom_mode`; these bits only help generic
/// ground stations, but `SAFETY_ARMED` is what every client reads for "armed".
pub fn base_mode(mode: u32, armed: bool) -> MavModeFlag {
    let mut f = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if has_manual_input(mode) {
        f |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    }
    if is_autopilot_mode(mode) {
        f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    if armed {
        f |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_ardupilot_numbers() {
        assert_eq!(name(10), Some("AUTO"));
        assert_eq!(name(15), Some("GUIDED"));
        assert_eq!(name(6), Some("FOLLOW"));
        assert_eq!(name(2), None);
        assert!(ALL.iter().all(|&m| name(m).is_some()));
    }

    #[test]
    fn base_mode_bits() {
        let hold = base_mode(HOLD, false);
        assert_eq!(hold, MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
        let auto = base_mode(AUTO, true);
        assert!(auto.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(auto.contains(MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED));
        assert!(base_mode(MANUAL, false).contains(MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED));
    }
}
