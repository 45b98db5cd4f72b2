//! Flight modes, numbered as ArduPilot Rover numbers them (what QGC, MAVProxy
//! and pymavlink show and send), one file each. A mode turns the boat's state
//! into a [`Demand`]: stop, a direct command, or a guidance target.
//!
//! A mode that needs a position estimate refuses entry without one
//! ([`Mode::needs_position`]); the reason is worded for the GCS.

pub mod auto;
pub mod guided;
pub mod hold;
pub mod loiter;
pub mod manual;
pub mod rtl;

use crate::guidance::Target;
use crate::params::{ParamDef, ParamStore};

/// Parameters of the modes.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "LOIT_RADIUS",
        "m",
        0.5,
        100.0,
        3.0,
        "Station keeping: drift freely inside this radius",
    ),
    ParamDef::real(
        "LOIT_SPEED",
        "m/s",
        0.1,
        2.0,
        0.6,
        "Speed at which LOITER sails back to its point",
    ),
    ParamDef::real(
        "RTL_SPEED",
        "m/s",
        0.0,
        2.0,
        0.0,
        "Return speed, 0 = WP_SPEED",
    ),
    ParamDef::int(
        "MIS_DONE_BEHAVE",
        0.0,
        1.0,
        1.0,
        "After the last mission item: 0 HOLD (drift), 1 LOITER at the last point",
    ),
];

/// A mode, with its Rover number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Manual = 0,
    Hold = 4,
    Loiter = 5,
    Auto = 10,
    Rtl = 11,
    Guided = 15,
}

impl Mode {
    pub const ALL: [Mode; 6] = [
        Mode::Manual,
        Mode::Hold,
        Mode::Loiter,
        Mode::Auto,
        Mode::Rtl,
        Mode::Guided,
    ];

    /// The Rover mode number (HEARTBEAT `custom_mode`).
    pub fn number(self) -> u32 {
        self as u32
    }

    pub fn from_number(n: u32) -> Option<Mode> {
        Self::ALL.into_iter().find(|m| m.number() == n)
    }

    /// The name ArduPilot uses.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "MANUAL",
            Mode::Hold => "HOLD",
            Mode::Loiter => "LOITER",
            Mode::Auto => "AUTO",
            Mode::Rtl => "RTL",
            Mode::Guided => "GUIDED",
        }
    }

    /// Modes that steer to positions need a usable position estimate.
    pub fn needs_position(self) -> bool {
        matches!(self, Mode::Loiter | Mode::Auto | Mode::Rtl | Mode::Guided)
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A refused request, with a reason for the operator (sent as STATUSTEXT).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct Refusal {
    pub reason: String,
}

impl Refusal {
    pub fn new(reason: impl Into<String>) -> Self {
        Self {
            reason: reason.into(),
        }
    }
}

/// What a mode asks for on this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Demand {
    /// Both propellers stopped.
    Stop,
    /// Direct command: `throttle` and `steering` in -1..1 (fractions of the
    /// surge force and yaw moment the propellers can give).
    Direct { throttle: f64, steering: f64 },
    /// Follow a guidance target.
    Track(Target),
}

/// The mode settings, read from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSettings {
    pub wp_speed: f64,
    pub wp_radius_m: f64,
    pub loiter_radius_m: f64,
    pub loiter_speed: f64,
    pub rtl_speed: f64,
    /// After the mission: loiter (true) or drift with the propellers stopped.
    pub done_loiter: bool,
}

impl ModeSettings {
    pub fn from_params(p: &ParamStore) -> Self {
        let wp_speed = p.get("WP_SPEED") as f64;
        let rtl = p.get("RTL_SPEED") as f64;
        Self {
            wp_speed,
            wp_radius_m: p.get("WP_RADIUS") as f64,
            loiter_radius_m: p.get("LOIT_RADIUS") as f64,
            loiter_speed: p.get("LOIT_SPEED") as f64,
            rtl_speed: if rtl > 0.0 { rtl } else { wp_speed },
            done_loiter: p.get("MIS_DONE_BEHAVE") >= 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rover_numbers_round_trip() {
        assert_eq!(Mode::Manual.number(), 0);
        assert_eq!(Mode::Hold.number(), 4);
        assert_eq!(Mode::Loiter.number(), 5);
        assert_eq!(Mode::Auto.number(), 10);
        assert_eq!(Mode::Rtl.number(), 11);
        assert_eq!(Mode::Guided.number(), 15);
        for m in Mode::ALL {
            assert_eq!(Mode::from_number(m.number()), Some(m));
        }
        assert_eq!(Mode::from_number(6), None, "FOLLOW is not built yet");
    }

    #[test]
    fn position_needs() {
        assert!(!Mode::Manual.needs_position());
        assert!(!Mode::Hold.needs_position());
        assert!(Mode::Auto.needs_position());
        assert!(Mode::Guided.needs_position());
    }
}
