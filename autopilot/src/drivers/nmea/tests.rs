//! The readers fed sentences in the formats of real receivers and
//! sounders (written out here, checksums computed), cut, corrupted and
//! buried in noise.

use super::sentence::checksum_hex;
use super::*;
use crate::sensors::FixType;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{SQRT_2, TAU};

const KN: f64 = 1852.0 / 3600.0;

/// `$payload*HH\r\n`.
fn s(payload: &str) -> String {
    format!("${payload}*{}\r\n", checksum_hex(payload))
}

fn lat(v: f64) -> String {
    let a = v.abs();
    let d = a.floor();
    let h = if v < 0.0 { 'S' } else { 'N' };
    format!("{:02}{:08.5},{h}", d as u32, (a - d) * 60.0)
}

fn lon(v: f64) -> String {
    let a = v.abs();
    let d = a.floor();
    let h = if v < 0.0 { 'W' } else { 'E' };
    format!("{:03}{:08.5},{h}", d as u32, (a - d) * 60.0)
}

fn hms(sec: u32) -> String {
    format!("{:02}{:02}{:02}", sec / 3600, sec / 60 % 60, sec % 60)
}

/// The position of epoch `i` of the tests' boat, sailing off Aalborg
/// (southern and western hemispheres too, with `sign`).
fn pos(i: usize, sign: f64) -> (f64, f64) {
    (
        sign * (57.05 + i as f64 * 1.3e-5),
        sign * (9.92 + i as f64 * 2.1e-5),
    )
}

/// One epoch of a u-blox NEO-M8 (NMEA 4.10, GN talker, GST enabled):
/// RMC, VTG, GGA, GSA per constellation, GSV, GLL, GST.
fn ublox_epoch(i: usize, sign: f64) -> String {
    let (la, lo) = pos(i, sign);
    let t = format!("{}.00", hms(30_000 + i as u32));
    let (la, lo) = (lat(la), lon(lo));
    [
        s(&format!("GNRMC,{t},A,{la},{lo},3.887,77.52,161226,,,A,V")),
        s("GNVTG,77.52,T,,M,3.887,N,7.199,K,A"),
        s(&format!("GNGGA,{t},{la},{lo},1,12,0.86,12.4,M,41.2,M,,")),
        s("GNGSA,A,3,05,07,13,15,18,23,24,,,,,,1.52,0.86,1.25,1"),
        s("GNGSA,A,3,65,66,72,73,88,,,,,,,,1.52,0.86,1.25,2"),
        s("GPGSV,2,1,07,05,32,286,41,07,15,046,38,13,61,187,45,15,44,233,40,1"),
        s(&format!("GNGLL,{la},{lo},{t},A,A")),
        s(&format!("GNGST,{t},12.0,0.80,0.60,45.0,0.71,0.62,1.40")),
    ]
    .concat()
}

/// One epoch of an older SiRF receiver (NMEA 2.1, GP talker): GGA, GSA,
/// GSV, RMC without the mode field.
fn sirf_epoch(i: usize, sign: f64) -> String {
    let (la, lo) = pos(i, sign);
    let t = format!("{}.000", hms(40_000 + i as u32));
    let (la, lo) = (lat(la), lon(lo));
    [
        s(&format!("GPGGA,{t},{la},{lo},1,07,1.2,3.1,M,42.5,M,,0000")),
        s("GPGSA,A,3,07,02,26,27,09,04,15,,,,,,2.0,1.2,1.6"),
        s("GPGSV,2,1,08,07,79,048,42,02,51,062,43,26,36,256,42,27,27,138,42"),
        s(&format!("GPRMC,{t},A,{la},{lo},2.10,185.3,161226,,")),
    ]
    .concat()
}

fn run(bytes: &[u8]) -> (Vec<NmeaOutput>, Counts) {
    let mut n = Nmea::new();
    n.push(1.0, bytes);
    n.flush();
    (std::iter::from_fn(|| n.poll()).collect(), n.counts())
}

fn fixes(out: &[NmeaOutput]) -> Vec<GpsReading> {
    out.iter()
        .filter_map(|o| match o {
            NmeaOutput::Gps(g) => Some(*g),
            _ => None,
        })
        .collect()
}

fn depths(out: &[NmeaOutput]) -> Vec<DepthReading> {
    out.iter()
        .filter_map(|o| match o {
            NmeaOutput::Depth(d) => Some(*d),
            _ => None,
        })
        .collect()
}

fn near(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn assert_at(g: &GpsReading, i: usize, sign: f64) {
    let (la, lo) = pos(i, sign);
    assert!(near(g.fix.lat_deg, la, 1e-7), "{i}: {} {la}", g.fix.lat_deg);
    assert!(near(g.fix.lon_deg, lo, 1e-7), "{i}: {} {lo}", g.fix.lon_deg);
}

#[test]
fn ublox_m8_gn_talker_every_sentence_of_an_epoch() {
    let mut n = Nmea::new();
    let mut got = Vec::new();
    for i in 0..4 {
        // Each sentence at its own host time: the fix's t is the first's.
        for (k, line) in ublox_epoch(i, 1.0).split_inclusive('\n').enumerate() {
            n.push(10.0 + i as f64 + 0.01 * k as f64, line.as_bytes());
            while let Some(o) = n.poll() {
                got.push((i, k, o));
            }
        }
    }
    // The first epoch leaves at its GGA (sentence 2), the next ones when
    // their GST is in (sentence 7): the u-blox's whole set.
    let at: Vec<_> = got.iter().map(|(i, k, _)| (*i, *k)).collect();
    assert_eq!(at, [(0, 2), (1, 7), (2, 7), (3, 7)]);
    let c = n.counts();
    assert_eq!(c.sentences, 32);
    assert_eq!(c.unknown_type, 8, "GSV and GLL");
    assert_eq!((c.bad_fields, c.bad_checksum, c.no_checksum), (0, 0, 0));
    for (i, _, o) in &got {
        let NmeaOutput::Gps(g) = o else { panic!() };
        let f = g.fix;
        assert_eq!(f.t, 10.0 + *i as f64);
        assert_at(g, *i, 1.0);
        assert_eq!(f.fix, FixType::Fix3d);
        assert_eq!(&g.talker, b"GN");
        assert!(near(f.alt_m, 12.4 + 41.2, 1e-9), "ellipsoidal altitude");
        assert!(near(f.sog, 3.887 * KN, 1e-9));
        assert!(near(f.cog, 77.52f64.to_radians(), 1e-12));
        assert_eq!(f.satellites, 12);
        assert_eq!(f.hdop, 0.86);
        assert_eq!(f.speed_acc, gps::SPEED_ACC_MPS);
        if *i == 0 {
            assert!(near(f.h_acc, 0.86 * gps::UERE_M / SQRT_2, 1e-12));
            assert!(f.v_acc.is_nan(), "its GSA came after");
        } else {
            assert!(near(
                f.h_acc,
                (0.5 * (0.71f64.powi(2) + 0.62f64.powi(2))).sqrt(),
                1e-12
            ));
            assert_eq!(f.v_acc, 1.40);
        }
        let utc = g.utc.unwrap();
        let d = utc.date.unwrap();
        assert_eq!((d.year, d.month, d.day), (2026, 12, 16));
        assert_eq!(utc.time_of_day_us, (30_000 + *i as u64) * 1_000_000);
        // 2026-12-16 08:20:00 UTC and i seconds.
        assert_eq!(utc.unix_us(), Some((1_797_409_200 + *i as i64) * 1_000_000));
    }
}

#[test]
fn sirf_gp_talker_nmea_2_1_rmc_without_mode() {
    let text: String = (0..5).map(|i| sirf_epoch(i, -1.0)).collect();
    let (out, c) = run(text.as_bytes());
    let f = fixes(&out);
    assert_eq!(f.len(), 5);
    assert_eq!(c.bad_fields, 0);
    for (i, g) in f.iter().enumerate() {
        assert_at(g, i, -1.0);
        assert_eq!(g.fix.fix, FixType::Fix3d);
        assert!(near(g.fix.alt_m, 3.1 + 42.5, 1e-9));
        assert!(near(g.fix.sog, 2.10 * KN, 1e-12));
        assert!(near(g.fix.cog, 185.3f64.to_radians(), 1e-12));
        assert!(near(g.fix.h_acc, 1.2 * gps::UERE_M / SQRT_2, 1e-12));
        assert!(near(g.fix.v_acc, 1.6 * gps::UERE_M, 1e-12));
        assert_eq!(g.fix.satellites, 7);
        assert_eq!(g.utc.unwrap().date.unwrap().year, 2026);
    }
}

#[test]
fn gga_and_vtg_only_and_rmc_only_receivers_give_fixes() {
    // GGA + VTG (no RMC): the first epoch is emitted when the second
    // starts, the next ones at their VTG; no date.
    let mut n = Nmea::new();
    let mut when = Vec::new();
    for i in 0..4 {
        let (la, lo) = pos(i, 1.0);
        let gga = s(&format!(
            "GPGGA,{}.0,{},{},2,09,0.9,1.0,M,,M,3.0,0123",
            hms(100 + i as u32),
            lat(la),
            lon(lo)
        ));
        n.push(i as f64, gga.as_bytes());
        n.push(
            i as f64 + 0.1,
            s("GPVTG,350.0,T,347.0,M,1.0,N,1.9,K,D").as_bytes(),
        );
        while let Some(NmeaOutput::Gps(g)) = n.poll() {
            when.push(i);
            assert_at(&g, when.len() - 1, 1.0);
            assert_eq!(g.fix.fix, FixType::Dgps);
            assert_eq!(g.fix.alt_m, 1.0, "no geoid separation: as given");
            assert!(near(g.fix.cog, 350f64.to_radians(), 1e-12));
            assert_eq!(g.utc.unwrap().date, None);
        }
    }
    assert_eq!(when, [1, 1, 2, 3]);

    // RMC only: 2D (no altitude), position and velocity, date.
    let text: String = (0..3)
        .map(|i| {
            let (la, lo) = pos(i, 1.0);
            s(&format!(
                "GPRMC,{},A,{},{},0.0,,311299,,,A",
                hms(200 + i as u32),
                lat(la),
                lon(lo)
            ))
        })
        .collect();
    let (out, _) = run(text.as_bytes());
    let f = fixes(&out);
    assert_eq!(f.len(), 3);
    for (i, g) in f.iter().enumerate() {
        assert_at(g, i, 1.0);
        assert_eq!(g.fix.fix, FixType::Fix2d);
        assert_eq!((g.fix.alt_m, g.fix.sog, g.fix.cog), (0.0, 0.0, 0.0));
        assert_eq!(g.fix.speed_acc, gps::SPEED_ACC_MPS, "at rest, course empty");
        assert!(g.fix.hdop.is_nan() && g.fix.h_acc.is_nan());
        let d = g.utc.unwrap().date.unwrap();
        assert_eq!((d.year, d.month, d.day), (1999, 12, 31));
    }
}

#[test]
fn a_receiver_without_a_fix_gives_no_position() {
    // Cold start: no time, nothing but the quality and the DOPs.
    let cold = [
        s("GPGGA,,,,,,0,00,99.99,,,,,,"),
        s("GPRMC,,V,,,,,,,,,,N"),
        s("GPGSA,A,1,,,,,,,,,,,,,99.99,99.99,99.99"),
    ]
    .concat();
    assert!(cold.starts_with("$GPGGA,,,,,,0,00,99.99,,,,,,*48\r\n"));
    // Time known, no fix yet (u-blox), and a fix lost with the last
    // position still in the fields (quality 0, status V).
    let later = [
        s("GNRMC,083559.00,V,,,,,,,161226,,,N,V"),
        s("GNGGA,083559.00,,,,,0,00,99.99,,,,,,"),
        s("GNRMC,083600.00,V,5703.00000,N,00955.20000,E,,,161226,,,N,V"),
        s("GNGGA,083600.00,5703.00000,N,00955.20000,E,0,03,4.1,3.0,M,41.0,M,,"),
        s("GNGGA,083601.00,5703.00000,N,00955.20000,E,6,03,4.1,3.0,M,41.0,M,,"),
    ]
    .concat();
    let (out, c) = run(format!("{cold}{later}").as_bytes());
    let f = fixes(&out);
    assert_eq!(f.len(), 4);
    assert_eq!(c.bad_fields, 0);
    for g in &f {
        assert_eq!(g.fix.fix, FixType::NoFix);
        assert!(g.fix.lat_deg.is_nan() && g.fix.lon_deg.is_nan() && g.fix.alt_m.is_nan());
        assert!(!g.fix.fix.has_position());
    }
    assert_eq!(f[0].utc, None);
    assert_eq!(f[0].fix.hdop, 99.99);
    assert!(f[1].utc.unwrap().date.is_some());
    assert_eq!(f[3].fix.satellites, 3, "dead reckoning is no fix");
}

#[test]
fn garmin_sounder_dpt_and_dbt_one_sample_a_ping() {
    // A Garmin echoMAP: DPT (with offset and range) and DBT each ping.
    let text = [
        s("SDDPT,4.2,0.4,100.0"),
        s("SDDBT,13.8,f,4.2,M,2.3,F"),
        s("SDDPT,,0.4,100.0"),
        s("SDDBT,,f,,M,,F"),
        s("SDDPT,4.5,-0.6"),
        s("SDDBT,14.8,f,4.5,M,2.5,F"),
    ]
    .concat();
    let (out, c) = run(text.as_bytes());
    let d = depths(&out);
    assert_eq!(c.bad_fields, 0);
    assert_eq!(d.len(), 3);
    assert!(d
        .iter()
        .all(|r| r.source == DepthSource::Dpt && &r.talker == b"SD"));
    assert_eq!(d[0].sample.depth_m, Some(4.2));
    assert_eq!((d[0].offset_m, d[0].max_range_m), (Some(0.4), Some(100.0)));
    assert_eq!(d[1].sample.depth_m, None, "no bottom echo");
    assert_eq!((d[2].offset_m, d[2].max_range_m), (Some(-0.6), None));
    assert_eq!(
        out[0].measurement(),
        crate::sensors::Measurement::Depth(d[0].sample)
    );
}

#[test]
fn airmar_ii_dbt_metres_else_feet_else_fathoms() {
    let text = [
        "$IIDBT,036.3,f,011.1,M,006.0,F\r\n".to_string(), // no checksum
        s("IIDBT,036.3,f,,M,,F"),
        s("YXDBT,,f,,M,006.0,F"),
        s("IIDBT,,,,,,"),
    ]
    .concat();
    let (out, c) = run(text.as_bytes());
    let d = depths(&out);
    assert_eq!(c.no_checksum, 1);
    let m: Vec<_> = d.iter().map(|r| r.sample.depth_m).collect();
    assert_eq!(m[0], Some(11.1));
    assert!(near(m[1].unwrap(), 36.3 * 0.3048, 1e-12));
    assert!(near(m[2].unwrap(), 6.0 * 1.8288, 1e-12));
    assert_eq!(m[3], None);
    assert!(d
        .iter()
        .all(|r| r.source == DepthSource::Dbt && r.offset_m.is_none()));
    // Fields that do not parse: counted, no sample.
    let (out, c) = run(
        [s("SDDBT,12,x,3,M,2,F"), s("SDDPT,-1.0,0.5"), s("SDDPT,abc")]
            .concat()
            .as_bytes(),
    );
    assert!(out.is_empty());
    assert_eq!(c.bad_fields, 3);
}

#[test]
fn wrong_checksums_and_cut_sentences_lose_only_themselves() {
    let mut text = String::new();
    for i in 0..6 {
        let e = ublox_epoch(i, 1.0);
        let e = match i {
            // The GGA's checksum wrong: the epoch's fix from its RMC.
            2 => e.replacen(",1,12,0.86,", ",1,12,0.87,", 1),
            // The RMC cut by a reconnect, a new sentence in its middle.
            4 => {
                let cut = e.find("$GNVTG").unwrap();
                format!("{}{}", &e[..cut / 2], &e[cut..])
            }
            _ => e,
        };
        text.push_str(&e);
    }
    let (out, c) = run(text.as_bytes());
    assert_eq!(c.bad_checksum, 1);
    assert_eq!(c.partial, 1);
    let f = fixes(&out);
    assert_eq!(f.len(), 6);
    for (i, g) in f.iter().enumerate() {
        assert_at(g, i, 1.0);
    }
    assert_eq!(f[2].fix.fix, FixType::Fix2d, "no altitude without GGA");
    assert_eq!(f[4].fix.fix, FixType::Fix3d);
    assert_eq!(f[4].utc.unwrap().date, None, "no RMC");
}

/// Every receiver's format in one stream (a multiplexer on one port).
fn mixed_stream() -> String {
    let mut t = String::new();
    for i in 0..3 {
        t.push_str(&ublox_epoch(i, 1.0));
        t.push_str(&s("SDDPT,4.2,0.4,100.0"));
        t.push_str(&s("SDDBT,13.8,f,4.2,M,2.3,F"));
    }
    t.push_str("$GNRMC,0835"); // cut
    t.push_str(&s("GNGGA,,,,,,0,00,99.99,,,,,,"));
    t.push_str("$IIDBT,036.3,f,011.1,M,006.0,F\n");
    t
}

fn debug(out: &[NmeaOutput], c: Counts) -> String {
    format!("{out:?} {c:?}")
}

#[test]
fn any_chunking_gives_the_same_output() {
    let text = mixed_stream();
    let b = text.as_bytes();
    let (whole, c) = run(b);
    assert_eq!(fixes(&whole).len(), 4);
    assert_eq!(depths(&whole).len(), 4);
    let want = debug(&whole, c);
    let chunked = |sizes: &mut dyn FnMut() -> usize| {
        let mut n = Nmea::new();
        let mut i = 0;
        while i < b.len() {
            let k = sizes().min(b.len() - i);
            n.push(1.0, &b[i..i + k]);
            i += k;
        }
        n.flush();
        let out: Vec<_> = std::iter::from_fn(|| n.poll()).collect();
        debug(&out, n.counts())
    };
    assert_eq!(chunked(&mut || 1), want, "a byte at a time");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        assert_eq!(chunked(&mut || rng.gen_range(1..40)), want);
    }
    for cut in 0..=b.len() {
        let mut n = Nmea::new();
        n.push(1.0, &b[..cut]);
        n.push(1.0, &b[cut..]);
        n.flush();
        let out: Vec<_> = std::iter::from_fn(|| n.poll()).collect();
        assert_eq!(debug(&out, n.counts()), want, "cut at {cut}");
    }
}

#[test]
fn noise_at_the_wrong_baud_rate_then_good_sentences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4800);
    let mut n = Nmea::new();
    let mut noise = vec![0u8; 20_000];
    rng.fill(&mut noise[..]);
    n.push(0.0, &noise);
    let c = n.counts();
    assert!(c.garbage_bytes > 10_000, "{c:?}");
    assert!(n.buffered() <= MAX_LEN);
    while n.poll().is_some() {}
    // The receiver at the right rate again: the line under way ends at
    // the first start byte, every epoch after it is read.
    n.push(1.0, sirf_epoch(0, 1.0).as_bytes());
    n.push(2.0, sirf_epoch(1, 1.0).as_bytes());
    n.flush();
    let f: Vec<_> = std::iter::from_fn(|| n.poll()).collect();
    let f = fixes(&f);
    assert_eq!(f.len(), 2);
    assert_at(&f[0], 0, 1.0);
    assert_at(&f[1], 1, 1.0);
    assert!(n.counts().garbage_bytes >= c.garbage_bytes);
}

#[test]
fn every_good_fix_is_used_between_garbage_lines() {
    let mut rng = ChaCha8Rng::seed_from_u64(183);
    let mut text = Vec::new();
    let n_epochs = 200;
    for i in 0..n_epochs {
        let e = if i % 2 == 0 {
            sirf_epoch(i, 1.0)
        } else {
            ublox_epoch(i, 1.0)
        };
        for line in e.split_inclusive('\n') {
            text.extend_from_slice(line.as_bytes());
            match rng.gen_range(0..6) {
                0 => {
                    let mut g = vec![0u8; rng.gen_range(1..150)];
                    rng.fill(&mut g[..]);
                    text.extend_from_slice(&g);
                    text.extend_from_slice(b"\r\n");
                }
                1 => text.extend_from_slice(s("GPGGA,1,2,3").replace('*', "0*").as_bytes()),
                2 => text.extend_from_slice(b"$GPRMC,1234\r\n"),
                3 => text.extend_from_slice(s("GPRMC,9x9,A,,,,,,,,,").as_bytes()),
                _ => {}
            }
        }
    }
    let (out, c) = run(&text);
    let f = fixes(&out);
    assert_eq!(f.len(), n_epochs);
    for (i, g) in f.iter().enumerate() {
        assert_at(g, i, 1.0);
        assert_eq!(g.fix.fix, FixType::Fix3d, "{i}");
    }
    assert!(
        c.bad_checksum > 0 && c.bad_fields > 0 && c.garbage_bytes > 0,
        "{c:?}"
    );
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic_nor_invent_sentences(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut n = Nmea::new();
        let k = cut.index(bytes.len() + 1);
        n.push(0.0, &bytes[..k]);
        prop_assert!(n.buffered() <= MAX_LEN);
        n.push(1.0, &bytes[k..]);
        n.flush();
        let starts = bytes.iter().filter(|&&b| b == b'$' || b == b'!').count() as u64;
        let c = n.counts();
        prop_assert!(c.sentences <= starts);
        prop_assert!(c.sentences + c.bad_checksum + c.too_long + c.partial <= starts);
        while let Some(o) = n.poll() {
            if let NmeaOutput::Gps(g) = o {
                let f = g.fix;
                prop_assert!(f.fix.has_position() == f.lat_deg.is_finite());
                prop_assert!((0.0..TAU).contains(&f.cog) && f.sog >= 0.0);
            }
        }
    }

    #[test]
    fn sentences_with_arbitrary_fields_never_panic(
        kind in prop::sample::select(vec!["GGA", "RMC", "VTG", "GSA", "GST", "DBT", "DPT"]),
        fields in proptest::collection::vec("[0-9NSEWAVMfF.,+-]{0,10}", 0..8),
    ) {
        let mut n = Nmea::new();
        for _ in 0..3 {
            n.push(0.0, s(&format!("GN{kind},{}", fields.join(","))).as_bytes());
        }
        n.flush();
        prop_assert_eq!(n.counts().sentences, 3);
        while let Some(o) = n.poll() {
            if let NmeaOutput::Gps(g) = o {
                prop_assert!(g.fix.fix.has_position() == g.fix.lat_deg.is_finite());
                prop_assert!(g.fix.lat_deg.is_nan() || g.fix.lat_deg.abs() <= 90.0);
            }
        }
    }
}

#[test]
fn every_gnss_talker_is_read_the_type_decides() {
    for (i, talker) in ["GP", "GN", "GL", "GA", "GB", "BD", "GQ", "ZZ"]
        .iter()
        .enumerate()
    {
        let (la, lo) = pos(i, 1.0);
        let (la, lo) = (lat(la), lon(lo));
        let t = hms(500 + i as u32);
        let text = [
            s(&format!(
                "{talker}GGA,{t},{la},{lo},1,09,0.9,1.0,M,40.0,M,,"
            )),
            s(&format!("{talker}RMC,{t},A,{la},{lo},1.0,90.0,161226,,,A")),
            s(&format!("{talker}DBT,,f,7.5,M,,F")),
        ]
        .concat();
        let (out, c) = run(text.as_bytes());
        let f = fixes(&out);
        assert_eq!((f.len(), depths(&out).len()), (1, 1), "{talker}");
        assert_eq!(&f[0].talker, talker.as_bytes());
        assert_at(&f[0], i, 1.0);
        assert_eq!((c.unknown_type, c.bad_fields), (0, 0));
    }
}
