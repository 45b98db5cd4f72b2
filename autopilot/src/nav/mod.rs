//! Navigation: where the boat is, how it is moving, and how far to trust it.
//!
//! - [`ahrs`]: Mahony complementary filter, attitude and magnetic heading at the IMU rate.
//! - [`ekf`]: the seed's 15-state EKF on the vessel model, fusing GPS, heading and accelerometer.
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
        0.01,
        "process noise u, v per 0.05 s",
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
        let e = &mut cfg.ekf;
        e.r_pos = g("EK_POS_VAR");
        e.r_hdg = g("EK_HDG_VAR");
        e.r_vel = g("EK_VEL_VAR");
        e.r_acc = g("EK_ACC_VAR");
        let groups: [(&[usize], &str); 6] = [
            (&[st::X, st::Y], "EK_Q_POS"),
            (&[st::PHI, st::THETA], "EK_Q_ATT"),
            (&[st::PSI], "EK_Q_HDG"),
            (&[st::U, st::V], "EK_Q_VEL"),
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
        Self {
            cfg,
            model: VesselMatrices::aauship(),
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
        let motion = self.ekf.as_ref().map(|e| {
            let x = e.state();
            BodyMotion {
                u: x[st::U],
                v: x[st::V],
                u_dot: x[st::U_DOT],
                v_dot: x[st::V_DOT],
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
        // The fix is `age` old: carry it forward with the estimated velocity.
        let [vn, ve] = ekf.ned_velocity();
        ekf.fuse_position([ned.north + vn * age, ned.east + ve * age], pos_var);
        ekf.fuse_sog_cog(f.sog, f.cog, vel_var);
    }

    /// Starts the filter at a first fix, heading from the AHRS.
    fn start(&mut self, f: &GpsFix, pos: [f64; 2], pos_var: f64, vel_var: f64) {
        if !self.ahrs.is_initialised() {
            return;
        }
        let psi = self.ahrs.euler().2;
        let vel = if f.sog >= self.cfg.ekf.cog_min_speed {
            let beta = f.cog - psi;
            [f.sog * beta.cos(), f.sog * beta.sin()]
        } else {
            [0.0, 0.0]
        };
        let t = f.t.max(self.t);
        let mut ekf = Ekf::new(
            self.cfg.ekf,
            self.model,
            t,
            pos,
            psi,
            vel,
            (pos_var, INIT_HDG_VAR, vel_var.max(f.sog * f.sog)),
        );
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
