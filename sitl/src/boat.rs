//! One simulated boat: hull dynamics, environment, battery and sensors,
//! advanced together by [`SimBoat::step`] on the boat's own clock.
//!
//! Per step: PWM -> bollard map -> thruster limits -> motor lag -> RK4 of the
//! 5-DOF body with wind and sea-state forces and the current; then the
//! battery, then every sensor that is due. Nothing is allocated per step;
//! each random source has its own seeded stream ([`crate::sensors::stream`]).

use autopilot::model::{DOF, THRUSTERS};
use autopilot::sensors::{ActuatorCommand, Measurement};
use mission::geo::{Geo, LocalFrame, Ned};

use crate::environment::{Environment, EnvironmentConfig};
use crate::hull::Hull;
use crate::sensors::battery::{BankTruth, BatteryPack};
use crate::sensors::{rng_for, stream, SensorConfig, Sensors};
use crate::vessel::{rotation_b_to_n, Vessel};

/// Where and how a boat starts: local position (m from home), attitude (rad)
/// and velocity relative to the water (m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InitialState {
    pub x: f64,
    pub y: f64,
    pub phi: f64,
    pub theta: f64,
    pub psi: f64,
    pub u: f64,
    pub v: f64,
    pub p: f64,
    pub q: f64,
    pub r: f64,
}

/// Everything that defines one simulated boat.
#[derive(Debug, Clone)]
pub struct SimConfig {
    pub hull: Hull,
    pub environment: EnvironmentConfig,
    pub sensors: SensorConfig,
    /// Origin of the local frame (x north, y east, m).
    pub home: Geo,
    pub initial: InitialState,
    /// Integration step, s; at most 0.01 (100 Hz).
    pub dt: f64,
    pub seed: u64,
}

impl SimConfig {
    /// The seed's boat with default sensors in calm water, at rest at home
    /// heading north.
    pub fn aauship(home: Geo, seed: u64) -> Self {
        Self {
            hull: Hull::aauship(),
            environment: EnvironmentConfig::calm(),
            sensors: SensorConfig::default(),
            home,
            initial: InitialState::default(),
            dt: 0.01,
            seed,
        }
    }
}

/// Why a boat could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("dt: must be in 0.0001..=0.01 s (at least 100 Hz), got {0}")]
    Step(f64),
    #[error("home: {0}")]
    Home(String),
    #[error("hull: {0}")]
    Hull(String),
    #[error("environment.{0}")]
    Environment(String),
    #[error("sensors.{0}")]
    Sensors(String),
    #[error("initial.{0}: must be finite, and |phi|, |theta| below 60 deg")]
    Initial(&'static str),
}

/// The true state of a boat at one instant (what the sensors see, before noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Sim time, s.
    pub t: f64,
    /// `[x, y, phi, theta, psi]`: m north and east of home, rad. `psi` is not
    /// wrapped (it counts turns).
    pub eta: [f64; DOF],
    /// `[u, v, p, q, r]` relative to the water, m/s and rad/s.
    pub nu: [f64; DOF],
    /// Its time derivative, m/s^2 and rad/s^2.
    pub nu_dot: [f64; DOF],
    /// Generalised thrust force applied (after the lag), N and N m.
    pub tau: [f64; DOF],
    /// Delivered thrust per thruster, N, in the order of `ActuatorCommand::pwm`.
    pub thrust_n: [f64; THRUSTERS],
    pub geo: Geo,
    /// Velocity over ground (water velocity plus current), m/s north, east.
    pub v_ground_ned: [f64; 2],
    /// Speed (m/s) and course (rad, 0..2 pi from north) over ground.
    pub sog: f64,
    pub cog: f64,
    /// Current now, m/s north and east.
    pub current_ned: [f64; 2],
    /// Water depth below the surface at the boat, m.
    pub water_depth_m: f64,
    /// True state of both battery banks.
    pub battery: [BankTruth; 2],
}

/// One simulated boat.
#[derive(Debug, Clone)]
pub struct SimBoat {
    cfg: SimConfig,
    frame: LocalFrame,
    vessel: Vessel,
    env: Environment,
    battery: BatteryPack,
    sensors: Sensors,
    truth: Truth,
    steps: u64,
}

impl SimBoat {
    /// Checks the configuration and builds the boat; the error names the bad
    /// field.
    pub fn new(cfg: SimConfig) -> Result<Self, SimError> {
        if !(cfg.dt.is_finite() && (1e-4..=0.01 + 1e-12).contains(&cfg.dt)) {
            return Err(SimError::Step(cfg.dt));
        }
        cfg.hull
            .model
            .validate()
            .map_err(|e| SimError::Hull(e.to_string()))?;
        if !(cfg.hull.motor_lag_s.is_finite() && cfg.hull.motor_lag_s >= 0.0) {
            return Err(SimError::Hull("field `motor_lag_s`: must be >= 0".into()));
        }
        Geo::checked(cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
            .map_err(|e| SimError::Home(e.to_string()))?;
        cfg.environment.validate().map_err(SimError::Environment)?;
        cfg.sensors.validate(cfg.dt).map_err(SimError::Sensors)?;
        let i = cfg.initial;
        for (name, v) in [
            ("x", i.x),
            ("y", i.y),
            ("phi", i.phi),
            ("theta", i.theta),
            ("psi", i.psi),
            ("u", i.u),
            ("v", i.v),
            ("p", i.p),
            ("q", i.q),
            ("r", i.r),
        ] {
            let tilt = name == "phi" || name == "theta";
            if !v.is_finite() || (tilt && v.abs() >= 60f64.to_radians()) {
                return Err(SimError::Initial(name));
            }
        }
        let mut vessel = Vessel::new(&cfg.hull);
        vessel.eta = [i.x, i.y, i.phi, i.theta, i.psi];
        vessel.nu = [i.u, i.v, i.p, i.q, i.r];
        let env = Environment::new(
            cfg.environment.clone(),
            cfg.dt,
            rng_for(cfg.seed, stream::ENVIRONMENT),
        );
        let mut battery_rng = rng_for(cfg.seed, stream::BATTERY_PACK);
        let battery = BatteryPack::new(cfg.sensors.battery.clone(), &mut battery_rng);
        let sensors = Sensors::new(&cfg.sensors, cfg.home, cfg.seed);
        let frame = LocalFrame::new(cfg.home);
        let truth = Truth {
            t: 0.0,
            eta: vessel.eta,
            nu: vessel.nu,
            nu_dot: [0.0; DOF],
            tau: [0.0; DOF],
            thrust_n: [0.0; THRUSTERS],
            geo: cfg.home,
            v_ground_ned: [0.0; 2],
            sog: 0.0,
            cog: 0.0,
            current_ned: [0.0; 2],
            water_depth_m: 0.0,
            battery: battery.truth(),
        };
        let mut boat = Self {
            cfg,
            frame,
            vessel,
            env,
            battery,
            sensors,
            truth,
            steps: 0,
        };
        boat.update_truth(0.0);
        Ok(boat)
    }

    fn ground_velocity(&self) -> [f64; 2] {
        let [_, _, phi, theta, psi] = self.vessel.eta;
        let r = rotation_b_to_n(phi, theta, psi);
        let [u, v, ..] = self.vessel.nu;
        let c = self.env.current_ned();
        [
            r[0][0] * u + r[0][1] * v + c[0],
            r[1][0] * u + r[1][1] * v + c[1],
        ]
    }

    fn update_truth(&mut self, t: f64) {
        let v = &self.vessel;
        let vg = self.ground_velocity();
        let t_ = &mut self.truth;
        t_.t = t;
        t_.eta = v.eta;
        t_.nu = v.nu;
        t_.nu_dot = v.nu_dot;
        t_.tau = v.tau_thrust;
        t_.thrust_n = v.thrust_n;
        t_.v_ground_ned = vg;
        t_.sog = vg[0].hypot(vg[1]);
        t_.cog = vg[1].atan2(vg[0]).rem_euclid(std::f64::consts::TAU);
        t_.current_ned = self.env.current_ned();
        t_.water_depth_m = self.env.water_depth(v.eta[0], v.eta[1]);
        t_.battery = self.battery.truth();
        t_.geo = self.frame.to_geo(Ned {
            north: v.eta[0],
            east: v.eta[1],
            down: 0.0,
        });
    }

    /// Advances by one dt with this command held; appends the measurements
    /// whose delivery time has come (in time order; a GPS fix is delivered
    /// `latency` after its time of validity).
    pub fn step(&mut self, cmd: &ActuatorCommand, out: &mut Vec<Measurement>) {
        let cmd = cmd.sanitized();
        let model = self.vessel.model();
        let mut thrust_cmd = [0.0; THRUSTERS];
        for (i, f) in thrust_cmd.iter_mut().enumerate() {
            *f = model.thruster_force(i, cmd.pwm[i]);
        }
        // Wind sees the velocity over ground in the body frame (level).
        let vg = self.ground_velocity();
        let psi = self.vessel.eta[4];
        let (s, c) = psi.sin_cos();
        let vg_body = [c * vg[0] + s * vg[1], -s * vg[0] + c * vg[1]];
        let tau_env = self.env.force(&self.cfg.hull.windage, psi, vg_body);
        let current = self.env.current_ned();
        self.vessel
            .step(self.cfg.dt, &thrust_cmd, &tau_env, current);
        self.env.step();
        self.battery
            .step(self.cfg.dt, &self.vessel.thrust_n, self.vessel.nu[0]);
        self.steps += 1;
        // Time as steps * dt: no drift from summing.
        let t = self.steps as f64 * self.cfg.dt;
        self.update_truth(t);
        self.sensors.sample(&self.truth, out);
    }

    pub fn time(&self) -> f64 {
        self.truth.t
    }

    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// To schedule faults mid-run.
    pub fn sensors_mut(&mut self) -> &mut Sensors {
        &mut self.sensors
    }

    pub fn environment_mut(&mut self) -> &mut Environment {
        &mut self.env
    }

    /// The local frame of `home`.
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_configurations_are_refused_by_field() {
        let home = Geo::new(57.0, 10.0, 0.0);
        let mut c = SimConfig::aauship(home, 1);
        c.dt = 0.02;
        assert_eq!(SimBoat::new(c).unwrap_err(), SimError::Step(0.02));
        let mut c = SimConfig::aauship(home, 1);
        c.home.lat_deg = 95.0;
        assert!(matches!(SimBoat::new(c), Err(SimError::Home(_))));
        let mut c = SimConfig::aauship(home, 1);
        c.sensors.imu.rate_hz = 200.0;
        let e = SimBoat::new(c).unwrap_err().to_string();
        assert!(e.starts_with("sensors.imu.rate_hz"), "{e}");
        let mut c = SimConfig::aauship(home, 1);
        c.sensors.gps.rate_hz = 20.0;
        let e = SimBoat::new(c).unwrap_err().to_string();
        assert!(e.starts_with("sensors.gps.rate_hz"), "{e}");
        let mut c = SimConfig::aauship(home, 1);
        c.initial.phi = f64::NAN;
        assert_eq!(SimBoat::new(c).unwrap_err(), SimError::Initial("phi"));
        let mut c = SimConfig::aauship(home, 1);
        c.hull.model.d[1][1] = 0.0;
        let e = SimBoat::new(c).unwrap_err().to_string();
        assert!(e.contains("d[1][1]"), "{e}");
    }

    #[test]
    fn truth_follows_the_boat_and_the_clock_does_not_drift() {
        let home = Geo::new(57.0, 10.0, 0.0);
        let mut c = SimConfig::aauship(home, 1);
        c.environment.current.east_mps = 0.5;
        let mut boat = SimBoat::new(c).unwrap();
        let mut out = Vec::new();
        for _ in 0..100_000 {
            out.clear();
            boat.step(&ActuatorCommand::mains(110.0, 110.0), &mut out);
        }
        let t = boat.truth();
        assert_eq!(t.t, 1000.0);
        let back = boat.frame().to_ned(t.geo);
        assert!((back.north - t.eta[0]).abs() < 1e-6 && (back.east - t.eta[1]).abs() < 1e-6);
        // Over ground: the water speed north plus the current east.
        assert!((t.v_ground_ned[1] - 0.5).abs() < 1e-6);
        assert!((t.sog - t.nu[0].hypot(0.5)).abs() < 1e-3, "{}", t.sog);
        assert!(t.cog > 0.0 && t.cog < std::f64::consts::FRAC_PI_2);
        assert!(t.water_depth_m > 0.0);
    }
}
