//! Attitude and heading: the explicit complementary filter of Mahony et al.
//! (2008) that the seed's boat ran (SPEC section 5, sec. 6.6 of the thesis),
//! with gyro-bias estimation.
//!
//! Two choices differ from the textbook filter, both for a boat:
//! - The magnetometer corrects yaw only. Its error is the tilt-compensated
//!   heading error, applied as a rotation about the *earth's* vertical, so a
//!   disturbed field (a steel hull nearby, a motor current) can turn the
//!   heading but can never tilt roll or pitch.
//! - The accelerometer is trusted only as a gravity sensor. Known motion is
//!   removed first (surge/sway acceleration and the centripetal term of a turn,
//!   from the navigator's velocity), and what is left is de-weighted as its
//!   magnitude departs from g (hard acceleration, a wave slam).
//!
//! Conventions: body FRD, local NED, angles in radians, `q` rotates body
//! vectors into NED (`v_n = q * v_b`).

use nalgebra::{UnitQuaternion, Vector2, Vector3};

use super::magcal::MagCalibrator;
use crate::sensors::ImuSample;

/// Gravity used to judge the accelerometer's magnitude, m/s^2 (SPEC section 4).
pub const GRAVITY: f64 = 9.82;

/// The filter's tunables (the seed's gains are the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AhrsConfig {
    /// Proportional gain of the attitude correction, rad/s per unit error.
    pub kp: f64,
    /// Integral gain of the gyro-bias estimate, rad/s^2 per unit error.
    pub ki: f64,
    /// Magnetic declination, rad, positive east: true heading = magnetic + declination.
    pub declination: f64,
    /// Fraction of g by which |accel| may depart from g before the gravity
    /// correction is switched off entirely (it fades linearly to zero).
    pub accel_tolerance: f64,
    /// Largest gyro bias the integrator may reach, rad/s per axis.
    pub bias_limit: f64,
    /// Longest gap between samples that is integrated, s; a longer gap
    /// re-initialises from the next sample (the attitude is unknown after it).
    pub max_gap: f64,
    /// Calibrated hard-iron offset, gauss, body axes: subtracted from every sample.
    pub mag_offset: Vector3<f64>,
    /// Learn the remaining horizontal offset while turning ([`MagCalibrator`]).
    pub learn_mag: bool,
    /// Time constant of that learning, s.
    pub mag_learn_tc: f64,
}

impl Default for AhrsConfig {
    fn default() -> Self {
        Self {
            kp: 8.8,
            ki: 0.5,
            declination: 2.167_f64.to_radians(),
            accel_tolerance: 0.1,
            bias_limit: 5.0_f64.to_radians(),
            max_gap: 1.0,
            mag_offset: Vector3::zeros(),
            learn_mag: true,
            mag_learn_tc: 600.0,
        }
    }
}

/// Motion of the body that the accelerometer also sees, from the navigator:
/// velocity and acceleration along the body axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyMotion {
    /// Surge and sway velocity, m/s.
    pub u: f64,
    pub v: f64,
    /// Surge and sway acceleration (time derivative of u, v), m/s^2.
    pub u_dot: f64,
    pub v_dot: f64,
}

impl BodyMotion {
    /// Kinematic acceleration of the body origin in body axes for body rate
    /// `w`: `nu_dot + w x v` with heave velocity zero (5-DOF model).
    pub fn acceleration(&self, w: &Vector3<f64>) -> Vector3<f64> {
        let vel = Vector3::new(self.u, self.v, 0.0);
        Vector3::new(self.u_dot, self.v_dot, 0.0) + w.cross(&vel)
    }
}

/// Why a sample was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AhrsError {
    #[error("IMU sample has a non-finite value")]
    NotFinite,
    #[error("IMU sample is older than the previous one")]
    TimeBackwards,
}

/// The Mahony filter state.
#[derive(Debug, Clone)]
pub struct Ahrs {
    cfg: AhrsConfig,
    q: UnitQuaternion<f64>,
    bias: Vector3<f64>,
    t: Option<f64>,
    /// Bias-corrected body rate of the last step, rad/s.
    rate: Vector3<f64>,
    /// Weight given to the accelerometer in the last step, 0..1.
    accel_weight: f64,
    /// Magnetometer heading minus estimated heading in the last step, rad.
    mag_heading_error: f64,
    /// Angle between measured and estimated gravity direction, rad.
    tilt_error: f64,
    mag_valid: bool,
    magcal: MagCalibrator,
}

impl Ahrs {
    pub fn new(cfg: AhrsConfig) -> Self {
        Self {
            cfg,
            q: UnitQuaternion::identity(),
            bias: Vector3::zeros(),
            t: None,
            rate: Vector3::zeros(),
            accel_weight: 0.0,
            mag_heading_error: 0.0,
            tilt_error: 0.0,
            mag_valid: false,
            magcal: MagCalibrator::new(cfg.mag_learn_tc),
        }
    }

    pub fn config(&self) -> &AhrsConfig {
        &self.cfg
    }

    /// Starts from a given attitude (roll, pitch, yaw in rad) instead of the
    /// first sample's; the filter then converges from it.
    pub fn init_euler(&mut self, t: f64, roll: f64, pitch: f64, yaw: f64) {
        self.q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        self.t = Some(t);
    }

    /// True once a first sample (or [`Ahrs::init_euler`]) set the attitude.
    pub fn is_initialised(&self) -> bool {
        self.t.is_some()
    }

    /// Feeds one IMU sample. The first sample (and the first after a gap
    /// longer than `max_gap`) initialises tilt from the accelerometer and
    /// heading from the magnetometer; later ones run one filter step.
    /// On error nothing changes.
    pub fn update(&mut self, imu: &ImuSample, motion: Option<BodyMotion>) -> Result<(), AhrsError> {
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !(imu.t.is_finite() && finite(&imu.accel) && finite(&imu.gyro) && finite(&imu.mag)) {
            return Err(AhrsError::NotFinite);
        }
        let dt = match self.t {
            None => {
                self.init_from(imu);
                return Ok(());
            }
            Some(t0) if imu.t < t0 => return Err(AhrsError::TimeBackwards),
            Some(t0) => imu.t - t0,
        };
        if dt > self.cfg.max_gap {
            self.init_from(imu);
            return Ok(());
        }
        self.t = Some(imu.t);
        let w = imu.gyro - self.bias;
        self.rate = w;
        // Predict to the sample's time with the gyro first, so that the
        // corrections compare the sample with the attitude at its own time
        // (correcting the old attitude leads the truth by `w dt` in a turn).
        self.q = UnitQuaternion::new_normalize(
            (self.q * UnitQuaternion::from_scaled_axis(w * dt)).into_inner(),
        );

        // Gravity: the specific force with known motion removed points up.
        let kin = motion.map_or(Vector3::zeros(), |m| m.acceleration(&w));
        let f = imu.accel - kin;
        let up_est = self.q.inverse_transform_vector(&-Vector3::z());
        let mut e = Vector3::zeros();
        let norm = imu.accel.norm();
        self.accel_weight = if norm > 0.0 {
            let dev = ((norm - GRAVITY) / GRAVITY).abs() / self.cfg.accel_tolerance.max(1e-6);
            (1.0 - dev).clamp(0.0, 1.0)
        } else {
            0.0
        };
        if let Some(up_meas) = f.try_normalize(1e-9) {
            let c = up_meas.cross(&up_est);
            self.tilt_error = c.norm().atan2(up_meas.dot(&up_est));
            e += c * self.accel_weight;
        }

        // Hard iron: learn from the levelled field while the tilt is trusted.
        let mag = imu.mag - self.cfg.mag_offset;
        if self.cfg.learn_mag && self.accel_weight > 0.9 && self.tilt_error < 0.05 {
            let h = self.level(&mag);
            self.magcal.add(imu.t, Vector2::new(h.x, h.y));
        }
        let mag = mag - self.learned_mag_offset();

        // Heading: rotate about the earth vertical only.
        if let Some(psi_mag) = self.mag_heading(&mag) {
            let (_, _, psi) = self.q.euler_angles();
            let err = wrap_pi(psi_mag - psi);
            self.mag_heading_error = err;
            let down_b = self.q.inverse_transform_vector(&Vector3::z());
            e += down_b * err;
            self.mag_valid = true;
        } else {
            self.mag_valid = false;
        }

        let lim = self.cfg.bias_limit;
        self.bias -= e * (self.cfg.ki * dt);
        self.bias = self.bias.map(|b| b.clamp(-lim, lim));
        let dq = UnitQuaternion::from_scaled_axis(e * (self.cfg.kp * dt));
        self.q = UnitQuaternion::new_normalize((self.q * dq).into_inner());
        Ok(())
    }

    fn init_from(&mut self, imu: &ImuSample) {
        self.t = Some(imu.t);
        self.rate = imu.gyro - self.bias;
        // Tilt from gravity alone: the accelerometer reads -g along body down.
        let (roll, pitch) = match (-imu.accel).try_normalize(1e-9) {
            Some(d) => (d.y.atan2(d.z), (-d.x).atan2((d.y * d.y + d.z * d.z).sqrt())),
            None => (0.0, 0.0),
        };
        self.q = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
        let mag = imu.mag - self.cfg.mag_offset - self.learned_mag_offset();
        let yaw = self.mag_heading(&mag).unwrap_or(0.0);
        self.q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    }

    /// True heading from the magnetometer, tilt-compensated with the current
    /// roll and pitch; `None` when the horizontal field is too weak to use.
    fn mag_heading(&self, mag_b: &Vector3<f64>) -> Option<f64> {
        let level = self.level(mag_b);
        let h = level.x.hypot(level.y);
        if h < 1e-3 || !h.is_finite() {
            return None;
        }
        // The level-frame field is Rz(psi)^T m_n, horizontal part at angle
        // (declination - psi) from the body's forward axis.
        Some(wrap_pi(self.cfg.declination - level.y.atan2(level.x)))
    }

    /// A body vector in the levelled frame (roll and pitch undone, heading kept).
    fn level(&self, v_b: &Vector3<f64>) -> Vector3<f64> {
        let (roll, pitch, _) = self.q.euler_angles();
        UnitQuaternion::from_euler_angles(roll, pitch, 0.0) * v_b
    }

    /// The hard-iron offset learnt so far (gauss, body axes; zero until the
    /// boat has turned through most of a circle, or when learning is off).
    pub fn learned_mag_offset(&self) -> Vector3<f64> {
        match (self.cfg.learn_mag, self.magcal.offset()) {
            (true, Some(b)) => Vector3::new(b.x, b.y, 0.0),
            _ => Vector3::zeros(),
        }
    }

    /// Body-to-NED rotation.
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        self.q
    }

    /// Roll, pitch, yaw (ZYX Euler), rad.
    pub fn euler(&self) -> (f64, f64, f64) {
        self.q.euler_angles()
    }

    /// Estimated gyro bias, rad/s.
    pub fn gyro_bias(&self) -> Vector3<f64> {
        self.bias
    }

    /// Bias-corrected body rate of the last sample, rad/s.
    pub fn rate(&self) -> Vector3<f64> {
        self.rate
    }

    /// Weight the accelerometer had in the last step (0 = ignored).
    pub fn accel_weight(&self) -> f64 {
        self.accel_weight
    }

    /// Angle between measured and estimated gravity in the last step, rad.
    pub fn tilt_error(&self) -> f64 {
        self.tilt_error
    }

    /// Magnetometer heading minus estimate in the last step, rad.
    pub fn mag_heading_error(&self) -> f64 {
        self.mag_heading_error
    }

    /// True when the last sample gave a usable magnetic heading.
    pub fn mag_valid(&self) -> bool {
        self.mag_valid
    }

    /// Gravity in the body frame (m/s^2, pointing down) at the current attitude:
    /// add it to the accelerometer's specific force to get body acceleration
    /// (SPEC eq. 6.17).
    pub fn gravity_body(&self) -> Vector3<f64> {
        self.q
            .inverse_transform_vector(&Vector3::new(0.0, 0.0, GRAVITY))
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Aalborg field (SPEC section 4), gauss, NED.
    fn field_ned() -> Vector3<f64> {
        let (dec, inc, b) = (2.167_f64.to_radians(), 70.883_f64.to_radians(), 0.50432);
        Vector3::new(
            b * inc.cos() * dec.cos(),
            b * inc.cos() * dec.sin(),
            b * inc.sin(),
        )
    }

    /// A perfect IMU at a fixed attitude, optionally with a gyro bias.
    fn sample(t: f64, q: &UnitQuaternion<f64>, bias: Vector3<f64>, m_n: Vector3<f64>) -> ImuSample {
        ImuSample {
            t,
            accel: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -GRAVITY)),
            gyro: bias,
            mag: q.inverse_transform_vector(&m_n),
        }
    }

    fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        a.angle_to(b)
    }

    #[test]
    fn first_sample_initialises_attitude_exactly() {
        let truth = UnitQuaternion::from_euler_angles(0.1, -0.05, 2.0);
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        ahrs.update(&sample(0.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        assert!(angle_between(&ahrs.quaternion(), &truth) < 1e-9);
    }

    #[test]
    fn converges_from_a_wrong_initial_attitude() {
        let truth = UnitQuaternion::from_euler_angles(0.05, 0.03, -1.0);
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        ahrs.init_euler(0.0, 0.5, -0.4, 1.5);
        // The bias integrator's slow pole is Ki / Kp = 0.057 1/s: give it a minute.
        for k in 1..=1200 {
            let t = k as f64 * 0.05;
            ahrs.update(&sample(t, &truth, Vector3::zeros(), field_ned()), None)
                .unwrap();
        }
        let (r, p, y) = ahrs.euler();
        assert!((r - 0.05).abs() < 1e-3, "roll {r}");
        assert!((p - 0.03).abs() < 1e-3, "pitch {p}");
        assert!(wrap_pi(y + 1.0).abs() < 1e-3, "yaw {y}");
    }

    #[test]
    fn recovers_a_constant_gyro_bias() {
        let truth = UnitQuaternion::from_euler_angles(0.02, -0.01, 0.7);
        let bias = Vector3::new(0.02, -0.015, 0.01);
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        for k in 0..=4000 {
            ahrs.update(&sample(k as f64 * 0.05, &truth, bias, field_ned()), None)
                .unwrap();
        }
        assert!(
            (ahrs.gyro_bias() - bias).norm() < 1e-4,
            "{:?}",
            ahrs.gyro_bias()
        );
        assert!(angle_between(&ahrs.quaternion(), &truth) < 1e-4);
    }

    #[test]
    fn magnetic_disturbance_turns_heading_but_not_tilt() {
        let truth = UnitQuaternion::from_euler_angles(0.03, -0.02, 0.4);
        let disturbed =
            UnitQuaternion::from_euler_angles(0.0, 0.0, 30f64.to_radians()) * field_ned();
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        for k in 0..200 {
            let m = if k >= 40 { disturbed } else { field_ned() };
            ahrs.update(&sample(k as f64 * 0.05, &truth, Vector3::zeros(), m), None)
                .unwrap();
            let (r, p, _) = ahrs.euler();
            assert!(
                (r - 0.03).abs() < 1e-6 && (p + 0.02).abs() < 1e-6,
                "k {k}: {r} {p}"
            );
        }
        let (_, _, y) = ahrs.euler();
        assert!(
            wrap_pi(y - 0.4 + 30f64.to_radians()).abs() < 5e-3,
            "yaw {y}"
        );
    }

    #[test]
    fn declination_is_applied() {
        let mut cfg = AhrsConfig::default();
        let truth = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.0);
        let mut ahrs = Ahrs::new(cfg);
        ahrs.update(&sample(0.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        assert!(wrap_pi(ahrs.euler().2 - 1.0).abs() < 1e-9);
        cfg.declination = 0.0;
        let mut ahrs = Ahrs::new(cfg);
        ahrs.update(&sample(0.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        assert!(wrap_pi(ahrs.euler().2 - 1.0 + 2.167f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn hard_acceleration_is_de_weighted_and_known_motion_removed() {
        let truth = UnitQuaternion::identity();
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        ahrs.update(&sample(0.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        // 2 m/s^2 forward: |f| departs from g by 2 %, weight 0.8; without
        // motion compensation the tilt would be pulled towards 11.5 deg.
        let mut s = sample(0.05, &truth, Vector3::zeros(), field_ned());
        s.accel.x += 2.0;
        ahrs.update(&s, None).unwrap();
        assert!((ahrs.accel_weight() - 0.8).abs() < 0.01);
        // A turn at 1 m/s and 0.3 rad/s with the motion supplied: no tilt.
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        ahrs.update(&sample(0.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        let motion = BodyMotion {
            u: 1.0,
            ..Default::default()
        };
        for k in 1..100 {
            let yaw = 0.3 * k as f64 * 0.05;
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            let mut s = sample(k as f64 * 0.05, &q, Vector3::zeros(), field_ned());
            s.gyro = Vector3::new(0.0, 0.0, 0.3);
            s.accel += Vector3::new(0.0, 0.3, 0.0); // r * u, to starboard
            ahrs.update(&s, Some(motion)).unwrap();
            let (r, p, _) = ahrs.euler();
            assert!(r.abs() < 1e-4 && p.abs() < 1e-4, "{r} {p}");
        }
    }

    #[test]
    fn noisy_level_boat_stays_within_a_fraction_of_a_degree() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let gyro_n = Normal::new(0.0, 0.3f64.to_radians()).unwrap();
        let acc_n = Normal::new(0.0, 0.017).unwrap();
        let mag_n = Normal::new(0.0, 0.001).unwrap();
        let truth = UnitQuaternion::from_euler_angles(0.0, 0.0, -2.5);
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let mut s = sample(k as f64 * 0.05, &truth, Vector3::zeros(), field_ned());
            s.gyro += Vector3::from_fn(|_, _| gyro_n.sample(&mut rng));
            s.accel += Vector3::from_fn(|_, _| acc_n.sample(&mut rng));
            s.mag += Vector3::from_fn(|_, _| mag_n.sample(&mut rng));
            ahrs.update(&s, None).unwrap();
            if k > 100 {
                worst = worst.max(angle_between(&ahrs.quaternion(), &truth));
            }
        }
        assert!(
            worst < 1.0f64.to_radians(),
            "worst {} deg",
            worst.to_degrees()
        );
    }

    /// Turns a level boat at 0.2 rad/s for `secs` with a hard-iron offset
    /// and returns the worst heading error of the last 10 s, rad.
    fn turn_with_hard_iron(ahrs: &mut Ahrs, offset: Vector3<f64>, secs: f64) -> f64 {
        let mut worst: f64 = 0.0;
        let n = (secs * 20.0) as usize;
        for k in 0..=n {
            let t = k as f64 * 0.05;
            let yaw = 0.2 * t;
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            let mut s = sample(t, &q, Vector3::new(0.0, 0.0, 0.2), field_ned());
            s.mag += offset;
            ahrs.update(&s, None).unwrap();
            if t > secs - 10.0 {
                worst = worst.max(wrap_pi(ahrs.euler().2 - yaw).abs());
            }
        }
        worst
    }

    #[test]
    fn hard_iron_offset_is_learnt_while_turning() {
        let offset = Vector3::new(0.003, -0.002, 0.001);
        let mut off = Ahrs::new(AhrsConfig {
            learn_mag: false,
            ..AhrsConfig::default()
        });
        let untreated = turn_with_hard_iron(&mut off, offset, 60.0);
        assert!(untreated > 1f64.to_radians(), "{}", untreated.to_degrees());
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        let learnt = turn_with_hard_iron(&mut ahrs, offset, 60.0);
        assert!(learnt < 0.1f64.to_radians(), "{} deg", learnt.to_degrees());
        let b = ahrs.learned_mag_offset();
        assert!(
            (b.x - offset.x).abs() < 2e-4 && (b.y - offset.y).abs() < 2e-4,
            "{b:?}"
        );
        // A calibrated offset given as a parameter does the same from the start.
        let mut given = Ahrs::new(AhrsConfig {
            learn_mag: false,
            mag_offset: offset,
            ..AhrsConfig::default()
        });
        assert!(turn_with_hard_iron(&mut given, offset, 20.0) < 0.05f64.to_radians());
    }

    #[test]
    fn bad_samples_are_refused_and_change_nothing() {
        let truth = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0);
        let mut ahrs = Ahrs::new(AhrsConfig::default());
        ahrs.update(&sample(1.0, &truth, Vector3::zeros(), field_ned()), None)
            .unwrap();
        let before = ahrs.quaternion();
        let mut s = sample(1.05, &truth, Vector3::zeros(), field_ned());
        s.gyro.x = f64::NAN;
        assert_eq!(ahrs.update(&s, None), Err(AhrsError::NotFinite));
        let s = sample(0.5, &truth, Vector3::zeros(), field_ned());
        assert_eq!(ahrs.update(&s, None), Err(AhrsError::TimeBackwards));
        assert_eq!(ahrs.quaternion(), before);
    }

    #[test]
    fn wrap_pi_stays_in_range() {
        for a in [-10.0, -3.2, -0.1, 0.0, 3.1, 3.2, 7.0, std::f64::consts::PI] {
            let w = wrap_pi(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
