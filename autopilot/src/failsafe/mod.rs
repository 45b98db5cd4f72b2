//! Failsafes, with ArduPilot Rover's parameters, defaults and meanings.
//!
//! Sans-IO: every check takes the time `now` (s, the vehicle's clock) and
//! its inputs as arguments, and says what to do as [`FsAction`]s and texts
//! for the operator; the [`crate::autopilot::Autopilot`] carries them out.
//!
//! - [`event`]: Rover's shared failsafe event (`Rover::failsafe_trigger`):
//!   a condition that persists for FS_TIMEOUT takes FS_ACTION once, is told
//!   as "GCS Failsafe" (WARNING) and, when it ends, "GCS Failsafe Cleared"
//!   (INFO); the mode is not given back. It does not act in RTL or HOLD.
//! - [`gcs`]: the ground-station heartbeat watch (FS_GCS_ENABLE,
//!   FS_GCS_TIMEOUT, SYSID_MYGCS): only heartbeats from SYSID_MYGCS count,
//!   and only once one has been heard and while the boat is armed.
//! - [`battery`]: low and critical per bank and per cell (BATT_LOW_VOLT,
//!   BATT_CRT_VOLT, BATT_LOW_TIMER, BATT_FS_LOW_ACT, BATT_FS_CRT_ACT), as
//!   ArduPilot's battery monitor.
//! - [`ekf`]: the EKF failsafe (FS_EKF_ACTION, FS_EKF_THRESH) on the
//!   filter's innovation test ratios and whether its position is usable.
//! - [`fence`]: the geofence (FENCE_ENABLE, FENCE_TYPE, FENCE_ACTION,
//!   FENCE_RADIUS, FENCE_MARGIN) on the stored fence plan and a circle
//!   around home.

pub mod battery;
pub mod ekf;
pub mod event;
pub mod fence;
pub mod gcs;

use crate::autopilot::Severity;
use crate::modes::Mode;
use crate::params::{ParamDef, ParamStore};
use crate::sensors::BatterySample;
use mission::geo::LocalFrame;
use mission::item::MissionPlan;
use nalgebra::Vector2;

pub use battery::{BatteryLevel, BatterySettings, BatteryWatch};
pub use ekf::{EkfSettings, EkfWatch};
pub use fence::{Fence, FenceSettings, FenceWatch};

use crate::nav::NavHealth;

pub use event::FailsafeEvent;
pub use gcs::GcsWatch;

/// The failsafe parameters (Rover's names, ranges and defaults).
pub const PARAMS: &[ParamDef] = &[
    ParamDef::int(
        "FS_ACTION",
        0.0,
        5.0,
        2.0,
        "Failsafe action: 0 Nothing, 1 RTL, 2 Hold, 3 SmartRTL or RTL, 4 SmartRTL or Hold, 5 Terminate (disarm)",
    ),
    ParamDef::real(
        "FS_TIMEOUT",
        "s",
        1.0,
        100.0,
        1.5,
        "How long a failsafe condition must persist before FS_ACTION is taken",
    ),
    ParamDef::int(
        "FS_GCS_ENABLE",
        0.0,
        2.0,
        0.0,
        "GCS failsafe: 0 Disabled, 1 Enabled, 2 Enabled, continue with the mission in AUTO",
    ),
    ParamDef::real(
        "FS_GCS_TIMEOUT",
        "s",
        2.0,
        120.0,
        5.0,
        "No heartbeat from SYSID_MYGCS for this long is a GCS failsafe condition",
    ),
    ParamDef::int(
        "SYSID_MYGCS",
        1.0,
        255.0,
        255.0,
        "System id whose heartbeats the GCS failsafe counts (a coordinator's id makes it the GCS)",
    ),
];

/// FS_ACTION, as Rover numbers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FsAction {
    Nothing,
    Rtl,
    Hold,
    /// This boat has no SmartRTL: RTL, and HOLD if RTL is refused.
    SmartRtlOrRtl,
    /// This boat has no SmartRTL: HOLD.
    SmartRtlOrHold,
    /// Disarm.
    Terminate,
    /// LOITER, and HOLD if LOITER is refused (FENCE_ACTION 6 only).
    LoiterOrHold,
}

impl FsAction {
    /// The action numbered `n` (FS_ACTION, BATT_FS_LOW_ACT, ...).
    pub fn from_number(n: f32) -> Option<Self> {
        Some(match n as i32 {
            0 => Self::Nothing,
            1 => Self::Rtl,
            2 => Self::Hold,
            3 => Self::SmartRtlOrRtl,
            4 => Self::SmartRtlOrHold,
            5 => Self::Terminate,
            _ => return None,
        })
    }

    /// The modes to try, in order (empty: no mode change).
    pub fn modes(self) -> &'static [Mode] {
        match self {
            Self::Rtl | Self::SmartRtlOrRtl => &[Mode::Rtl, Mode::Hold],
            Self::Hold | Self::SmartRtlOrHold => &[Mode::Hold],
            Self::LoiterOrHold => &[Mode::Loiter, Mode::Hold],
            Self::Nothing | Self::Terminate => &[],
        }
    }
}

/// FS_GCS_ENABLE.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsEnable {
    Disabled,
    Enabled,
    /// Enabled, but a boat in AUTO sails on with its mission.
    ContinueInAuto,
}

/// The failsafe settings, read from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeSettings {
    pub action: FsAction,
    pub timeout_s: f64,
    pub gcs_enable: GcsEnable,
    pub gcs_timeout_s: f64,
    pub my_gcs: u8,
    pub battery: BatterySettings,
    pub ekf: EkfSettings,
    pub fence: FenceSettings,
}

impl FailsafeSettings {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            // The store has checked the range: every value is defined.
            action: FsAction::from_number(p.get("FS_ACTION")).unwrap_or(FsAction::Hold),
            timeout_s: f64::from(p.get("FS_TIMEOUT")),
            gcs_enable: match p.get("FS_GCS_ENABLE") as i32 {
                1 => GcsEnable::Enabled,
                2 => GcsEnable::ContinueInAuto,
                _ => GcsEnable::Disabled,
            },
            gcs_timeout_s: f64::from(p.get("FS_GCS_TIMEOUT")),
            my_gcs: p.get("SYSID_MYGCS") as u8,
            battery: BatterySettings::from_params(p),
            ekf: EkfSettings::from_params(p),
            fence: FenceSettings::from_params(p),
        }
    }
}

/// What the boat is doing, as the failsafes need to know it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoatState {
    pub armed: bool,
    pub mode: Mode,
    /// The latest battery monitor reading.
    pub battery: Option<BatterySample>,
    /// The navigator's health now.
    pub nav: NavHealth,
}

/// What the failsafes ask of the autopilot on one step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FailsafeOutput {
    /// Take these actions now, in order.
    pub actions: Vec<FsAction>,
    /// Lines for the operator.
    pub texts: Vec<(Severity, String)>,
    /// A fence breach began: send FENCE_STATUS now (ArduPilot's
    /// `record_breach`).
    pub fence_status_now: bool,
}

/// Every failsafe of one boat.
#[derive(Debug, Clone)]
pub struct Failsafes {
    pub settings: FailsafeSettings,
    gcs: GcsWatch,
    /// Rover's failsafe event (GCS loss is its one source here).
    event: FailsafeEvent,
    battery: BatteryWatch,
    ekf: EkfWatch,
    fence: FenceWatch,
    /// The stored fence plan (mission type 1).
    fence_plan: MissionPlan,
    /// The fence built from it, and what it was built for (home, settings).
    fence_cache: Option<(Option<Vector2<f64>>, FenceSettings, Fence)>,
}

impl Failsafes {
    pub fn new(settings: FailsafeSettings) -> Self {
        Self {
            settings,
            gcs: GcsWatch::default(),
            event: FailsafeEvent::default(),
            battery: BatteryWatch::default(),
            ekf: EkfWatch::default(),
            fence: FenceWatch::default(),
            fence_plan: MissionPlan::default(),
            fence_cache: None,
        }
    }

    /// A HEARTBEAT from system `sysid` was heard at `now`.
    pub fn heard_heartbeat(&mut self, now: f64, sysid: u8) {
        self.gcs.heard(now, sysid, &self.settings);
    }

    /// The time of the last heartbeat from SYSID_MYGCS, if one was heard.
    pub fn gcs_last_seen(&self) -> Option<f64> {
        self.gcs.last_seen()
    }

    /// Runs every check at `now` (call it at every control step).
    pub fn update(&mut self, now: f64, boat: BoatState) -> FailsafeOutput {
        let mut out = FailsafeOutput::default();
        let s = self.settings;
        let gcs_lost = self.gcs.lost(now, boat.armed, &s);
        if let Some(t) = self
            .event
            .update(now, event::Source::Gcs, gcs_lost, boat.mode, &s)
        {
            match t {
                event::Transition::Triggered { name } => {
                    out.texts
                        .push((Severity::Warning, format!("{name} Failsafe")));
                    let continue_auto =
                        boat.mode == Mode::Auto && s.gcs_enable == GcsEnable::ContinueInAuto;
                    if continue_auto {
                        out.texts.push((
                            Severity::Warning,
                            "Failsafe - Continuing Auto Mode".to_string(),
                        ));
                    } else {
                        out.actions.push(s.action);
                    }
                }
                event::Transition::Cleared { name } => {
                    out.texts
                        .push((Severity::Info, format!("{name} Failsafe Cleared")));
                }
            }
        }
        let events = self
            .battery
            .update(now, boat.battery.as_ref(), boat.armed, &s.battery);
        for e in events {
            let severity = match e.level {
                BatteryLevel::Critical => Severity::Critical,
                _ => Severity::Warning,
            };
            out.texts.push((severity, e.text()));
            out.actions.push(e.action);
        }
        let needs_position = boat.mode.needs_position();
        match self
            .ekf
            .update(now, &boat.nav, boat.armed, needs_position, &s.ekf)
        {
            Some(ekf::EkfTransition::Triggered { warn, hold }) => {
                if warn {
                    out.texts.push((Severity::Critical, "EKF variance".into()));
                }
                out.texts.push((Severity::Critical, "EKF failsafe!".into()));
                if hold {
                    out.actions.push(FsAction::Hold);
                }
            }
            Some(ekf::EkfTransition::Cleared) => {
                out.texts
                    .push((Severity::Critical, "EKF failsafe cleared".into()));
            }
            None => {}
        }
        out
    }

    /// The stored fence plan changed (accepted, cleared or restored).
    pub fn set_fence_plan(&mut self, plan: MissionPlan) {
        self.fence_plan = plan;
        self.fence_cache = None;
    }

    /// The fence the last [`Self::check_fence`] checked (FENCE_ENABLE 1
    /// and a frame), in the navigator's frame.
    pub fn checked_fence(&self) -> Option<&Fence> {
        if !self.settings.fence.enabled {
            return None;
        }
        self.fence_cache.as_ref().map(|(_, _, f)| f)
    }

    pub fn fence_plan(&self) -> &MissionPlan {
        &self.fence_plan
    }

    /// The fence as it stands in `frame` with home at `home` (local), when
    /// FENCE_ENABLE is 1.
    pub fn build_fence(&self, frame: &LocalFrame, home: Option<Vector2<f64>>) -> Option<Fence> {
        let s = &self.settings.fence;
        s.enabled
            .then(|| Fence::build(&self.fence_plan, frame, home, s))
    }

    /// The fence check at `now` (every control step): `pos` is the boat's
    /// position and `home` home's, in `frame` (the navigator's). A new
    /// breach is "Fence Breached" and FENCE_ACTION when armed (HOLD when
    /// more than 100 m out), and FENCE_STATUS at once in any case.
    pub fn check_fence(
        &mut self,
        now: f64,
        frame: Option<&LocalFrame>,
        home: Option<Vector2<f64>>,
        pos: Option<Vector2<f64>>,
        armed: bool,
    ) -> FailsafeOutput {
        let mut out = FailsafeOutput::default();
        let s = self.settings.fence;
        let fence = match (s.enabled, frame) {
            (true, Some(frame)) => {
                let fresh = self
                    .fence_cache
                    .as_ref()
                    .is_some_and(|(h, cs, _)| *h == home && *cs == s);
                if !fresh {
                    let f = Fence::build(&self.fence_plan, frame, home, &s);
                    self.fence_cache = Some((home, s, f));
                }
                self.fence_cache.as_ref().map(|(_, _, f)| f)
            }
            _ => None,
        };
        let had = self.fence.breaches();
        if let Some(b) = self.fence.update(now, fence, pos, armed) {
            out.fence_status_now = had == 0;
            if b.armed {
                out.texts.push((Severity::Notice, "Fence Breached".into()));
                if s.action != FsAction::Nothing {
                    out.actions
                        .push(if b.distance_m <= fence::GIVE_UP_DISTANCE_M {
                            s.action
                        } else {
                            FsAction::Hold
                        });
                }
            }
        }
        out
    }

    /// The fence's breach state.
    pub fn fence_watch(&self) -> &FenceWatch {
        &self.fence
    }

    /// FENCE_TYPE bits whose zones exist (ArduPilot's `present()`): the
    /// home circle when configured, the plan's zones when configured and
    /// stored.
    pub fn fence_present(&self) -> u8 {
        let types = self.settings.fence.types;
        let zones = self.fence_plan.items.iter().any(|it| {
            (mission::item::cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
                ..=mission::item::cmd::NAV_FENCE_CIRCLE_EXCLUSION)
                .contains(&it.command)
        });
        (types & fence::TYPE_CIRCLE)
            | if zones {
                types & fence::TYPE_POLYGON
            } else {
                0
            }
    }

    /// Each battery bank's failsafe level.
    pub fn battery_levels(&self) -> [BatteryLevel; 2] {
        self.battery.levels()
    }

    /// A failsafe condition holds now (HEARTBEAT system_status CRITICAL).
    pub fn active(&self) -> bool {
        self.event.active()
            || self.ekf.failsafe()
            || self.battery_levels().iter().any(|&l| l != BatteryLevel::Ok)
    }

    /// The EKF failsafe holds.
    pub fn ekf_failsafe(&self) -> bool {
        self.ekf.failsafe()
    }

    /// The GCS failsafe has taken (or declined) its action and its
    /// condition still holds.
    pub fn gcs_triggered(&self) -> bool {
        self.event.triggered(event::Source::Gcs)
    }
}

#[cfg(test)]
mod tests;
