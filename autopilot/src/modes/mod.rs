//! Flight modes, numbered as ArduPilot Rover numbers them (what QGC, MAVProxy
//! and pymavlink show and send), one file each. A mode turns the boat's state
//! into a [`Demand`]: stop, a direct command, or a guidance target.
//!
//! Every mode has the one shape of ArduPilot's `Mode` base class: a
//! [`ModeDef`] in [`MODES`] (number, name, whether it needs a position, and
//! how to enter it, which may refuse), and a value implementing
//! [`ModeBehaviour`] that says on each step what it demands, given a
//! [`ModeContext`] holding everything a mode may read or drive. The
//! [`crate::autopilot::Autopilot`] facade knows no mode by name: a new mode
//! is a new file, a variant of [`Mode`] and a line in [`MODES`].
//!
//! A mode that needs a position estimate refuses entry without one
//! ([`Mode::needs_position`]); the reason is worded for the GCS.

pub mod auto;
pub mod follow;
pub mod guided;
pub mod hold;
pub mod loiter;
pub mod manual;
pub mod rtl;

use mission::geo::{Geo, LocalFrame};
use nalgebra::Vector2;

use crate::autopilot::Severity;
use crate::exec::MissionExecutor;
use crate::formation::Formation;
use crate::guidance::{NavState, Target};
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

/// Every parameter group of the modes.
pub const PARAM_GROUPS: [&[ParamDef]; 2] = [PARAMS, follow::PARAMS];

/// A mode, with its Rover number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Manual = 0,
    Hold = 4,
    Loiter = 5,
    Follow = 6,
    Auto = 10,
    Rtl = 11,
    Guided = 15,
}

/// How a mode is entered: what it needs and how it starts.
pub type EnterFn = fn(&mut EntryContext<'_>) -> Result<Box<dyn ModeBehaviour>, Refusal>;

/// One mode's declaration.
#[derive(Clone, Copy)]
pub struct ModeDef {
    pub mode: Mode,
    /// The name ArduPilot uses.
    pub name: &'static str,
    /// Steers to positions: refused, and left for HOLD, without a usable
    /// position estimate.
    pub needs_position: bool,
    pub enter: EnterFn,
}

impl std::fmt::Debug for ModeDef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModeDef")
            .field("mode", &self.mode)
            .field("name", &self.name)
            .field("needs_position", &self.needs_position)
            .finish()
    }
}

/// Every mode this boat has, in Rover number order.
pub const MODES: &[ModeDef] = &[
    manual::DEF,
    hold::DEF,
    loiter::DEF,
    follow::DEF,
    auto::DEF,
    rtl::DEF,
    guided::DEF,
];

impl Mode {
    pub const ALL: [Mode; 7] = [
        Mode::Manual,
        Mode::Hold,
        Mode::Loiter,
        Mode::Follow,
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

    /// The mode's declaration.
    pub fn def(self) -> &'static ModeDef {
        MODES
            .iter()
            .find(|d| d.mode == self)
            .expect("every mode is declared in MODES")
    }

    /// The name ArduPilot uses.
    pub fn name(self) -> &'static str {
        self.def().name
    }

    /// Modes that steer to positions need a usable position estimate.
    pub fn needs_position(self) -> bool {
        self.def().needs_position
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
    /// FOLLOW's FOLL_* settings.
    pub follow: follow::FollowSettings,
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
            follow: follow::FollowSettings::from_params(p),
        }
    }
}

/// Everything a mode may read or drive on one step.
pub struct ModeContext<'a> {
    pub now: f64,
    /// The navigation state, `None` without a usable position.
    pub nav: Option<NavState>,
    pub settings: &'a ModeSettings,
    /// The local frame, once the navigator has an origin.
    pub frame: Option<&'a LocalFrame>,
    pub home: Option<Geo>,
    /// DO_CHANGE_SPEED's speed for GUIDED, m/s.
    pub guided_speed: Option<f64>,
    /// MANUAL's stick input.
    pub manual: &'a manual::Manual,
    pub executor: &'a mut MissionExecutor,
    pub formation: &'a mut Formation,
    texts: &'a mut Vec<(Severity, String)>,
}

impl<'a> ModeContext<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        now: f64,
        nav: Option<NavState>,
        settings: &'a ModeSettings,
        frame: Option<&'a LocalFrame>,
        home: Option<Geo>,
        guided_speed: Option<f64>,
        manual: &'a manual::Manual,
        executor: &'a mut MissionExecutor,
        formation: &'a mut Formation,
        texts: &'a mut Vec<(Severity, String)>,
    ) -> Self {
        Self {
            now,
            nav,
            settings,
            frame,
            home,
            guided_speed,
            manual,
            executor,
            formation,
            texts,
        }
    }

    /// The boat's position, when usable.
    pub fn pos(&self) -> Option<Vector2<f64>> {
        self.nav.map(|n| n.pos)
    }

    /// A line for the operator.
    pub fn text(&mut self, severity: Severity, text: impl Into<String>) {
        self.texts.push((severity, text.into()));
    }
}

/// What entering a mode may read or prepare.
pub struct EntryContext<'a> {
    pub now: f64,
    /// The boat's position, `None` without a usable estimate.
    pub pos: Option<Vector2<f64>>,
    pub settings: &'a ModeSettings,
    /// Home in the local frame, once set.
    pub home: Option<Vector2<f64>>,
    pub executor: &'a mut MissionExecutor,
    pub manual: &'a mut manual::Manual,
    pub formation: &'a mut Formation,
}

/// What one mode does while it is active. The facade calls [`demand`]
/// once per control step, and [`goto`] for a GUIDED target.
///
/// [`demand`]: ModeBehaviour::demand
/// [`goto`]: ModeBehaviour::goto
pub trait ModeBehaviour: std::fmt::Debug + Send {
    fn mode(&self) -> Mode;

    /// The demand on this step.
    fn demand(&mut self, cx: &mut ModeContext<'_>) -> Demand;

    /// A new point to go to from `from`; false when this mode takes none.
    fn goto(&mut self, _from: Vector2<f64>, _to: Vector2<f64>) -> bool {
        false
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
        assert_eq!(Mode::Follow.number(), 6);
        assert_eq!(Mode::Auto.number(), 10);
        assert_eq!(Mode::Rtl.number(), 11);
        assert_eq!(Mode::Guided.number(), 15);
        for m in Mode::ALL {
            assert_eq!(Mode::from_number(m.number()), Some(m));
        }
        assert_eq!(Mode::from_number(7), None, "SIMPLE is not built");
    }

    #[test]
    fn every_mode_is_declared_once_under_the_name_the_vehicle_uses() {
        assert_eq!(MODES.len(), Mode::ALL.len());
        for m in Mode::ALL {
            assert_eq!(MODES.iter().filter(|d| d.mode == m).count(), 1, "{m:?}");
            assert_eq!(
                Some(m.name()),
                crate::vehicle::modes::name(m.number()),
                "{m:?}"
            );
        }
    }

    #[test]
    fn position_needs() {
        assert!(!Mode::Manual.needs_position());
        assert!(!Mode::Hold.needs_position());
        assert!(Mode::Auto.needs_position());
        assert!(Mode::Guided.needs_position());
        assert!(Mode::Follow.needs_position());
    }
}
