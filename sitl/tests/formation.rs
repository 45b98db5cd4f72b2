//! The formation figures of `sitl formation-report`, as tests: every boat
//! in closed loop with its MAVLink vehicle, boats joined by the simulated
//! network, the seed's GPS noise, errors on the TRUE positions. The
//! lawnmower tests sail the first 900 m of the harbour survey (two run
//! lines and the turn between, and the start of the third); the report
//! sails all of it.

use sitl::flotilla::{BoatSpec, Flotilla, FlotillaConfig, NetConfig};
use sitl::formation_report::*;

const LEGS_M: f64 = 900.0;

fn legs(layout: Layout) -> LawnmowerReport {
    let lm = harbour_lawnmower().expect("plans");
    lawnmower(
        &LawnmowerSpec {
            length_m: Some(LEGS_M),
            ..LawnmowerSpec::new(layout, 1)
        },
        &lm,
    )
    .expect("runs")
}

#[test]
fn the_planner_gives_the_four_boat_lawnmower_of_the_harbour() {
    let lm = harbour_lawnmower().expect("plans");
    // Slots port to starboard, fixed offsets across the first leg; every
    // boat a translated copy of the leader's path, turning on the boat's
    // own 5 m at the survey speed.
    assert_eq!(lm.lateral_m, vec![-12.0, -4.0, 4.0, 12.0]);
    assert!((lm.leader_radius_m - 5.0).abs() < 1e-9);
    assert!((lm.turn_speed_m_s - CRUISE_M_S).abs() < 1e-9);
    assert!(lm.length_m > 5000.0 && lm.waypoints.len() > 50);
}

#[test]
fn the_potential_field_holds_four_boats_abreast_through_lines_and_a_turn() {
    let r = legs(Layout::PotentialField);
    assert!(r.finished, "the leader reached the end of the legs");
    assert!(r.all.straight.len() > 10_000 && r.all.turn.len() > 5_000);
    assert!(
        r.all.straight_rms() <= target::STRAIGHT_RMS_M,
        "straight RMS {:.3} m",
        r.all.straight_rms()
    );
    assert!(
        r.all.turn_p95() <= target::TURN_P95_M,
        "turn p95 {:.3} m",
        r.all.turn_p95()
    );
    assert!(
        r.min_separation_m >= r.r_min_m,
        "closest {:.2} m at {:.0} s",
        r.min_separation_m,
        r.min_separation_t
    );
    // The messages really travelled, and every frame decoded.
    assert!(r.net.delivered > 100_000);
    assert_eq!(r.net.undecodable, 0);
}

#[test]
fn echelon_and_duckling_sail_the_same_legs_with_larger_errors_in_the_turn() {
    let field = legs(Layout::PotentialField);
    for layout in [Layout::Echelon, Layout::Duckling] {
        let r = legs(layout);
        assert!(r.finished, "{layout:?}");
        assert!(
            r.all.straight_rms() < 1.5,
            "{layout:?}: {:.3}",
            r.all.straight_rms()
        );
        // Leader-follower passes on its leader's errors and lags its turns
        // (the seed's "improper path" in table 4.1).
        assert!(
            r.all.turn_p95() > field.all.turn_p95(),
            "{layout:?}: {:.3} vs {:.3}",
            r.all.turn_p95(),
            field.all.turn_p95()
        );
    }
}

#[test]
fn a_boat_that_goes_silent_or_stops_dead_is_kept_clear_of_and_the_others_sail_on() {
    let lm = harbour_lawnmower().expect("plans");
    for kind in [FailureKind::Blackout, FailureKind::StopDead] {
        let spec = LawnmowerSpec {
            length_m: Some(LEGS_M),
            ..failure_spec(1, kind)
        };
        let r = lawnmower(&spec, &lm).expect("runs");
        assert!(r.finished, "{kind:?}: the survey goes on");
        assert!(
            r.all.straight_rms() <= target::STRAIGHT_RMS_M,
            "{kind:?}: {:.3}",
            r.all.straight_rms()
        );
        assert!(
            r.all.turn_p95() <= target::TURN_P95_M,
            "{kind:?}: {:.3}",
            r.all.turn_p95()
        );
        assert!(
            r.min_to_failed_m >= r.r_min_m && r.min_separation_m >= r.r_min_m,
            "{kind:?}: {:.2} / {:.2}",
            r.min_to_failed_m,
            r.min_separation_m
        );
        // The failed boat's samples are left out after it failed.
        assert!(r.per_boat[1].straight.len() < r.per_boat[0].straight.len());
    }
}

#[test]
fn the_local_minimum_of_fig_7_4_traps_the_field_and_clustering_frees_it() {
    for seed in 1..=3 {
        let stuck = local_minimum(seed, false).expect("runs");
        let free = local_minimum(seed, true).expect("runs");
        assert!(
            !stuck.passed && stuck.closest_to_slot_m > 20.0,
            "seed {seed}: without clustering {stuck:?}"
        );
        assert!(
            stuck.end_pos.x < 40.0,
            "in front of the pair: {:?}",
            stuck.end_pos
        );
        assert!(free.passed, "seed {seed}: with clustering {free:?}");
        assert_eq!(free.largest_cluster, 2, "the pair seen as one");
        for r in [&stuck, &free] {
            assert!(
                r.min_to_moored_m >= 3.0,
                "seed {seed}: {:.2}",
                r.min_to_moored_m
            );
        }
    }
}

#[test]
fn follow_with_plain_ardupilot_parameters_keeps_its_offset_from_a_boat_in_guided() {
    let r = plain_follow(1, NetConfig::default()).expect("runs");
    assert!(r.accepted, "every PARAM_SET and command accepted");
    assert!(r.samples > 1000);
    assert!(r.rms_m <= 1.0 && r.max_m <= 2.5, "{r:?}");
    // The same over a lossy link (20 % of the leader's messages lost).
    let lossy = plain_follow(
        2,
        NetConfig {
            loss: 0.2,
            latency_max_s: 0.2,
            ..NetConfig::default()
        },
    )
    .expect("runs");
    assert!(lossy.rms_m <= 1.2, "{lossy:?}");
}

#[test]
fn fifty_seeded_runs_with_loss_and_a_blackout_never_come_closer_than_the_safety_radius() {
    let runs = batch(7_000, 50, 2).expect("runs");
    assert_eq!(runs.len(), 50);
    let bad: Vec<_> = runs.iter().filter(|r| r.violated()).collect();
    assert!(bad.is_empty(), "{bad:?}");
    let finished = runs.iter().filter(|r| r.finished).count();
    assert!(finished >= 45, "{finished} of 50 sailed the whole path");
    // The draws cover the range the issue asks for.
    assert!(runs.iter().any(|r| r.loss > 0.25) && runs.iter().any(|r| r.loss < 0.05));
}

#[test]
fn the_network_loses_what_it_is_told_to_and_the_run_repeats_bit_for_bit() {
    let run = || {
        let boats = vec![BoatSpec::at(0.0, 0.0, 0.0), BoatSpec::at(0.0, 10.0, 0.0)];
        let mut f = Flotilla::new(&FlotillaConfig {
            home: sitl::track_report::HOME,
            seed: 5,
            net: NetConfig {
                loss: 0.25,
                ..NetConfig::default()
            },
            boats,
        })
        .expect("builds");
        f.run_for(60.0, |_| {});
        let heard = f.boats[1]
            .autopilot()
            .formation()
            .neighbours()
            .get(1)
            .map(|n| n.report.geo);
        (f.stats, f.boats[0].true_pos(), heard)
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b, "same seed, same run");
    let s = a.0;
    let lost = s.lost as f64 / (s.lost + s.delivered) as f64;
    assert!((lost - 0.25).abs() < 0.02, "{lost}");
    assert!(a.2.is_some(), "boat 2 heard boat 1's position");
}
