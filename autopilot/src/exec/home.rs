//! Is item 0 of an uploaded mission the home position, or the first real
//! waypoint?
//!
//! ArduPilot keeps home at seq 0 and never sails it; QGC and ArduPilot-style
//! scripts upload their planned home there. MAVSDK's Mission plugin instead
//! uploads the user's first waypoint as seq 0 with `current = 1` and a
//! relative-altitude frame (3 or 6), and no home at all. Treating that item
//! as home would silently drop a waypoint the user planned, so it is sailed.

use mission::item::{cmd, frame, MissionPlan};

/// True when item 0 is a home position to skip, false when it is the first
/// item to execute. An empty plan has no home item.
pub fn first_item_is_home(plan: &MissionPlan) -> bool {
    let Some(first) = plan.items.first() else {
        return false;
    };
    let relative = matches!(
        first.frame,
        frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT
    );
    let mavsdk_first_waypoint =
        first.current == 1 && relative && first.command == cmd::NAV_WAYPOINT;
    !mavsdk_first_waypoint
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission::geo::Geo;
    use mission::item::MissionItem;

    fn wp(seq: u16, frame: u8, current: u8) -> MissionItem {
        let mut it = MissionItem::waypoint(seq, Geo::new(57.0, 10.0, 0.0));
        it.frame = frame;
        it.current = current;
        it
    }

    #[test]
    fn qgc_home_item_is_home() {
        // QGC: planned home at seq 0 in the absolute frame, current 0.
        let plan = MissionPlan::new(vec![wp(0, frame::GLOBAL, 0), wp(1, 3, 0)]);
        assert!(first_item_is_home(&plan));
        // Even if it is marked current.
        let plan = MissionPlan::new(vec![wp(0, frame::GLOBAL, 1), wp(1, 3, 0)]);
        assert!(first_item_is_home(&plan));
    }

    #[test]
    fn mavsdk_first_waypoint_is_sailed() {
        for f in [frame::GLOBAL_RELATIVE_ALT, frame::GLOBAL_RELATIVE_ALT_INT] {
            let plan = MissionPlan::new(vec![wp(0, f, 1), wp(1, f, 0)]);
            assert!(!first_item_is_home(&plan));
        }
    }

    #[test]
    fn a_script_home_in_a_relative_frame_without_current_is_home() {
        let plan = MissionPlan::new(vec![wp(0, frame::GLOBAL_RELATIVE_ALT, 0), wp(1, 3, 0)]);
        assert!(first_item_is_home(&plan));
    }

    #[test]
    fn empty_plan_has_no_home() {
        assert!(!first_item_is_home(&MissionPlan::default()));
    }
}
