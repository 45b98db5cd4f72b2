//! The water and air around a boat: current (constant plus a slow seeded
//! variation), wind (mean plus gusts) and sea-state process noise entering as
//! a generalised force, the `E w` of the seed's eq. 6.1.
//!
//! Every random part is a first-order Gauss-Markov process
//! `w_k+1 = a w_k + sqrt(1 - a^2) sigma n_k`, `a = exp(-dt / T)`, so its
//! stationary standard deviation is `sigma` whatever the step, and its
//! correlation time `T` sets how slowly it varies.

use std::sync::Arc;

use autopilot::model::DOF;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::hull::Windage;
use crate::seabed::Seabed;

/// Density of air, kg/m^3.
pub const AIR_DENSITY: f64 = 1.225;

/// Water current over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentConfig {
    /// Mean current towards north and east, m/s.
    pub north_mps: f64,
    pub east_mps: f64,
    /// Standard deviation of the slow variation on each axis, m/s.
    pub variation_std_mps: f64,
    /// Correlation time of the variation, s.
    pub variation_time_s: f64,
}

/// Wind over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindConfig {
    /// Mean wind speed, m/s.
    pub speed_mps: f64,
    /// Direction the wind comes FROM, deg clockwise from north (meteorological).
    pub from_deg: f64,
    /// Gust standard deviation on the speed, m/s.
    pub gust_std_mps: f64,
    /// Gust correlation time, s.
    pub gust_time_s: f64,
}

/// Sea-state process noise: a generalised force per DOF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeaState {
    /// Standard deviation of the force on `[X, Y, K, M, N]`, N and N m.
    pub force_std: [f64; DOF],
    /// Correlation time, s (about a wave period).
    pub correlation_s: f64,
}

impl SeaState {
    /// Flat water: no process noise.
    pub const CALM: SeaState = SeaState {
        force_std: [0.0; DOF],
        correlation_s: 1.0,
    };
    /// Ripples in a harbour basin.
    pub const LIGHT: SeaState = SeaState {
        force_std: [0.3, 0.3, 0.02, 0.15, 0.03],
        correlation_s: 1.0,
    };
    /// Short chop on the fjord.
    pub const MODERATE: SeaState = SeaState {
        force_std: [1.0, 1.0, 0.06, 0.5, 0.1],
        correlation_s: 1.5,
    };
    /// As rough as this boat should be out in.
    pub const ROUGH: SeaState = SeaState {
        force_std: [2.0, 2.0, 0.15, 1.2, 0.2],
        correlation_s: 2.0,
    };

    /// A preset by name: `calm`, `light`, `moderate`, `rough`.
    pub fn by_name(name: &str) -> Option<SeaState> {
        match name {
            "calm" => Some(Self::CALM),
            "light" => Some(Self::LIGHT),
            "moderate" => Some(Self::MODERATE),
            "rough" => Some(Self::ROUGH),
            _ => None,
        }
    }
}

/// Everything about the surroundings of a boat.
#[derive(Debug, Clone)]
pub struct EnvironmentConfig {
    pub current: CurrentConfig,
    pub wind: WindConfig,
    pub sea_state: SeaState,
    /// The bottom, shared between boats (a grid can be large).
    pub seabed: Arc<Seabed>,
    /// Where the seabed's own origin lies in the boat's local frame
    /// (north, east), m: a fleet's boats share one frame, and a survey
    /// puts the seabed under its area rather than under the start.
    pub seabed_origin_ned: [f64; 2],
}

impl EnvironmentConfig {
    /// No current, no wind, flat water, the built-in harbour seabed.
    pub fn calm() -> Self {
        Self {
            current: CurrentConfig {
                north_mps: 0.0,
                east_mps: 0.0,
                variation_std_mps: 0.0,
                variation_time_s: 600.0,
            },
            wind: WindConfig {
                speed_mps: 0.0,
                from_deg: 0.0,
                gust_std_mps: 0.0,
                gust_time_s: 10.0,
            },
            sea_state: SeaState::CALM,
            seabed: Arc::new(Seabed::harbour()),
            seabed_origin_ned: [0.0; 2],
        }
    }

    /// Checks every number; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let c = &self.current;
        let w = &self.wind;
        let checks: [(&str, f64, bool); 10] = [
            ("current.north_mps", c.north_mps, true),
            ("current.east_mps", c.east_mps, true),
            ("current.variation_std_mps", c.variation_std_mps, false),
            ("current.variation_time_s", c.variation_time_s, false),
            ("wind.speed_mps", w.speed_mps, false),
            ("wind.from_deg", w.from_deg, true),
            ("wind.gust_std_mps", w.gust_std_mps, false),
            ("wind.gust_time_s", w.gust_time_s, false),
            (
                "sea_state.correlation_s",
                self.sea_state.correlation_s,
                false,
            ),
            (
                "sea_state.force_std",
                self.sea_state.force_std.iter().fold(0.0, |a, b| a.min(*b)),
                false,
            ),
        ];
        for (name, v, signed) in checks {
            if !v.is_finite() || (!signed && v < 0.0) {
                return Err(format!(
                    "{name}: must be a finite number{}, got {v}",
                    if signed { "" } else { " >= 0" }
                ));
            }
        }
        for (name, v) in [
            ("current.variation_time_s", c.variation_time_s),
            ("wind.gust_time_s", w.gust_time_s),
            ("sea_state.correlation_s", self.sea_state.correlation_s),
        ] {
            if v <= 0.0 {
                return Err(format!("{name}: must be positive, got {v}"));
            }
        }
        if self.sea_state.force_std.iter().any(|v| !v.is_finite()) {
            return Err("sea_state.force_std: must be finite".into());
        }
        Ok(())
    }
}

/// A stationary first-order Gauss-Markov process.
#[derive(Debug, Clone, Copy)]
struct GaussMarkov {
    a: f64,
    b: f64,
    x: f64,
}

impl GaussMarkov {
    fn new(std: f64, time_s: f64, dt: f64, rng: &mut ChaCha8Rng) -> Self {
        let a = (-dt / time_s).exp();
        let b = std * (1.0 - a * a).sqrt();
        // Start from the stationary distribution.
        let x = if std > 0.0 {
            std * rng.sample::<f64, _>(StandardNormal)
        } else {
            0.0
        };
        Self { a, b, x }
    }

    fn step(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        if self.b > 0.0 {
            self.x = self.a * self.x + self.b * rng.sample::<f64, _>(StandardNormal);
        }
        self.x
    }
}

/// The environment of one boat, stepped with the boat.
#[derive(Debug, Clone)]
pub struct Environment {
    pub cfg: EnvironmentConfig,
    rng: ChaCha8Rng,
    current: [GaussMarkov; 2],
    gust: GaussMarkov,
    waves: [GaussMarkov; DOF],
    /// Current now, m/s north and east.
    current_ned: [f64; 2],
    /// Wind velocity over ground now (the way the air moves), m/s north, east.
    wind_ned: [f64; 2],
    /// Sea-state force now, N and N m.
    wave_tau: [f64; DOF],
}

impl Environment {
    /// `dt` is the step it will be advanced by, s; `rng` its own stream.
    pub fn new(cfg: EnvironmentConfig, dt: f64, mut rng: ChaCha8Rng) -> Self {
        let c = cfg.current;
        let current = [
            GaussMarkov::new(c.variation_std_mps, c.variation_time_s, dt, &mut rng),
            GaussMarkov::new(c.variation_std_mps, c.variation_time_s, dt, &mut rng),
        ];
        let gust = GaussMarkov::new(cfg.wind.gust_std_mps, cfg.wind.gust_time_s, dt, &mut rng);
        let s = cfg.sea_state;
        let waves = s
            .force_std
            .map(|std| GaussMarkov::new(std, s.correlation_s, dt, &mut rng));
        let mut env = Self {
            cfg,
            rng,
            current,
            gust,
            waves,
            current_ned: [0.0; 2],
            wind_ned: [0.0; 2],
            wave_tau: [0.0; DOF],
        };
        env.update_outputs();
        env
    }

    fn update_outputs(&mut self) {
        let c = self.cfg.current;
        self.current_ned = [
            c.north_mps + self.current[0].x,
            c.east_mps + self.current[1].x,
        ];
        let speed = (self.cfg.wind.speed_mps + self.gust.x).max(0.0);
        let (s, co) = self.cfg.wind.from_deg.to_radians().sin_cos();
        // Air moves opposite to where it comes from.
        self.wind_ned = [-speed * co, -speed * s];
        for (t, w) in self.wave_tau.iter_mut().zip(&self.waves) {
            *t = w.x;
        }
    }

    /// Advances the random processes by one step.
    pub fn step(&mut self) {
        for p in &mut self.current {
            p.step(&mut self.rng);
        }
        self.gust.step(&mut self.rng);
        for w in &mut self.waves {
            w.step(&mut self.rng);
        }
        self.update_outputs();
    }

    /// Current now, m/s towards north and east.
    pub fn current_ned(&self) -> [f64; 2] {
        self.current_ned
    }

    /// Wind velocity now (where the air goes), m/s north and east.
    pub fn wind_ned(&self) -> [f64; 2] {
        self.wind_ned
    }

    /// Environmental generalised force on the boat, N and N m: the wind's
    /// drag in the body frame (zero in still air, see below), plus the
    /// sea-state force.
    /// `psi` heading (rad); `v_ground_body` the boat's velocity over ground in
    /// the body frame, m/s.
    pub fn force(&self, windage: &Windage, psi: f64, v_ground_body: [f64; 2]) -> [f64; DOF] {
        let (s, c) = psi.sin_cos();
        let w = self.wind_ned;
        // Air velocity relative to the boat, in the body frame (level approx.).
        let ax = c * w[0] + s * w[1] - v_ground_body[0];
        let ay = -s * w[0] + c * w[1] - v_ground_body[1];
        // The seed identified D in still air, so D already holds the air drag
        // of the boat's own motion: the wind adds only the difference between
        // drag in the moving air and drag in still air.
        let (sx, sy) = (-v_ground_body[0], -v_ground_body[1]);
        let q = 0.5 * AIR_DENSITY;
        let fx = q * windage.cx * windage.frontal_area_m2 * (ax * ax.abs() - sx * sx.abs());
        let fy = q * windage.cy * windage.lateral_area_m2 * (ay * ay.abs() - sy * sy.abs());
        let mut tau = self.wave_tau;
        tau[0] += fx;
        tau[1] += fy;
        // Moment of a side force applied at (x_cp, 0, z_cp): K = -z F_y, N = x F_y.
        tau[2] += -windage.z_cp_m * fy;
        tau[4] += windage.x_cp_m * fy;
        tau
    }

    /// Water depth below the surface at a local position, m.
    pub fn water_depth(&self, north: f64, east: f64) -> f64 {
        let [n0, e0] = self.cfg.seabed_origin_ned;
        self.cfg.seabed.depth_at(north - n0, east - e0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gauss_markov_keeps_its_variance_and_correlation() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let dt = 0.1;
        let mut p = GaussMarkov::new(2.0, 1.0, dt, &mut rng);
        let n = 200_000;
        let (mut s2, mut lag) = (0.0, 0.0);
        let mut prev = p.x;
        for _ in 0..n {
            let x = p.step(&mut rng);
            s2 += x * x;
            lag += x * prev;
            prev = x;
        }
        let var = s2 / n as f64;
        assert!((var - 4.0).abs() < 0.2, "var {var}");
        let rho = lag / s2;
        assert!((rho - (-dt / 1.0f64).exp()).abs() < 0.02, "rho {rho}");
    }

    #[test]
    fn wind_from_north_pushes_a_north_facing_boat_back() {
        let mut cfg = EnvironmentConfig::calm();
        cfg.wind.speed_mps = 5.0;
        let env = Environment::new(cfg, 0.01, ChaCha8Rng::seed_from_u64(1));
        let tau = env.force(&Windage::AAUSHIP, 0.0, [0.0, 0.0]);
        let want = -0.5 * AIR_DENSITY * 0.9 * 0.04 * 25.0;
        assert!((tau[0] - want).abs() < 1e-12, "{tau:?}");
        assert_eq!(tau[1], 0.0);
        // In still air a moving boat gets no extra force (D holds it).
        let env = Environment::new(
            EnvironmentConfig::calm(),
            0.01,
            ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(env.force(&Windage::AAUSHIP, 0.3, [1.5, 0.2]), [0.0; 5]);
        // Abeam: the wind from the east pushes west, to port, and heels.
        let mut cfg = EnvironmentConfig::calm();
        cfg.wind.speed_mps = 5.0;
        cfg.wind.from_deg = 90.0;
        let env = Environment::new(cfg, 0.01, ChaCha8Rng::seed_from_u64(1));
        let tau = env.force(&Windage::AAUSHIP, 0.0, [0.0, 0.0]);
        assert!(tau[1] < 0.0 && tau[2] < 0.0 && tau[4] < 0.0, "{tau:?}");
    }

    #[test]
    fn constant_current_without_variation_is_exact() {
        let mut cfg = EnvironmentConfig::calm();
        cfg.current.north_mps = 0.3;
        let mut env = Environment::new(cfg, 0.01, ChaCha8Rng::seed_from_u64(1));
        for _ in 0..100 {
            env.step();
        }
        assert_eq!(env.current_ned(), [0.3, 0.0]);
    }

    #[test]
    fn bad_numbers_are_refused_by_name() {
        let mut cfg = EnvironmentConfig::calm();
        cfg.wind.gust_std_mps = -1.0;
        assert!(cfg.validate().unwrap_err().starts_with("wind.gust_std_mps"));
        let mut cfg = EnvironmentConfig::calm();
        cfg.current.north_mps = f64::NAN;
        assert!(cfg.validate().unwrap_err().starts_with("current.north_mps"));
    }
}
