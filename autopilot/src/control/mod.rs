//! Control: from a desired heading and surge speed to propeller commands.
//!
//! - [`heading`]: heading autopilot (reference model, PID, feed-forward) -> yaw moment N;
//! - [`speed`]: speed controller (surge feed-forward + PI) -> surge force X;
//! - [`allocation`]: X and N -> the two main propellers, keeping yaw authority;
//! - [`plant`]: the model numbers the three use;
//! - [`angle`]: wrap-safe angle arithmetic.
//!
//! The saturation the allocation reports is fed back to both controllers on
//! the next step, for anti-windup.

pub mod allocation;
pub mod angle;
pub mod heading;
pub mod plant;
pub mod speed;

use crate::guidance::NavState;
use crate::params::{ParamDef, ParamStore};
use allocation::{allocate, Allocation, Saturation};
use heading::{HeadingCtl, HeadingGains};
use plant::Plant;
use speed::{SpeedCtl, SpeedGains};

/// Parameters of the heading and speed controllers.
pub const PARAMS: &[ParamDef] = &[
    ParamDef::real(
        "HDG_P",
        "N.m/rad",
        0.0,
        5.0,
        0.3,
        "Heading PID proportional gain",
    ),
    ParamDef::real(
        "HDG_I",
        "N.m/rad/s",
        0.0,
        1.0,
        0.03,
        "Heading PID integral gain",
    ),
    ParamDef::real(
        "HDG_D",
        "N.m.s/rad",
        0.0,
        5.0,
        0.7,
        "Heading PID gain on yaw-rate error",
    ),
    ParamDef::real(
        "HDG_IMAX",
        "N.m",
        0.0,
        1.0,
        0.05,
        "Largest yaw moment the heading integrator holds",
    ),
    ParamDef::real(
        "HDG_REF_WN",
        "rad/s",
        0.05,
        5.0,
        0.5,
        "Heading reference model natural frequency",
    ),
    ParamDef::real(
        "HDG_REF_ZETA",
        "",
        0.3,
        2.0,
        1.0,
        "Heading reference model damping ratio",
    ),
    ParamDef::real(
        "ATC_STR_RAT_MAX",
        "deg/s",
        1.0,
        180.0,
        15.0,
        "Yaw-rate limit of the heading reference",
    ),
    ParamDef::real(
        "ATC_STR_ACC_MAX",
        "deg/s/s",
        0.5,
        360.0,
        6.0,
        "Yaw-acceleration limit of the heading reference",
    ),
    ParamDef::real(
        "ATC_SPEED_P",
        "N.s/m",
        0.0,
        50.0,
        5.0,
        "Speed PI proportional gain",
    ),
    ParamDef::real(
        "ATC_SPEED_I",
        "N/m",
        0.0,
        20.0,
        0.5,
        "Speed PI integral gain",
    ),
    ParamDef::real(
        "ATC_SPEED_IMAX",
        "N",
        0.0,
        20.0,
        2.0,
        "Largest surge force the speed integrator holds",
    ),
    ParamDef::real(
        "ATC_ACCEL_MAX",
        "m/s/s",
        0.01,
        2.0,
        0.1,
        "Acceleration limit of the speed reference",
    ),
];

pub fn heading_gains(p: &ParamStore) -> HeadingGains {
    HeadingGains {
        kp: p.get("HDG_P") as f64,
        ki: p.get("HDG_I") as f64,
        kd: p.get("HDG_D") as f64,
        i_max: p.get("HDG_IMAX") as f64,
        ref_wn: p.get("HDG_REF_WN") as f64,
        ref_zeta: p.get("HDG_REF_ZETA") as f64,
        rate_max: (p.get("ATC_STR_RAT_MAX") as f64).to_radians(),
        accel_max: (p.get("ATC_STR_ACC_MAX") as f64).to_radians(),
    }
}

pub fn speed_gains(p: &ParamStore) -> SpeedGains {
    SpeedGains {
        kp: p.get("ATC_SPEED_P") as f64,
        ki: p.get("ATC_SPEED_I") as f64,
        i_max: p.get("ATC_SPEED_IMAX") as f64,
        accel_max: p.get("ATC_ACCEL_MAX") as f64,
    }
}

/// Heading and speed control with allocation, one boat.
#[derive(Debug, Clone)]
pub struct Controller {
    plant: Plant,
    heading: HeadingCtl,
    speed: SpeedCtl,
    last_sat: Saturation,
}

impl Controller {
    pub fn new(plant: Plant, params: &ParamStore) -> Self {
        Self {
            plant,
            heading: HeadingCtl::new(heading_gains(params), plant),
            speed: SpeedCtl::new(speed_gains(params), plant),
            last_sat: Saturation::default(),
        }
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Re-reads the gains (after a parameter change); state is kept.
    pub fn apply_params(&mut self, params: &ParamStore) {
        self.heading.gains = heading_gains(params);
        self.speed.gains = speed_gains(params);
    }

    /// Starts both references at the boat's present state: a mode change
    /// never kicks the propellers.
    pub fn reset(&mut self, nav: &NavState) {
        self.heading.reset(nav.psi, nav.r);
        self.speed.reset(nav.u);
        self.last_sat = Saturation::default();
    }

    /// The heading reference being tracked, rad.
    pub fn heading_reference(&self) -> f64 {
        self.heading.reference().psi
    }

    /// One control step of `dt` s towards `heading` (rad) and `speed` (m/s).
    pub fn step(&mut self, dt: f64, nav: &NavState, heading: f64, speed: f64) -> Allocation {
        let n = self
            .heading
            .step(dt, heading, nav.psi, nav.r, self.last_sat.yaw);
        let x = self.speed.step(dt, speed, nav.u, self.last_sat.surge);
        let a = allocate(&self.plant, x, n);
        self.last_sat = a.saturation;
        a
    }
}
