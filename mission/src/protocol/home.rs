//! Is item 0 of a mission the home position, or the user's first waypoint?
//!
//! The ArduPilot convention, which QGroundControl, MAVProxy's `.waypoints`
//! files and ArduPilot-style scripts follow, is that mission item 0 is home:
//! QGC uploads its planned home as a `NAV_WAYPOINT` in `MAV_FRAME_GLOBAL` (0)
//! with `current = 0`; a `QGC WPL 110` file's first line is home with frame 0
//! and `current = 1`. MAVSDK's Mission plugin instead uploads the first real
//! waypoint as item 0 with `current = 1` in a relative-altitude frame (3 or 6),
//! and treating that as home would silently skip the user's first waypoint.
//!
//! The decision: item 0 is home when it is a `NAV_WAYPOINT` in a global frame,
//! except when it is marked current in a relative-altitude frame (MAVSDK's
//! shape). Storage keeps exactly what was uploaded either way; this only tells
//! execution where the user's plan starts.

use crate::item::{cmd, frame, MissionPlan};

/// Whether item 0 of a mission plan is the home position (see module docs).
pub fn first_item_is_home(plan: &MissionPlan) -> bool {
    let Some(first) = plan.items.first() else {
        return false;
    };
    let relative = matches!(
        first.frame,
        frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT
    );
    first.command == cmd::NAV_WAYPOINT
        && frame::is_global(first.frame)
        && !(first.current == 1 && relative)
}

/// Index of the first item execution should run: 1 after a home item, else 0.
pub fn first_planned_item(plan: &MissionPlan) -> usize {
    usize::from(first_item_is_home(plan))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;
    use crate::item::MissionItem;

    fn wp(seq: u16, frame_no: u8, current: u8) -> MissionItem {
        let mut it = MissionItem::waypoint(seq, Geo::new(57.01 + seq as f64 * 1e-3, 9.9, 0.0));
        it.frame = frame_no;
        it.current = current;
        it
    }

    #[test]
    fn qgc_plan_starts_with_home() {
        // QGC: home in frame 0, current 0, then waypoints in frame 3.
        let plan = MissionPlan::new(vec![wp(0, 0, 0), wp(1, 3, 0), wp(2, 3, 0)]);
        assert!(first_item_is_home(&plan));
        assert_eq!(first_planned_item(&plan), 1);
    }

    #[test]
    fn waypoints_file_home_line_is_home() {
        // `0 1 0 16 ...`: current 1 but the absolute frame 0.
        let plan = MissionPlan::new(vec![wp(0, 0, 1), wp(1, 3, 0)]);
        assert!(first_item_is_home(&plan));
    }

    #[test]
    fn mavsdk_plan_has_no_home() {
        for f in [frame::GLOBAL_RELATIVE_ALT, frame::GLOBAL_RELATIVE_ALT_INT] {
            let plan = MissionPlan::new(vec![wp(0, f, 1), wp(1, f, 0), wp(2, f, 0)]);
            assert!(!first_item_is_home(&plan), "frame {f}");
            assert_eq!(first_planned_item(&plan), 0);
        }
    }

    #[test]
    fn a_command_first_is_not_home() {
        let plan = MissionPlan::new(vec![
            MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, 1.0, -1.0, 0.0]),
            wp(1, 3, 0),
        ]);
        assert!(!first_item_is_home(&plan));
        assert!(!first_item_is_home(&MissionPlan::default()));
    }
}
