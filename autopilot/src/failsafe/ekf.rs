//! The EKF failsafe, as Rover's `ekf_check`: while armed, once the filter
//! has an origin, the estimate is over the threshold when two of the
//! heading, velocity and position innovation test ratios (the figures
//! EKF_STATUS_REPORT carries, 1 = on the rejection gate) are at or above
//! FS_EKF_THRESH, or when the position is not usable (a GPS lost or
//! rejected for longer than the filter's timeout). One second over it
//! ("EKF variance", "EKF failsafe!", both CRITICAL) takes FS_EKF_ACTION;
//! the failsafe clears when the estimate has been back under it for as
//! long as it was over ("EKF failsafe cleared").

use crate::nav::NavHealth;
use crate::params::{ParamDef, ParamStore};

pub const PARAMS: &[ParamDef] = &[
    ParamDef::int(
        "FS_EKF_ACTION",
        0.0,
        2.0,
        1.0,
        "EKF failsafe: 0 Disabled, 1 Hold (in modes that need a position), 2 Report only",
    ),
    ParamDef::real(
        "FS_EKF_THRESH",
        "",
        0.0,
        10.0,
        0.8,
        "EKF failsafe threshold on the innovation test ratios (0.6 strict, 0.8 default, 1.0 relaxed); 0: off",
    ),
];

/// How long the estimate must be over the threshold, s (Rover: ten checks at 10 Hz).
pub const BAD_FOR_S: f64 = 1.0;
/// "EKF variance" is told at most this often, s.
const WARN_EVERY_S: f64 = 30.0;

/// FS_EKF_ACTION.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EkfAction {
    Disabled,
    Hold,
    ReportOnly,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfSettings {
    pub action: EkfAction,
    pub thresh: f64,
}

impl EkfSettings {
    pub fn from_params(p: &ParamStore) -> Self {
        Self {
            action: match p.get("FS_EKF_ACTION") as i32 {
                0 => EkfAction::Disabled,
                2 => EkfAction::ReportOnly,
                _ => EkfAction::Hold,
            },
            thresh: f64::from(p.get("FS_EKF_THRESH")),
        }
    }
}

/// True when the estimate is over `thresh` (two ratios, or no position).
pub fn over_threshold(h: &NavHealth, thresh: f64) -> bool {
    if thresh <= 0.0 {
        return false;
    }
    let over = [h.hdg_test_ratio, h.vel_test_ratio, h.pos_test_ratio]
        .iter()
        .filter(|&&r| r >= thresh)
        .count();
    over >= 2 || !h.position_usable
}

/// A change of the EKF failsafe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EkfTransition {
    /// Tell "EKF variance" (when not told within 30 s) and "EKF failsafe!",
    /// and hold when `hold`.
    Triggered {
        warn: bool,
        hold: bool,
    },
    Cleared,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EkfWatch {
    /// Seconds over the threshold, counted down when under it (0..1).
    bad_s: f64,
    failsafe: bool,
    last_step: Option<f64>,
    last_warn: Option<f64>,
}

impl EkfWatch {
    /// The check at `now`; `needs_position`: the mode steers to positions.
    pub fn update(
        &mut self,
        now: f64,
        h: &NavHealth,
        armed: bool,
        needs_position: bool,
        s: &EkfSettings,
    ) -> Option<EkfTransition> {
        let dt = self.last_step.map_or(0.0, |t| (now - t).clamp(0.0, 0.5));
        self.last_step = Some(now);
        if !h.initialised {
            return None;
        }
        if !armed || s.thresh <= 0.0 || s.action == EkfAction::Disabled {
            self.bad_s = 0.0;
            return self.clear();
        }
        if over_threshold(h, s.thresh) {
            if !self.failsafe {
                self.bad_s = (self.bad_s + dt).min(BAD_FOR_S);
                if self.bad_s >= BAD_FOR_S - 1e-9 {
                    self.failsafe = true;
                    let warn = self.last_warn.is_none_or(|t| now - t > WARN_EVERY_S);
                    if warn {
                        self.last_warn = Some(now);
                    }
                    return Some(EkfTransition::Triggered {
                        warn,
                        hold: needs_position && s.action == EkfAction::Hold,
                    });
                }
            }
        } else if self.bad_s > 0.0 {
            self.bad_s = (self.bad_s - dt).max(0.0);
            if self.bad_s <= 0.0 {
                return self.clear();
            }
        }
        None
    }

    fn clear(&mut self) -> Option<EkfTransition> {
        std::mem::replace(&mut self.failsafe, false).then_some(EkfTransition::Cleared)
    }

    pub fn failsafe(&self) -> bool {
        self.failsafe
    }
}
