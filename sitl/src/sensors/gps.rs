//! GNSS receiver: position with the seed's variances, speed and course over
//! ground, fix type, satellites, HDOP, a latency between the time of validity
//! and delivery, and scheduled outages and position offsets.

use std::collections::VecDeque;

use autopilot::sensors::{FixType, GpsFix, Measurement};
use mission::geo::{Geo, LocalFrame, Ned};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{check_non_negative, check_rate, in_window, Schedule};
use crate::boat::Truth;

/// GNSS receiver settings and fault schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct GpsConfig {
    /// Solutions per second, 1..10.
    pub rate_hz: f64,
    /// Delay from a fix's time of validity to its delivery, s.
    pub latency_s: f64,
    /// Position noise variance north and east, m^2. Default 3 m^2 per axis,
    /// the seed's filter value (SPEC section 4); [`GpsConfig::seed_measured`]
    /// uses the measured 5.3135 / 0.5938 m^2.
    pub position_var_m2: [f64; 2],
    /// Altitude noise variance, m^2.
    pub altitude_var_m2: f64,
    /// Velocity noise variance per horizontal axis (north, east), (m/s)^2.
    /// Default 0.2, the seed's filter value for u and v derived from SOG/COG
    /// (eq. 6.69), so SOG and COG are consistent with what the filter expects.
    pub velocity_var: f64,
    /// Correlation time of the position error, s; 0 for white noise. Real
    /// receivers wander slowly; the seed's variances are of that wander.
    pub position_correlation_s: f64,
    /// Reported fix type, satellites and HDOP while the receiver has a fix.
    pub fix: FixType,
    pub satellites: u8,
    pub hdop: f64,
    /// No fix at all with a time of validity in `[start, end)`, s.
    pub outages: Vec<(f64, f64)>,
    /// `(start, end, north_m, east_m)`: position shifted in `[start, end)`.
    pub offsets: Vec<(f64, f64, f64, f64)>,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            latency_s: 0.1,
            position_var_m2: [3.0, 3.0],
            altitude_var_m2: 9.0,
            velocity_var: 0.2,
            position_correlation_s: 0.0,
            fix: FixType::Fix3d,
            satellites: 10,
            hdop: 1.0,
            outages: Vec::new(),
            offsets: Vec::new(),
        }
    }
}

impl GpsConfig {
    /// The variances measured on the seed's boat at a poor site (app. D).
    pub fn seed_measured() -> Self {
        Self {
            position_var_m2: [5.3135, 0.5938],
            ..Self::default()
        }
    }

    pub fn validate(&self, dt: f64) -> Result<(), String> {
        check_rate("gps.rate_hz", self.rate_hz, 1.0, 10.0, dt)?;
        check_non_negative("gps.latency_s", self.latency_s)?;
        if self.latency_s > 5.0 {
            return Err(format!(
                "gps.latency_s: at most 5 s, got {}",
                self.latency_s
            ));
        }
        check_non_negative("gps.position_var_m2[0]", self.position_var_m2[0])?;
        check_non_negative("gps.position_var_m2[1]", self.position_var_m2[1])?;
        check_non_negative("gps.altitude_var_m2", self.altitude_var_m2)?;
        check_non_negative("gps.velocity_var", self.velocity_var)?;
        check_non_negative("gps.position_correlation_s", self.position_correlation_s)?;
        check_non_negative("gps.hdop", self.hdop)?;
        for (i, &(a, b)) in self.outages.iter().enumerate() {
            if a.is_nan() || b.is_nan() || b < a {
                return Err(format!(
                    "gps.outages[{i}]: need start <= end, got ({a}, {b})"
                ));
            }
        }
        for (i, &(a, b, n, e)) in self.offsets.iter().enumerate() {
            if a.is_nan() || b.is_nan() || b < a || !n.is_finite() || !e.is_finite() {
                return Err(format!(
                    "gps.offsets[{i}]: need start <= end and finite offsets"
                ));
            }
        }
        Ok(())
    }
}

/// The receiver.
#[derive(Debug, Clone)]
pub struct Gps {
    pub cfg: GpsConfig,
    frame: LocalFrame,
    schedule: Schedule,
    rng: ChaCha8Rng,
    /// Current position error, m north and east (correlated case).
    err: [f64; 2],
    /// Fixes waiting for their latency to pass.
    pending: VecDeque<GpsFix>,
}

impl Gps {
    pub fn new(cfg: GpsConfig, home: Geo, rng: ChaCha8Rng) -> Self {
        let cap = (cfg.latency_s * cfg.rate_hz).ceil() as usize + 4;
        Self {
            schedule: Schedule::new(cfg.rate_hz),
            cfg,
            frame: LocalFrame::new(home),
            rng,
            err: [0.0; 2],
            pending: VecDeque::with_capacity(cap),
        }
    }

    fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    /// Takes a fix if one is due at `truth.t` (held until its latency passes).
    pub fn sample(&mut self, truth: &Truth) {
        if !self.schedule.due(truth.t) {
            return;
        }
        let t = truth.t;
        // Noise is drawn even in an outage, so a fault leaves later noise unchanged.
        let period = self.schedule.period();
        let a = if self.cfg.position_correlation_s > 0.0 {
            (-period / self.cfg.position_correlation_s).exp()
        } else {
            0.0
        };
        for axis in 0..2 {
            let sd = self.cfg.position_var_m2[axis].sqrt();
            let n = self.normal();
            self.err[axis] = a * self.err[axis] + (1.0 - a * a).sqrt() * sd * n;
        }
        let alt_err = self.cfg.altitude_var_m2.sqrt() * self.normal();
        let sv = self.cfg.velocity_var.sqrt();
        let vn = truth.v_ground_ned[0] + sv * self.normal();
        let ve = truth.v_ground_ned[1] + sv * self.normal();
        if in_window(&self.cfg.outages, t, |w| *w) {
            return;
        }
        let (mut dn, mut de) = (0.0, 0.0);
        for &(a, b, n, e) in &self.cfg.offsets {
            if t >= a && t < b {
                dn += n;
                de += e;
            }
        }
        let pos = Ned {
            north: truth.eta[0] + self.err[0] + dn,
            east: truth.eta[1] + self.err[1] + de,
            down: -alt_err,
        };
        let geo = self.frame.to_geo(pos);
        let h_acc = (0.5 * (self.cfg.position_var_m2[0] + self.cfg.position_var_m2[1])).sqrt();
        let fix = GpsFix {
            t,
            fix: self.cfg.fix,
            lat_deg: geo.lat_deg,
            lon_deg: geo.lon_deg,
            alt_m: geo.alt_m,
            sog: vn.hypot(ve),
            cog: ve.atan2(vn).rem_euclid(std::f64::consts::TAU),
            satellites: self.cfg.satellites,
            hdop: self.cfg.hdop,
            h_acc,
            v_acc: self.cfg.altitude_var_m2.sqrt(),
            speed_acc: sv,
        };
        self.pending.push_back(fix);
    }

    /// Appends the fixes whose latency has passed at `now`.
    pub fn deliver(&mut self, now: f64, out: &mut Vec<Measurement>) {
        while let Some(f) = self.pending.front() {
            if f.t + self.cfg.latency_s > now + 1e-9 {
                break;
            }
            out.push(Measurement::Gps(*f));
            self.pending.pop_front();
        }
    }
}
