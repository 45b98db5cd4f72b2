//! The sans-IO halves of the real boat's sensor drivers: bytes in (as a
//! serial port delivers them, with the host's time), [`crate::sensors`]
//! samples out. The ports themselves are the binary's business.
//!
//! - [`nmea`]: NMEA 0183 GNSS receivers and echosounders.
//! - [`ubx`]: u-blox UBX GNSS receivers (NAV-PVT).
//! - [`lli`]: the low-level interface board's MAVLink messages (IMU,
//!   battery banks in; thruster commands out).

pub mod lli;
pub mod nmea;
pub mod ubx;
