//! u-blox UBX as the boat's GNSS receiver writes it when told
//! (`--gps-protocol ubx`): one NAV-PVT per delivered fix, from the
//! autopilot's own encoder ([`nav_pvt_frame`]), its UTC the fix's time of
//! validity counted from [`UTC_START`] as the NMEA epochs' is.

use autopilot::drivers::nmea::{Date, Utc};
use autopilot::drivers::ubx::nav_pvt_frame;
use autopilot::sensors::GpsFix;

use super::nmea::{civil_from_days, UTC_START};

/// The UTC of sim time `t` (s, >= 0), to the microsecond.
pub fn utc(t: f64) -> Utc {
    let us = (t.max(0.0) * 1e6).round() as u64 + UTC_START.1 * 1_000_000;
    let day_us = 86_400 * 1_000_000;
    let (y, m, d) = civil_from_days(UTC_START.0 + (us / day_us) as i64);
    Utc {
        date: Some(Date {
            year: y as u16,
            month: m as u8,
            day: d as u8,
        }),
        time_of_day_us: us % day_us,
    }
}

/// The NAV-PVT frame of `fix` (time of validity `fix.t`, sim s).
pub fn gps_frame(fix: &GpsFix) -> Vec<u8> {
    nav_pvt_frame(fix, Some(&utc(fix.t)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use autopilot::drivers::ubx::Ubx;
    use autopilot::sensors::FixType;

    fn fix(t: f64, ty: FixType) -> GpsFix {
        GpsFix {
            t,
            fix: ty,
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

    #[test]
    fn the_simulators_fix_reads_back_through_the_autopilots_reader() {
        let m_per_deg = 111_320.0;
        for ty in [
            FixType::Fix2d,
            FixType::Fix3d,
            FixType::Dgps,
            FixType::RtkFloat,
            FixType::RtkFixed,
        ] {
            let want = fix(61.25, ty);
            let mut u = Ubx::new();
            u.push(7.0, &gps_frame(&want));
            let r = u.poll().expect("one reading per frame");
            assert_eq!(u.counts().bad(), 0);
            let g = r.fix;
            assert_eq!(g.t, 7.0, "dated by the host, as NMEA's");
            assert!((g.lat_deg - want.lat_deg).abs() * m_per_deg < 0.01);
            let m_per_deg_lon = m_per_deg * want.lat_deg.to_radians().cos();
            assert!((g.lon_deg - want.lon_deg).abs() * m_per_deg_lon < 0.01);
            assert!((g.alt_m - want.alt_m).abs() < 1e-3);
            assert!((g.sog - want.sog).abs() < 1e-3);
            assert!((g.cog - want.cog).abs() < 1e-6);
            assert!((g.h_acc - want.h_acc).abs() < 1e-3);
            assert!((g.v_acc - want.v_acc).abs() < 1e-3);
            assert!((g.speed_acc - want.speed_acc).abs() < 1e-3);
            assert!((g.hdop - want.hdop).abs() < 1e-9);
            assert_eq!((g.fix, g.satellites), (ty, 10));
            // 12:00:00 + 61.25 s on the run's first day.
            let utc = r.utc.unwrap();
            let d = utc.date.unwrap();
            assert_eq!((d.year, d.month, d.day), (2026, 6, 1));
            assert_eq!(utc.time_of_day_us, (12 * 3600 + 61) * 1_000_000 + 250_000);
        }
        for ty in [FixType::NoFix, FixType::NoGps] {
            let mut u = Ubx::new();
            u.push(0.0, &gps_frame(&fix(1.0, ty)));
            let g = u.poll().unwrap().fix;
            assert_eq!(g.fix, FixType::NoFix);
            assert!(g.lat_deg.is_nan() && g.lon_deg.is_nan());
        }
    }

    #[test]
    fn the_day_rolls_over_at_midnight() {
        let u = utc(12.0 * 3600.0 + 1.5);
        assert_eq!(u.date.unwrap().day, 2);
        assert_eq!(u.time_of_day_us, 1_500_000);
    }
}
