//! Single-beam echosounder (app. E): range along the hull's vertical axis from
//! the transducer to the true seabed, so it reads long when the boat rolls or
//! pitches, as a real hull-mounted transducer does.

use autopilot::sensors::DepthSample;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{check_non_negative, check_rate, in_window, Schedule};
use crate::boat::Truth;

/// Echosounder settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EchosounderConfig {
    /// Pings per second.
    pub rate_hz: f64,
    /// Depth of the transducer below the surface, m.
    pub transducer_depth_m: f64,
    /// Noise: a constant part (m) and a part proportional to range (fraction).
    pub noise_std_m: f64,
    pub noise_fraction: f64,
    /// Shortest and longest range with a bottom echo, m.
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// No echo (aerated water, a fault) in `[start, end)`, s.
    pub dropouts: Vec<(f64, f64)>,
}

impl Default for EchosounderConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            transducer_depth_m: 0.1,
            noise_std_m: 0.02,
            noise_fraction: 0.002,
            min_range_m: 0.3,
            max_range_m: 100.0,
            dropouts: Vec::new(),
        }
    }
}

impl EchosounderConfig {
    pub fn validate(&self, dt: f64) -> Result<(), String> {
        check_rate("echosounder.rate_hz", self.rate_hz, 0.1, 100.0, dt)?;
        check_non_negative("echosounder.transducer_depth_m", self.transducer_depth_m)?;
        check_non_negative("echosounder.noise_std_m", self.noise_std_m)?;
        check_non_negative("echosounder.noise_fraction", self.noise_fraction)?;
        check_non_negative("echosounder.min_range_m", self.min_range_m)?;
        if !(self.max_range_m.is_finite() && self.max_range_m > self.min_range_m) {
            return Err(format!(
                "echosounder.max_range_m: must exceed min_range_m, got {}",
                self.max_range_m
            ));
        }
        Ok(())
    }
}

/// The echosounder.
#[derive(Debug, Clone)]
pub struct Echosounder {
    pub cfg: EchosounderConfig,
    schedule: Schedule,
    rng: ChaCha8Rng,
}

impl Echosounder {
    pub fn new(cfg: EchosounderConfig, rng: ChaCha8Rng) -> Self {
        Self {
            schedule: Schedule::new(cfg.rate_hz),
            cfg,
            rng,
        }
    }

    /// The true range the beam would see now, m (before noise and limits).
    pub fn true_range(&self, truth: &Truth) -> f64 {
        let below = (truth.water_depth_m - self.cfg.transducer_depth_m).max(0.0);
        let tilt = truth.eta[2].cos() * truth.eta[3].cos();
        below / tilt.max(0.1)
    }

    /// A ping if one is due at `truth.t`.
    pub fn sample(&mut self, truth: &Truth) -> Option<DepthSample> {
        if !self.schedule.due(truth.t) {
            return None;
        }
        let n: f64 = self.rng.sample(StandardNormal);
        let range = self.true_range(truth);
        let sd = self.cfg.noise_std_m.hypot(self.cfg.noise_fraction * range);
        let measured = range + sd * n;
        let echo = !in_window(&self.cfg.dropouts, truth.t, |w| *w)
            && range >= self.cfg.min_range_m
            && range <= self.cfg.max_range_m;
        Some(DepthSample {
            t: truth.t,
            depth_m: echo.then_some(measured.max(0.0)),
        })
    }
}
