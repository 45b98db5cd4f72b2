//! GNSS sentences (GGA, RMC, VTG, GSA, GST) assembled into one
//! [`GpsFix`] per epoch.
//!
//! **Epochs.** An epoch is keyed by the UTC time field of its timed
//! sentences (GGA, RMC, GST). A timed sentence with another time than the
//! open epoch's, or of a type the open epoch already holds, closes it and
//! opens the next. VTG and GSA carry no time: they join the open epoch,
//! except a VTG when the open epoch holds one already or none is open,
//! which waits for the next epoch (a receiver that sends VTG ahead of
//! RMC).
//!
//! **When a fix is emitted.** As soon as the open epoch holds every
//! sentence type the previous epoch held (the receiver's own set: RMC,
//! VTG, GGA, GSA, GST for a u-blox with GST on; GGA and VTG for some;
//! RMC alone for others), and for the first epoch as soon as it holds
//! GGA and RMC. An epoch that never completes (a sentence lost to noise,
//! the first epoch of a GGA-only receiver) is emitted when the next
//! epoch's first timed sentence closes it, or on [`GpsAssembler::flush`].
//! Every epoch holding a GGA or an RMC gives exactly one fix. So the
//! first fix of a u-blox lacks the GSA and GST that follow its GGA (it
//! leaves when GGA and RMC are in), the next ones have them.
//!
//! **What the fix holds.**
//! - `t`: the host time at which the epoch's first sentence arrived (the
//!   caller's `now`), the closest the host sees to the time of validity;
//!   the receiver's own UTC is [`GpsReading::utc`].
//! - Position from GGA when the epoch has one, else from RMC. No fix (GGA
//!   quality 0, or 6-8: dead reckoning, manual, simulator; RMC status V
//!   or mode N/E/M/S; GSA fix type 1; empty latitude or longitude) gives
//!   `FixType::NoFix` with latitude, longitude and altitude NaN: never a
//!   made-up position.
//! - Fix type: GSA's 2D/3D, else 3D when GGA gives an altitude, else 2D;
//!   without an altitude at most 2D; raised to `Dgps`, `RtkFloat`,
//!   `RtkFixed` by GGA quality 2, 5, 4 (or RMC mode D, F, R).
//! - `alt_m`: ellipsoidal, GGA's altitude above mean sea level plus its
//!   geoid separation (an empty separation reads as 0: the receiver gave
//!   the altitude as it is); 0 when the epoch has no altitude.
//! - `sog` (m/s), `cog` (rad, 0..2pi, true): VTG's, else RMC's. A course
//!   left empty (receivers do at rest) reads as 0 when the speed is 0;
//!   with no speed, or a speed but no course, the velocity is unknown:
//!   `sog` and `cog` 0 and `speed_acc` [`UNKNOWN_SPEED_ACC_MPS`], so a
//!   consumer weighting by it takes nothing from them.
//! - `h_acc`, `v_acc`: GST's 1-sigma errors (`h_acc` the RMS of the
//!   latitude and longitude sigmas, per axis as the simulator's), else
//!   HDOP (VDOP) x [`UERE_M`] / sqrt(2) (x 1 for VDOP); NaN when unknown.
//! - `speed_acc`: NMEA gives none: [`SPEED_ACC_MPS`].
//! - `satellites` from GGA (0 without), `hdop` from GGA else GSA (NaN
//!   without).

use std::collections::VecDeque;
use std::f64::consts::{SQRT_2, TAU};

use super::sentence::{BadField, Fields, Sentence};
use super::Handled;
use crate::sensors::{FixType, GpsFix};

/// User equivalent range error, 1 sigma, m, of a single-frequency receiver
/// without corrections (ionosphere, clock, ephemeris and multipath; the
/// usual budgets give 4 to 6 m): HDOP x UERE is the horizontal RMS error.
pub const UERE_M: f64 = 4.0;

/// The speed accuracy reported for a fix with a velocity, m/s (1 sigma).
/// NMEA carries none; a u-blox M8 on a small boat in a seaway does about
/// this over ground.
pub const SPEED_ACC_MPS: f64 = 0.5;

/// The speed accuracy of a fix without velocity (GGA only), m/s: so large
/// that the zero speed it carries weighs nothing.
pub const UNKNOWN_SPEED_ACC_MPS: f64 = 1000.0;

const KNOT_MPS: f64 = 1852.0 / 3600.0;

/// A calendar date (UTC), from RMC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Date {
    pub year: u16,
    pub month: u8,
    pub day: u8,
}

impl Date {
    pub fn is_valid(&self) -> bool {
        let y = self.year;
        let leap = y.is_multiple_of(4) && (!y.is_multiple_of(100) || y.is_multiple_of(400));
        let days = match self.month {
            1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
            4 | 6 | 9 | 11 => 30,
            2 if leap => 29,
            2 => 28,
            _ => return false,
        };
        (1..=days).contains(&self.day)
    }

    /// Days since 1970-01-01 (the civil-from-days inverse of H. Hinnant).
    pub fn days_since_epoch(&self) -> i64 {
        let (y, m, d) = (self.year as i64, self.month as i64, self.day as i64);
        let y = if m <= 2 { y - 1 } else { y };
        let era = y.div_euclid(400);
        let yoe = y - era * 400;
        let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d - 1;
        let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
        era * 146_097 + doe - 719_468
    }
}

/// The receiver's UTC for an epoch: the time of day of its sentences and,
/// when it sent an RMC, the date.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Utc {
    pub date: Option<Date>,
    /// Microseconds since midnight UTC.
    pub time_of_day_us: u64,
}

impl Utc {
    /// Microseconds since the Unix epoch (UTC, leap seconds not counted),
    /// when the date is known.
    pub fn unix_us(&self) -> Option<i64> {
        let d = self.date?;
        Some(d.days_since_epoch() * 86_400_000_000 + self.time_of_day_us as i64)
    }
}

/// One epoch's fix and the receiver's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsReading {
    pub fix: GpsFix,
    /// `None` when the receiver sent no time (no fix yet, often).
    pub utc: Option<Utc>,
    /// The talker of the epoch's position sentence (`GP`, `GN`...).
    pub talker: [u8; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Gga {
    quality: u8,
    lat: Option<f64>,
    lon: Option<f64>,
    satellites: Option<u8>,
    hdop: Option<f64>,
    alt_msl: Option<f64>,
    geoid_sep: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Rmc {
    valid: bool,
    lat: Option<f64>,
    lon: Option<f64>,
    sog_kn: Option<f64>,
    cog_deg: Option<f64>,
    date: Option<Date>,
    mode: Option<char>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Vtg {
    cog_deg: Option<f64>,
    sog_mps: Option<f64>,
    valid: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Gsa {
    fix: Option<u8>,
    hdop: Option<f64>,
    vdop: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Gst {
    sd_lat: Option<f64>,
    sd_lon: Option<f64>,
    sd_alt: Option<f64>,
}

const GGA: u8 = 1;
const RMC: u8 = 2;
const VTG: u8 = 4;
const GSA: u8 = 8;
const GST: u8 = 16;
const POSITION: u8 = GGA | RMC;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Parsed {
    Gga(Option<u64>, Gga),
    Rmc(Option<u64>, Rmc),
    Gst(Option<u64>, Gst),
    Vtg(Vtg),
    Gsa(Gsa),
}

impl Parsed {
    fn bit(&self) -> u8 {
        match self {
            Parsed::Gga(..) => GGA,
            Parsed::Rmc(..) => RMC,
            Parsed::Gst(..) => GST,
            Parsed::Vtg(_) => VTG,
            Parsed::Gsa(_) => GSA,
        }
    }

    fn key(&self) -> Option<Option<u64>> {
        match *self {
            Parsed::Gga(k, _) | Parsed::Rmc(k, _) | Parsed::Gst(k, _) => Some(k),
            _ => None,
        }
    }
}

fn parse(s: &Sentence) -> Option<Result<Parsed, BadField>> {
    let f = Fields(s.fields());
    Some(match s.kind() {
        "GGA" => (|| {
            let quality = f.num(5)?.unwrap_or(0.0);
            if !(0.0..=8.0).contains(&quality) || quality.fract() != 0.0 {
                return Err(BadField);
            }
            let satellites = f.num(6)?;
            if satellites.is_some_and(|n| !(0.0..=255.0).contains(&n)) {
                return Err(BadField);
            }
            Ok(Parsed::Gga(
                f.time(0)?,
                Gga {
                    quality: quality as u8,
                    lat: f.angle(1, false)?,
                    lon: f.angle(3, true)?,
                    satellites: satellites.map(|n| n as u8),
                    hdop: nonneg(f.num(7)?)?,
                    alt_msl: f.num(8)?,
                    geoid_sep: f.num(10)?,
                },
            ))
        })(),
        "RMC" => (|| {
            let valid = match f.char(1)? {
                Some('A') => true,
                Some('V') | None => false,
                Some(_) => return Err(BadField),
            };
            Ok(Parsed::Rmc(
                f.time(0)?,
                Rmc {
                    valid,
                    lat: f.angle(2, false)?,
                    lon: f.angle(4, true)?,
                    sog_kn: nonneg(f.num(6)?)?,
                    cog_deg: f.num(7)?,
                    date: f.date(8)?,
                    mode: f.char(11)?,
                },
            ))
        })(),
        "VTG" => (|| {
            let sog_mps = match (nonneg(f.num(4)?)?, nonneg(f.num(6)?)?) {
                (Some(kn), _) => Some(kn * KNOT_MPS),
                (None, Some(kmh)) => Some(kmh / 3.6),
                (None, None) => None,
            };
            Ok(Parsed::Vtg(Vtg {
                cog_deg: f.num(0)?,
                sog_mps,
                valid: !matches!(f.char(8)?, Some('N')),
            }))
        })(),
        "GSA" => (|| {
            let fix = f.num(1)?;
            if fix.is_some_and(|n| ![1.0, 2.0, 3.0].contains(&n)) {
                return Err(BadField);
            }
            Ok(Parsed::Gsa(Gsa {
                fix: fix.map(|n| n as u8),
                hdop: nonneg(f.num(15)?)?,
                vdop: nonneg(f.num(16)?)?,
            }))
        })(),
        "GST" => (|| {
            Ok(Parsed::Gst(
                f.time(0)?,
                Gst {
                    sd_lat: nonneg(f.num(5)?)?,
                    sd_lon: nonneg(f.num(6)?)?,
                    sd_alt: nonneg(f.num(7)?)?,
                },
            ))
        })(),
        _ => return None,
    })
}

fn nonneg(v: Option<f64>) -> Result<Option<f64>, BadField> {
    match v {
        Some(x) if x < 0.0 => Err(BadField),
        v => Ok(v),
    }
}

#[derive(Debug, Clone, Default)]
struct Epoch {
    /// The UTC time of its timed sentences (`None`: they had none).
    key: Option<u64>,
    t: f64,
    seen: u8,
    emitted: bool,
    talker: [u8; 2],
    gga: Option<Gga>,
    rmc: Option<Rmc>,
    vtg: Option<Vtg>,
    gsa: Option<Gsa>,
    gst: Option<Gst>,
}

impl Epoch {
    fn new(t: f64) -> Self {
        Self {
            t,
            ..Self::default()
        }
    }

    fn merge(&mut self, p: Parsed, talker: [u8; 2]) {
        self.seen |= p.bit();
        match p {
            Parsed::Gga(_, g) => {
                self.gga = Some(g);
                self.talker = talker;
            }
            Parsed::Rmc(_, r) => {
                self.rmc = Some(r);
                if self.gga.is_none() {
                    self.talker = talker;
                }
            }
            Parsed::Vtg(v) => self.vtg = Some(v),
            // Several GSA an epoch (one per constellation): the best fix
            // type, the first DOPs given.
            Parsed::Gsa(g) => {
                let a = self.gsa.get_or_insert(g);
                a.fix = a.fix.max(g.fix);
                a.hdop = a.hdop.or(g.hdop);
                a.vdop = a.vdop.or(g.vdop);
            }
            Parsed::Gst(_, g) => self.gst = Some(g),
        }
    }

    fn reading(&self) -> GpsReading {
        let gga = self.gga;
        let rmc = self.rmc;
        let (lat, lon, mut fix) = match (gga, rmc) {
            (Some(g), _) => {
                let fix = match g.quality {
                    1 | 3 => Some(FixType::Fix3d),
                    2 => Some(FixType::Dgps),
                    4 => Some(FixType::RtkFixed),
                    5 => Some(FixType::RtkFloat),
                    _ => None,
                };
                (g.lat, g.lon, fix)
            }
            (None, Some(r)) => {
                let fix = match (r.valid, r.mode) {
                    (false, _) => None,
                    (true, None | Some('A') | Some('P')) => Some(FixType::Fix3d),
                    (true, Some('D')) => Some(FixType::Dgps),
                    (true, Some('R')) => Some(FixType::RtkFixed),
                    (true, Some('F')) => Some(FixType::RtkFloat),
                    (true, Some(_)) => None,
                };
                (r.lat, r.lon, fix)
            }
            (None, None) => (None, None, None),
        };
        if self.gsa.is_some_and(|g| g.fix == Some(1)) {
            fix = None;
        }
        let altitude = gga
            .and_then(|g| g.alt_msl.map(|a| a + g.geoid_sep.unwrap_or(0.0)))
            .filter(|a| a.is_finite());
        let position = match (lat, lon, fix) {
            (Some(lat), Some(lon), Some(quality)) => {
                let base = match (self.gsa.and_then(|g| g.fix), altitude) {
                    (_, None) | (Some(2), _) => FixType::Fix2d,
                    _ => FixType::Fix3d,
                };
                let fix = if quality > FixType::Fix3d {
                    quality
                } else {
                    base
                };
                Some((lat, lon, fix))
            }
            _ => None,
        };

        // Velocity: VTG's, else RMC's.
        let (sog, cog_deg) = match self.vtg {
            Some(v) if v.valid && v.sog_mps.is_some() => (v.sog_mps, v.cog_deg),
            _ => match rmc {
                Some(r) => (r.sog_kn.map(|k| k * KNOT_MPS), r.cog_deg),
                None => (None, None),
            },
        };
        let velocity = match (sog, cog_deg) {
            (Some(s), Some(c)) => {
                // rem_euclid rounds a tiny negative angle up to TAU itself.
                let c = c.to_radians().rem_euclid(TAU);
                Some((s, if c < TAU { c } else { 0.0 }))
            }
            (Some(0.0), None) => Some((0.0, 0.0)),
            _ => None,
        };

        let hdop = gga.and_then(|g| g.hdop).or(self.gsa.and_then(|g| g.hdop));
        let vdop = self.gsa.and_then(|g| g.vdop);
        let gst_h = self.gst.and_then(|g| {
            let (a, b) = (g.sd_lat?, g.sd_lon?);
            Some((0.5 * (a * a + b * b)).sqrt())
        });
        let h_acc = gst_h
            .or(hdop.map(|h| h * UERE_M / SQRT_2))
            .unwrap_or(f64::NAN);
        let v_acc = self
            .gst
            .and_then(|g| g.sd_alt)
            .or(vdop.map(|v| v * UERE_M))
            .unwrap_or(f64::NAN);

        let (fix, lat_deg, lon_deg, alt_m) = match position {
            Some((lat, lon, fix)) => (fix, lat, lon, altitude.unwrap_or(0.0)),
            None => (FixType::NoFix, f64::NAN, f64::NAN, f64::NAN),
        };
        let (sog, cog, speed_acc) = match velocity {
            Some((s, c)) => (s, c, SPEED_ACC_MPS),
            None => (0.0, 0.0, UNKNOWN_SPEED_ACC_MPS),
        };
        GpsReading {
            fix: GpsFix {
                t: self.t,
                fix,
                lat_deg,
                lon_deg,
                alt_m,
                sog,
                cog,
                satellites: gga.and_then(|g| g.satellites).unwrap_or(0),
                hdop: hdop.unwrap_or(f64::NAN),
                h_acc,
                v_acc,
                speed_acc,
            },
            utc: self.key.map(|time_of_day_us| Utc {
                date: rmc.and_then(|r| r.date),
                time_of_day_us,
            }),
            talker: self.talker,
        }
    }
}

/// GGA, RMC, VTG, GSA and GST of any talker into one [`GpsReading`] per
/// epoch (see the module's documentation for the rules).
#[derive(Debug, Clone, Default)]
pub struct GpsAssembler {
    open: Option<Epoch>,
    /// Untimed sentences waiting for their epoch's first timed one.
    pending: Option<Epoch>,
    /// The sentence types of the last closed epoch.
    expected: u8,
    out: VecDeque<GpsReading>,
}

impl GpsAssembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one sentence that arrived at host time `now`.
    pub fn handle(&mut self, now: f64, s: &Sentence) -> Handled {
        let p = match parse(s) {
            None => return Handled::NotMine,
            Some(Err(BadField)) => return Handled::BadFields,
            Some(Ok(p)) => p,
        };
        let talker = {
            let t = s.talker().as_bytes();
            [t[0], t[1]]
        };
        let bit = p.bit();
        match p.key() {
            Some(key) => {
                if self
                    .open
                    .as_ref()
                    .is_some_and(|e| e.key != key || e.seen & bit != 0)
                {
                    self.close();
                }
                let e = self.open.get_or_insert_with(|| {
                    let mut e = self.pending.take().unwrap_or_else(|| Epoch::new(now));
                    e.key = key;
                    e
                });
                e.merge(p, talker);
            }
            None => match &mut self.open {
                Some(e) if bit == GSA || e.seen & bit == 0 => e.merge(p, talker),
                _ => {
                    if self
                        .pending
                        .as_ref()
                        .is_some_and(|e| e.seen & bit & VTG != 0)
                    {
                        self.pending = None;
                    }
                    self.pending
                        .get_or_insert_with(|| Epoch::new(now))
                        .merge(p, talker);
                }
            },
        }
        if let Some(e) = &mut self.open {
            let want = if self.expected & POSITION != 0 {
                self.expected
            } else {
                GGA | RMC
            };
            if !e.emitted && e.seen & POSITION != 0 && e.seen & want == want {
                e.emitted = true;
                self.out.push_back(e.reading());
            }
        }
        Handled::Used
    }

    /// Emits the open epoch if it was not (a receiver gone quiet: the host
    /// calls this after a silence longer than the receiver's period).
    pub fn flush(&mut self) {
        self.close();
        self.pending = None;
    }

    /// The next assembled fix.
    pub fn poll(&mut self) -> Option<GpsReading> {
        self.out.pop_front()
    }

    fn close(&mut self) {
        if let Some(e) = self.open.take() {
            if e.seen & POSITION != 0 {
                self.expected = e.seen;
                if !e.emitted {
                    self.out.push_back(e.reading());
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn days_since_epoch() {
        let d = |year, month, day| Date { year, month, day }.days_since_epoch();
        assert_eq!(d(1970, 1, 1), 0);
        assert_eq!(d(2000, 3, 1), 11_017);
        assert_eq!(d(2024, 2, 29), 19_782);
        let u = Utc {
            date: Some(Date {
                year: 2026,
                month: 12,
                day: 16,
            }),
            time_of_day_us: 12 * 3_600_000_000 + 500_000,
        };
        // 2026-12-16T12:00:00.5Z
        assert_eq!(u.unix_us(), Some(1_797_422_400_500_000));
        assert!(!Date {
            year: 2025,
            month: 2,
            day: 29
        }
        .is_valid());
    }
}
