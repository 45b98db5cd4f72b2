//! The routing core alone: learning and routing frames as a bridge does for
//! every frame it forwards, for a shore side (a few GCS links) and a fleet
//! of boats each behind its own link.
//!
//! `cargo bench -p fleet-link --bench router`: the figure per frame; msg/s
//! is its inverse.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use fleet_link::dialect::{MavCmd, MavMessage, COMMAND_LONG_DATA, SYSTEM_TIME_DATA};
use fleet_link::frame::FrameDecoder;
use fleet_link::router::{Route, Router};
use fleet_link::{Addr, RawFrame};

/// A mix of what a fleet sends: telemetry broadcasts from boats, and
/// commands from the GCS to one boat.
fn frames(boats: u8) -> Vec<(u32, RawFrame)> {
    let mut out = Vec::new();
    for i in 0..boats {
        let boat = Addr::new(i + 1, 1);
        for k in 0..8u32 {
            let t = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: u64::from(k),
                time_boot_ms: k,
            });
            out.push((u32::from(i) + 10, RawFrame::encode(boat, k as u8, &t)));
        }
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            target_system: i + 1,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        });
        out.push((1, RawFrame::encode(Addr::new(255, 190), i, &cmd)));
    }
    out
}

fn route(c: &mut Criterion) {
    let mut g = c.benchmark_group("router/learn+route");
    for boats in [4u8, 64, 250] {
        let input = frames(boats);
        g.throughput(Throughput::Elements(input.len() as u64));
        g.bench_with_input(BenchmarkId::from_parameter(boats), &input, |b, input| {
            let mut r = Router::new(60.0);
            let mut t = 0.0;
            b.iter(|| {
                let mut n = 0usize;
                t += 0.001;
                for (link, f) in input {
                    r.heard(t, *link, f.sender());
                    n += match r.route(t, *link, f.target()) {
                        Route::AllBut(_) => 1,
                        Route::Links(l) => l.len(),
                        Route::Nowhere => 0,
                    };
                }
                black_box(n)
            })
        });
    }
    g.finish();
}

/// Framing plus target lookup, the rest of a bridge's work per frame.
fn frame_and_target(c: &mut Criterion) {
    let input: Vec<u8> = frames(16)
        .iter()
        .flat_map(|(_, f)| f.bytes().to_vec())
        .collect();
    let n = frames(16).len();
    let mut g = c.benchmark_group("router/frame+target");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("16 boats", |b| {
        b.iter(|| {
            let mut d = FrameDecoder::new();
            d.push(black_box(&input));
            let mut s = 0u32;
            while let Some(Ok(f)) = d.next_frame() {
                s += u32::from(f.target().system_id);
            }
            black_box(s)
        })
    });
    g.finish();
}

criterion_group!(benches, route, frame_and_target);
criterion_main!(benches);
