//! The formation's band-to-band turn in the closed loop, against the walls
//! of the basin it is planned in (a few of `sitl turn-report`'s seeds).

use sitl::turn_report::{turn_run, OUTSIDE_LIMIT_M};

#[test]
fn the_formation_turns_inside_the_basin_and_clear_of_each_other() {
    for seed in [1, 2, 3] {
        let r = turn_run(seed).unwrap();
        assert!(r.finished, "seed {seed}: {r:?}");
        assert!(r.outside_m <= OUTSIDE_LIMIT_M, "seed {seed}: {r:?}");
        assert!(r.min_separation_m >= r.r_min_m, "seed {seed}: {r:?}");
    }
}
