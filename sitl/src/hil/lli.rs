//! The LLI board's side of its serial MAVLink link: HIGHRES_IMU and
//! BATTERY_STATUS out, FLEET_LLI_PROPELLERS in, with the board's watchdog.
//!
//! [`Board`] is sans-IO: bytes in with the sim time ([`Board::receive`]),
//! the command in force out ([`Board::command`]), frames to send built by
//! [`Board::frame`]. Frames it cannot use (bad CRC, truncated, unknown or
//! other messages) are counted and skipped. The messages are the
//! autopilot's own ([`autopilot::drivers::lli`]): both sides of the link
//! share one definition of the wire.

use autopilot::sensors::ActuatorCommand;
use fleet_link::dialect::MavMessage;
use fleet_link::{Addr, FrameDecoder, RawFrame};

pub use autopilot::drivers::lli::{battery_messages, imu_message};
use autopilot::drivers::lli::{propellers, WATCHDOG_S};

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
