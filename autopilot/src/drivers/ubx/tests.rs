//! The UBX reader on frames of its own encoder and on hand-made payloads.

use std::f64::consts::TAU;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn fix(ty: FixType) -> GpsFix {
    GpsFix {
        t: 0.0,
        fix: ty,
        lat_deg: 57.049_876_5,
        lon_deg: -9.920_123_4,
        alt_m: 41.234,
        sog: 1.5,
        cog: 4.0,
        satellites: 14,
        hdop: 1.27,
        h_acc: 1.2,
        v_acc: 2.5,
        speed_acc: 0.12,
    }
}

fn utc(s: u64) -> Utc {
    Utc {
        date: Some(Date {
            year: 2026,
            month: 6,
            day: 1,
        }),
        time_of_day_us: (12 * 3600 + s) * 1_000_000 + 250_000,
    }
}

/// Every reading of `bytes` pushed whole at `now`, and the counts.
fn read(bytes: &[u8]) -> (Vec<UbxReading>, Counts) {
    let mut u = Ubx::new();
    u.push(1.0, bytes);
    (std::iter::from_fn(|| u.poll()).collect(), u.counts())
}

/// A NAV-PVT payload of the encoder, changed by `edit`.
type Edit = dyn Fn(&mut Vec<u8>);

fn edited(f: &GpsFix, edit: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
    let frame = nav_pvt_frame(f, Some(&utc(0)));
    let mut p = frame[6..6 + NAV_PVT_LEN].to_vec();
    edit(&mut p);
    super::frame(NAV_CLASS, NAV_PVT_ID, &p)
}

fn stream(n: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..n {
        let mut f = fix(FixType::Fix3d);
        f.lat_deg += i as f64 * 1e-5;
        out.extend(nav_pvt_frame(&f, Some(&utc(i as u64))));
    }
    out
}

#[test]
fn a_frame_is_sync_class_id_length_payload_and_fletcher() {
    let f = frame(0x06, 0x01, &[0xF0, 0x05, 0x00]);
    // CFG-MSG turning GxVTG off, as u-center writes it.
    assert_eq!(
        f,
        [0xB5, 0x62, 0x06, 0x01, 0x03, 0x00, 0xF0, 0x05, 0x00, 0xFF, 0x19]
    );
    let (r, c) = read(&f);
    assert!(r.is_empty());
    assert_eq!((c.frames, c.unknown_message, c.bad()), (1, 1, 0));
}

#[test]
fn a_fix_reads_back_as_written() {
    let want = fix(FixType::Fix3d);
    let frame = nav_pvt_frame(&want, Some(&utc(61)));
    assert_eq!(frame.len(), 8 + NAV_PVT_LEN);
    let (r, c) = read(&frame);
    assert_eq!((r.len(), c.nav_pvt, c.bad()), (1, 1, 0), "{c:?}");
    let g = r[0].fix;
    assert_eq!(g.t, 1.0, "stamped with the host time of its bytes");
    assert_eq!((g.fix, g.satellites), (FixType::Fix3d, 14));
    assert!((g.lat_deg - want.lat_deg).abs() < 0.6e-7);
    assert!((g.lon_deg - want.lon_deg).abs() < 0.6e-7);
    assert!((g.alt_m - want.alt_m).abs() < 1e-3);
    assert!((g.sog - 1.5).abs() < 1e-3 && (g.cog - 4.0).abs() < 1e-6);
    assert!((g.h_acc - 1.2).abs() < 1e-3 && (g.v_acc - 2.5).abs() < 1e-3);
    assert!((g.speed_acc - 0.12).abs() < 1e-3);
    assert!((g.hdop - 1.27).abs() < 1e-9, "pDOP used for hdop");
    let u = r[0].utc.unwrap();
    assert_eq!(u, utc(61));
    assert!(r[0].utc_fully_resolved);
    // 2026-06-01 is a Monday: 1 day, 12:01:01.25 and 18 s into the GPS week.
    assert_eq!(
        r[0].itow_ms,
        ((86_400 + 12 * 3600 + 61 + 18) * 1000 + 250) as u32
    );
}

#[test]
fn fix_types_from_fixtype_and_flags() {
    for ty in [
        FixType::Fix2d,
        FixType::Fix3d,
        FixType::Dgps,
        FixType::RtkFloat,
        FixType::RtkFixed,
    ] {
        let (r, _) = read(&nav_pvt_frame(&fix(ty), None));
        assert_eq!(r[0].fix.fix, ty);
        assert!(r[0].fix.lat_deg.is_finite());
        assert_eq!(r[0].utc, None, "no time, none given");
    }
    // Dead reckoning combined with GNSS is a 3D fix.
    let f = fix(FixType::Fix3d);
    let (r, _) = read(&edited(&f, |p| p[20] = 4));
    assert_eq!(r[0].fix.fix, FixType::Fix3d);
    // Dead reckoning only, time only, an unknown type, gnssFixOK clear,
    // invalidLlh: no fix and no position.
    let cases: [&Edit; 5] = [
        &|p| p[20] = 1,
        &|p| p[20] = 5,
        &|p| p[20] = 9,
        &|p| p[21] &= !1,
        &|p| p[78] |= 1,
    ];
    for edit in cases {
        let (r, c) = read(&edited(&f, edit));
        let g = r[0].fix;
        assert_eq!(g.fix, FixType::NoFix, "{c:?}");
        assert!(g.lat_deg.is_nan() && g.lon_deg.is_nan() && g.alt_m.is_nan());
    }
}

#[test]
fn a_cold_start_has_no_fix_and_no_position() {
    // A receiver just powered: fixType 0, no valid time, zeros everywhere.
    let mut p = vec![0u8; NAV_PVT_LEN];
    p[40..48].copy_from_slice(&[0xFF; 8]);
    let (r, c) = read(&frame(NAV_CLASS, NAV_PVT_ID, &p));
    assert_eq!(c.bad(), 0);
    let g = r[0].fix;
    assert_eq!(g.fix, FixType::NoFix);
    assert!(g.lat_deg.is_nan() && g.lon_deg.is_nan() && g.alt_m.is_nan());
    assert_eq!(r[0].utc, None);
    // The encoder writes a no-fix as that receiver does.
    let (r, _) = read(&nav_pvt_frame(&fix(FixType::NoFix), Some(&utc(0))));
    assert_eq!(r[0].fix.fix, FixType::NoFix);
    assert!(r[0].fix.lat_deg.is_nan());
    assert!(r[0].fix.h_acc > 1e6);
    // A time without date: time only.
    let (r, _) = read(&edited(&fix(FixType::Fix3d), |p| p[11] = 0b10));
    let u = r[0].utc.unwrap();
    assert_eq!((u.date, u.time_of_day_us), (None, utc(0).time_of_day_us));
}

#[test]
fn course_is_0_to_2pi_and_speed_not_negative() {
    let f = fix(FixType::Fix3d);
    let (r, _) = read(&edited(&f, |p| {
        p[64..68].copy_from_slice(&(-9_000_000i32).to_le_bytes());
        p[60..64].copy_from_slice(&(-5i32).to_le_bytes());
    }));
    assert!((r[0].fix.cog - 270f64.to_radians()).abs() < 1e-9);
    assert_eq!(r[0].fix.sog, 0.0);
    let mut g = f;
    g.cog = TAU - 1e-9;
    let (r, _) = read(&nav_pvt_frame(&g, None));
    assert!((0.0..TAU).contains(&r[0].fix.cog));
}

#[test]
fn the_same_readings_at_every_split_and_any_chunking() {
    let b = stream(3);
    let (want, want_counts) = read(&b);
    assert_eq!(want.len(), 3);
    for cut in 0..=b.len() {
        let mut u = Ubx::new();
        u.push(1.0, &b[..cut]);
        u.push(1.0, &b[cut..]);
        let got: Vec<_> = std::iter::from_fn(|| u.poll()).collect();
        assert_eq!(
            (got, u.counts()),
            (want.clone(), want_counts),
            "cut at {cut}"
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(92);
    for _ in 0..50 {
        let mut u = Ubx::new();
        let mut i = 0;
        while i < b.len() {
            let k = rng.gen_range(1..40).min(b.len() - i);
            u.push(1.0, &b[i..i + k]);
            i += k;
        }
        let got: Vec<_> = std::iter::from_fn(|| u.poll()).collect();
        assert_eq!((got, u.counts()), (want.clone(), want_counts));
    }
}

#[test]
fn a_frame_is_stamped_when_its_first_byte_came() {
    let b = stream(1);
    let mut u = Ubx::new();
    u.push(3.0, &b[..10]);
    u.push(3.5, &b[10..]);
    assert_eq!(u.poll().unwrap().fix.t, 3.0);
}

#[test]
fn garbage_between_frames_is_counted_and_every_frame_read() {
    let mut rng = ChaCha8Rng::seed_from_u64(38400);
    let mut b = Vec::new();
    let mut junk = 0;
    for i in 0..100 {
        let mut g = vec![0u8; rng.gen_range(0..60)];
        rng.fill(&mut g[..]);
        // No sync byte in this junk: every byte of it is counted.
        g.retain(|&x| x != SYNC[0]);
        junk += g.len();
        b.extend(g);
        b.extend(nav_pvt_frame(&fix(FixType::Fix3d), Some(&utc(i))));
    }
    let (r, c) = read(&b);
    assert_eq!(r.len(), 100);
    assert_eq!(c.garbage_bytes, junk as u64);
    assert_eq!((c.bad_checksum, c.too_long), (0, 0));
    // Junk with sync bytes and made-up headers: still every frame.
    let mut b = Vec::new();
    for i in 0..100 {
        let mut g = vec![0u8; rng.gen_range(0..60)];
        rng.fill(&mut g[..]);
        if i % 3 == 0 {
            g.extend_from_slice(&[0xB5, 0x62, 0x01, 0x07, rng.gen(), rng.gen()]);
        }
        b.extend(g);
        b.extend(nav_pvt_frame(&fix(FixType::Fix3d), Some(&utc(i))));
    }
    let (r, c) = read(&b);
    assert_eq!(r.len(), 100, "{c:?}");
    assert!(c.garbage_bytes > 1000 && c.bad() > c.garbage_bytes, "{c:?}");
}

#[test]
fn a_bad_checksum_is_refused_and_the_next_frame_read() {
    let mut b = nav_pvt_frame(&fix(FixType::Fix3d), Some(&utc(0)));
    let last = b.len() - 1;
    b[last] ^= 0x40;
    let mut bad_payload = nav_pvt_frame(&fix(FixType::Fix3d), Some(&utc(0)));
    bad_payload[30] ^= 1;
    b.extend(bad_payload);
    b.extend(nav_pvt_frame(&fix(FixType::RtkFixed), Some(&utc(1))));
    let (r, c) = read(&b);
    assert_eq!(c.bad_checksum, 2);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].fix.fix, FixType::RtkFixed);
}

#[test]
fn a_truncated_frame_does_not_hide_the_next() {
    // A cut header may claim up to MAX_PAYLOAD bytes: the frames after it
    // are read once that much has come, each dated by its own bytes.
    let cut = nav_pvt_frame(&fix(FixType::Fix3d), Some(&utc(0)));
    let after = nav_pvt_frame(&fix(FixType::Fix2d), Some(&utc(1)));
    let n = MAX_FRAME / after.len() + 2;
    for keep in 1..cut.len() {
        let mut u = Ubx::new();
        u.push(1.0, &cut[..keep]);
        for i in 0..n {
            u.push(2.0 + i as f64, &after);
        }
        let r: Vec<_> = std::iter::from_fn(|| u.poll()).collect();
        let c = u.counts();
        assert_eq!(r.len(), n, "cut after {keep}: {c:?}");
        for (i, g) in r.iter().enumerate() {
            assert_eq!((g.fix.fix, g.fix.t), (FixType::Fix2d, 2.0 + i as f64));
        }
        assert!(c.bad() > 0);
    }
}

#[test]
fn refusals_by_reason() {
    let good = nav_pvt_frame(&fix(FixType::Fix3d), None);
    // A length above the bound: refused at the header.
    let mut b = vec![0xB5, 0x62, 0x01, 0x07, 0x01, 0x08];
    b.extend(&good);
    let (r, c) = read(&b);
    assert_eq!((r.len(), c.too_long, c.garbage_bytes), (1, 1, 4));
    // A u-blox 7's 84-byte NAV-PVT, refused at its header.
    let (r, c) = read(&[&frame(NAV_CLASS, NAV_PVT_ID, &good[6..6 + 84])[..], &good].concat());
    assert_eq!((r.len(), c.bad_length, c.frames), (1, 1, 1), "{c:?}");
    // A class u-blox does not define, refused at its header.
    let (r, c) = read(&[&[0xB5, 0x62, 0x77, 0x01, 0x10, 0x00][..], &good].concat());
    assert_eq!(
        (r.len(), c.unknown_class, c.garbage_bytes),
        (1, 1, 4),
        "{c:?}"
    );
    // NAV-SAT and ACK-ACK: checked, not read, not bad.
    let mut b = frame(0x01, 0x35, &[0; 8 + 12 * 3]);
    b.extend(frame(0x05, 0x01, &[0x06, 0x01]));
    b.extend(&good);
    let (r, c) = read(&b);
    assert_eq!(r.len(), 1);
    assert_eq!((c.frames, c.unknown_message, c.bad()), (3, 2, 0), "{c:?}");
    // A valid fix out of range.
    let (r, c) = read(&edited(&fix(FixType::Fix3d), |p| {
        p[28..32].copy_from_slice(&950_000_000i32.to_le_bytes())
    }));
    assert!(r.is_empty());
    assert_eq!(c.bad_fields, 1);
}

#[test]
fn noise_keeps_the_buffer_bounded() {
    let mut rng = ChaCha8Rng::seed_from_u64(9600);
    let mut u = Ubx::new();
    for _ in 0..200 {
        let mut g = vec![0u8; 100];
        rng.fill(&mut g[..]);
        if rng.gen_bool(0.3) {
            g[0] = 0xB5;
            g[1] = 0x62;
        }
        u.push(0.0, &g);
        assert!(u.buffered() <= MAX_FRAME);
    }
    while u.poll().is_some() {}
    u.push(1.0, &vec![0u8; MAX_FRAME]);
    u.push(1.0, &stream(2));
    assert_eq!(std::iter::from_fn(|| u.poll()).count(), 2);
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic_nor_overflow(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut u = Ubx::new();
        let k = cut.index(bytes.len() + 1);
        u.push(0.0, &bytes[..k]);
        prop_assert!(u.buffered() <= MAX_FRAME);
        u.push(1.0, &bytes[k..]);
        prop_assert!(u.buffered() <= MAX_FRAME);
        let syncs = bytes.windows(2).filter(|w| w == &SYNC).count() as u64;
        let c = u.counts();
        prop_assert!(c.frames <= syncs);
        while let Some(r) = u.poll() {
            let f = r.fix;
            prop_assert!(f.fix.has_position() == f.lat_deg.is_finite());
            prop_assert!((0.0..TAU).contains(&f.cog) && f.sog >= 0.0);
        }
    }

    #[test]
    fn any_fix_round_trips(
        lat in -90.0f64..90.0, lon in -180.0f64..180.0, alt in -100.0f64..1000.0,
        sog in 0.0f64..30.0, cog in 0.0f64..TAU, sats in 0u8..40,
    ) {
        let mut f = fix(FixType::Fix3d);
        (f.lat_deg, f.lon_deg, f.alt_m, f.sog, f.cog, f.satellites) = (lat, lon, alt, sog, cog, sats);
        let (r, c) = read(&nav_pvt_frame(&f, Some(&utc(5))));
        prop_assert_eq!(c.bad(), 0);
        let g = r[0].fix;
        prop_assert!((g.lat_deg - lat).abs() < 0.6e-7 && (g.lon_deg - lon).abs() < 0.6e-7);
        prop_assert!((g.alt_m - alt).abs() < 0.6e-3 && (g.sog - sog).abs() < 0.6e-3);
        let dc = (g.cog - cog).rem_euclid(TAU);
        prop_assert!(dc.min(TAU - dc) < 1e-6);
        prop_assert_eq!(g.satellites, sats);
    }
}

#[test]
fn frames_packed_by_python_read_as_packed() {
    // fuzz/make_seeds.py's own NAV-PVT encoder: struct packing, as the
    // end-to-end test's.
    let (r, c) = read(include_bytes!("../../../../fuzz/seeds/ubx/seed-ublox-m8"));
    assert_eq!(
        (r.len(), c.frames, c.unknown_message, c.bad()),
        (2, 4, 2, 0)
    );
    let (a, b) = (r[0].fix, r[1].fix);
    assert_eq!((a.fix, a.satellites), (FixType::Fix3d, 14));
    assert!((a.lat_deg - 57.05).abs() < 1e-9 && (a.lon_deg - 9.92).abs() < 1e-9);
    assert!((a.alt_m - 41.234).abs() < 1e-9 && (a.h_acc - 1.2).abs() < 1e-9);
    assert!((a.sog - 1.118).abs() < 1e-9 && (a.cog - 26.56505f64.to_radians()).abs() < 1e-9);
    assert!((a.hdop - 1.27).abs() < 1e-9 && (a.speed_acc - 0.12).abs() < 1e-9);
    assert_eq!(b.fix, FixType::RtkFixed);
    let u = r[0].utc.unwrap();
    assert_eq!(u.date.map(|d| (d.year, d.month, d.day)), Some((2026, 6, 1)));
    assert_eq!(u.time_of_day_us, 12 * 3600 * 1_000_000);
}
