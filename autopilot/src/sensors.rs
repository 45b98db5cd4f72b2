//! Sensor samples in, actuator commands out: the boundary between the
//! autopilot and whatever produces measurements (the `sitl` simulator, or
//! drivers on the real boat).
//!
//! Conventions, fixed here for every producer and consumer:
//! - Time `t` is seconds on the vehicle's own clock (injected, never the wall
//!   clock), and is the time of validity of the measurement. A producer
//!   delivers a sample no earlier than `t` (a GPS fix arrives after its latency).
//! - Body frame is forward-right-down (FRD); the local frame is north-east-down.
//! - Angles in radians, distances in metres, speeds in m/s, magnetic field in gauss.

use nalgebra::Vector3;

/// One inertial measurement unit sample: accelerometer, gyroscope and magnetometer
/// read together, as on the seed's boat (sec. 6.2-6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    pub t: f64,
    /// Specific force in the body frame, m/s^2: the body acceleration minus
    /// gravity, so a level boat at rest reads `[0, 0, -g]` like a real
    /// accelerometer. (The seed's eq. 6.15 writes the gravity term with the
    /// opposite sign; its magnitude and use in eq. 6.17 are the same.)
    pub accel: Vector3<f64>,
    /// Angular rate in the body frame, rad/s.
    pub gyro: Vector3<f64>,
    /// Magnetic field in the body frame, gauss.
    pub mag: Vector3<f64>,
}

/// GNSS fix quality, numbered as MAVLink's `GPS_FIX_TYPE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FixType {
    NoGps = 0,
    NoFix = 1,
    Fix2d = 2,
    Fix3d = 3,
    Dgps = 4,
    RtkFloat = 5,
    RtkFixed = 6,
}

impl FixType {
    /// True for a fix that gives a horizontal position.
    pub fn has_position(self) -> bool {
        self >= FixType::Fix2d
    }
}

/// One GNSS solution, as a receiver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Time of validity of the solution (the receiver's measurement epoch).
    pub t: f64,
    pub fix: FixType,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude above the WGS84 ellipsoid, m.
    pub alt_m: f64,
    /// Speed over ground, m/s.
    pub sog: f64,
    /// Course over ground, rad from true north, 0..2pi.
    pub cog: f64,
    pub satellites: u8,
    pub hdop: f64,
    /// Receiver's own 1-sigma estimates: horizontal and vertical position (m),
    /// speed (m/s).
    pub h_acc: f64,
    pub v_acc: f64,
    pub speed_acc: f64,
}

/// One echosounder ping: depth of water below the transducer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthSample {
    pub t: f64,
    /// Depth below the transducer, m; `None` when there was no bottom echo
    /// (out of range, too shallow, aerated water).
    pub depth_m: Option<f64>,
}

/// One battery bank as its monitor reads it (the seed's boat has two banks of
/// 4S LiPo, each cell read through a divider, app. F).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryBank {
    /// Cell voltages, V, cell 1 first.
    pub cells_v: [f64; 4],
    /// Current out of the bank, A (positive when discharging).
    pub current_a: f64,
    /// Charge drawn since start, mAh, from the monitor's coulomb counter.
    pub consumed_mah: f64,
    /// Nominal capacity, mAh.
    pub capacity_mah: f64,
}

/// Both banks, read at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatterySample {
    pub t: f64,
    pub banks: [BatteryBank; 2],
}

/// Everything a sensor suite may deliver in one step. The autopilot is fed
/// these in time order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measurement {
    Imu(ImuSample),
    Gps(GpsFix),
    Depth(DepthSample),
    Battery(BatterySample),
}

impl Measurement {
    pub fn t(&self) -> f64 {
        match self {
            Measurement::Imu(s) => s.t,
            Measurement::Gps(s) => s.t,
            Measurement::Depth(s) => s.t,
            Measurement::Battery(s) => s.t,
        }
    }
}

/// Index of each thruster in [`ActuatorCommand::pwm`], in the seed's order
/// (SPEC section 3: F1, F2 bow thrusters; F3, F4 main propellers).
pub mod thruster {
    /// Forward bow thruster, arm [0.41, 0, 0.05] m.
    pub const BOW_FORE: usize = 0;
    /// Aft bow thruster, arm [-0.18, 0, 0.05] m.
    pub const BOW_AFT: usize = 1;
    /// Starboard main propeller, arm [-0.48, 0.05, 0.05] m.
    pub const MAIN_STARBOARD: usize = 2;
    /// Port main propeller, arm [-0.48, -0.05, 0.05] m.
    pub const MAIN_PORT: usize = 3;
}

/// The command to the low-level motor board: a signed PWM value per thruster,
/// in the units of the seed's bollard-pull tests (app. B): positive pushes the
/// boat forward (or to starboard, for the bow thrusters), negative backward,
/// magnitude 0..=255.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCommand {
    pub pwm: [f64; 4],
}

impl ActuatorCommand {
    pub const PWM_MAX: f64 = 255.0;

    /// Main propellers only, bow thrusters off.
    pub fn mains(starboard: f64, port: f64) -> Self {
        let mut pwm = [0.0; 4];
        pwm[thruster::MAIN_STARBOARD] = starboard;
        pwm[thruster::MAIN_PORT] = port;
        Self { pwm }
    }

    /// Every value clamped to +-PWM_MAX, NaN replaced by 0 (stop).
    pub fn sanitized(mut self) -> Self {
        for p in &mut self.pwm {
            *p = if p.is_nan() {
                0.0
            } else {
                p.clamp(-Self::PWM_MAX, Self::PWM_MAX)
            };
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fix_types_order_by_quality() {
        assert!(!FixType::NoFix.has_position());
        assert!(FixType::Fix2d.has_position());
        assert!(FixType::RtkFixed.has_position());
    }

    #[test]
    fn sanitize_clamps_and_stops_nan() {
        let c = ActuatorCommand {
            pwm: [f64::NAN, 300.0, -400.0, 12.0],
        }
        .sanitized();
        assert_eq!(c.pwm, [0.0, 255.0, -255.0, 12.0]);
        let m = ActuatorCommand::mains(100.0, 110.0);
        assert_eq!(m.pwm[thruster::MAIN_STARBOARD], 100.0);
        assert_eq!(m.pwm[thruster::MAIN_PORT], 110.0);
    }
}
