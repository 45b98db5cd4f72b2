//! Surge speed controller: a rate-limited speed reference, the surge row of
//! the model as feed-forward (`X = X_u u_ref + m u_dot_ref`) and a PI on the
//! speed error. The integrator is frozen while the allocation reports the
//! surge force cut in the same direction.

use super::plant::Plant;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedGains {
    /// N per m/s of speed error.
    pub kp: f64,
    /// N per m of integrated speed error.
    pub ki: f64,
    /// Largest force the integrator may hold, N.
    pub i_max: f64,
    /// Acceleration limit of the reference, m/s^2.
    pub accel_max: f64,
}

impl Default for SpeedGains {
    fn default() -> Self {
        Self {
            kp: 5.0,
            ki: 0.5,
            i_max: 2.0,
            accel_max: 0.1,
        }
    }
}

#[derive(Debug, Clone)]
pub struct SpeedCtl {
    pub gains: SpeedGains,
    plant: Plant,
    u_ref: f64,
    integral: f64,
}

impl SpeedCtl {
    pub fn new(gains: SpeedGains, plant: Plant) -> Self {
        Self {
            gains,
            plant,
            u_ref: 0.0,
            integral: 0.0,
        }
    }

    /// Starts the reference at the measured surge speed, integrator empty.
    pub fn reset(&mut self, u: f64) {
        self.u_ref = if u.is_finite() { u } else { 0.0 };
        self.integral = 0.0;
    }

    /// The current speed reference, m/s.
    pub fn reference(&self) -> f64 {
        self.u_ref
    }

    /// One step of `dt` s towards `u_cmd` (m/s) from the measured surge
    /// speed `u` (m/s); `surge_sat` is the sign of the surge force cut on the
    /// previous step. Returns the desired surge force X, N.
    pub fn step(&mut self, dt: f64, u_cmd: f64, u: f64, surge_sat: i8) -> f64 {
        let g = self.gains;
        let mut u_dot_ref = 0.0;
        if dt > 0.0 {
            let step = (u_cmd - self.u_ref).clamp(-g.accel_max * dt, g.accel_max * dt);
            self.u_ref += step;
            u_dot_ref = step / dt;
        }
        let e = self.u_ref - u;
        let blocked = (surge_sat > 0 && e > 0.0) || (surge_sat < 0 && e < 0.0);
        if !blocked && dt > 0.0 && g.ki > 0.0 {
            let lim = g.i_max / g.ki;
            self.integral = (self.integral + e * dt).clamp(-lim, lim);
        }
        let p = &self.plant;
        p.surge_damping * self.u_ref + p.mass_kg * u_dot_ref + g.kp * e + g.ki * self.integral
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_speed_needs_only_the_damping_force() {
        let p = Plant::aauship();
        let mut c = SpeedCtl::new(SpeedGains::default(), p);
        c.reset(1.0);
        let x = c.step(0.05, 1.0, 1.0, 0);
        assert!((x - p.surge_damping).abs() < 1e-12);
    }

    #[test]
    fn reference_ramps_at_the_acceleration_limit() {
        let mut c = SpeedCtl::new(SpeedGains::default(), Plant::aauship());
        c.reset(0.0);
        for _ in 0..20 {
            c.step(0.05, 1.0, 0.0, 0);
        }
        assert!((c.reference() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn reaches_speed_on_the_surge_model_and_integrates_out_a_bias() {
        // m u_dot + X_u u = X - 1 N (an unmodelled drag).
        let p = Plant::aauship();
        let mut c = SpeedCtl::new(SpeedGains::default(), p);
        c.reset(0.0);
        let dt = 0.05;
        let mut u = 0.0;
        for _ in 0..(60.0 / dt) as usize {
            let x = c.step(dt, 1.0, u, 0);
            u += (x - 1.0 - p.surge_damping * u) / p.mass_kg * dt;
        }
        assert!((u - 1.0).abs() < 0.01, "{u}");
    }

    #[test]
    fn integrator_freezes_while_surge_is_saturated() {
        let mut c = SpeedCtl::new(SpeedGains::default(), Plant::aauship());
        c.reset(1.0);
        let x0 = c.step(0.05, 1.0, 0.5, 1);
        for _ in 0..100 {
            c.step(0.05, 1.0, 0.5, 1);
        }
        let x1 = c.step(0.05, 1.0, 0.5, 1);
        assert!((x1 - x0).abs() < 1e-12);
    }
}
