//! Cost of the MAVLink vehicle services per boat: one simulated second of a
//! boat's telemetry at the default stream rates (about 30 messages), and a
//! full parameter list. The figure bounds how many boats one core serves.

use criterion::{criterion_group, criterion_main, Criterion};
use fleet_link::dialect::{MavMessage, PARAM_REQUEST_LIST_DATA};

use autopilot::params::ParamStore;
use autopilot::vehicle::boat::{boat_vehicle, param_defs};
use fleet_link::Origin;

fn one_second_of_telemetry(c: &mut Criterion) {
    let mut v = boat_vehicle(ParamStore::new(param_defs()), Vec::new(), 0.0);
    let mut t = 0.0;
    c.bench_function("vehicle: 1 s of default telemetry (20 Hz polling)", |b| {
        b.iter(|| {
            let mut n = 0usize;
            for _ in 0..20 {
                t += 0.05;
                while let Some(o) = v.poll_transmit(t) {
                    std::hint::black_box(&o);
                    n += 1;
                }
            }
            n
        })
    });
}

fn full_parameter_list(c: &mut Criterion) {
    let mut v = boat_vehicle(ParamStore::new(param_defs()), Vec::new(), 0.0);
    let mut t = 0.0;
    let gcs = Origin::local(255, 190);
    let req = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 0,
    });
    c.bench_function("vehicle: full PARAM_REQUEST_LIST answered", |b| {
        b.iter(|| {
            v.handle(t, gcs, &req);
            let mut n = 0;
            while let Some(wake) = v.poll_timeout() {
                t = t.max(wake);
                while let Some(o) = v.poll_transmit(t) {
                    n += usize::from(matches!(o.msg.typed(), Some(MavMessage::PARAM_VALUE(_))));
                }
                if n >= v.backend().params().len() {
                    break;
                }
            }
            n
        })
    });
}

criterion_group!(benches, one_second_of_telemetry, full_parameter_list);
criterion_main!(benches);
