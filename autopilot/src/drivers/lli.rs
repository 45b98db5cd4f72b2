//! The low-level interface (LLI) board's link: the serial MAVLink link
//! between the autopilot and the board that reads the IMU and the battery
//! monitor and drives the thrusters (the seed's boat, sec. 4).
//!
//! The wire, both directions, MAVLink 2 in the fleet dialect:
//! - board to autopilot: HIGHRES_IMU at the IMU rate (accelerometer in
//!   m/s^2, gyroscope in rad/s, magnetometer in gauss, body FRD: the units
//!   of [`ImuSample`]); one BATTERY_STATUS per bank and battery reading,
//!   `id` 0 and 1, cell voltages in mV, current in cA, charge drawn in mAh;
//! - autopilot to board: FLEET_LLI_PROPELLERS at the control rate, the
//!   signed PWM of each thruster. The board stops every thruster when no
//!   command has come for [`WATCHDOG_S`].
//!
//! Standard messages where one fits (ground tools plot HIGHRES_IMU and
//! BATTERY_STATUS as they are); the fleet dialect's own only for the
//! thruster command, which no common message carries as the seed's signed
//! PWM.
//!
//! Sans-IO: [`LliReader`] turns decoded messages into [`Measurement`]s on
//! the autopilot's clock; the builders below make the messages of either
//! side.
//!
//! Time: the board stamps each sample on its own clock (`time_usec`), and
//! the serial port delivers samples in bursts, so the arrival time alone
//! would space them wrongly (the AHRS integrates the gyro over the time
//! between samples). A sample is placed at its board time plus the
//! smallest arrival delay seen, which is allowed to grow by
//! [`CLOCK_DRIFT`] so a board clock running slow is followed: samples keep
//! the board's spacing, and none is later than its arrival.

use fleet_link::dialect::{
    HighresImuUpdatedFlags, MavBatteryChargeState, MavBatteryFault, MavBatteryFunction,
    MavBatteryMode, MavBatteryType, MavMessage, BATTERY_STATUS_DATA, FLEET_LLI_PROPELLERS_DATA,
    HIGHRES_IMU_DATA,
};
use nalgebra::Vector3;

use crate::sensors::{ActuatorCommand, BatteryBank, BatterySample, ImuSample, Measurement};

/// The board holds a thruster command this long at most, s; then it
/// stops every thruster until the next.
pub const WATCHDOG_S: f64 = 0.5;

/// How fast the board's clock may drift from the host's, s/s (crystals
/// are good to 50 ppm).
pub const CLOCK_DRIFT: f64 = 1e-4;

/// A board time this far behind the last one is a board restart, s.
const BOARD_RESTART_S: f64 = 1.0;

/// Cells per bank (the seed's 4S packs, app. F).
const CELLS: usize = 4;

/// The fields of HIGHRES_IMU the board fills: accelerometer, gyroscope
/// and magnetometer, bits 0-8.
fn imu_fields() -> HighresImuUpdatedFlags {
    HighresImuUpdatedFlags::from_bits_truncate(0x1ff)
}

/// HIGHRES_IMU of one sample; `time_usec` on the board's clock.
pub fn imu_message(s: &ImuSample, time_usec: u64) -> MavMessage {
    let f = |v: f64| v as f32;
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec,
        xacc: f(s.accel.x),
        yacc: f(s.accel.y),
        zacc: f(s.accel.z),
        xgyro: f(s.gyro.x),
        ygyro: f(s.gyro.y),
        zgyro: f(s.gyro.z),
        xmag: f(s.mag.x),
        ymag: f(s.mag.y),
        zmag: f(s.mag.z),
        abs_pressure: f32::NAN,
        diff_pressure: f32::NAN,
        pressure_alt: f32::NAN,
        temperature: f32::NAN,
        fields_updated: imu_fields(),
        id: 0,
    })
}

/// One BATTERY_STATUS per bank of one reading, `id` 0 then 1.
pub fn battery_messages(b: &BatterySample, _time_usec: u64) -> [MavMessage; 2] {
    let bank = |i: usize| {
        let k = &b.banks[i];
        let mut voltages = [u16::MAX; 10];
        for (v, cell) in voltages.iter_mut().zip(k.cells_v) {
            *v = (cell * 1000.0).round().clamp(0.0, f64::from(u16::MAX - 1)) as u16;
        }
        MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
            current_consumed: k.consumed_mah.round() as i32,
            energy_consumed: -1,
            temperature: i16::MAX,
            voltages,
            current_battery: (k.current_a * 100.0)
                .round()
                .clamp(f64::from(i16::MIN + 1), f64::from(i16::MAX))
                as i16,
            id: i as u8,
            battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
            mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
            // The board has no capacity to judge by: the autopilot's.
            battery_remaining: -1,
            time_remaining: 0,
            charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_UNDEFINED,
            voltages_ext: [0; 4],
            mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
            fault_bitmask: MavBatteryFault::empty(),
        })
    };
    [bank(0), bank(1)]
}

/// FLEET_LLI_PROPELLERS of a command (sanitized and rounded to whole PWM).
pub fn propellers_message(cmd: &ActuatorCommand, time_boot_ms: u32) -> MavMessage {
    let c = cmd.sanitized();
    MavMessage::FLEET_LLI_PROPELLERS(FLEET_LLI_PROPELLERS_DATA {
        time_boot_ms,
        pwm: c.pwm.map(|p| p.round() as i16),
    })
}

/// The command a FLEET_LLI_PROPELLERS carries, clamped to the board's
/// range.
pub fn propellers(m: &FLEET_LLI_PROPELLERS_DATA) -> ActuatorCommand {
    ActuatorCommand {
        pwm: m.pwm.map(f64::from),
    }
    .sanitized()
}

/// What the reader refused, by reason: each message is skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LliCounts {
    /// HIGHRES_IMU and BATTERY_STATUS taken.
    pub imu: u64,
    pub battery: u64,
    /// HIGHRES_IMU without all of accelerometer, gyroscope and
    /// magnetometer, or with a value that is not finite.
    pub bad_imu: u64,
    /// BATTERY_STATUS of a bank other than 0 and 1, or with a missing cell.
    pub bad_battery: u64,
    /// Messages of other kinds (a board's HEARTBEAT, say).
    pub other: u64,
}

/// Board messages in, [`Measurement`]s out.
///
/// A battery reading is both banks: it is emitted when bank 1 follows bank
/// 0 (the board sends them in that order), with the last bank 0 seen.
#[derive(Debug, Clone)]
pub struct LliReader {
    capacity_mah: f64,
    bank0: Option<BatteryBank>,
    counts: LliCounts,
    /// Host time minus board time at the smallest delay seen, and the host
    /// time it was last lowered or allowed to grow at.
    offset: Option<(f64, f64)>,
    /// The last board time and host time given out.
    last: Option<(f64, f64)>,
}

impl LliReader {
    /// `capacity_mah`: the nominal capacity of each bank (BATTERY_STATUS
    /// carries none).
    pub fn new(capacity_mah: f64) -> Self {
        Self {
            capacity_mah,
            bank0: None,
            counts: LliCounts::default(),
            offset: None,
            last: None,
        }
    }

    /// The host time of a board time `board` that arrived at `now`.
    fn place(&mut self, now: f64, board: f64) -> f64 {
        let delay = now - board;
        let restart = self.last.is_some_and(|(b, _)| board < b - BOARD_RESTART_S);
        let offset = match self.offset {
            Some((off, at)) if !restart => {
                let grown = off + CLOCK_DRIFT * (now - at).max(0.0);
                grown.min(delay)
            }
            _ => delay,
        };
        self.offset = Some((offset, now));
        let floor = self.last.filter(|_| !restart).map_or(f64::MIN, |(_, t)| t);
        let t = (board + offset).clamp(floor, now);
        self.last = Some((board, t));
        t
    }

    pub fn counts(&self) -> LliCounts {
        self.counts
    }

    /// One message from the board, received at host time `now`. A battery
    /// reading is stamped with its arrival (its time does not matter to
    /// the autopilot).
    pub fn take(&mut self, now: f64, msg: &MavMessage) -> Option<Measurement> {
        match msg {
            MavMessage::HIGHRES_IMU(m) => {
                let v =
                    |x: f32, y: f32, z: f32| Vector3::new(f64::from(x), f64::from(y), f64::from(z));
                let s = ImuSample {
                    t: self.place(now, m.time_usec as f64 * 1e-6),
                    accel: v(m.xacc, m.yacc, m.zacc),
                    gyro: v(m.xgyro, m.ygyro, m.zgyro),
                    mag: v(m.xmag, m.ymag, m.zmag),
                };
                let finite = [s.accel, s.gyro, s.mag]
                    .iter()
                    .all(|v| v.iter().all(|x| x.is_finite()));
                if !m.fields_updated.contains(imu_fields()) || !finite {
                    self.counts.bad_imu += 1;
                    return None;
                }
                self.counts.imu += 1;
                Some(Measurement::Imu(s))
            }
            MavMessage::BATTERY_STATUS(m) => {
                let Some(bank) = self.bank(m) else {
                    self.counts.bad_battery += 1;
                    return None;
                };
                self.counts.battery += 1;
                if m.id == 0 {
                    self.bank0 = Some(bank);
                    return None;
                }
                let bank0 = self.bank0.take()?;
                Some(Measurement::Battery(BatterySample {
                    t: now,
                    banks: [bank0, bank],
                }))
            }
            _ => {
                self.counts.other += 1;
                None
            }
        }
    }

    fn bank(&self, m: &BATTERY_STATUS_DATA) -> Option<BatteryBank> {
        if m.id > 1 {
            return None;
        }
        let mut cells_v = [0.0; CELLS];
        for (c, &mv) in cells_v.iter_mut().zip(&m.voltages) {
            if mv == u16::MAX {
                return None;
            }
            *c = f64::from(mv) / 1000.0;
        }
        Some(BatteryBank {
            cells_v,
            current_a: f64::from(m.current_battery) / 100.0,
            consumed_mah: f64::from(m.current_consumed.max(0)),
            capacity_mah: self.capacity_mah,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ImuSample {
        ImuSample {
            t: 3.0,
            accel: Vector3::new(0.1, -0.2, -9.82),
            gyro: Vector3::new(0.01, 0.02, -0.3),
            mag: Vector3::new(0.16, 0.01, 0.47),
        }
    }

    fn battery() -> BatterySample {
        let bank = |v: f64, a: f64| BatteryBank {
            cells_v: [v, v - 0.01, v + 0.01, v],
            current_a: a,
            consumed_mah: 1234.0,
            capacity_mah: 10_800.0,
        };
        BatterySample {
            t: 2.0,
            banks: [bank(4.1, 3.5), bank(4.0, 2.25)],
        }
    }

    #[test]
    fn an_imu_sample_comes_back_at_its_arrival_the_first_time() {
        let mut r = LliReader::new(10_800.0);
        let Some(Measurement::Imu(s)) = r.take(7.5, &imu_message(&sample(), 99)) else {
            panic!("no sample");
        };
        assert_eq!(s.t, 7.5);
        let want = sample();
        for (a, b) in [
            (s.accel, want.accel),
            (s.gyro, want.gyro),
            (s.mag, want.mag),
        ] {
            assert!((a - b).norm() < 1e-6, "{a} against {b}");
        }
        assert_eq!(r.counts().imu, 1);
    }

    fn imu_t(r: &mut LliReader, now: f64, board_s: f64) -> f64 {
        match r.take(now, &imu_message(&sample(), (board_s * 1e6) as u64)) {
            Some(Measurement::Imu(s)) => s.t,
            m => panic!("{m:?}"),
        }
    }

    #[test]
    fn samples_read_in_a_burst_keep_the_boards_spacing() {
        let mut r = LliReader::new(10_800.0);
        // 100 Hz samples arriving 3 at a time, 5-35 ms late.
        let mut ts = Vec::new();
        for k in 0..300 {
            let board = 100.0 + k as f64 * 0.01;
            let now = 20.0 + (k / 3 * 3 + 2) as f64 * 0.01 + 0.005 + 0.01 * (k % 4) as f64 / 4.0;
            ts.push(imu_t(&mut r, now, board));
        }
        // After the first smallest delay is seen, the spacing is the board's
        // (to the drift allowed between two smallest delays).
        for w in ts[10..].windows(2) {
            assert!((w[1] - w[0] - 0.01).abs() < 2e-5, "{w:?}");
        }
        assert!(ts.windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn a_board_restart_is_followed() {
        let mut r = LliReader::new(10_800.0);
        assert_eq!(imu_t(&mut r, 50.0, 1000.0), 50.0);
        assert!((imu_t(&mut r, 50.01, 1000.01) - 50.01).abs() < 1e-9);
        // Rebooted: its clock starts again from zero.
        assert_eq!(imu_t(&mut r, 52.0, 0.0), 52.0);
        assert!((imu_t(&mut r, 52.02, 0.01) - 52.01).abs() < 1e-5);
    }

    #[test]
    fn an_imu_sample_missing_a_sensor_or_not_finite_is_counted_and_skipped() {
        let mut r = LliReader::new(10_800.0);
        let MavMessage::HIGHRES_IMU(mut m) = imu_message(&sample(), 0) else {
            unreachable!()
        };
        m.fields_updated = HighresImuUpdatedFlags::from_bits_truncate(0x3f); // no magnetometer
        assert_eq!(r.take(0.0, &MavMessage::HIGHRES_IMU(m.clone())), None);
        m.fields_updated = imu_fields();
        m.zgyro = f32::NAN;
        assert_eq!(r.take(0.0, &MavMessage::HIGHRES_IMU(m)), None);
        assert_eq!(r.counts().bad_imu, 2);
    }

    #[test]
    fn both_banks_make_one_battery_reading() {
        let mut r = LliReader::new(10_800.0);
        let [b0, b1] = battery_messages(&battery(), 0);
        // Bank 1 alone is not a reading.
        assert_eq!(r.take(1.0, &b1), None);
        assert_eq!(r.take(1.0, &b0), None);
        let Some(Measurement::Battery(got)) = r.take(1.1, &b1) else {
            panic!("no reading");
        };
        let want = battery();
        assert_eq!(got.t, 1.1);
        for (g, w) in got.banks.iter().zip(&want.banks) {
            for (a, b) in g.cells_v.iter().zip(&w.cells_v) {
                assert!((a - b).abs() < 1e-9);
            }
            assert!((g.current_a - w.current_a).abs() < 1e-9);
            assert_eq!(g.consumed_mah, w.consumed_mah);
            assert_eq!(g.capacity_mah, 10_800.0);
        }
    }

    #[test]
    fn a_bank_with_a_missing_cell_or_a_third_bank_is_refused() {
        let mut r = LliReader::new(10_800.0);
        let [b0, _] = battery_messages(&battery(), 0);
        let MavMessage::BATTERY_STATUS(mut m) = b0 else {
            unreachable!()
        };
        m.voltages[3] = u16::MAX;
        assert_eq!(r.take(0.0, &MavMessage::BATTERY_STATUS(m.clone())), None);
        m.voltages[3] = 4000;
        m.id = 2;
        assert_eq!(r.take(0.0, &MavMessage::BATTERY_STATUS(m)), None);
        assert_eq!(r.counts().bad_battery, 2);
    }

    #[test]
    fn a_command_goes_over_whole_and_clamped() {
        let cmd = ActuatorCommand {
            pwm: [0.0, -12.4, 150.6, 400.0],
        };
        let MavMessage::FLEET_LLI_PROPELLERS(m) = propellers_message(&cmd, 5) else {
            unreachable!()
        };
        assert_eq!(m.pwm, [0, -12, 151, 255]);
        let mut wild = m;
        wild.pwm = [i16::MIN, i16::MAX, 0, -255];
        assert_eq!(propellers(&wild).pwm, [-255.0, 255.0, 0.0, -255.0]);
    }
}
