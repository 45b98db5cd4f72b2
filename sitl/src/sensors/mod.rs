//! The simulated sensor suite: each sensor samples the truth at its own rate
//! with the noise of SPEC section 4 and its own seeded random stream, and
//! delivers [`Measurement`]s through the same types the real drivers use.
//!
//! Faults are data: outages, offsets and disturbances are time windows in
//! the configs (seconds of sim time), and may be added mid-run through
//! [`crate::boat::SimBoat::sensors_mut`].

pub mod battery;
pub mod echosounder;
pub mod gps;
pub mod imu;

use autopilot::sensors::Measurement;
use mission::geo::Geo;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::boat::Truth;
pub use battery::{BatteryConfig, BatteryMonitor, BatteryPack};
pub use echosounder::{Echosounder, EchosounderConfig};
pub use gps::{Gps, GpsConfig};
pub use imu::{Imu, ImuConfig, MagneticField};

/// Random stream numbers of the sources of one boat (ChaCha8 streams of the
/// boat's seed), fixed so that changing one sensor leaves the others' noise
/// unchanged.
pub mod stream {
    pub const ENVIRONMENT: u64 = 1;
    pub const GPS: u64 = 2;
    pub const IMU: u64 = 3;
    pub const ECHOSOUNDER: u64 = 4;
    pub const BATTERY: u64 = 5;
    /// The battery's cell-to-cell imbalance (plant, not monitor).
    pub const BATTERY_PACK: u64 = 6;
}

/// The random generator of one source of one boat.
pub fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Configuration of every sensor of a boat.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SensorConfig {
    pub gps: GpsConfig,
    pub imu: ImuConfig,
    pub echosounder: EchosounderConfig,
    pub battery: BatteryConfig,
}

impl SensorConfig {
    /// Checks every rate and noise figure against the step `dt`; the error
    /// names the field.
    pub fn validate(&self, dt: f64) -> Result<(), String> {
        self.gps.validate(dt)?;
        self.imu.validate(dt)?;
        self.echosounder.validate(dt)?;
        self.battery.validate(dt)?;
        Ok(())
    }
}

/// When a periodic sensor is due: sample `k` is at `k * period` exactly (no
/// drift from summing periods), taken at the first step at or after it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Schedule {
    period: f64,
    k: u64,
}

impl Schedule {
    pub(crate) fn new(rate_hz: f64) -> Self {
        Self {
            period: 1.0 / rate_hz,
            k: 1,
        }
    }

    pub(crate) fn period(&self) -> f64 {
        self.period
    }

    /// True when a sample is due at time `t`; then moves to the next one.
    pub(crate) fn due(&mut self, t: f64) -> bool {
        if t + 1e-9 < self.k as f64 * self.period {
            return false;
        }
        // Skip samples a long step jumped over rather than bunching them.
        self.k = ((t + 1e-9) / self.period).floor() as u64 + 1;
        true
    }
}

/// True when `t` is inside any of the windows `[start, end)`.
pub(crate) fn in_window<T>(windows: &[T], t: f64, span: impl Fn(&T) -> (f64, f64)) -> bool {
    windows.iter().any(|w| {
        let (a, b) = span(w);
        t >= a && t < b
    })
}

/// Checks that `v` is finite and >= 0.
pub(crate) fn check_non_negative(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("{name}: must be a finite number >= 0, got {v}"))
    }
}

/// Checks a sample rate against the range and the simulation rate.
pub(crate) fn check_rate(
    name: &str,
    rate_hz: f64,
    min: f64,
    max: f64,
    dt: f64,
) -> Result<(), String> {
    if !(rate_hz.is_finite() && rate_hz >= min && rate_hz <= max) {
        return Err(format!("{name}: must be {min}..{max} Hz, got {rate_hz}"));
    }
    if rate_hz > 1.0 / dt + 1e-9 {
        return Err(format!(
            "{name}: {rate_hz} Hz is faster than the simulation step ({} Hz)",
            1.0 / dt
        ));
    }
    Ok(())
}

/// The sensors of one boat.
#[derive(Debug, Clone)]
pub struct Sensors {
    pub gps: Gps,
    pub imu: Imu,
    pub echosounder: Echosounder,
    pub battery: BatteryMonitor,
}

impl Sensors {
    /// `cfg` must be validated; `seed` is the boat's seed.
    pub fn new(cfg: &SensorConfig, home: Geo, seed: u64) -> Self {
        Self {
            gps: Gps::new(cfg.gps.clone(), home, rng_for(seed, stream::GPS)),
            imu: Imu::new(cfg.imu.clone(), rng_for(seed, stream::IMU)),
            echosounder: Echosounder::new(
                cfg.echosounder.clone(),
                rng_for(seed, stream::ECHOSOUNDER),
            ),
            battery: BatteryMonitor::new(cfg.battery.clone(), rng_for(seed, stream::BATTERY)),
        }
    }

    /// Samples whatever is due at `truth.t` and appends what is delivered
    /// now, oldest time of validity first (late GPS fixes come first).
    pub fn sample(&mut self, truth: &Truth, out: &mut Vec<Measurement>) {
        self.gps.sample(truth);
        self.gps.deliver(truth.t, out);
        if let Some(s) = self.imu.sample(truth) {
            out.push(Measurement::Imu(s));
        }
        if let Some(s) = self.echosounder.sample(truth) {
            out.push(Measurement::Depth(s));
        }
        if let Some(s) = self.battery.sample(truth) {
            out.push(Measurement::Battery(s));
        }
    }

    /// No GPS fix at all with a time of validity in `[t_start, t_end)`, s.
    pub fn add_gps_outage(&mut self, t_start: f64, t_end: f64) {
        self.gps.cfg.outages.push((t_start, t_end));
    }

    /// GPS positions shifted by `north_m`, `east_m` in `[t_start, t_end)`;
    /// `t_end = f64::INFINITY` for a permanent shift.
    pub fn add_gps_offset(&mut self, t_start: f64, t_end: f64, north_m: f64, east_m: f64) {
        self.gps.cfg.offsets.push((t_start, t_end, north_m, east_m));
    }

    /// The magnetic field rotated about the vertical by `yaw_deg` in
    /// `[t_start, t_end)` (a local disturbance: steel, a motor).
    pub fn add_mag_disturbance(&mut self, t_start: f64, t_end: f64, yaw_deg: f64) {
        self.imu
            .cfg
            .mag_disturbances
            .push((t_start, t_end, yaw_deg));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_hits_every_period_without_drift() {
        let mut s = Schedule::new(20.0);
        let mut hits = Vec::new();
        for i in 1..=10_000u32 {
            let t = f64::from(i) * 0.01;
            if s.due(t) {
                hits.push(i);
            }
        }
        assert_eq!(hits.len(), 2000);
        assert!(hits.iter().all(|i| i % 5 == 0));
    }

    #[test]
    fn streams_differ() {
        use rand::Rng;
        let a: u64 = rng_for(1, stream::GPS).gen();
        let b: u64 = rng_for(1, stream::IMU).gen();
        let c: u64 = rng_for(2, stream::GPS).gen();
        assert!(a != b && a != c);
    }
}
