//! Upload of 100 and 1000 items through the mission protocol's two state
//! machines: in memory (no sockets, zero-latency virtual link: the cost of the
//! protocol itself, which bounds how many boats one process can serve), and
//! over loopback TCP with real time (what `mission upload` costs against a
//! vehicle on this machine).

#[path = "../tests/support/vehicle.rs"]
mod vehicle;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fleet_link::Addr;
use mission::geo::Geo;
use mission::item::{MissionItem, MissionPlan, MissionType};
use mission::protocol::sim::{LinkConfig, Pair};
use mission::protocol::{ClientEvent, MissionClient, MissionServer, ServerConfig, Timing};

fn plan(n: usize) -> MissionPlan {
    let mut p = MissionPlan::new(
        (0..n)
            .map(|i| {
                MissionItem::waypoint(
                    0,
                    Geo::new(
                        57.0 + (i / 50) as f64 * 1e-4,
                        9.9 + (i % 50) as f64 * 1e-4,
                        0.0,
                    ),
                )
            })
            .collect(),
    );
    p.renumber();
    p
}

fn upload(plan: &MissionPlan) -> u32 {
    let link = LinkConfig {
        latency_s: 0.0,
        ..LinkConfig::perfect()
    };
    let mut p = Pair::new(
        MissionClient::new(Addr::new(255, 190), Addr::new(1, 1), Timing::default()),
        MissionServer::new(ServerConfig::new(1, 1)),
        link,
        link,
        1,
    );
    p.a.upload(0.0, MissionType::Mission, plan).unwrap();
    p.run(60.0);
    let mut id = 0;
    while let Some(ev) = p.a.poll_event() {
        if let ClientEvent::Uploaded { opaque_id, .. } = ev {
            id = opaque_id;
        }
    }
    assert_ne!(id, 0, "upload accepted");
    id
}

fn upload_over_tcp(link: &mut mission::cli::link::Link, plan: &MissionPlan) {
    let mut client = link.client(Addr::new(1, 1));
    client
        .upload(link.now(), MissionType::Mission, plan)
        .unwrap();
    let mut ok = false;
    link.drive(&mut client, |e| {
        ok |= matches!(e, ClientEvent::Uploaded { .. })
    })
    .unwrap();
    assert!(ok, "upload accepted");
}

fn bench_loopback(c: &mut Criterion) {
    let v = vehicle::Vehicle::spawn();
    let mut link = v.connect();
    link.wait_vehicle(Some(1), 5.0).unwrap();
    let mut g = c.benchmark_group("upload_loopback_tcp");
    g.sample_size(10);
    for n in [100usize, 1000] {
        let p = plan(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &p, |b, p| {
            b.iter(|| upload_over_tcp(&mut link, p))
        });
    }
    g.finish();
    drop(link);
    v.stop();
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("upload_in_memory");
    for n in [100usize, 1000] {
        let p = plan(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &p, |b, p| {
            b.iter(|| upload(p))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_loopback);
criterion_main!(benches);
