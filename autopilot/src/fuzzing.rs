//! Entry points of the fuzz targets (`fuzz/`) that live in this crate: a
//! boat's whole MAVLink vehicle, its parameter service, and the parameter
//! file reader. The corpus regression tests below run the committed seeds
//! through them on the stable toolchain.

use fleet_link::dialect::MavMessage;
use fleet_link::fuzzing::frames;

use crate::autopilot::Autopilot;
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
}
