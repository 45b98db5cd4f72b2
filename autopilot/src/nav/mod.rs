//! Navigation: where the boat is, how it is moving, and how far to trust it.
//!
//! - [`ahrs`]: Mahony complementary filter, attitude and magnetic heading at the IMU rate.
//! - [`ekf`]: the seed's 15-state EKF on the vessel model, fusing GPS, heading and accelerometer.
//! - [`magcal`]: hard-iron offset learnt from the turns.
//! - [`health`]: variances, test ratios and the "position usable" flag.
//!
//! [`Navigator`] owns all three and the local NED origin. It is fed
//! [`Measurement`]s in time order and the thrust the propellers apply; it
//! keeps no clock of its own and opens nothing.
//!
//! Data flow per IMU sample: AHRS step (its accelerometer compensated with the
//! filter's velocity), EKF prediction to the sample's time, fusion of the AHRS
//! heading and of the gravity-free acceleration. Per GPS fix: position
//! (extrapolated over the fix's latency) and SOG/COG as body velocity.

pub mod ahrs;
pub mod ekf;
pub mod health;
pub mod magcal;

use mission::geo::{Geo, LocalFrame, Ned};

use crate::params::{ParamDef, ParamStore};
use crate::sensors::{GpsFix, ImuSample, Measurement};
use ahrs::{Ahrs, AhrsConfig, BodyMotion};
use ekf::{st, Ekf, EkfConfig, Group, VesselMatrices};
pub use health::NavHealth;

/// The navigator's parameters.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "AHRS_KP",
        "1/s",
        0.0,
        50.0,
        8.8,
        "attitude filter proportional gain",
    ),
    ParamDef::real(
        "AHRS_KI",
        "1/s^2",
        0.0,
        10.0,
        0.5,
        "attitude filter gyro-bias integral gain",
    ),
    ParamDef::real(
        "AHRS_MAG_DEC",
        "deg",
        -180.0,
        180.0,
        2.167,
        "magnetic declination, east positive",
    ),
    ParamDef::real(
        "AHRS_ACC_TOL",
        "",
        0.01,
        1.0,
        0.1,
        "fraction of g off which the accelerometer is ignored",
    ),
    ParamDef::real(
        "AHRS_MAG_OFS_X",
        "G",
        -2.0,
        2.0,
        0.0,
        "calibrated magnetometer offset, body x",
    ),
    ParamDef::real(
        "AHRS_MAG_OFS_Y",
        "G",
        -2.0,
        2.0,
        0.0,
        "calibrated magnetometer offset, body y",
    ),
    ParamDef::real(
        "AHRS_MAG_OFS_Z",
        "G",
        -2.0,
        2.0,
        0.0,
        "calibrated magnetometer offset, body z",
    ),
    ParamDef::int(
        "AHRS_MAG_LEARN",
        0.0,
        1.0,
        1.0,
        "learn the magnetometer offset while turning",
    ),
    ParamDef::real(
        "EK_POS_VAR",
        "m^2",
        0.0001,
        1000.0,
        3.0,
        "GPS position variance per axis",
    ),
    ParamDef::real(
        "EK_HDG_VAR",
        "rad^2",
        1e-9,
        1.0,
        13.6e-6,
        "AHRS heading variance",
    ),
    ParamDef::real(
        "EK_VEL_VAR",
        "m^2/s^2",
        1e-6,
        100.0,
        0.2,
        "GPS body velocity variance per axis",
    ),
    ParamDef::real(
        "EK_ACC_VAR",
        "m^2/s^4",
        1e-8,
        100.0,
        0.00033,
        "accelerometer variance per axis",
    ),
    ParamDef::real(
        "EK_Q_POS",
        "m^2",
        0.0,
        10.0,
        0.001,
        "process noise x, y per 0.05 s",
    ),
    ParamDef::real(
        "EK_Q_ATT",
        "rad^2",
        0.0,
        10.0,
        0.01,
        "process noise roll, pitch per 0.05 s",
    ),
    ParamDef::real(
        "EK_Q_HDG",
        "rad^2",
        0.0,
        10.0,
        1e-6,
        "process noise heading per 0.05 s",
    ),
    ParamDef::real(
        "EK_Q_VEL",
        "m^2/s^2",
        0.0,
        10.0,
        1e-4,
        "process noise u, v per 0.05 s (seed: 0.01)",
    ),
    ParamDef::real(
        "EK_Q_CUR",
        "m^2/s^2",
        0.0,
        1e-3,
        ekf::Q_CURRENT as f32,
        "process noise of the water current per 0.05 s (0: current held at its start value)",
    ),
    ParamDef::real(
        "EK_CUR_VAR",
        "m^2/s^2",
        0.0,
        4.0,
        ekf::CURRENT_VAR0 as f32,
        "variance of the water current at start (0 with EK_Q_CUR 0: no current, the seed's filter)",
    ),
    ParamDef::real(
        "EK_Q_RATE",
        "rad^2/s^2",
        0.0,
        10.0,
        0.001,
        "process noise p, q, r per 0.05 s",
    ),
    ParamDef::real(
        "EK_Q_ACC",
        "",
        0.0,
        10.0,
        0.01,
        "process noise accelerations per 0.05 s",
    ),
    ParamDef::real(
        "EK_POS_GATE",
        "SD",
        1.0,
        100.0,
        5.0,
        "GPS position innovation gate",
    ),
    ParamDef::real(
        "EK_VEL_GATE",
        "SD",
        1.0,
        100.0,
        5.0,
        "GPS velocity innovation gate",
    ),
    ParamDef::real(
        "EK_HDG_GATE",
        "SD",
        1.0,
        100.0,
        5.0,
        "heading innovation gate",
    ),
    ParamDef::real(
        "EK_ACC_GATE",
        "SD",
        1.0,
        100.0,
        5.0,
        "accelerometer innovation gate",
    ),
    ParamDef::real(
        "EK_RST_TIMEOUT",
        "s",
        0.5,
        60.0,
        5.0,
        "rejected this long, a GPS offset is accepted",
    ),
    ParamDef::real(
        "EK_GPS_TIMEOUT",
        "s",
        0.5,
        120.0,
        5.0,
        "no position fusion this long: not usable",
    ),
    ParamDef::real(
        "EK_POS_STEP",
        "m",
        0.0,
        100.0,
        0.5,
        "largest correction per GPS fix, 0 off",
    ),
    ParamDef::real(
        "EK_COG_MIN_SPD",
        "m/s",
        0.0,
        5.0,
        0.3,
        "below this speed the course is noise",
    ),
    ParamDef::real(
        "EK_GPS_MAX_AGE",
        "s",
        0.05,
        5.0,
        1.0,
        "older fixes are dropped",
    ),
    ParamDef::int(
        "EK_ACC_USE",
        0.0,
        1.0,
        1.0,
        "fuse the accelerometer in the EKF",
    ),
];

/// Longest time the filter predicts without any IMU sample, s; after a
/// longer silence it is re-initialised from the next GPS fix.
const MAX_COAST: f64 = 10.0;

/// Initial variance of the velocity through the water of a hull whose
/// propellers are still, (m/s)^2: wind and the last of a wake.
const STILL_WATER_VEL_VAR: f64 = 0.01;

/// Initial heading variance when the filter starts from the AHRS, rad^2.
const INIT_HDG_VAR: f64 = 0.01;

/// Everything the navigator is tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig {
    pub ahrs: AhrsConfig,
    pub ekf: EkfConfig,
    /// Time without position fusion after which the position is not usable, s.
    pub gps_timeout: f64,
    /// Fixes older than this when they arrive are dropped, s.
    pub gps_max_age: f64,
    /// Fuse the accelerometer in the EKF.
    pub use_accel: bool,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            ahrs: AhrsConfig::default(),
            ekf: EkfConfig::default(),
            gps_timeout: 5.0,
            gps_max_age: 1.0,
            use_accel: true,
        }
    }
}

impl NavConfig {
    /// Reads [`PARAMS`] from a store.
    ///
    /// # Panics
    /// If the store was built without [`PARAMS`] (a programming error).
    pub fn from_params(p: &ParamStore) -> Self {
        let g = |n: &str| p.get(n) as f64;
        let mut cfg = Self::default();
        cfg.ahrs.kp = g("AHRS_KP");
        cfg.ahrs.ki = g("AHRS_KI");
        cfg.ahrs.declination = g("AHRS_MAG_DEC").to_radians();
        cfg.ahrs.accel_tolerance = g("AHRS_ACC_TOL");
        cfg.ahrs.mag_offset = nalgebra::Vector3::new(
            g("AHRS_MAG_OFS_X"),
            g("AHRS_MAG_OFS_Y"),
            g("AHRS_MAG_OFS_Z"),
        );
        cfg.ahrs.learn_mag = p.get("AHRS_MAG_LEARN") != 0.0;
        let e = &mut cfg.ekf;
        e.r_pos = g("EK_POS_VAR");
        e.r_hdg = g("EK_HDG_VAR");
        e.r_vel = g("EK_VEL_VAR");
        e.r_acc = g("EK_ACC_VAR");
        let groups: [(&[usize], &str); 7] = [
            (&[st::X, st::Y], "EK_Q_POS"),
            (&[st::PHI, st::THETA], "EK_Q_ATT"),
            (&[st::PSI], "EK_Q_HDG"),
            (&[st::U, st::V], "EK_Q_VEL"),
            (&[st::C_N, st::C_E], "EK_Q_CUR"),
            (&[st::P, st::Q, st::R], "EK_Q_RATE"),
            (
                &[st::U_DOT, st::V_DOT, st::P_DOT, st::Q_DOT, st::R_DOT],
                "EK_Q_ACC",
            ),
        ];
        for (idx, name) in groups {
            for &i in idx {
                e.q[i] = g(name);
            }
        }
        e.pos_gate = g("EK_POS_GATE");
        e.vel_gate = g("EK_VEL_GATE");
        e.hdg_gate = g("EK_HDG_GATE");
        e.acc_gate = g("EK_ACC_GATE");
        e.reset_timeout = g("EK_RST_TIMEOUT");
        e.max_pos_step = g("EK_POS_STEP");
        e.cog_min_speed = g("EK_COG_MIN_SPD");
        e.current_var0 = g("EK_CUR_VAR");
        cfg.gps_timeout = g("EK_GPS_TIMEOUT");
        cfg.gps_max_age = g("EK_GPS_MAX_AGE");
        cfg.use_accel = p.get("EK_ACC_USE") != 0.0;
        cfg
    }
}

/// The navigation solution at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavEstimate {
    /// Time of validity, s.
    pub t: f64,
    /// The position and velocity are filter outputs (the filter has started).
    pub valid: bool,
    /// Position in the local frame, m (down is always 0: no vertical solution).
    pub ned: Ned,
    /// Position as latitude/longitude, once an origin is known; altitude from the last fix.
    pub geo: Option<Geo>,
    /// Roll and pitch from the AHRS, heading from the EKF, rad.
    pub phi: f64,
    pub theta: f64,
    pub psi: f64,
    /// Surge and sway, m/s.
    pub u: f64,
    pub v: f64,
    /// Body rates, gyro less its estimated bias, rad/s.
    pub p: f64,
    pub q: f64,
    pub r: f64,
    /// Velocity north and east, m/s.
    pub vel_n: f64,
    pub vel_e: f64,
    /// Speed and course over ground, m/s and rad (0..2pi).
    pub sog: f64,
    pub cog: f64,
    /// Estimated water current, north and east, m/s.
    pub current_n: f64,
    pub current_e: f64,
    /// Diagonal of the EKF covariance in state order ([`ekf::st`]); zeros before start.
    pub cov_diag: [f64; ekf::N],
}

/// AHRS + EKF + the local origin.
#[derive(Debug, Clone)]
pub struct Navigator {
    cfg: NavConfig,
    model: VesselMatrices,
    ahrs: Ahrs,
    ekf: Option<Ekf>,
    frame: Option<LocalFrame>,
    tau: [f64; 5],
    /// Latest measurement time seen, s.
    t: f64,
    last_alt: f64,
    bad_samples: u64,
    stale_fixes: u64,
}

impl Navigator {
    /// A navigator tuned by the store's [`PARAMS`], on the seed's vessel model.
    pub fn new(params: &ParamStore) -> Self {
        Self::with_config(NavConfig::from_params(params))
    }

    pub fn with_config(cfg: NavConfig) -> Self {
        Self::with_config_and_model(cfg, VesselMatrices::aauship())
    }

    /// A navigator tuned by the store's [`PARAMS`], predicting with `model`.
    pub fn with_model(params: &ParamStore, model: VesselMatrices) -> Self {
        Self::with_config_and_model(NavConfig::from_params(params), model)
    }

    pub fn with_config_and_model(cfg: NavConfig, model: VesselMatrices) -> Self {
        Self {
            cfg,
            model,
            ahrs: Ahrs::new(cfg.ahrs),
            ekf: None,
            frame: None,
            tau: [0.0; 5],
            t: f64::NEG_INFINITY,
            last_alt: 0.0,
            bad_samples: 0,
            stale_fixes: 0,
        }
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// The vessel model the filter predicts with.
    pub fn model(&self) -> &VesselMatrices {
        &self.model
    }

    /// Feeds one measurement; depth and battery samples are not navigation
    /// inputs and are ignored. A malformed sample is counted
    /// ([`NavHealth::bad_samples`]) and changes nothing else.
    pub fn handle(&mut self, m: &Measurement) {
        match m {
            Measurement::Imu(s) => self.handle_imu(s),
            Measurement::Gps(f) => self.handle_gps(f),
            Measurement::Depth(_) | Measurement::Battery(_) => {}
        }
    }

    /// The generalised force `[X, Y, K, M, N]` (N, N m) the propellers apply now.
    pub fn set_thrust(&mut self, tau: [f64; 5]) {
        self.tau = tau;
        if let Some(ekf) = &mut self.ekf {
            ekf.set_thrust(tau);
        }
    }

    /// Sets the local origin (home). Only before the filter has started; later
    /// the estimate would jump, so a moved home is a mission matter instead.
    pub fn set_origin(&mut self, g: Geo) -> Result<(), NavError> {
        if self.ekf.is_some() {
            return Err(NavError::OriginAfterStart);
        }
        Geo::checked(g.lat_deg, g.lon_deg, g.alt_m).map_err(|_| NavError::BadOrigin)?;
        self.frame = Some(LocalFrame::new(g));
        Ok(())
    }

    pub fn origin(&self) -> Option<Geo> {
        self.frame.map(|f| f.origin())
    }

    pub fn ahrs(&self) -> &Ahrs {
        &self.ahrs
    }

    /// The filter, once a first GPS fix started it.
    pub fn ekf(&self) -> Option<&Ekf> {
        self.ekf.as_ref()
    }

    fn handle_imu(&mut self, s: &ImuSample) {
        // The AHRS removes the boat's own acceleration from the
        // accelerometer before it takes the rest as gravity: the centripetal
        // part of a turn (r u, up to 0.3 m/s^2, 1.7 deg of false roll) from
        // the filter's velocity, the linear part from the vessel model
        // (thrust less damping). Left in, a speed-up at 0.09 m/s^2 tilts the
        // AHRS 0.5 deg nose-up, the gravity-free acceleration it hands the
        // filter reads zero, and the filter takes "less acceleration than
        // the thrust explains" for "faster than thought": 0.1 m/s too fast
        // in every speed-up. The model's acceleration, not the filter's
        // accelerometer-corrected one, so that no tilt error feeds itself.
        let motion = self.ekf.as_ref().map(|e| {
            let x = e.state();
            let acc = e.model_acceleration();
            BodyMotion {
                u: x[st::U],
                v: x[st::V],
                u_dot: acc[0],
                v_dot: 0.0,
            }
        });
        if self.ahrs.update(s, motion).is_err() {
            self.bad_samples += 1;
            return;
        }
        self.t = self.t.max(s.t);
        let Some(ekf) = &mut self.ekf else { return };
        if s.t - ekf.time() > MAX_COAST {
            self.ekf = None;
            return;
        }
        ekf.predict(s.t);
        if self.ahrs.mag_valid() {
            ekf.fuse_heading(self.ahrs.euler().2, self.cfg.ekf.r_hdg);
        }
        if self.cfg.use_accel && self.ahrs.accel_weight() > 0.5 {
            let a = s.accel + self.ahrs.gravity_body();
            ekf.fuse_accel([a.x, a.y], self.cfg.ekf.r_acc);
        }
    }

    fn handle_gps(&mut self, f: &GpsFix) {
        // A receiver with no fix says so with no position at all (an NMEA
        // GGA of quality 0 has empty fields): a sample, not a bad one.
        if !f.fix.has_position() && f.t.is_finite() {
            self.t = self.t.max(f.t);
            return;
        }
        let sane = f.t.is_finite() && f.sog.is_finite() && f.sog >= 0.0 && f.cog.is_finite();
        let geo = Geo::checked(f.lat_deg, f.lon_deg, f.alt_m);
        let Ok(geo) = geo
            .map_err(|_| ())
            .and_then(|g| if sane { Ok(g) } else { Err(()) })
        else {
            self.bad_samples += 1;
            return;
        };
        self.t = self.t.max(f.t);
        if !f.fix.has_position() {
            return;
        }
        let frame = *self.frame.get_or_insert_with(|| LocalFrame::new(geo));
        self.last_alt = geo.alt_m;
        let ned = frame.to_ned(geo);
        let acc_var = |sd: f64| {
            if sd.is_finite() && sd > 0.0 {
                sd * sd
            } else {
                0.0
            }
        };
        let pos_var = self.cfg.ekf.r_pos.max(acc_var(f.h_acc));
        let vel_var = self.cfg.ekf.r_vel.max(acc_var(f.speed_acc));
        let Some(ekf) = &mut self.ekf else {
            self.start(f, [ned.north, ned.east], pos_var, vel_var);
            return;
        };
        if f.t > ekf.time() {
            ekf.predict(f.t);
        }
        let age = ekf.time() - f.t;
        if age > self.cfg.gps_max_age {
            self.stale_fixes += 1;
            return;
        }
        // The fix is `age` old: carried forward with the estimated velocity
        // (position) and acceleration (velocity).
        let [vn, ve] = ekf.ned_velocity();
        ekf.fuse_position([ned.north + vn * age, ned.east + ve * age], pos_var);
        ekf.fuse_sog_cog(f.sog, f.cog, vel_var, age);
    }

    /// Starts the filter at a first fix, heading from the AHRS.
    fn start(&mut self, f: &GpsFix, pos: [f64; 2], pos_var: f64, vel_var: f64) {
        if !self.ahrs.is_initialised() {
            return;
        }
        let psi = self.ahrs.euler().2;
        let over_ground = if f.sog >= self.cfg.ekf.cog_min_speed {
            [f.sog * f.cog.cos(), f.sog * f.cog.sin()]
        } else {
            [0.0, 0.0]
        };
        // A hull with its propellers still moves with the water: with the
        // current estimated, its velocity through the water starts at zero
        // and what the GPS sees is current. Otherwise (propellers running,
        // or no current state) the GPS velocity is the body velocity.
        let unpowered = self.tau.iter().all(|f| f.abs() < 1e-6);
        let current = self.cfg.ekf.current_var0 > 0.0 && unpowered;
        let (vel, vel0_var) = if current {
            ([0.0, 0.0], STILL_WATER_VEL_VAR)
        } else {
            (
                ekf::ned_to_body(psi, over_ground),
                vel_var.max(f.sog * f.sog),
            )
        };
        let t = f.t.max(self.t);
        let mut ekf = Ekf::new(
            self.cfg.ekf,
            self.model,
            t,
            pos,
            psi,
            vel,
            (pos_var, INIT_HDG_VAR, vel0_var),
        );
        if current {
            ekf.set_current(over_ground, self.cfg.ekf.current_var0);
        }
        ekf.set_thrust(self.tau);
        self.ekf = Some(ekf);
    }

    /// The current estimate.
    pub fn estimate(&self) -> NavEstimate {
        let (phi, theta, yaw) = self.ahrs.euler();
        let w = self.ahrs.rate();
        let mut e = NavEstimate {
            t: self.t.max(0.0),
            phi,
            theta,
            psi: yaw,
            p: w.x,
            q: w.y,
            r: w.z,
            ..Default::default()
        };
        let Some(ekf) = &self.ekf else { return e };
        let x = ekf.state();
        let [vn, ve] = ekf.ned_velocity();
        e.t = ekf.time();
        e.valid = true;
        e.ned = Ned {
            north: x[st::X],
            east: x[st::Y],
            down: 0.0,
        };
        e.geo = self.frame.map(|f| {
            let g = f.to_geo(e.ned);
            Geo::new(g.lat_deg, g.lon_deg, self.last_alt)
        });
        e.psi = x[st::PSI];
        e.u = x[st::U];
        e.v = x[st::V];
        e.vel_n = vn;
        e.vel_e = ve;
        e.sog = vn.hypot(ve);
        e.cog = ve.atan2(vn).rem_euclid(std::f64::consts::TAU);
        [e.current_n, e.current_e] = ekf.current();
        let p = ekf.covariance();
        for (i, c) in e.cov_diag.iter_mut().enumerate() {
            *c = p[(i, i)];
        }
        e
    }

    /// The current health.
    pub fn health(&self) -> NavHealth {
        let t = self.t;
        let attitude_ok = self.ahrs.is_initialised() && self.ahrs.tilt_error() < 0.2;
        let mut h = NavHealth {
            t: t.max(0.0),
            attitude_ok,
            since_pos_fusion: f64::INFINITY,
            since_vel_fusion: f64::INFINITY,
            since_hdg_fusion: f64::INFINITY,
            bad_samples: self.bad_samples + self.stale_fixes,
            ..Default::default()
        };
        let Some(ekf) = &self.ekf else { return h };
        let since = |g: Group| {
            ekf.stats(g)
                .last_fused
                .map_or(f64::INFINITY, |tf| (t - tf).max(0.0))
        };
        let (pos, vel, hdg, acc) = (
            ekf.stats(Group::Position),
            ekf.stats(Group::Velocity),
            ekf.stats(Group::Heading),
            ekf.stats(Group::Accel),
        );
        let p = ekf.covariance();
        h.initialised = true;
        h.since_pos_fusion = since(Group::Position);
        h.since_vel_fusion = since(Group::Velocity);
        h.since_hdg_fusion = since(Group::Heading);
        h.position_usable = h.since_pos_fusion <= self.cfg.gps_timeout;
        h.velocity_ok = h.since_vel_fusion <= self.cfg.gps_timeout;
        h.heading_ok = self.ahrs.mag_valid() && hdg.rejecting_since.is_none();
        h.gps_glitching = pos.rejecting_since.is_some();
        h.pos_test_ratio = pos.test_ratio;
        h.vel_test_ratio = vel.test_ratio;
        h.hdg_test_ratio = hdg.test_ratio;
        h.acc_test_ratio = acc.test_ratio;
        h.pos_sd = (p[(st::X, st::X)] + p[(st::Y, st::Y)]).sqrt();
        h.vel_sd = (p[(st::U, st::U)] + p[(st::V, st::V)]).sqrt();
        h.hdg_sd = p[(st::PSI, st::PSI)].sqrt();
        h.gps_rejected = pos.rejected;
        h.pos_resets = pos.resets;
        h.hdg_resets = hdg.resets;
        h.vel_resets = vel.resets;
        h.numerical_faults = ekf.numerical_faults();
        h
    }
}

/// Why a navigator request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NavError {
    #[error("the origin cannot move once the filter has started")]
    OriginAfterStart,
    #[error("origin is not a valid WGS84 coordinate")]
    BadOrigin,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::FixType;
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const HOME: Geo = Geo::new(57.05, 9.92, 0.0);

    fn store() -> ParamStore {
        ParamStore::new([PARAMS])
    }

    /// A boat at rest at `at` (m north, east of HOME) heading `psi`: perfect
    /// IMU at 20 Hz, GPS with 3 m^2 noise at 5 Hz.
    struct Still {
        frame: LocalFrame,
        at: [f64; 2],
        psi: f64,
        rng: ChaCha8Rng,
        /// The water's velocity, which carries the still hull, m/s north, east.
        drift: [f64; 2],
    }

    impl Still {
        fn imu(&self, t: f64) -> Measurement {
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, self.psi);
            let (dec, inc, b) = (2.167f64.to_radians(), 70.883f64.to_radians(), 0.50432);
            let m_n = Vector3::new(
                b * inc.cos() * dec.cos(),
                b * inc.cos() * dec.sin(),
                b * inc.sin(),
            );
            Measurement::Imu(ImuSample {
                t,
                accel: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -9.82)),
                gyro: Vector3::zeros(),
                mag: q.inverse_transform_vector(&m_n),
            })
        }

        fn gps(&mut self, t: f64) -> Measurement {
            let n = Normal::new(0.0, 3f64.sqrt()).unwrap();
            let g = self.frame.to_geo(Ned {
                north: self.at[0] + self.drift[0] * t + n.sample(&mut self.rng),
                east: self.at[1] + self.drift[1] * t + n.sample(&mut self.rng),
                down: 0.0,
            });
            let [dn, de] = self.drift;
            let (sog, cog) = if dn.hypot(de) > 0.0 {
                (dn.hypot(de), de.atan2(dn).rem_euclid(std::f64::consts::TAU))
            } else {
                (0.05, 1.0)
            };
            Measurement::Gps(GpsFix {
                t,
                fix: FixType::Fix3d,
                lat_deg: g.lat_deg,
                lon_deg: g.lon_deg,
                alt_m: g.alt_m,
                sog,
                cog,
                satellites: 10,
                hdop: 1.0,
                h_acc: 1.7,
                v_acc: 3.0,
                speed_acc: 0.45,
            })
        }

        /// Runs from `t0` to `t1`, GPS on or off.
        fn run(&mut self, nav: &mut Navigator, t0: f64, t1: f64, gps: bool) {
            let mut k = (t0 * 20.0).round() as i64;
            while (k as f64) / 20.0 < t1 {
                k += 1;
                let t = k as f64 / 20.0;
                nav.handle(&self.imu(t));
                if gps && k % 4 == 0 {
                    let m = self.gps(t);
                    nav.handle(&m);
                }
            }
        }
    }

    fn still() -> Still {
        Still {
            frame: LocalFrame::new(HOME),
            at: [30.0, -20.0],
            psi: -2.0,
            rng: ChaCha8Rng::seed_from_u64(1),
            drift: [0.0, 0.0],
        }
    }

    #[test]
    fn a_drifting_still_hull_is_at_rest_in_the_water_and_the_drift_is_current() {
        let mut s = Still {
            drift: [0.2, -0.3],
            ..still()
        };
        let mut nav = Navigator::new(&store());
        s.run(&mut nav, 0.0, 90.0, true);
        let e = nav.estimate();
        assert!(e.valid);
        assert!(
            (e.current_n - 0.2).abs() < 0.05 && (e.current_e + 0.3).abs() < 0.05,
            "current {} {}",
            e.current_n,
            e.current_e
        );
        assert!(e.u.abs() < 0.05 && e.v.abs() < 0.05, "u {} v {}", e.u, e.v);
        assert!((e.vel_n - 0.2).abs() < 0.05 && (e.vel_e + 0.3).abs() < 0.05);
        // The position keeps up with the drift (the origin is the first fix).
        let truth = s.frame.to_ned(nav.frame.unwrap().to_geo(e.ned));
        let (tn, te) = (30.0 + 0.2 * 90.0, -20.0 - 0.3 * 90.0);
        let err = (truth.north - tn).hypot(truth.east - te);
        assert!(err < 1.0, "position error {err:.2} m");
    }

    #[test]
    fn params_are_valid_and_give_the_seed_defaults() {
        let cfg = NavConfig::from_params(&store());
        assert_eq!(cfg.ahrs.kp, 8.8f32 as f64);
        assert_eq!(cfg.ekf.r_pos, 3.0);
        assert_eq!(cfg.ekf.q[st::PSI], 1e-6f32 as f64);
        assert!(PARAMS.iter().all(|d| d.name.len() <= 16));
    }

    #[test]
    fn first_fix_sets_the_origin_and_the_estimate_converges() {
        let mut s = still();
        let mut nav = Navigator::new(&store());
        assert!(!nav.estimate().valid);
        assert!(!nav.health().position_usable);
        s.run(&mut nav, 0.0, 60.0, true);
        let origin = nav.origin().expect("origin from the first fix");
        let e = nav.estimate();
        assert!(e.valid);
        // The estimate is in the frame of the first fix; compare on the globe.
        let truth = s.frame.to_geo(Ned {
            north: 30.0,
            east: -20.0,
            down: 0.0,
        });
        // The origin is the first (noisy) fix of the boat.
        assert!(mission::geo::haversine_m(origin, truth) < 10.0);
        let err = mission::geo::haversine_m(e.geo.unwrap(), truth);
        assert!(err < 1.5, "error {err} m");
        assert!((e.psi + 2.0).abs() < 1e-3, "psi {}", e.psi);
        assert!(
            e.phi.abs() < 1e-3 && e.theta.abs() < 1e-3,
            "{} {}",
            e.phi,
            e.theta
        );
        assert!(e.sog < 0.1);
        let h = nav.health();
        assert!(h.position_usable && h.attitude_ok && h.heading_ok && h.velocity_ok);
        assert!(h.since_pos_fusion < 0.3);
        assert!(h.pos_sd > 0.0 && h.pos_sd < 1.5);
    }

    #[test]
    fn position_is_not_usable_past_the_timeout_and_returns_with_gps() {
        let mut s = still();
        let mut nav = Navigator::new(&store());
        s.run(&mut nav, 0.0, 30.0, true);
        s.run(&mut nav, 30.0, 34.9, false);
        assert!(nav.health().position_usable);
        s.run(&mut nav, 34.9, 35.3, false);
        let h = nav.health();
        assert!(!h.position_usable && h.since_pos_fusion > 5.0);
        assert_eq!(h.ekf_status_flags() & health::ekf_flags::POS_HORIZ_ABS, 0);
        s.run(&mut nav, 35.3, 36.0, true);
        assert!(nav.health().position_usable);
    }

    #[test]
    fn malformed_samples_are_counted_and_ignored() {
        let mut s = still();
        let mut nav = Navigator::new(&store());
        s.run(&mut nav, 0.0, 10.0, true);
        let before = nav.estimate();
        let Measurement::Gps(mut f) = s.gps(10.0) else {
            unreachable!()
        };
        f.lat_deg = 123.0;
        nav.handle(&Measurement::Gps(f));
        f.lat_deg = 57.05;
        f.sog = f64::NAN;
        nav.handle(&Measurement::Gps(f));
        let Measurement::Imu(mut i) = s.imu(10.0) else {
            unreachable!()
        };
        i.accel.x = f64::INFINITY;
        nav.handle(&Measurement::Imu(i));
        assert_eq!(nav.health().bad_samples, 3);
        assert_eq!(nav.estimate(), before);
        // A receiver without a fix gives no position (NaN, as the NMEA
        // reader does for empty fields): not a bad sample, nothing fused.
        let Measurement::Gps(mut none) = s.gps(10.0) else {
            unreachable!()
        };
        none.fix = crate::sensors::FixType::NoFix;
        none.lat_deg = f64::NAN;
        none.lon_deg = f64::NAN;
        none.alt_m = f64::NAN;
        nav.handle(&Measurement::Gps(none));
        assert_eq!(nav.health().bad_samples, 3);
        assert_eq!(nav.estimate(), before);
    }

    #[test]
    fn origin_is_fixed_once_the_filter_runs() {
        let mut s = still();
        let mut nav = Navigator::new(&store());
        assert_eq!(
            nav.set_origin(Geo::new(95.0, 0.0, 0.0)),
            Err(NavError::BadOrigin)
        );
        nav.set_origin(HOME).unwrap();
        s.run(&mut nav, 0.0, 2.0, true);
        assert_eq!(nav.origin(), Some(HOME));
        assert_eq!(nav.set_origin(HOME), Err(NavError::OriginAfterStart));
        // The estimate is now in the frame of HOME itself.
        let e = nav.estimate();
        assert!((e.ned.north - 30.0).abs() < 4.0 && (e.ned.east + 20.0).abs() < 4.0);
    }
}
