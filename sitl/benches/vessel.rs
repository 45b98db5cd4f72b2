//! Cost of the simulator: one boat's step (dynamics, environment, battery,
//! sensors) and a step of a fleet of 100 boats, in moderate sea with wind and
//! current so every random source is drawn.

use autopilot::sensors::ActuatorCommand;
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use mission::geo::Geo;
use sitl::boat::{SimBoat, SimConfig};
use sitl::environment::SeaState;

fn config(seed: u64) -> SimConfig {
    let mut cfg = SimConfig::aauship(Geo::new(57.0488, 9.9217, 0.0), seed);
    cfg.environment.sea_state = SeaState::MODERATE;
    cfg.environment.wind.speed_mps = 5.0;
    cfg.environment.wind.gust_std_mps = 1.0;
    cfg.environment.current.north_mps = 0.2;
    cfg.environment.current.variation_std_mps = 0.05;
    cfg
}

fn bench(c: &mut Criterion) {
    let cmd = ActuatorCommand::mains(112.0, 108.0);
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(1));
    let mut boat = SimBoat::new(config(1)).unwrap();
    let mut out = Vec::with_capacity(16);
    g.bench_function("one_boat_step", |b| {
        b.iter(|| {
            out.clear();
            boat.step(black_box(&cmd), &mut out);
            black_box(out.len())
        })
    });
    g.throughput(Throughput::Elements(100));
    let mut fleet: Vec<SimBoat> = (0..100).map(|i| SimBoat::new(config(i)).unwrap()).collect();
    g.bench_function("fleet_100_step", |b| {
        b.iter(|| {
            let mut n = 0;
            for boat in &mut fleet {
                out.clear();
                boat.step(black_box(&cmd), &mut out);
                n += out.len();
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
