//! Inertial measurement unit: accelerometer (specific force, eq. 6.15),
//! gyroscope and magnetometer (the local field, eq. 6.11-6.14), each with
//! white noise of the seed's measured variances and a small constant bias
//! drawn once from the boat's seed.
//!
//! Units of the seed's variances (app. D gives none; SPEC section 4):
//! accelerometer (m/s^2)^2, gyroscope (deg/s)^2, magnetometer gauss^2.

use autopilot::model::GRAVITY;
use autopilot::sensors::ImuSample;
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{check_non_negative, check_rate, Schedule};
use crate::boat::Truth;
use crate::vessel::{rotate_t, rotation_b_to_n};

/// The Earth's field where the boat sails.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagneticField {
    /// East of true north, deg.
    pub declination_deg: f64,
    /// Below the horizontal, deg.
    pub inclination_deg: f64,
    /// Total intensity, nT.
    pub total_nt: f64,
}

impl MagneticField {
    /// Aalborg, WMM 2010 (SPEC section 4).
    pub const AALBORG: MagneticField = MagneticField {
        declination_deg: 2.167,
        inclination_deg: 70.883,
        total_nt: 50432.0,
    };

    /// The field in NED, gauss (1 G = 1e5 nT).
    pub fn ned_gauss(&self) -> [f64; 3] {
        let f = self.total_nt * 1e-5;
        let (si, ci) = self.inclination_deg.to_radians().sin_cos();
        let (sd, cd) = self.declination_deg.to_radians().sin_cos();
        [f * ci * cd, f * ci * sd, f * si]
    }
}

/// IMU settings and fault schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuConfig {
    /// Samples per second; the seed's AHRS ran at 20 Hz.
    pub rate_hz: f64,
    /// Accelerometer noise variance per axis, (m/s^2)^2.
    pub accel_var: [f64; 3],
    /// Gyroscope noise variance per axis, (deg/s)^2.
    pub gyro_var_dps2: [f64; 3],
    /// Magnetometer noise variance per axis, gauss^2.
    pub mag_var_g2: [f64; 3],
    /// Standard deviation of the constant biases drawn at start:
    /// accelerometer m/s^2, gyroscope deg/s, magnetometer (hard iron) gauss.
    pub accel_bias_std: f64,
    pub gyro_bias_std_dps: f64,
    pub mag_bias_std_g: f64,
    pub field: MagneticField,
    /// `(start, end, yaw_deg)`: the field rotated about the vertical by
    /// `yaw_deg` (positive clockwise seen from above) in `[start, end)`.
    pub mag_disturbances: Vec<(f64, f64, f64)>,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            accel_var: [285.4e-6, 264.5e-6, 317.1e-6],
            gyro_var_dps2: [94.07e-3, 28.14e-3, 99.34e-3],
            mag_var_g2: [1.0415e-6, 544.2e-9, 419.3e-9],
            accel_bias_std: 0.02,
            gyro_bias_std_dps: 0.1,
            mag_bias_std_g: 0.003,
            field: MagneticField::AALBORG,
            mag_disturbances: Vec::new(),
        }
    }
}

impl ImuConfig {
    /// The same sensor without biases (for checks against known answers).
    pub fn without_bias(self) -> Self {
        Self {
            accel_bias_std: 0.0,
            gyro_bias_std_dps: 0.0,
            mag_bias_std_g: 0.0,
            ..self
        }
    }

    pub fn validate(&self, dt: f64) -> Result<(), String> {
        check_rate("imu.rate_hz", self.rate_hz, 1.0, 1000.0, dt)?;
        for i in 0..3 {
            check_non_negative(&format!("imu.accel_var[{i}]"), self.accel_var[i])?;
            check_non_negative(&format!("imu.gyro_var_dps2[{i}]"), self.gyro_var_dps2[i])?;
            check_non_negative(&format!("imu.mag_var_g2[{i}]"), self.mag_var_g2[i])?;
        }
        check_non_negative("imu.accel_bias_std", self.accel_bias_std)?;
        check_non_negative("imu.gyro_bias_std_dps", self.gyro_bias_std_dps)?;
        check_non_negative("imu.mag_bias_std_g", self.mag_bias_std_g)?;
        let f = self.field;
        if !(f.declination_deg.is_finite() && f.inclination_deg.abs() <= 90.0 && f.total_nt > 0.0) {
            return Err(
                "imu.field: need finite declination, |inclination| <= 90, total > 0".into(),
            );
        }
        for (i, &(a, b, y)) in self.mag_disturbances.iter().enumerate() {
            if a.is_nan() || b.is_nan() || b < a || !y.is_finite() {
                return Err(format!(
                    "imu.mag_disturbances[{i}]: need start <= end and a finite angle"
                ));
            }
        }
        Ok(())
    }
}

/// The IMU.
#[derive(Debug, Clone)]
pub struct Imu {
    pub cfg: ImuConfig,
    schedule: Schedule,
    rng: ChaCha8Rng,
    field_ned: [f64; 3],
    /// Constant biases: accelerometer m/s^2, gyroscope rad/s, magnetometer G.
    pub accel_bias: [f64; 3],
    pub gyro_bias: [f64; 3],
    pub mag_bias: [f64; 3],
    sd_accel: [f64; 3],
    sd_gyro: [f64; 3],
    sd_mag: [f64; 3],
}

impl Imu {
    pub fn new(cfg: ImuConfig, mut rng: ChaCha8Rng) -> Self {
        let mut draw =
            |sd: f64| -> [f64; 3] { [0; 3].map(|_| sd * rng.sample::<f64, _>(StandardNormal)) };
        let accel_bias = draw(cfg.accel_bias_std);
        let gyro_bias = draw(cfg.gyro_bias_std_dps.to_radians());
        let mag_bias = draw(cfg.mag_bias_std_g);
        Self {
            schedule: Schedule::new(cfg.rate_hz),
            field_ned: cfg.field.ned_gauss(),
            sd_accel: cfg.accel_var.map(f64::sqrt),
            sd_gyro: cfg.gyro_var_dps2.map(|v| v.sqrt().to_radians()),
            sd_mag: cfg.mag_var_g2.map(f64::sqrt),
            cfg,
            rng,
            accel_bias,
            gyro_bias,
            mag_bias,
        }
    }

    fn noisy(&mut self, v: [f64; 3], bias: [f64; 3], sd: [f64; 3]) -> Vector3<f64> {
        let mut out = [0.0; 3];
        for i in 0..3 {
            out[i] = v[i] + bias[i] + sd[i] * self.rng.sample::<f64, _>(StandardNormal);
        }
        Vector3::from(out)
    }

    /// A sample if one is due at `truth.t`.
    pub fn sample(&mut self, truth: &Truth) -> Option<ImuSample> {
        if !self.schedule.due(truth.t) {
            return None;
        }
        let [_, _, phi, theta, psi] = truth.eta;
        let [u, v, p, q, r] = truth.nu;
        let rot = rotation_b_to_n(phi, theta, psi);
        // Acceleration of the body origin in the body frame: nu_dot + omega x v,
        // with v = [u, v, 0] (heave is not modelled).
        let a_b = [
            truth.nu_dot[0] - r * v,
            truth.nu_dot[1] + r * u,
            p * v - q * u,
        ];
        let g_b = rotate_t(&rot, [0.0, 0.0, GRAVITY]);
        // Specific force: what an accelerometer measures (level at rest: [0, 0, -g]).
        let f_b = [a_b[0] - g_b[0], a_b[1] - g_b[1], a_b[2] - g_b[2]];
        let mut m_n = self.field_ned;
        let yaw: f64 = self
            .cfg
            .mag_disturbances
            .iter()
            .filter(|&&(a, b, _)| truth.t >= a && truth.t < b)
            .map(|w| w.2)
            .sum();
        if yaw != 0.0 {
            let (s, c) = yaw.to_radians().sin_cos();
            m_n = [c * m_n[0] - s * m_n[1], s * m_n[0] + c * m_n[1], m_n[2]];
        }
        let m_b = rotate_t(&rot, m_n);
        let accel = self.noisy(f_b, self.accel_bias, self.sd_accel);
        let gyro = self.noisy([p, q, r], self.gyro_bias, self.sd_gyro);
        let mag = self.noisy(m_b, self.mag_bias, self.sd_mag);
        Some(ImuSample {
            t: truth.t,
            accel,
            gyro,
            mag,
        })
    }
}
