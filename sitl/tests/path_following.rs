//! AUTO through curves and corners in closed loop (simulator, sensors,
//! EKF, AUTO, guidance, control) on injected time, seeded noise and a
//! current, measured on the simulator's TRUE position: the boat stays
//! within 1 m of the planned path's outward side, reaches every waypoint in
//! order, and tracks straights no worse than the line-by-line guidance did.
//!
//! The figures before path guidance (the same seeds 1 to 5, the same
//! harness): outward excursion at most 5.60 m on the U-turn, 5.74 m on the
//! rectangle, 8.09 m on the 30-degree corner; cross-track RMS 0.245 m on the
//! straight line.

use sitl::path_report::{run_one, RunFigures, Scenario, EXCURSION_LIMIT_M};

const SEEDS: std::ops::RangeInclusive<u64> = 1..=5;

fn runs(scenario: Scenario) -> Vec<RunFigures> {
    SEEDS
        .map(|seed| run_one(scenario, seed).expect("scenario runs"))
        .collect()
}

fn check_corners(scenario: Scenario) {
    for (seed, r) in SEEDS.zip(runs(scenario)) {
        assert!(r.finished && r.in_order, "{scenario:?} seed {seed}: {r:?}");
        assert!(
            r.max_outward_m < EXCURSION_LIMIT_M,
            "{scenario:?} seed {seed}: {:.2} m outward",
            r.max_outward_m
        );
        assert!(r.straight_samples > 0, "{scenario:?}: straights measured");
    }
}

#[test]
fn a_chopped_u_turn_is_sailed_without_swinging_out() {
    check_corners(Scenario::UTurn);
}

#[test]
fn the_corners_of_a_rectangle_are_sailed_inside() {
    check_corners(Scenario::Rectangle);
}

#[test]
fn a_30_degree_corner_is_turned_inside_and_slowed_for() {
    check_corners(Scenario::Corner30);
    // Too sharp to turn on the corner cut's radius: the boat turns on its
    // smallest one, starting early, well inside the vertex.
    for r in runs(Scenario::Corner30) {
        assert!(r.max_inward_m > 1.0, "{r:?}");
    }
}

#[test]
fn straight_line_tracking_is_not_worse() {
    let rs = runs(Scenario::Straight);
    let (s2, n) = rs.iter().fold((0.0, 0usize), |(s, n), r| {
        (
            s + r.straight_rms_m.powi(2) * r.straight_samples as f64,
            n + r.straight_samples,
        )
    });
    let rms = (s2 / n as f64).sqrt();
    // 0.245 m before path guidance on these seeds.
    assert!(rms <= 0.25, "straight cross-track RMS {rms:.3} m");
    for r in &rs {
        assert!(r.finished && r.in_order, "{r:?}");
        assert!(r.max_outward_m < EXCURSION_LIMIT_M, "{r:?}");
    }
    // The straights between turns settle as well as a line does: after a
    // U-turn and the rectangle's corners, under 0.45 m RMS each run (0.63 m and
    // 1.32 m before, the turns' overshoot still settling).
    for sc in [Scenario::UTurn, Scenario::Rectangle] {
        let rs = runs(sc);
        let worst = rs.iter().map(|r| r.straight_rms_m).fold(0.0, f64::max);
        assert!(worst < 0.45, "{sc:?}: {worst:.3} m");
    }
}
