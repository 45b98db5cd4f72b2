//! The navigation scenarios of `sitl nav-report`, with the limits.

use autopilot::nav;
use autopilot::params::ParamStore;
use sitl::nav_report::{context_checks, format_table, params_with, standard_checks};

#[test]
fn standard_scenarios_meet_their_limits() {
    let params = ParamStore::new([nav::PARAMS]);
    let checks = standard_checks(1, &params).expect("scenarios run");
    let table = format_table(&checks);
    println!("{table}");
    assert_eq!(checks.len(), 13, "{table}");
    for c in &checks {
        assert!(!c.informational);
        assert!(c.value.is_finite(), "{} is not finite\n{table}", c.metric);
        assert!(
            c.pass,
            "{} = {} {} (limit {})\n{table}",
            c.metric, c.value, c.unit, c.limit
        );
    }
}

#[test]
fn context_rows_are_computed_and_never_judged() {
    let params = ParamStore::new([nav::PARAMS]);
    let checks = context_checks(1, &params).expect("scenarios run");
    let table = format_table(&checks);
    println!("{table}");
    assert_eq!(checks.len(), 8, "{table}");
    assert!(
        checks
            .iter()
            .all(|c| c.informational && c.value.is_finite()),
        "{table}"
    );
    assert!(
        table.lines().skip(1).all(|l| l.ends_with("info")),
        "{table}"
    );
}

#[test]
fn parameter_overrides_are_checked() {
    let p = params_with(&["EK_Q_VEL=0.01".into(), " EK_POS_GATE = 6 ".into()]).unwrap();
    assert_eq!(p.get("EK_Q_VEL"), 0.01);
    assert_eq!(p.get("EK_POS_GATE"), 6.0);
    for bad in ["EK_Q_VEL", "EK_Q_VEL=x", "NO_SUCH=1", "EK_POS_GATE=1000"] {
        let e = params_with(&[bad.into()]).unwrap_err();
        assert!(
            format!("{e:#}").contains(bad.split('=').next().unwrap()),
            "{e:#}"
        );
    }
}
