//! One step of the formation layer (the seed's potential field with
//! clustering, the inter-agent term and the braking barrier) for a boat
//! with N = 4, 16 and 64 neighbours heard, every one of them a member of
//! the formation, some of them close enough to repel and to cluster.

use autopilot::autopilot::Autopilot;
use autopilot::formation::{
    Formation, FormationConfig, LeaderMotion, Offset, OffsetFrame, PeerReport, ReportKind,
    SlotAssignment, Strategy,
};
use autopilot::params::ParamStore;
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use mission::geo::{Geo, LocalFrame, Ned};
use nalgebra::Vector2;

const HOME: Geo = Geo::new(57.0480, 9.9187, 0.0);
const LEADER: u8 = 250;

/// A boat in the middle of a line abreast of `n` others, 6 m apart but
/// the two nearest 2.5 m off (so that they repel and cluster), each heard
/// 0.2 s ago.
fn formation(n: usize) -> (Formation, LeaderMotion) {
    let p = ParamStore::new(Autopilot::param_defs());
    let mut f = Formation::new(FormationConfig::from_params(&p, 4.5));
    let frame = LocalFrame::new(HOME);
    let slot = |k: i64| SlotAssignment {
        target_system: (k + 100) as u8,
        formation_id: 1,
        strategy: Strategy::PotentialField,
        slot: 0,
        offset_x: 0.0,
        offset_y: 6.0 * k as f32,
        offset_frame: OffsetFrame::Heading,
        leader_system: LEADER,
    };
    f.assign(slot(0));
    for i in 0..n {
        // Alternately to port and starboard: -1, 1, -2, 2, ...
        let k = if i % 2 == 0 {
            -(i as i64 / 2 + 1)
        } else {
            i as i64 / 2 + 1
        };
        f.heard_assignment(slot(k));
        let g = frame.to_geo(Ned {
            north: 0.3 * (i % 3) as f64,
            east: if k.abs() == 1 {
                2.5 * k as f64
            } else {
                6.0 * k as f64
            },
            down: 0.0,
        });
        f.heard(
            9.8,
            &PeerReport {
                system_id: (k + 100) as u8,
                kind: ReportKind::GlobalPosition,
                geo: g,
                vel_ne: [1.5, 0.0],
                heading: Some(0.0),
                turn_rate: None,
                accel_ne: None,
            },
        );
    }
    let leader = LeaderMotion {
        t: 10.0,
        pos: Vector2::new(0.5, 0.0),
        vel: Vector2::new(1.5, 0.0),
        course: 0.0,
        turn_rate: 0.01,
        accel: Vector2::zeros(),
    };
    (f, leader)
}

fn formation_step(c: &mut Criterion) {
    let frame = LocalFrame::new(HOME);
    let mut g = c.benchmark_group("formation step (potential field, N neighbours)");
    for n in [4usize, 16, 64] {
        let (mut f, leader) = formation(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                black_box(f.step(
                    10.0,
                    &frame,
                    black_box(Vector2::new(0.0, 0.2)),
                    Vector2::new(1.5, 0.0),
                    0.0,
                    LEADER,
                    &leader,
                    ReportKind::VirtualLeader,
                    Offset::heading(0.0, 0.0),
                    Strategy::PotentialField,
                    0.2,
                ))
            })
        });
        let out = f.last_step().expect("stepped").output;
        assert!(out.blocked, "the nearest neighbours repel: {n}");
        assert_eq!(f.repulsors().len(), n);
    }
    g.finish();
}

criterion_group!(benches, formation_step);
criterion_main!(benches);
