//! u-blox UBX binary protocol for a GNSS receiver: framing, and NAV-PVT
//! (class 0x01, id 0x07, the 92-byte payload of u-blox 8 / M8, protocol
//! 15 and later, and of the u-blox 9 and 10) into one [`GpsFix`] per
//! navigation epoch with the receiver's UTC beside it ([`UbxReading`]).
//!
//! **Framing.** A frame is `0xB5 0x62`, class, id, a little-endian `u16`
//! payload length, the payload, and the two bytes of the 8-bit Fletcher
//! checksum over class..payload. [`Ubx::push`] takes bytes as a serial
//! port delivers them (any chunking); [`Ubx::poll`] gives the readings
//! they completed. What is refused, counted by reason in [`Counts`]:
//! - a wrong checksum: `bad_checksum`;
//! - a length above [`MAX_PAYLOAD`]: `too_long`, at its header;
//! - a class u-blox does not define ([`CLASSES`]): `unknown_class`, at
//!   its header;
//! - a NAV-PVT whose length is not 92 (a u-blox 7's 84 bytes):
//!   `bad_length`, at its header;
//! - bytes outside any frame: `garbage_bytes`;
//! - a checked frame of another id (NAV-SAT, ACK-ACK, ...):
//!   `unknown_message` (not bad input: a receiver sends what it is
//!   configured to);
//! - a NAV-PVT with a position out of range while its fix is valid:
//!   `bad_fields`.
//!
//! After a refused frame the bytes after its sync are looked at again, so
//! a frame cut short does not hide the start of the next one (which is
//! read once the cut frame's claimed length has arrived, dated by its own
//! first byte's time); those of them outside a frame count as garbage. Memory is bounded: one frame of
//! at most [`MAX_FRAME`] bytes, and the readings not yet polled.
//!
//! **What the fix holds.**
//! - `t`: the host time (the caller's `now`) of the push that brought
//!   the frame's first byte; the receiver's own UTC is
//!   [`UbxReading::utc`].
//! - Fix type from fixType: 2 is `Fix2d`, 3 and 4 (GNSS with dead
//!   reckoning) `Fix3d`; 0 (none), 1 (dead reckoning only), 5 (time only)
//!   and anything else `NoFix`, as is a fix whose flags have gnssFixOK
//!   (bit 0) clear or whose flags3 has invalidLlh (bit 0, protocol 19+).
//!   A fix is raised to `RtkFloat` or `RtkFixed` by carrSoln (flags bits
//!   6-7: 1 float, 2 fixed), else to `Dgps` by diffSoln (flags bit 1).
//! - No fix gives latitude, longitude and altitude NaN: never 0, 0.
//! - `lat_deg`, `lon_deg` (1e-7 deg), `alt_m` the height above the
//!   ellipsoid (mm; hMSL is not used), `h_acc`, `v_acc` (mm), `sog` from
//!   gSpeed (mm/s), `cog` from headMot (1e-5 deg) in radians 0..2pi,
//!   `speed_acc` from sAcc (mm/s), `satellites` numSV.
//! - `hdop`: NAV-PVT carries no HDOP, only pDOP (0.01), which is used
//!   instead (PDOP >= HDOP: the pessimistic side).

use std::collections::VecDeque;
use std::f64::consts::TAU;

use crate::drivers::nmea::{Date, Utc};
use crate::sensors::{FixType, GpsFix};

/// The two sync bytes of every frame.
pub const SYNC: [u8; 2] = [0xB5, 0x62];
/// The longest payload taken, bytes (NAV-PVT's is 92; the longest a
/// receiver sends in navigation, NAV-SAT with many satellites, is under
/// 1 kB).
pub const MAX_PAYLOAD: usize = 1024;
/// The longest frame held: header, payload, checksum.
pub const MAX_FRAME: usize = 6 + MAX_PAYLOAD + 2;
/// NAV-PVT's class, id and payload length.
pub const NAV_CLASS: u8 = 0x01;
pub const NAV_PVT_ID: u8 = 0x07;
pub const NAV_PVT_LEN: usize = 92;
/// The message classes u-blox defines (NAV, RXM, INF, ACK, CFG, UPD, MON,
/// AID, TIM, ESF, MGA, LOG, SEC, HNR, NAV2): a header of another class is
/// refused at once rather than waiting for the length it claims.
pub const CLASSES: [u8; 15] = [
    0x01, 0x02, 0x04, 0x05, 0x06, 0x09, 0x0A, 0x0B, 0x0D, 0x10, 0x13, 0x21, 0x27, 0x28, 0x29,
];
/// The readings held before the oldest is dropped (a caller that never
/// polls).
const MAX_READINGS: usize = 256;

/// What the reader refused or noted, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frames whose checksum was right.
    pub frames: u64,
    /// NAV-PVT frames read into a reading.
    pub nav_pvt: u64,
    pub bad_checksum: u64,
    pub too_long: u64,
    /// Bytes outside any frame.
    pub garbage_bytes: u64,
    /// Checked frames of a class and id not read.
    pub unknown_message: u64,
    /// Headers of a class u-blox does not define.
    pub unknown_class: u64,
    /// NAV-PVT headers of another length than 92.
    pub bad_length: u64,
    /// NAV-PVT frames with a valid fix at a position out of range.
    pub bad_fields: u64,
}

impl Counts {
    /// What counts as bad input (messages not read are not).
    pub fn bad(&self) -> u64 {
        self.bad_checksum
            + self.too_long
            + self.garbage_bytes
            + self.unknown_class
            + self.bad_length
            + self.bad_fields
    }
}

/// One NAV-PVT: the fix and the receiver's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UbxReading {
    pub fix: GpsFix,
    /// The UTC of the solution: `None` unless validTime (valid bit 1);
    /// its date `None` unless validDate (bit 0) and a real date.
    pub utc: Option<Utc>,
    /// GPS time of week of the navigation epoch, ms.
    pub itow_ms: u32,
    /// The UTC is fully resolved (valid bit 2: no leap-second ambiguity).
    pub utc_fully_resolved: bool,
}

/// The 8-bit Fletcher checksum of `bytes` (class..payload).
pub fn checksum(bytes: &[u8]) -> [u8; 2] {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    [a, b]
}

/// A whole frame of `class`, `id` and `payload` (at most 65535 bytes).
pub fn frame(class: u8, id: u8, payload: &[u8]) -> Vec<u8> {
    let len = u16::try_from(payload.len()).expect("a UBX payload fits in 65535 bytes");
    let mut out = Vec::with_capacity(8 + payload.len());
    out.extend_from_slice(&SYNC);
    out.extend_from_slice(&[class, id]);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(payload);
    let ck = checksum(&out[2..]);
    out.extend_from_slice(&ck);
    out
}

/// `x` scaled to an unsigned integer unit, non-finite or negative as the
/// largest (an unknown accuracy is the worst one).
fn unsigned(x: f64, scale: f64) -> u32 {
    if x.is_finite() && x >= 0.0 {
        (x * scale).round().min(u32::MAX as f64) as u32
    } else {
        u32::MAX
    }
}

fn signed(x: f64, scale: f64) -> i32 {
    if x.is_finite() {
        (x * scale).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
    } else {
        0
    }
}

/// GPS time of week, ms, of a UTC (the 18 leap seconds of 2017 on).
fn itow_ms(utc: &Utc) -> u32 {
    // 1980-01-06, the GPS epoch, is day 3657 of the Unix epoch.
    const GPS_EPOCH_US: i64 = 3657 * 86_400_000_000;
    const LEAP_S: i64 = 18;
    const WEEK_MS: i64 = 7 * 86_400_000;
    let us = utc.unix_us().unwrap_or(utc.time_of_day_us as i64);
    ((us - GPS_EPOCH_US) / 1000 + LEAP_S * 1000).rem_euclid(WEEK_MS) as u32
}

/// The NAV-PVT frame a u-blox M8 sends for `fix` at `utc` (the encoder of
/// the simulator and of the tests). A fix without position is sent as a
/// receiver without one sends it: fixType 0, gnssFixOK clear, a zero
/// position and huge accuracies. `Dgps`, `RtkFloat` and `RtkFixed` are a
/// 3D fix with diffSoln, and carrSoln 1 or 2. hMSL is the height (no
/// geoid model), headVeh the motion's heading.
pub fn nav_pvt_frame(fix: &GpsFix, utc: Option<&Utc>) -> Vec<u8> {
    let mut p = [0u8; NAV_PVT_LEN];
    let put =
        |p: &mut [u8; NAV_PVT_LEN], at: usize, b: &[u8]| p[at..at + b.len()].copy_from_slice(b);
    if let Some(u) = utc {
        put(&mut p, 0, &itow_ms(u).to_le_bytes());
        let mut valid = 0b110; // validTime, fullyResolved
        if let Some(d) = u.date {
            put(&mut p, 4, &d.year.to_le_bytes());
            p[6] = d.month;
            p[7] = d.day;
            valid |= 1;
        }
        let s = u.time_of_day_us / 1_000_000;
        p[8] = (s / 3600 % 24) as u8;
        p[9] = (s / 60 % 60) as u8;
        p[10] = (s % 60) as u8;
        p[11] = valid;
        put(&mut p, 12, &50u32.to_le_bytes()); // tAcc, ns
        let nano = (u.time_of_day_us % 1_000_000) as i32 * 1000;
        put(&mut p, 16, &nano.to_le_bytes());
    }
    let has = fix.fix.has_position() && fix.lat_deg.is_finite() && fix.lon_deg.is_finite();
    let (fix_type, flags) = match fix.fix {
        _ if !has => (0u8, 0u8),
        FixType::Fix2d => (2, 0b1),
        FixType::Fix3d => (3, 0b1),
        FixType::Dgps => (3, 0b11),
        FixType::RtkFloat => (3, 0b11 | 1 << 6),
        FixType::RtkFixed => (3, 0b11 | 2 << 6),
        FixType::NoGps | FixType::NoFix => (0, 0),
    };
    p[20] = fix_type;
    p[21] = flags;
    p[22] = 0b1110_0000; // flags2: confirmedAvai, confirmedDate, confirmedTime
    p[23] = fix.satellites;
    let sog = if fix.sog.is_finite() {
        fix.sog.max(0.0)
    } else {
        0.0
    };
    let cog = if fix.cog.is_finite() {
        fix.cog.rem_euclid(TAU)
    } else {
        0.0
    };
    let head = (cog.to_degrees() * 1e5).round() as i64 % 36_000_000;
    if has {
        put(&mut p, 24, &signed(fix.lon_deg, 1e7).to_le_bytes());
        put(&mut p, 28, &signed(fix.lat_deg, 1e7).to_le_bytes());
        put(&mut p, 32, &signed(fix.alt_m, 1e3).to_le_bytes());
        put(&mut p, 36, &signed(fix.alt_m, 1e3).to_le_bytes());
        put(&mut p, 40, &unsigned(fix.h_acc, 1e3).to_le_bytes());
        put(&mut p, 44, &unsigned(fix.v_acc, 1e3).to_le_bytes());
        put(&mut p, 48, &signed(sog * cog.cos(), 1e3).to_le_bytes());
        put(&mut p, 52, &signed(sog * cog.sin(), 1e3).to_le_bytes());
        put(&mut p, 60, &signed(sog, 1e3).to_le_bytes());
        put(&mut p, 64, &(head as i32).to_le_bytes());
        put(&mut p, 84, &(head as i32).to_le_bytes());
    } else {
        put(&mut p, 40, &u32::MAX.to_le_bytes());
        put(&mut p, 44, &u32::MAX.to_le_bytes());
    }
    put(&mut p, 68, &unsigned(fix.speed_acc, 1e3).to_le_bytes());
    // headAcc: the course's 1-sigma from the speed's, at most 180 deg.
    let head_acc = if sog > 0.0 && fix.speed_acc.is_finite() {
        (fix.speed_acc / sog).atan().to_degrees().min(180.0)
    } else {
        180.0
    };
    put(&mut p, 72, &unsigned(head_acc, 1e5).to_le_bytes());
    let pdop = if fix.hdop.is_finite() && fix.hdop >= 0.0 {
        (fix.hdop * 100.0).round().min(9999.0) as u16
    } else {
        9999
    };
    put(&mut p, 76, &pdop.to_le_bytes());
    frame(NAV_CLASS, NAV_PVT_ID, &p)
}

fn u16_at(p: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([p[at], p[at + 1]])
}

fn u32_at(p: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]])
}

fn i32_at(p: &[u8], at: usize) -> i32 {
    u32_at(p, at) as i32
}

/// Why a NAV-PVT payload gave no reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    BadLength,
    BadFields,
}

/// Reads one NAV-PVT payload that arrived at host time `now`.
pub fn parse_nav_pvt(now: f64, p: &[u8]) -> Result<UbxReading, Refused> {
    if p.len() != NAV_PVT_LEN {
        return Err(Refused::BadLength);
    }
    let valid = p[11];
    let utc = (valid & 0b10 != 0 && p[8] < 24 && p[9] < 60 && p[10] <= 60).then(|| {
        let s = u64::from(p[8]) * 3600 + u64::from(p[9]) * 60 + u64::from(p[10]);
        let nano = i64::from(i32_at(p, 16)).clamp(-1_000_000_000, 1_000_000_000);
        let us = (s as i64 * 1_000_000 + nano / 1000).max(0) as u64;
        let date = Date {
            year: u16_at(p, 4),
            month: p[6],
            day: p[7],
        };
        Utc {
            date: (valid & 1 != 0 && date.is_valid()).then_some(date),
            time_of_day_us: us,
        }
    });
    let flags = p[21];
    let fix_ok = flags & 1 != 0 && p[78] & 1 == 0;
    let mut fix = match p[20] {
        _ if !fix_ok => FixType::NoFix,
        2 => FixType::Fix2d,
        3 | 4 => FixType::Fix3d,
        _ => FixType::NoFix,
    };
    if fix.has_position() {
        fix = match flags >> 6 {
            1 => FixType::RtkFloat,
            2 | 3 => FixType::RtkFixed,
            _ if flags & 0b10 != 0 => FixType::Dgps,
            _ => fix,
        };
    }
    let (mut lat, mut lon, mut alt) = (f64::NAN, f64::NAN, f64::NAN);
    if fix.has_position() {
        lon = f64::from(i32_at(p, 24)) * 1e-7;
        lat = f64::from(i32_at(p, 28)) * 1e-7;
        alt = f64::from(i32_at(p, 32)) * 1e-3;
        if lat.abs() > 90.0 || lon.abs() > 180.0 {
            return Err(Refused::BadFields);
        }
    }
    let cog = (f64::from(i32_at(p, 64)) * 1e-5)
        .to_radians()
        .rem_euclid(TAU);
    Ok(UbxReading {
        fix: GpsFix {
            t: now,
            fix,
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
            sog: (f64::from(i32_at(p, 60)) * 1e-3).max(0.0),
            // rem_euclid may round up to TAU itself.
            cog: if cog < TAU { cog } else { 0.0 },
            satellites: p[23],
            hdop: f64::from(u16_at(p, 76)) * 0.01,
            h_acc: f64::from(u32_at(p, 40)) * 1e-3,
            v_acc: f64::from(u32_at(p, 44)) * 1e-3,
            speed_acc: f64::from(u32_at(p, 68)) * 1e-3,
        },
        utc,
        itow_ms: u32_at(p, 0),
        utc_fully_resolved: valid & 0b100 != 0,
    })
}

/// The UBX reader of one port: `push(now, bytes)`, then `poll()`.
#[derive(Debug, Clone, Default)]
pub struct Ubx {
    /// The frame under way, from its first sync byte, and when each of
    /// its bytes came.
    frame: Vec<u8>,
    times: Vec<f64>,
    /// Bytes of a refused frame to look at again, with their times.
    again: VecDeque<(f64, u8)>,
    readings: VecDeque<UbxReading>,
    counts: Counts,
}

impl Ubx {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes bytes that arrived at host time `now`.
    pub fn push(&mut self, now: f64, bytes: &[u8]) {
        for &b in bytes {
            self.step(now, b);
            while let Some((t, b)) = self.again.pop_front() {
                self.step(t, b);
            }
        }
    }

    /// The next reading, oldest first.
    pub fn poll(&mut self) -> Option<UbxReading> {
        self.readings.pop_front()
    }

    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Bytes of the frame under way.
    pub fn buffered(&self) -> usize {
        self.frame.len()
    }

    /// Drops the frame under way (refused): what followed its sync is
    /// looked at again.
    fn refuse(&mut self) {
        for (&t, &b) in self.times[2..].iter().zip(&self.frame[2..]).rev() {
            self.again.push_front((t, b));
        }
        self.frame.clear();
        self.times.clear();
    }

    fn step(&mut self, now: f64, b: u8) {
        let f = &mut self.frame;
        match f.len() {
            0 if b != SYNC[0] => {
                self.counts.garbage_bytes += 1;
                return;
            }
            1 if b != SYNC[1] => {
                // A lone 0xB5 was garbage; this byte may start a frame.
                f.clear();
                self.times.clear();
                self.counts.garbage_bytes += 1;
                self.step(now, b);
                return;
            }
            _ => {
                f.push(b);
                self.times.push(now);
            }
        }
        if f.len() == 3 && !CLASSES.contains(&b) {
            self.counts.unknown_class += 1;
            self.refuse();
            return;
        }
        if f.len() < 6 {
            return;
        }
        let len = usize::from(u16_at(f, 4));
        if len > MAX_PAYLOAD {
            self.counts.too_long += 1;
            self.refuse();
            return;
        }
        if (f[2], f[3]) == (NAV_CLASS, NAV_PVT_ID) && len != NAV_PVT_LEN {
            self.counts.bad_length += 1;
            self.refuse();
            return;
        }
        if f.len() < 8 + len {
            return;
        }
        let ck = checksum(&f[2..6 + len]);
        if ck != [f[6 + len], f[7 + len]] {
            self.counts.bad_checksum += 1;
            self.refuse();
            return;
        }
        self.counts.frames += 1;
        let frame = std::mem::take(&mut self.frame);
        let (class, id) = (frame[2], frame[3]);
        if (class, id) != (NAV_CLASS, NAV_PVT_ID) {
            self.counts.unknown_message += 1;
            return;
        }
        match parse_nav_pvt(self.times[0], &frame[6..6 + len]) {
            Ok(r) => {
                self.counts.nav_pvt += 1;
                if self.readings.len() == MAX_READINGS {
                    self.readings.pop_front();
                }
                self.readings.push_back(r);
            }
            Err(Refused::BadLength) => self.counts.bad_length += 1,
            Err(Refused::BadFields) => self.counts.bad_fields += 1,
        }
        self.frame = frame;
        self.frame.clear();
        self.times.clear();
    }
}

#[cfg(test)]
mod tests;
