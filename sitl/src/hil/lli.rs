//! The LLI board's side of its serial MAVLink link: HIGHRES_IMU and
//! BATTERY_STATUS out, FLEET_LLI_PROPELLERS in, with the board's watchdog.
//!
//! [`Board`] is sans-IO: bytes in with the sim time ([`Board::receive`]),
//! the command in force out ([`Board::command`]), frames to send built by
//! [`Board::frame`]. Frames it cannot use (bad CRC, truncated, unknown or
//! other messages) are counted and skipped.

use autopilot::sensors::ActuatorCommand;
use fleet_link::dialect::MavMessage;
use fleet_link::{Addr, FrameDecoder, RawFrame};

pub use wire::{battery_messages, imu_message};
use wire::{propellers, WATCHDOG_S};

/// MAV_COMP_ID_PERIPHERAL: the component id the board sends as.
pub const COMPONENT_ID: u8 = 158;

/// What the board has received and refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BoardCounts {
    /// FLEET_LLI_PROPELLERS taken.
    pub commands: u64,
    /// Frames of other messages (the board reads nothing else).
    pub other: u64,
    /// Rejected by the framing (CRC, truncated, unknown id) or not decoding.
    pub bad: u64,
}

/// The simulated LLI board.
pub struct Board {
    from: Addr,
    sequence: u8,
    decoder: FrameDecoder,
    /// The last command and the sim time it came (s).
    last: Option<(f64, ActuatorCommand)>,
    /// Whether the watchdog holds the thrusters stopped now.
    tripped: bool,
    pub counts: BoardCounts,
}

impl Board {
    pub fn new(system_id: u8) -> Self {
        Self {
            from: Addr::new(system_id, COMPONENT_ID),
            sequence: 0,
            decoder: FrameDecoder::new(),
            last: None,
            tripped: true,
            counts: BoardCounts::default(),
        }
    }

    /// Takes bytes from the autopilot that arrived at sim time `now`.
    pub fn receive(&mut self, now: f64, bytes: &[u8]) {
        self.decoder.push(bytes);
        while let Some(r) = self.decoder.next_frame() {
            let frame = match r {
                Ok(f) => f,
                Err(_) => {
                    self.counts.bad += 1;
                    continue;
                }
            };
            match frame.decode() {
                Ok(MavMessage::FLEET_LLI_PROPELLERS(m)) => {
                    self.counts.commands += 1;
                    self.last = Some((now, propellers(&m)));
                    if self.tripped {
                        self.tripped = false;
                        tracing::info!(t = format!("{now:.2}"), "lli: thruster commands coming");
                    }
                }
                Ok(_) => self.counts.other += 1,
                Err(_) => self.counts.bad += 1,
            }
        }
    }

    /// The command in force at sim time `now`: the last one received, or
    /// every thruster stopped when it is older than the watchdog's
    /// [`WATCHDOG_S`] (or none came yet).
    pub fn command(&mut self, now: f64) -> ActuatorCommand {
        match self.last {
            Some((t, cmd)) if now - t <= WATCHDOG_S => cmd,
            _ => {
                if !self.tripped {
                    self.tripped = true;
                    tracing::warn!(
                        t = format!("{now:.2}"),
                        "lli: no thruster command for {WATCHDOG_S} s, watchdog stops the thrusters"
                    );
                }
                ActuatorCommand::default()
            }
        }
    }

    /// `msg` framed as MAVLink 2 from the board, the next sequence number.
    pub fn frame(&mut self, msg: &MavMessage) -> RawFrame {
        let f = RawFrame::encode(self.from, self.sequence, msg);
        self.sequence = self.sequence.wrapping_add(1);
        f
    }
}

/// The message conversions of the LLI link (the board's side).
mod wire {
    use autopilot::sensors::{ActuatorCommand, BatterySample, ImuSample};
    use fleet_link::dialect::{
        HighresImuUpdatedFlags, MavBatteryFunction, MavBatteryType, MavMessage,
        BATTERY_STATUS_DATA, FLEET_LLI_PROPELLERS_DATA, HIGHRES_IMU_DATA,
    };

    /// How long the board holds a command, s.
    pub const WATCHDOG_S: f64 = 0.5;

    /// HIGHRES_IMU of one sample (FRD body, m/s^2, rad/s, gauss).
    pub fn imu_message(s: &ImuSample, time_usec: u64) -> MavMessage {
        use HighresImuUpdatedFlags as F;
        MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec,
            xacc: s.accel.x as f32,
            yacc: s.accel.y as f32,
            zacc: s.accel.z as f32,
            xgyro: s.gyro.x as f32,
            ygyro: s.gyro.y as f32,
            zgyro: s.gyro.z as f32,
            xmag: s.mag.x as f32,
            ymag: s.mag.y as f32,
            zmag: s.mag.z as f32,
            fields_updated: F::HIGHRES_IMU_UPDATED_XACC
                | F::HIGHRES_IMU_UPDATED_YACC
                | F::HIGHRES_IMU_UPDATED_ZACC
                | F::HIGHRES_IMU_UPDATED_XGYRO
                | F::HIGHRES_IMU_UPDATED_YGYRO
                | F::HIGHRES_IMU_UPDATED_ZGYRO
                | F::HIGHRES_IMU_UPDATED_XMAG
                | F::HIGHRES_IMU_UPDATED_YMAG
                | F::HIGHRES_IMU_UPDATED_ZMAG,
            ..HIGHRES_IMU_DATA::default()
        })
    }

    /// One BATTERY_STATUS per bank, id 0 and 1 (mV per cell, cA, mAh).
    pub fn battery_messages(b: &BatterySample, _time_usec: u64) -> [MavMessage; 2] {
        [0u8, 1].map(|id| {
            let bank = &b.banks[id as usize];
            let mut voltages = [u16::MAX; 10];
            for (v, c) in voltages.iter_mut().zip(bank.cells_v) {
                *v = (c * 1000.0).round().clamp(0.0, 65_534.0) as u16;
            }
            let remaining = 100.0 * (1.0 - bank.consumed_mah / bank.capacity_mah);
            MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                id,
                battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                temperature: i16::MAX,
                voltages,
                current_battery: (bank.current_a * 100.0).round().clamp(-32_768.0, 32_767.0) as i16,
                current_consumed: bank.consumed_mah.round() as i32,
                energy_consumed: -1,
                battery_remaining: remaining.round().clamp(0.0, 100.0) as i8,
                ..BATTERY_STATUS_DATA::default()
            })
        })
    }

    /// The command of a FLEET_LLI_PROPELLERS, sanitized.
    pub fn propellers(m: &FLEET_LLI_PROPELLERS_DATA) -> ActuatorCommand {
        ActuatorCommand {
            pwm: m.pwm.map(f64::from),
        }
        .sanitized()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fleet_link::dialect::FLEET_LLI_PROPELLERS_DATA;

    fn command_bytes(pwm: [i16; 4]) -> Vec<u8> {
        let m = MavMessage::FLEET_LLI_PROPELLERS(FLEET_LLI_PROPELLERS_DATA {
            time_boot_ms: 0,
            pwm,
        });
        RawFrame::encode(Addr::new(1, 1), 0, &m).bytes().to_vec()
    }

    #[test]
    fn commands_hold_for_the_watchdog_then_stop() {
        let mut b = Board::new(1);
        assert_eq!(b.command(0.0), ActuatorCommand::default());
        let mut bytes = vec![0xFD, 3, 0, 0, 0xAA];
        bytes.extend(command_bytes([0, 0, 150, 150]));
        let mut corrupt = command_bytes([0, 0, 255, 255]);
        let n = corrupt.len();
        corrupt[n - 1] ^= 0xFF;
        bytes.extend(corrupt);
        // In two pieces: the framing waits for the rest.
        b.receive(1.0, &bytes[..7]);
        b.receive(1.0, &bytes[7..]);
        assert_eq!(b.counts.commands, 1);
        assert!(b.counts.bad >= 1, "{:?}", b.counts);
        assert_eq!(b.command(1.5), ActuatorCommand::mains(150.0, 150.0));
        assert_eq!(b.command(1.51), ActuatorCommand::default());
        b.receive(2.0, &command_bytes([0, 0, 300, -300]));
        assert_eq!(b.command(2.0), ActuatorCommand::mains(255.0, -255.0));
    }
}
