//! The GCS failsafe's watch on the ground station's heartbeat, as Rover's
//! `gcs_failsafe_check`: only heartbeats from system SYSID_MYGCS count (any
//! component and any MAV_TYPE, so a coordinator counts when SYSID_MYGCS is
//! its id); a boat that never heard one never fails safe for missing it;
//! the condition is no heartbeat for FS_GCS_TIMEOUT while armed.

use super::{FailsafeSettings, GcsEnable};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GcsWatch {
    last_seen: Option<f64>,
}

impl GcsWatch {
    /// A HEARTBEAT from `sysid` at `now`.
    pub fn heard(&mut self, now: f64, sysid: u8, s: &FailsafeSettings) {
        if sysid == s.my_gcs {
            self.last_seen = Some(self.last_seen.map_or(now, |t| t.max(now)));
        }
    }

    pub fn last_seen(&self) -> Option<f64> {
        self.last_seen
    }

    /// The GCS failsafe condition at `now`.
    pub fn lost(&self, now: f64, armed: bool, s: &FailsafeSettings) -> bool {
        s.gcs_enable != GcsEnable::Disabled
            && armed
            && self.last_seen.is_some_and(|t| now - t >= s.gcs_timeout_s)
    }
}
