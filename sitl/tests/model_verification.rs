//! The simulator against the seed's numbers (SPEC section 2, table A.1).

use autopilot::model::VesselModel;
use nalgebra::Complex;
use sitl::hull::Hull;
use sitl::model_cmd::{report, Check, Status};
use sitl::vessel::state_matrix;

fn eigenvalues() -> Vec<Complex<f64>> {
    state_matrix(&VesselModel::aauship())
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect()
}

fn has(eig: &[Complex<f64>], re: f64, im: f64) -> bool {
    eig.iter()
        .any(|c| (c.re - re).abs() < 0.006 && (c.im - im).abs() < 0.006)
}

#[test]
fn eigenvalues_of_a_are_the_seeds() {
    let e = eigenvalues();
    assert_eq!(e.len(), 10);
    for (re, im) in [
        (-3.31, 10.58),
        (-3.31, -10.58),
        (-1.60, 11.34),
        (-1.60, -11.34),
        (-2.62, 0.0),
        (-0.23, 0.0),
        (-0.22, 0.0),
    ] {
        assert!(has(&e, re, im), "{re}{im:+}j not in {e:?}");
    }
    assert_eq!(e.iter().filter(|c| c.norm() < 1e-9).count(), 3, "{e:?}");
    assert!(e.iter().all(|c| c.re <= 1e-9), "unstable: {e:?}");
}

fn check<'a>(checks: &'a [Check], name: &str) -> &'a Check {
    checks
        .iter()
        .find(|c| c.name.starts_with(name))
        .unwrap_or_else(|| panic!("no check {name}"))
}

fn value(c: &Check) -> f64 {
    c.computed.parse().unwrap()
}

#[test]
fn simulated_responses_match_the_seed() {
    let checks = report(&Hull::aauship(), 0.01);
    let tau = value(check(&checks, "surge time constant"));
    assert!((tau - 4.5).abs() <= 0.05 * 4.5, "tau {tau}");
    let u = value(check(&checks, "surge at 1 N"));
    assert!((u - 0.70).abs() <= 0.02 * 0.70, "u {u}");
    let sigma = value(check(&checks, "pitch decay sigma"));
    let wd = value(check(&checks, "pitch damped frequency"));
    // Table A.1: two runs; within 10 % of their mean.
    assert!((sigma - 3.305).abs() <= 0.10 * 3.305, "pitch sigma {sigma}");
    assert!((wd - 10.49).abs() <= 0.10 * 10.49, "pitch wd {wd}");
    let roll_wd = value(check(&checks, "roll damped frequency"));
    assert!((roll_wd - 10.29).abs() <= 0.12 * 10.29, "roll wd {roll_wd}");
    // Roll damping: the seed's model gives about twice its fit; stated, not hidden.
    let roll = check(&checks, "roll decay sigma");
    assert_eq!(roll.status, Status::Note);
    let roll_sigma = value(roll);
    assert!(
        roll_sigma > 1.4 && roll_sigma < 1.8,
        "roll sigma {roll_sigma}"
    );
    assert!(roll.note.contains("2x"));
    let full = value(check(&checks, "surge at full command"));
    assert!(full > 1.8 && full < 2.0, "full {full}");
    assert!(
        checks.iter().all(|c| c.status != Status::Fail),
        "{checks:#?}"
    );
}

#[test]
fn a_finer_step_gives_the_same_answers() {
    let coarse = report(&Hull::aauship(), 0.01);
    let fine = report(&Hull::aauship(), 0.002);
    for name in [
        "pitch decay sigma",
        "pitch damped frequency",
        "roll damped frequency",
    ] {
        let (a, b) = (value(check(&coarse, name)), value(check(&fine, name)));
        assert!((a - b).abs() < 0.01 * b, "{name}: {a} vs {b}");
    }
}
