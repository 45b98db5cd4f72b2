//! The standard navigation scenarios of `sitl nav-report`, with their limits.

use autopilot::nav;
use autopilot::params::ParamStore;
use sitl::nav_report::{format_table, standard_checks};

#[test]
fn standard_scenarios_meet_their_limits() {
    let params = ParamStore::new([nav::PARAMS]);
    let checks = standard_checks(1, &params).expect("scenarios run");
    let table = format_table(&checks);
    println!("{table}");
    assert!(checks.len() >= 12, "{table}");
    for c in &checks {
        assert!(c.value.is_finite(), "{} is not finite\n{table}", c.metric);
        assert!(
            c.pass,
            "{} = {} {} (limit {})\n{table}",
            c.metric, c.value, c.unit, c.limit
        );
    }
}
