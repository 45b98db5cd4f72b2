//! Heading autopilot: a second-order reference model that turns a step in
//! the commanded heading into a smooth heading, yaw rate and yaw
//! acceleration within the rate and acceleration limits, followed by a PID on
//! the tracking error with model feed-forward
//!
//! ```text
//! N = I_z r_dot_ref + N_r r_ref + Kp e_psi + Kd (r_ref - r) + Ki int(e_psi)
//! ```
//!
//! Angles are compared with [`angle::diff`], so crossing north is harmless.
//! The integrator stops growing while the allocation reports the yaw moment
//! cut in the same direction (anti-windup).

use super::angle;
use super::plant::Plant;

/// Gains and limits (from the parameters `HDG_*`, `ATC_STR_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingGains {
    /// N m per rad of heading error.
    pub kp: f64,
    /// N m per rad s of integrated heading error.
    pub ki: f64,
    /// N m per rad/s of yaw-rate error.
    pub kd: f64,
    /// Largest moment the integrator may hold, N m.
    pub i_max: f64,
    /// Reference model natural frequency, rad/s.
    pub ref_wn: f64,
    /// Reference model damping ratio.
    pub ref_zeta: f64,
    /// Yaw-rate limit of the reference, rad/s.
    pub rate_max: f64,
    /// Yaw-acceleration limit of the reference, rad/s^2.
    pub accel_max: f64,
}

impl Default for HeadingGains {
    fn default() -> Self {
        Self {
            kp: 0.3,
            ki: 0.03,
            kd: 0.7,
            i_max: 0.05,
            ref_wn: 0.5,
            ref_zeta: 1.0,
            rate_max: 15f64.to_radians(),
            accel_max: 6f64.to_radians(),
        }
    }
}

/// The reference model's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingRef {
    /// rad, wrapped to (-pi, pi].
    pub psi: f64,
    /// rad/s.
    pub r: f64,
    /// rad/s^2.
    pub r_dot: f64,
}

#[derive(Debug, Clone)]
pub struct HeadingCtl {
    pub gains: HeadingGains,
    plant: Plant,
    reference: HeadingRef,
    integral: f64,
}

impl HeadingCtl {
    pub fn new(gains: HeadingGains, plant: Plant) -> Self {
        Self {
            gains,
            plant,
            reference: HeadingRef::default(),
            integral: 0.0,
        }
    }

    /// Starts the reference at the boat's own heading and rate, integrator
    /// empty: no kick when a mode takes over.
    pub fn reset(&mut self, psi: f64, r: f64) {
        let g = &self.gains;
        self.reference = HeadingRef {
            psi: angle::wrap_pi(psi),
            r: r.clamp(-g.rate_max, g.rate_max),
            r_dot: 0.0,
        };
        self.integral = 0.0;
    }

    pub fn reference(&self) -> HeadingRef {
        self.reference
    }

    /// The integrator's share of the moment, N m.
    pub fn integral_nm(&self) -> f64 {
        self.gains.ki * self.integral
    }

    /// One step of `dt` s towards heading `psi_cmd` (rad) from the measured
    /// heading `psi` (rad) and yaw rate `r` (rad/s). `yaw_sat` is the sign
    /// of the yaw moment the allocation cut on the previous step. Returns the
    /// desired yaw moment N, N m.
    pub fn step(&mut self, dt: f64, psi_cmd: f64, psi: f64, r: f64, yaw_sat: i8) -> f64 {
        let g = self.gains;
        let rf = &mut self.reference;
        if dt > 0.0 {
            let e_ref = angle::diff(psi_cmd, rf.psi);
            let acc = g.ref_wn * g.ref_wn * e_ref - 2.0 * g.ref_zeta * g.ref_wn * rf.r;
            let acc = acc.clamp(-g.accel_max, g.accel_max);
            let r_new = (rf.r + acc * dt).clamp(-g.rate_max, g.rate_max);
            rf.r_dot = (r_new - rf.r) / dt;
            rf.r = r_new;
            rf.psi = angle::wrap_pi(rf.psi + rf.r * dt);
        }
        let e_psi = angle::diff(rf.psi, psi);
        let e_r = rf.r - r;

        let blocked = (yaw_sat > 0 && e_psi > 0.0) || (yaw_sat < 0 && e_psi < 0.0);
        if !blocked && dt > 0.0 && g.ki > 0.0 {
            let lim = g.i_max / g.ki;
            self.integral = (self.integral + e_psi * dt).clamp(-lim, lim);
        }
        let p = &self.plant;
        p.yaw_inertia * rf.r_dot
            + p.yaw_damping * rf.r
            + g.kp * e_psi
            + g.kd * e_r
            + g.ki * self.integral
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctl() -> HeadingCtl {
        HeadingCtl::new(HeadingGains::default(), Plant::aauship())
    }

    #[test]
    fn on_heading_at_rest_gives_no_moment() {
        let mut c = ctl();
        c.reset(1.0, 0.0);
        let n = c.step(0.05, 1.0, 1.0, 0.0, 0);
        assert!(n.abs() < 1e-12);
    }

    #[test]
    fn turns_the_short_way_across_north() {
        let mut c = ctl();
        c.reset(350f64.to_radians(), 0.0);
        // Commanded 10 deg: a 20 deg turn to starboard, positive N.
        let n = c.step(0.05, 10f64.to_radians(), 350f64.to_radians(), 0.0, 0);
        assert!(n > 0.0, "{n}");
    }

    #[test]
    fn reference_respects_the_rate_limit_and_settles() {
        let mut c = ctl();
        c.reset(0.0, 0.0);
        let target = 170f64.to_radians();
        let mut max_r: f64 = 0.0;
        for _ in 0..(60.0 / 0.05) as usize {
            // Heading follows its reference exactly: only the reference runs.
            let rf = c.reference();
            c.step(0.05, target, rf.psi, rf.r, 0);
            max_r = max_r.max(c.reference().r.abs());
        }
        assert!(max_r <= c.gains.rate_max + 1e-12);
        assert!(
            max_r > 0.9 * c.gains.rate_max,
            "the limit is reached in a big turn"
        );
        assert!(angle::diff(c.reference().psi, target).abs() < 1e-3);
    }

    #[test]
    fn integrator_freezes_while_yaw_is_saturated() {
        let mut c = ctl();
        c.reset(0.0, 0.0);
        // Boat stuck 0.5 rad to port of a steady reference, yaw cut positive.
        for _ in 0..100 {
            c.step(0.05, 0.0, -0.5, 0.0, 1);
        }
        assert_eq!(c.integral_nm(), 0.0);
        for _ in 0..100 {
            c.step(0.05, 0.0, -0.5, 0.0, 0);
        }
        assert!(c.integral_nm() > 0.0);
        assert!(c.integral_nm() <= c.gains.i_max + 1e-12);
    }

    #[test]
    fn closes_a_heading_step_on_the_yaw_model() {
        // I_z r_dot + N_r r = N, the yaw row of the seed's model.
        let p = Plant::aauship();
        let mut c = ctl();
        c.reset(0.0, 0.0);
        let (mut psi, mut r) = (0.0f64, 0.0f64);
        let dt = 0.01;
        let target = 1.0;
        let mut peak: f64 = 0.0;
        for _ in 0..(40.0 / dt) as usize {
            let n = c.step(dt, target, psi, r, 0);
            let r_dot = (n - p.yaw_damping * r) / p.yaw_inertia;
            r += r_dot * dt;
            psi += r * dt;
            peak = peak.max(psi);
        }
        assert!((psi - target).abs() < 1e-3, "settles: {psi}");
        assert!(peak < target + 0.02, "overshoot {}", peak - target);
    }
}
