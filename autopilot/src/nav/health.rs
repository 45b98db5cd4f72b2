//! How far the navigation estimate can be trusted: what the modes and
//! failsafes read, and what EKF_STATUS_REPORT / ESTIMATOR_STATUS will carry.

/// A snapshot of the navigator's health at its latest time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavHealth {
    /// Time of the snapshot (the latest measurement handed in), s.
    pub t: f64,
    /// The filter runs (it has had a GPS fix and an origin).
    pub initialised: bool,
    /// Attitude from the AHRS is sound: initialised and the accelerometer
    /// agrees with the estimated gravity direction.
    pub attitude_ok: bool,
    /// The heading is magnetically referenced and the filter accepts it.
    pub heading_ok: bool,
    /// Horizontal velocity fused recently (within the GPS timeout).
    pub velocity_ok: bool,
    /// Horizontal position fused within the configured timeout: modes that
    /// need a position (AUTO, GUIDED, RTL, LOITER) may run.
    pub position_usable: bool,
    /// GPS is being rejected right now (a glitch, or an offset awaiting reset).
    pub gps_glitching: bool,
    /// Seconds since a GPS position last changed the estimate (infinite before the first).
    pub since_pos_fusion: f64,
    /// Seconds since a GPS velocity last changed the estimate.
    pub since_vel_fusion: f64,
    /// Seconds since a heading last changed the estimate.
    pub since_hdg_fusion: f64,
    /// Test ratios of the last measurement of each group (1 = on the gate).
    pub pos_test_ratio: f64,
    pub vel_test_ratio: f64,
    pub hdg_test_ratio: f64,
    pub acc_test_ratio: f64,
    /// Horizontal position standard deviation, m (sqrt of P_xx + P_yy).
    pub pos_sd: f64,
    /// Horizontal velocity standard deviation, m/s.
    pub vel_sd: f64,
    /// Heading standard deviation, rad.
    pub hdg_sd: f64,
    /// Counters since start.
    pub gps_rejected: u64,
    pub pos_resets: u64,
    pub hdg_resets: u64,
    pub vel_resets: u64,
    /// Samples refused as malformed (non-finite, time going backwards, bad coordinates).
    pub bad_samples: u64,
    /// Filter updates refused for numerical reasons.
    pub numerical_faults: u64,
}

/// Bits of MAVLink's `EKF_STATUS_FLAGS`.
pub mod ekf_flags {
    pub const ATTITUDE: u16 = 1;
    pub const VELOCITY_HORIZ: u16 = 2;
    pub const VELOCITY_VERT: u16 = 4;
    pub const POS_HORIZ_REL: u16 = 8;
    pub const POS_HORIZ_ABS: u16 = 16;
    pub const POS_VERT_ABS: u16 = 32;
    pub const POS_VERT_AGL: u16 = 64;
    pub const CONST_POS_MODE: u16 = 128;
    pub const PRED_POS_HORIZ_REL: u16 = 256;
    pub const PRED_POS_HORIZ_ABS: u16 = 512;
    pub const UNINITIALIZED: u16 = 1024;
    pub const GPS_GLITCH: u16 = 32768;
}

impl NavHealth {
    /// The `flags` field of EKF_STATUS_REPORT. A boat has no vertical
    /// solution: the vertical bits are never set.
    pub fn ekf_status_flags(&self) -> u16 {
        use ekf_flags::*;
        if !self.initialised {
            return if self.attitude_ok {
                ATTITUDE | UNINITIALIZED
            } else {
                UNINITIALIZED
            };
        }
        let mut f = 0;
        if self.attitude_ok {
            f |= ATTITUDE;
        }
        if self.velocity_ok {
            f |= VELOCITY_HORIZ;
        }
        if self.position_usable {
            f |= POS_HORIZ_REL | POS_HORIZ_ABS | PRED_POS_HORIZ_REL | PRED_POS_HORIZ_ABS;
        }
        if self.gps_glitching {
            f |= GPS_GLITCH;
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_follow_the_health() {
        let mut h = NavHealth {
            attitude_ok: true,
            ..Default::default()
        };
        assert_eq!(
            h.ekf_status_flags(),
            ekf_flags::ATTITUDE | ekf_flags::UNINITIALIZED
        );
        h.initialised = true;
        h.velocity_ok = true;
        h.position_usable = true;
        let f = h.ekf_status_flags();
        assert_eq!(f & ekf_flags::UNINITIALIZED, 0);
        assert_ne!(f & ekf_flags::POS_HORIZ_ABS, 0);
        h.position_usable = false;
        h.gps_glitching = true;
        let f = h.ekf_status_flags();
        assert_eq!(f & ekf_flags::POS_HORIZ_ABS, 0);
        assert_ne!(f & ekf_flags::GPS_GLITCH, 0);
    }
}
