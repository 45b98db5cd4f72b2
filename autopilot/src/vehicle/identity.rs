//! Who this vehicle says it is: HEARTBEAT, AUTOPILOT_VERSION, PROTOCOL_VERSION
//! and the banner.
//!
//! The profile is ArduPilot Rover (MAV_AUTOPILOT_ARDUPILOTMEGA): with it QGC
//! offers mode selection, Start Mission, Pause and RTL, and pymavlink,
//! MAVProxy and MAVSDK decode modes the same way. The software itself is
//! identified honestly (own vendor and product ids, own version, banner).

use fleet_link::dialect::{
    MavAutopilot, MavMessage, MavModeFlag, MavProtocolCapability, MavState, MavType,
    AUTOPILOT_VERSION_DATA, HEARTBEAT_DATA, PROTOCOL_VERSION_DATA,
};

use super::backend::VehicleSnapshot;
use super::modes;

/// Software name, as the banner and AUTOPILOT_VERSION tell it.
pub const SOFTWARE_NAME: &str = "survey-boat autopilot";
/// Our vendor id in AUTOPILOT_VERSION: not a USB-registered vendor, only a
/// value that is not ArduPilot's or PX4's, so no client mistakes us for them.
pub const VENDOR_ID: u16 = 0x5342;
/// Product id: a surface vessel running this autopilot.
pub const PRODUCT_ID: u16 = 0x0001;

/// The capability bits every client checks (MAVSDK fails every mission
/// transfer without MISSION_INT; parameters travel C-cast encoded).
pub fn capabilities() -> MavProtocolCapability {
    MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
}

/// A vehicle's MAVLink identity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identity {
    /// System id, 1..=254.
    pub system_id: u8,
    /// Component id (1 = MAV_COMP_ID_AUTOPILOT1).
    pub component_id: u8,
    pub mav_type: MavType,
    pub autopilot: MavAutopilot,
    /// Stable unique id of this vehicle (AUTOPILOT_VERSION `uid`).
    pub uid: u64,
}

impl Identity {
    /// A survey boat on the ArduPilot Rover profile.
    pub fn survey_boat(system_id: u8) -> Self {
        Self {
            system_id,
            component_id: 1,
            mav_type: MavType::MAV_TYPE_SURFACE_BOAT,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            uid: 0x5342_0000_0000_0000 | u64::from(system_id),
        }
    }

    /// HEARTBEAT, built field by field (the generated `Default` has
    /// `SAFETY_ARMED` set, which would announce a disarmed boat as armed).
    pub fn heartbeat(&self, s: &VehicleSnapshot) -> MavMessage {
        let system_status = if s.failsafe {
            MavState::MAV_STATE_CRITICAL
        } else if s.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        let base_mode: MavModeFlag = modes::base_mode(s.custom_mode, s.armed);
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: s.custom_mode,
            mavtype: self.mav_type,
            autopilot: self.autopilot,
            base_mode,
            system_status,
            mavlink_version: 3,
        })
    }

    pub fn autopilot_version(&self) -> MavMessage {
        let mut custom = [0u8; 8];
        let v = env!("CARGO_PKG_VERSION").as_bytes();
        let n = v.len().min(8);
        custom[..n].copy_from_slice(&v[..n]);
        let mut uid2 = [0u8; 18];
        uid2[..8].copy_from_slice(&self.uid.to_le_bytes());
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: capabilities(),
            uid: self.uid,
            flight_sw_version: flight_sw_version(),
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: VENDOR_ID,
            product_id: PRODUCT_ID,
            flight_custom_version: custom,
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2,
        })
    }

    /// The banner sent at start and after a client connects.
    pub fn banner(&self) -> String {
        format!(
            "{} v{} sys {}",
            SOFTWARE_NAME,
            env!("CARGO_PKG_VERSION"),
            self.system_id
        )
    }
}

/// `flight_sw_version` encoded as ArduPilot does: major, minor, patch, and a
/// release type in the low byte (0 = development build).
pub fn flight_sw_version() -> u32 {
    let parse = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xff;
    let major = parse(env!("CARGO_PKG_VERSION_MAJOR"));
    let minor = parse(env!("CARGO_PKG_VERSION_MINOR"));
    let patch = parse(env!("CARGO_PKG_VERSION_PATCH"));
    (major << 24) | (minor << 16) | (patch << 8)
}

/// PROTOCOL_VERSION: MAVLink 2 only (QGC drops MAVLink 1 frames anyway).
pub fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: 200,
        min_version: 200,
        max_version: 200,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeat_of_a_disarmed_boat_is_not_armed() {
        let id = Identity::survey_boat(3);
        let MavMessage::HEARTBEAT(h) = id.heartbeat(&VehicleSnapshot::empty(modes::HOLD)) else {
            unreachable!()
        };
        assert_eq!(h.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(h.custom_mode, 4);
        assert!(!h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
    }

    #[test]
    fn system_status_follows_arming_and_failsafe() {
        let id = Identity::survey_boat(1);
        let mut s = VehicleSnapshot::empty(modes::AUTO);
        s.armed = true;
        let MavMessage::HEARTBEAT(h) = id.heartbeat(&s) else {
            unreachable!()
        };
        assert_eq!(h.system_status, MavState::MAV_STATE_ACTIVE);
        assert!(h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        s.failsafe = true;
        let MavMessage::HEARTBEAT(h) = id.heartbeat(&s) else {
            unreachable!()
        };
        assert_eq!(h.system_status, MavState::MAV_STATE_CRITICAL);
    }

    #[test]
    fn autopilot_version_has_the_capabilities_clients_need() {
        let MavMessage::AUTOPILOT_VERSION(v) = Identity::survey_boat(1).autopilot_version() else {
            unreachable!()
        };
        assert!(v
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
        assert!(v
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST));
        assert!(!v
            .capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
        assert_eq!(v.vendor_id, VENDOR_ID);
        assert_eq!(v.flight_sw_version >> 16, 0x0001); // 0.1.x
    }
}
