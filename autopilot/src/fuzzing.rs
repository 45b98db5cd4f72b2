//! Entry points of the fuzz targets (`fuzz/`) that live in this crate: a
//! boat's whole MAVLink vehicle, its parameter service, the parameter
//! file reader, the NMEA 0183 readers and the UBX reader. The corpus regression tests
//! below run the committed seeds through them on the stable toolchain.

use fleet_link::dialect::MavMessage;
use fleet_link::fuzzing::frames;

use crate::autopilot::Autopilot;
use crate::drivers::nmea::{self, Nmea, NmeaOutput};
use crate::drivers::ubx::{self, Ubx};
use crate::params::ParamStore;
use crate::vehicle::boat::{boat_vehicle, param_defs};
use crate::vehicle::{Vehicle, VehicleEvent};

/// The parameter protocol's message ids (and HEARTBEAT, which a ground
/// station sends between them): PARAM_REQUEST_READ, PARAM_REQUEST_LIST,
/// PARAM_VALUE, PARAM_SET, the PARAM_EXT_* family.
pub const PARAM_IDS: &[u32] = &[0, 20, 21, 22, 23, 320, 321, 322, 323, 324];

fn run(data: &[u8], ids: &[u32], step_autopilot: bool) -> Vehicle<Autopilot> {
    let mut v = boat_vehicle(ParamStore::new(param_defs()), Vec::new(), 0.0);
    let mut now = 0.0;
    for f in frames(data, ids) {
        now += f.dt;
        let _ = v.handle_frame_on(now, f.link, f.trusted, &f.frame);
        if step_autopilot {
            v.backend_mut().step(now);
        }
        while let Some(e) = v.poll_event() {
            // A host that cannot save: the vehicle takes the plan back.
            if let VehicleEvent::MissionChanged { mission_type, .. } = e {
                if f.frame.sequence() % 4 == 0 {
                    v.plan_not_saved(now, mission_type);
                }
            }
        }
        while let Some(out) = v.poll_transmit(now) {
            if let Some(MavMessage::PARAM_VALUE(p)) = out.msg.typed() {
                assert!(p.param_value.is_finite(), "{p:?}");
            }
        }
    }
    v
}

/// A boat's vehicle fed the frames of `data` (any message of the dialect,
/// see [`frames`]), its autopilot stepped at each.
pub fn vehicle(data: &[u8]) {
    run(data, &[], true);
}

/// The parameter service: a boat's vehicle fed parameter messages; every
/// value it holds afterwards is one its definition takes, and the
/// parameter file it would save reads back bit for bit.
pub fn param_service(data: &[u8]) {
    let v = run(data, PARAM_IDS, false);
    check_store(v.backend().params());
}

/// The parameter file reader: whatever it takes from `data` is a value
/// the definitions take, and saves and reads back bit for bit.
pub fn param_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut s = ParamStore::new(param_defs());
    if s.load_text(text).is_ok() {
        check_store(&s);
    }
}

/// The NMEA 0183 readers (framing, the GNSS and depth assemblers) fed
/// `data` whole and in chunks of 1 to 16 bytes (the first byte says how
/// many): the same sentences, fixes, soundings and counts either way; no
/// more sentences than start bytes; a line never held past its bound; a
/// fix has a position exactly when its type says so, in range; course in
/// 0..2pi, speed and depth not negative.
pub fn nmea(data: &[u8]) {
    let chunk = data.first().map_or(1, |b| usize::from(b % 16) + 1);
    let run = |size: usize| {
        let mut n = Nmea::new();
        for c in data.chunks(size.max(1)) {
            n.push(0.0, c);
            assert!(n.buffered() <= nmea::MAX_LEN);
        }
        n.flush();
        let out: Vec<_> = std::iter::from_fn(|| n.poll()).collect();
        (format!("{out:?}"), out, n.counts())
    };
    let (whole, out, counts) = run(data.len());
    let (chunked, _, chunked_counts) = run(chunk);
    assert_eq!(whole, chunked);
    assert_eq!(counts, chunked_counts);
    let starts = data.iter().filter(|&&b| b == b'$' || b == b'!').count() as u64;
    let c = counts;
    assert!(c.sentences + c.bad_checksum + c.too_long + c.partial <= starts);
    assert!(c.no_checksum <= c.sentences && c.bad_fields <= c.sentences);
    for o in out {
        match o {
            NmeaOutput::Gps(g) => check_fix(&g.fix, g.utc),
            NmeaOutput::Depth(d) => {
                assert!(d.sample.depth_m.is_none_or(|m| m >= 0.0 && m.is_finite()));
            }
        }
    }
}

/// The UBX reader fed `data` whole and in chunks of 1 to 16 bytes (the
/// first byte says how many): the same readings and counts either way; no
/// more frames than sync pairs; a frame never held past its bound; a fix
/// has a position exactly when its type says so, in range; course in
/// 0..2pi, speed not negative.
pub fn ubx(data: &[u8]) {
    let chunk = data.first().map_or(1, |b| usize::from(b % 16) + 1);
    let run = |size: usize| {
        let mut u = Ubx::new();
        for c in data.chunks(size.max(1)) {
            u.push(0.0, c);
            assert!(u.buffered() <= ubx::MAX_FRAME);
        }
        let out: Vec<_> = std::iter::from_fn(|| u.poll()).collect();
        (format!("{out:?}"), out, u.counts())
    };
    let (whole, out, counts) = run(data.len());
    let (chunked, _, chunked_counts) = run(chunk);
    assert_eq!(whole, chunked);
    assert_eq!(counts, chunked_counts);
    let syncs = data.windows(2).filter(|w| w == &ubx::SYNC).count() as u64;
    let c = counts;
    // Every frame tried starts at a sync pair of its own.
    assert!(c.frames + c.bad_checksum + c.too_long + c.unknown_class + c.bad_length <= syncs);
    assert!(c.nav_pvt + c.bad_fields + c.unknown_message <= c.frames);
    for r in out {
        check_fix(&r.fix, r.utc);
    }
}

/// What any receiver's reading must be, whatever the bytes: a position
/// exactly when the fix type says so, in range; course in 0..2pi, speed
/// not negative; the host time it was given (0 here); a time of day
/// within a day.
fn check_fix(f: &crate::sensors::GpsFix, utc: Option<crate::drivers::nmea::Utc>) {
    assert_eq!(f.fix.has_position(), f.lat_deg.is_finite(), "{f:?}");
    assert_eq!(f.lat_deg.is_finite(), f.lon_deg.is_finite(), "{f:?}");
    if f.fix.has_position() {
        assert!(f.lat_deg.abs() <= 90.0 && f.lon_deg.abs() <= 180.0);
        assert!(f.alt_m.is_finite());
    }
    assert!((0.0..std::f64::consts::TAU).contains(&f.cog), "{f:?}");
    assert!(f.sog >= 0.0 && f.sog.is_finite(), "{f:?}");
    assert!(f.t == 0.0);
    if let Some(u) = utc {
        assert!(u.time_of_day_us < 86_401_000_000);
        let _ = u.unix_us();
    }
}

fn check_store(s: &ParamStore) {
    for (d, v) in s.iter() {
        assert_eq!(d.check(v).map(f32::to_bits), Ok(v.to_bits()), "{}", d.name);
    }
    let text = s.to_text();
    let mut back = ParamStore::new(param_defs());
    let report = back.load_text(&text).expect("a saved file reads back");
    assert!(report.rejected.is_empty(), "{:?}", report.rejected);
    for ((d, a), (_, b)) in s.iter().zip(back.iter()) {
        assert_eq!(a.to_bits(), b.to_bits(), "{}", d.name);
    }
    for (name, v) in s.unknown() {
        let w = back.unknown().get(name).copied();
        assert!(
            w.is_some_and(|w| w.to_bits() == v.to_bits() || (w.is_nan() && v.is_nan())),
            "{name}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fleet_link::fuzzing::corpus;

    fn run_corpus(target: &str, f: impl Fn(&[u8])) {
        for (name, data) in corpus(target) {
            eprintln!("{target}/{name}");
            f(&data);
        }
    }

    #[test]
    fn the_vehicle_corpus_runs_clean() {
        run_corpus("vehicle", vehicle);
    }

    #[test]
    fn the_parameter_corpora_run_clean() {
        run_corpus("param_service", param_service);
        run_corpus("param_file", param_file);
    }

    #[test]
    fn the_nmea_corpus_runs_clean() {
        run_corpus("nmea", nmea);
    }

    #[test]
    fn the_ubx_corpus_runs_clean() {
        run_corpus("ubx", ubx);
    }
}
