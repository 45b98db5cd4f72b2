//! NMEA 0183 as the boat's devices write it: a u-blox-like GNSS receiver
//! (one epoch of RMC, VTG, GGA, GSA, GST, talker `GN`) and a single-beam
//! echosounder (DPT and DBT, talker `SD`).
//!
//! Every sentence is `$...*hh` with its checksum and CRLF. Positions carry
//! 7 decimals of minutes (under 0.2 mm of rounding), times the UTC of the
//! fix's time of validity in centiseconds, counted from [`UTC_START`].

use std::fmt::Write as _;

use autopilot::drivers::nmea::sentence::checksum_hex;
use autopilot::sensors::{DepthSample, FixType, GpsFix};

/// The UTC of sim time 0 (days since 1970-01-01, seconds of the day):
/// 2026-06-01 12:00:00, fixed so that runs are reproducible.
pub const UTC_START: (i64, u64) = (20_605, 12 * 3600);

/// The geoid separation the receiver reports, m (about that of the
/// Danish waters the seed sailed in). GGA's altitude is the fix's
/// ellipsoidal altitude minus it, so that the reader's MSL + separation
/// gives the fix's altitude back.
pub const GEOID_SEPARATION_M: f64 = 40.0;

/// User equivalent range error the GSA's PDOP and VDOP are derived with, m
/// (as the autopilot's reader assumes).
const UERE_M: f64 = autopilot::drivers::nmea::gps::UERE_M;

const KNOT_MPS: f64 = 1852.0 / 3600.0;
const FOOT_M: f64 = 0.3048;
const FATHOM_M: f64 = 1.8288;

/// Appends `$payload*hh\r\n` to `out`.
fn sentence(out: &mut String, payload: &str) {
    let _ = write!(out, "${payload}*{}\r\n", checksum_hex(payload));
}

/// The calendar date of `days` since 1970-01-01 (H. Hinnant's
/// civil-from-days): (year, month, day).
pub fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// `hhmmss.ss` and `ddmmyy` of sim time `t` (s, >= 0).
fn utc(t: f64) -> (String, String) {
    let cs = (t.max(0.0) * 100.0).round() as u64 + UTC_START.1 * 100;
    let days = UTC_START.0 + (cs / 8_640_000) as i64;
    let cs = cs % 8_640_000;
    let (h, m, s, c) = (cs / 360_000, cs / 6000 % 60, cs / 100 % 60, cs % 100);
    let (y, mo, d) = civil_from_days(days);
    (
        format!("{h:02}{m:02}{s:02}.{c:02}"),
        format!("{d:02}{mo:02}{:02}", y.rem_euclid(100)),
    )
}

/// `ddmm.mmmmmmm,N` (or `dddmm.mmmmmmm,E` for a longitude).
fn angle(deg: f64, lon: bool) -> String {
    // In units of 1e-7 minute, so that the minutes never round up to 60.
    let q = (deg.abs() * 60.0 * 1e7).round() as u64;
    let (d, rest) = (q / 600_000_000, q % 600_000_000);
    let (m, frac) = (rest / 10_000_000, rest % 10_000_000);
    let hemi = match (lon, deg < 0.0) {
        (false, false) => 'N',
        (false, true) => 'S',
        (true, false) => 'E',
        (true, true) => 'W',
    };
    if lon {
        format!("{d:03}{m:02}.{frac:07},{hemi}")
    } else {
        format!("{d:02}{m:02}.{frac:07},{hemi}")
    }
}

/// One epoch of the receiver for `fix` (time of validity `fix.t`, sim s):
/// RMC, VTG, GGA, GSA, GST in u-blox order. A fix without position is
/// written as a receiver without one writes it: empty position and speed
/// fields, RMC status V, GGA quality 0, GSA fix type 1.
pub fn gps_epoch(fix: &GpsFix) -> String {
    let (time, date) = utc(fix.t);
    let mut out = String::with_capacity(512);
    let has = fix.fix.has_position()
        && fix.lat_deg.is_finite()
        && fix.lon_deg.is_finite()
        && fix.alt_m.is_finite();
    if !has {
        sentence(&mut out, &format!("GNRMC,{time},V,,,,,,,{date},,,N,V"));
        sentence(&mut out, "GNVTG,,T,,M,,N,,K,N");
        sentence(&mut out, &format!("GNGGA,{time},,,,,0,00,99.99,,,,,,"));
        sentence(&mut out, "GNGSA,A,1,,,,,,,,,,,,,99.99,99.99,99.99,1");
        sentence(&mut out, &format!("GNGST,{time},,,,,,,"));
        return out;
    }
    let (quality, mode) = match fix.fix {
        FixType::Dgps => (2, 'D'),
        FixType::RtkFixed => (4, 'R'),
        FixType::RtkFloat => (5, 'F'),
        _ => (1, 'A'),
    };
    let gsa_fix = if fix.fix == FixType::Fix2d { 2 } else { 3 };
    let lat = angle(fix.lat_deg, false);
    let lon = angle(fix.lon_deg, true);
    let sog = if fix.sog.is_finite() {
        fix.sog.max(0.0)
    } else {
        0.0
    };
    let kn = sog / KNOT_MPS;
    let cog = if fix.cog.is_finite() {
        fix.cog.to_degrees().rem_euclid(360.0)
    } else {
        0.0
    };
    // 360.000 after rounding reads back as 2 pi: write 0 instead.
    let cog = if cog >= 359.9995 { 0.0 } else { cog };
    let hdop = if fix.hdop.is_finite() {
        fix.hdop
    } else {
        99.99
    };
    let (h_acc, v_acc) = (finite_or(fix.h_acc, 99.0), finite_or(fix.v_acc, 99.0));
    let vdop = v_acc / UERE_M;
    let pdop = hdop.hypot(vdop);
    let msl = fix.alt_m - GEOID_SEPARATION_M;
    sentence(
        &mut out,
        &format!("GNRMC,{time},A,{lat},{lon},{kn:.3},{cog:.3},{date},,,{mode},V"),
    );
    sentence(
        &mut out,
        &format!("GNVTG,{cog:.3},T,,M,{kn:.3},N,{:.3},K,{mode}", sog * 3.6),
    );
    sentence(
        &mut out,
        &format!(
            "GNGGA,{time},{lat},{lon},{quality},{:02},{hdop:.2},{msl:.3},M,{GEOID_SEPARATION_M:.3},M,,",
            fix.satellites
        ),
    );
    let mut sats = String::new();
    for i in 0..12 {
        if i < fix.satellites as usize {
            let _ = write!(sats, "{:02},", i + 1);
        } else {
            sats.push(',');
        }
    }
    sentence(
        &mut out,
        &format!("GNGSA,A,{gsa_fix},{sats}{pdop:.2},{hdop:.2},{vdop:.2},1"),
    );
    sentence(
        &mut out,
        &format!(
            "GNGST,{time},{:.3},{h_acc:.3},{h_acc:.3},0.0,{h_acc:.3},{h_acc:.3},{v_acc:.3}",
            h_acc.hypot(v_acc)
        ),
    );
    out
}

fn finite_or(x: f64, or: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        or
    }
}

/// One ping of the sounder: DPT (depth below the transducer, m; the
/// transducer's `offset_m`, positive to the waterline; the scale's
/// `range_m`) and DBT (feet, metres, fathoms). No echo leaves the depth
/// fields empty.
pub fn depth(s: &DepthSample, offset_m: f64, range_m: f64) -> String {
    let mut out = String::with_capacity(96);
    match s.depth_m.filter(|d| d.is_finite() && *d >= 0.0) {
        Some(d) => {
            sentence(
                &mut out,
                &format!("SDDPT,{d:.2},{offset_m:.2},{range_m:.0}"),
            );
            sentence(
                &mut out,
                &format!("SDDBT,{:.1},f,{d:.2},M,{:.1},F", d / FOOT_M, d / FATHOM_M),
            );
        }
        None => {
            sentence(&mut out, &format!("SDDPT,,{offset_m:.2},{range_m:.0}"));
            sentence(&mut out, "SDDBT,,f,,M,,F");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use autopilot::drivers::nmea::{Nmea, NmeaOutput};

    fn fix(t: f64) -> GpsFix {
        GpsFix {
            t,
            fix: FixType::Fix3d,
            lat_deg: 57.049_876_543_21,
            lon_deg: -9.920_123_456_78,
            alt_m: 1.234,
            sog: 1.5,
            cog: 4.0,
            satellites: 10,
            hdop: 0.9,
            h_acc: 1.2,
            v_acc: 2.5,
            speed_acc: 0.1,
        }
    }

    /// Everything the reader made of `text`, with its counts checked clean.
    fn read(text: &str) -> Vec<NmeaOutput> {
        let mut n = Nmea::new();
        n.push(0.0, text.as_bytes());
        n.flush();
        let c = n.counts();
        assert_eq!(
            c.bad_checksum + c.bad_fields + c.unknown_type + c.too_long,
            0,
            "{c:?}"
        );
        assert_eq!(c.garbage_bytes + c.partial + c.no_checksum, 0, "{c:?}");
        std::iter::from_fn(|| n.poll()).collect()
    }

    fn gps(out: &[NmeaOutput]) -> Vec<GpsFix> {
        out.iter()
            .map(|o| match o {
                NmeaOutput::Gps(g) => g.fix,
                NmeaOutput::Depth(_) => panic!("a sounding from the receiver"),
            })
            .collect()
    }

    #[test]
    fn an_epoch_reads_back_as_the_same_fix() {
        let (a, b) = (fix(0.2), fix(0.4));
        let text = gps_epoch(&a) + &gps_epoch(&b);
        assert!(text.lines().all(|l| l.len() <= 100), "{text}");
        let fixes = gps(&read(&text));
        assert_eq!(fixes.len(), 2);
        // The first epoch leaves on its GGA and RMC (the reader's rule); the
        // second has the whole set.
        let g = fixes[1];
        let m_per_deg = 111_320.0;
        assert!((g.lat_deg - b.lat_deg).abs() * m_per_deg < 0.01);
        assert!((g.lon_deg - b.lon_deg).abs() * m_per_deg * b.lat_deg.to_radians().cos() < 0.01);
        assert!((g.alt_m - b.alt_m).abs() < 1e-3, "{}", g.alt_m);
        assert!((g.sog - b.sog).abs() < 1e-3);
        assert!((g.cog - b.cog).abs() < 1e-4);
        assert_eq!((g.fix, g.satellites), (FixType::Fix3d, 10));
        assert!((g.hdop - 0.9).abs() < 1e-9);
        assert!((g.h_acc - 1.2).abs() < 1e-9);
        assert!((g.v_acc - 2.5).abs() < 1e-9);
        assert!(fixes[0].fix.has_position());
        assert!((fixes[0].lat_deg - a.lat_deg).abs() * m_per_deg < 0.01);
    }

    #[test]
    fn the_utc_of_validity_and_the_date() {
        let mut n = Nmea::new();
        n.push(0.0, gps_epoch(&fix(3600.0 * 12.0 + 61.25)).as_bytes());
        n.flush();
        let NmeaOutput::Gps(r) = n.poll().unwrap() else {
            panic!()
        };
        let utc = r.utc.unwrap();
        let d = utc.date.unwrap();
        // 12:00:00 + 12 h 1 min 1.25 s: the next day, 00:01:01.25.
        assert_eq!((d.year, d.month, d.day), (2026, 6, 2));
        assert_eq!(utc.time_of_day_us, 61_250_000);
        assert_eq!(&r.talker, b"GN");
        assert_eq!(civil_from_days(UTC_START.0), (2026, 6, 1));
    }

    #[test]
    fn fix_types_and_the_southern_and_eastern_hemispheres() {
        for (ty, lat) in [
            (FixType::Fix2d, -33.5),
            (FixType::Dgps, 0.000_000_1),
            (FixType::RtkFloat, 89.999_999_999),
            (FixType::RtkFixed, -0.5),
        ] {
            let mut f = fix(1.0);
            f.fix = ty;
            f.lat_deg = lat;
            f.lon_deg = 179.999_999_99;
            let mut next = f;
            next.t += 0.2;
            let g = gps(&read(&(gps_epoch(&f) + &gps_epoch(&next))))[1];
            assert_eq!(g.fix, ty);
            assert!((g.lat_deg - lat).abs() < 1e-7, "{lat}: {}", g.lat_deg);
            assert!((g.lon_deg - f.lon_deg).abs() < 1e-7);
        }
    }

    #[test]
    fn no_fix_is_written_without_a_position() {
        let mut f = fix(0.2);
        f.fix = FixType::NoFix;
        let text = gps_epoch(&fix(0.0)) + &gps_epoch(&f) + &gps_epoch(&fix(0.4));
        let fixes = gps(&read(&text));
        assert_eq!(fixes.len(), 3);
        let g = fixes[1];
        assert_eq!(g.fix, FixType::NoFix);
        assert!(g.lat_deg.is_nan() && g.lon_deg.is_nan());
        assert!(fixes[2].fix.has_position(), "and the next fix comes back");
        f.fix = FixType::NoGps;
        assert!(gps_epoch(&f).contains(",V,,,,,"));
    }

    #[test]
    fn soundings_read_back_with_their_offset_and_no_echo_empty() {
        let text = depth(
            &DepthSample {
                t: 0.0,
                depth_m: Some(12.345),
            },
            0.1,
            100.0,
        ) + &depth(
            &DepthSample {
                t: 0.1,
                depth_m: None,
            },
            0.1,
            100.0,
        );
        let out = read(&text);
        let d: Vec<_> = out
            .iter()
            .map(|o| match o {
                NmeaOutput::Depth(d) => *d,
                NmeaOutput::Gps(_) => panic!(),
            })
            .collect();
        // DPT and DBT of one ping give one sounding.
        assert_eq!(d.len(), 2);
        assert!((d[0].sample.depth_m.unwrap() - 12.345).abs() < 0.006);
        assert_eq!(d[0].offset_m, Some(0.1));
        assert_eq!(d[0].max_range_m, Some(100.0));
        assert_eq!(d[1].sample.depth_m, None);
        // The DBT alone (a reader without DPT) gives the same depth.
        let dbt = text.lines().nth(1).unwrap().to_owned() + "\r\n";
        let NmeaOutput::Depth(only) = read(&dbt)[0] else {
            panic!()
        };
        assert!((only.sample.depth_m.unwrap() - 12.345).abs() < 0.006);
    }

    #[test]
    fn checksums_are_the_xor_of_the_payload() {
        for line in gps_epoch(&fix(0.0)).split_terminator("\r\n") {
            let (payload, sum) = line[1..].split_once('*').unwrap();
            let x = payload.bytes().fold(0u8, |a, b| a ^ b);
            assert_eq!(sum, format!("{x:02X}"), "{line}");
        }
    }
}
