//! What the vehicle accepts, item by item and plan by plan, and the precise
//! `MAV_MISSION_RESULT` for what it refuses.
//!
//! Rules (checked in this order for every item):
//! 1. The command must belong to the mission type: fence plans take only the
//!    fence commands 5000..=5004, rally plans only `NAV_RALLY_POINT` (5100),
//!    missions neither of those. Missions take the navigation commands a boat
//!    can sail (waypoint, the three loiters, return to launch, `NAV_DELAY`) and
//!    any `CONDITION_*`/`DO_*`/camera command, which execution may ignore
//!    (QGC Survey adds camera triggers and speed changes); aircraft-only
//!    navigation (take-off, landing, VTOL) is `UNSUPPORTED`.
//! 2. The frame must be known to the boat: global frames (0, 3, 5, 6, 10, 11)
//!    for items with a position, or `MAV_FRAME_MISSION` (2) for items without
//!    one; local and body frames are `UNSUPPORTED_FRAME`.
//! 3. Positions: latitude within +-90 degrees (`INVALID_PARAM5_X`), longitude
//!    within +-180 degrees (`INVALID_PARAM6_Y`), altitude finite
//!    (`INVALID_PARAM7`).
//! 4. Parameters with a meaning the boat checks: `DO_JUMP` target below the
//!    plan's count and not itself (`INVALID_PARAM1`), repeat count -1 or more
//!    (`INVALID_PARAM2`); a fence polygon vertex count of at least 3 and a
//!    circle radius above 0 (`INVALID_PARAM1`).
//!
//! At the end of an upload the fence plan is checked as a whole: the vertices
//! of each polygon must be consecutive items of one command that all state the
//! same count (`INVALID`).

use fleet_link::dialect::MavMissionResult as R;

use crate::item::{cmd, frame, MissionItem, MissionPlan, MissionType};

/// `NAV_DELAY` (93): wait, then go on; no position.
const NAV_DELAY: u16 = 93;

/// Whether a command's x/y/z are a position to check.
pub fn has_position(command: u16, param1: f32) -> bool {
    match command {
        cmd::NAV_WAYPOINT
        | cmd::NAV_LOITER_UNLIM
        | cmd::NAV_LOITER_TURNS
        | cmd::NAV_LOITER_TIME
        | cmd::NAV_FENCE_RETURN_POINT
        | cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
        | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        | cmd::NAV_FENCE_CIRCLE_INCLUSION
        | cmd::NAV_FENCE_CIRCLE_EXCLUSION
        | cmd::NAV_RALLY_POINT => true,
        // DO_SET_HOME with param1 = 1 means "here"; 0 gives a position.
        cmd::DO_SET_HOME => param1 == 0.0,
        _ => false,
    }
}

fn is_fence_command(c: u16) -> bool {
    (cmd::NAV_FENCE_RETURN_POINT..=cmd::NAV_FENCE_CIRCLE_EXCLUSION).contains(&c)
}

/// Commands a mission (type 0) may hold.
pub fn mission_accepts(c: u16) -> bool {
    match c {
        cmd::NAV_WAYPOINT
        | cmd::NAV_LOITER_UNLIM
        | cmd::NAV_LOITER_TURNS
        | cmd::NAV_LOITER_TIME
        | cmd::NAV_RETURN_TO_LAUNCH
        | NAV_DELAY => true,
        // CONDITION_* (112..=159) and DO_* (176..=252).
        112..=159 | 176..=252 => true,
        // Camera, gimbal and video commands (SET_CAMERA_*, IMAGE_*, VIDEO_*,
        // DO_GIMBAL_MANAGER_*): harmless to carry, execution may ignore them.
        530..=534 | 1000..=1001 | 2000..=2004 | 2500..=2505 => true,
        _ => false,
    }
}

fn command_fits_type(t: MissionType, c: u16) -> bool {
    match t {
        MissionType::Mission => mission_accepts(c),
        MissionType::Fence => is_fence_command(c),
        MissionType::Rally => c == cmd::NAV_RALLY_POINT,
    }
}

/// Check one item of an upload of `count` items of type `t`.
pub fn check_item(t: MissionType, it: &MissionItem, count: u16) -> Result<(), R> {
    if !command_fits_type(t, it.command) {
        return Err(R::MAV_MISSION_UNSUPPORTED);
    }
    let positional = has_position(it.command, it.param1);
    let frame_ok = if positional {
        frame::is_global(it.frame)
    } else {
        frame::is_global(it.frame) || it.frame == frame::MISSION
    };
    if !frame_ok {
        return Err(R::MAV_MISSION_UNSUPPORTED_FRAME);
    }
    if positional {
        if !(-900_000_000..=900_000_000).contains(&it.x) {
            return Err(R::MAV_MISSION_INVALID_PARAM5_X);
        }
        if !(-1_800_000_000..=1_800_000_000).contains(&it.y) {
            return Err(R::MAV_MISSION_INVALID_PARAM6_Y);
        }
        if !it.z.is_finite() {
            return Err(R::MAV_MISSION_INVALID_PARAM7);
        }
    }
    match it.command {
        cmd::DO_JUMP => {
            let target = it.param1;
            if !(target.is_finite()
                && target >= 0.0
                && target.fract() == 0.0
                && (target as u32) < count as u32
                && target as u32 != it.seq as u32)
            {
                return Err(R::MAV_MISSION_INVALID_PARAM1);
            }
            if !(it.param2.is_finite() && it.param2 >= -1.0) {
                return Err(R::MAV_MISSION_INVALID_PARAM2);
            }
        }
        cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            if !(it.param1.is_finite() && it.param1 >= 3.0 && it.param1.fract() == 0.0) =>
        {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION
            if !(it.param1.is_finite() && it.param1 > 0.0) =>
        {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        _ => {}
    }
    Ok(())
}

/// Check a complete plan (items already checked one by one).
pub fn check_plan(t: MissionType, plan: &MissionPlan) -> Result<(), R> {
    if t != MissionType::Fence {
        return Ok(());
    }
    let items = &plan.items;
    let mut i = 0;
    while i < items.len() {
        let c = items[i].command;
        if c == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            || c == cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        {
            let n = items[i].param1 as usize;
            let group = items[i..].iter().take(n);
            if i + n > items.len()
                || !group
                    .clone()
                    .all(|v| v.command == c && v.param1 == items[i].param1)
            {
                return Err(R::MAV_MISSION_INVALID);
            }
            i += n;
        } else {
            i += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geo;

    fn wp(lat: f64, lon: f64) -> MissionItem {
        MissionItem::waypoint(1, Geo::new(lat, lon, 0.0))
    }

    #[test]
    fn coordinates_out_of_range_name_their_parameter() {
        let m = MissionType::Mission;
        assert_eq!(check_item(m, &wp(57.0, 9.9), 3), Ok(()));
        assert_eq!(check_item(m, &wp(90.0, 180.0), 3), Ok(()));
        let mut it = wp(57.0, 9.9);
        it.x = 950_000_000;
        assert_eq!(check_item(m, &it, 3), Err(R::MAV_MISSION_INVALID_PARAM5_X));
        let mut it = wp(57.0, 9.9);
        it.y = -1_800_000_001;
        assert_eq!(check_item(m, &it, 3), Err(R::MAV_MISSION_INVALID_PARAM6_Y));
        let mut it = wp(57.0, 9.9);
        it.z = f32::NAN;
        assert_eq!(check_item(m, &it, 3), Err(R::MAV_MISSION_INVALID_PARAM7));
    }

    #[test]
    fn frames_follow_the_position() {
        let m = MissionType::Mission;
        let mut it = wp(57.0, 9.9);
        for f in [0, 3, 5, 6, 10, 11] {
            it.frame = f;
            assert_eq!(check_item(m, &it, 3), Ok(()), "frame {f}");
        }
        for f in [frame::MISSION, frame::LOCAL_NED, frame::LOCAL_ENU, 8, 12] {
            it.frame = f;
            assert_eq!(check_item(m, &it, 3), Err(R::MAV_MISSION_UNSUPPORTED_FRAME));
        }
        let mut speed = MissionItem::command(1, cmd::DO_CHANGE_SPEED, [1.0, 1.5, -1.0, 0.0]);
        assert_eq!(check_item(m, &speed, 3), Ok(()));
        speed.frame = frame::LOCAL_NED;
        assert_eq!(
            check_item(m, &speed, 3),
            Err(R::MAV_MISSION_UNSUPPORTED_FRAME)
        );
        // A position-less item's x/y are not coordinates.
        let mut speed = MissionItem::command(1, cmd::DO_CHANGE_SPEED, [1.0, 1.5, -1.0, 0.0]);
        speed.x = i32::MAX;
        assert_eq!(check_item(m, &speed, 3), Ok(()));
    }

    #[test]
    fn commands_belong_to_their_mission_type() {
        let mut v = wp(57.0, 9.9);
        v.command = cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION;
        v.param1 = 4.0;
        assert_eq!(check_item(MissionType::Fence, &v, 4), Ok(()));
        assert_eq!(
            check_item(MissionType::Mission, &v, 4),
            Err(R::MAV_MISSION_UNSUPPORTED)
        );
        assert_eq!(
            check_item(MissionType::Fence, &wp(57.0, 9.9), 4),
            Err(R::MAV_MISSION_UNSUPPORTED)
        );
        let mut r = wp(57.0, 9.9);
        r.command = cmd::NAV_RALLY_POINT;
        assert_eq!(check_item(MissionType::Rally, &r, 1), Ok(()));
        assert_eq!(
            check_item(MissionType::Rally, &wp(57.0, 9.9), 1),
            Err(R::MAV_MISSION_UNSUPPORTED)
        );
        let mut land = wp(57.0, 9.9);
        land.command = cmd::NAV_LAND;
        assert_eq!(
            check_item(MissionType::Mission, &land, 3),
            Err(R::MAV_MISSION_UNSUPPORTED)
        );
    }

    #[test]
    fn do_jump_target_must_exist() {
        let m = MissionType::Mission;
        let mut j = MissionItem::command(3, cmd::DO_JUMP, [1.0, 2.0, 0.0, 0.0]);
        assert_eq!(check_item(m, &j, 5), Ok(()));
        j.param1 = 5.0;
        assert_eq!(check_item(m, &j, 5), Err(R::MAV_MISSION_INVALID_PARAM1));
        j.param1 = 3.0;
        assert_eq!(
            check_item(m, &j, 5),
            Err(R::MAV_MISSION_INVALID_PARAM1),
            "jump to itself"
        );
        j.param1 = 1.5;
        assert_eq!(check_item(m, &j, 5), Err(R::MAV_MISSION_INVALID_PARAM1));
        j.param1 = 1.0;
        j.param2 = -2.0;
        assert_eq!(check_item(m, &j, 5), Err(R::MAV_MISSION_INVALID_PARAM2));
        j.param2 = -1.0;
        assert_eq!(check_item(m, &j, 5), Ok(()), "repeat forever");
    }

    #[test]
    fn fence_polygons_must_be_whole() {
        let vertex = |seq: u16, n: f32| {
            let mut v = MissionItem::waypoint(seq, Geo::new(57.0, 9.9 + seq as f64 * 1e-3, 0.0));
            v.command = cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION;
            v.param1 = n;
            v.mission_type = MissionType::Fence;
            v
        };
        let good = MissionPlan::new((0..3).map(|i| vertex(i, 3.0)).collect());
        assert_eq!(check_plan(MissionType::Fence, &good), Ok(()));
        let short = MissionPlan::new((0..3).map(|i| vertex(i, 4.0)).collect());
        assert_eq!(
            check_plan(MissionType::Fence, &short),
            Err(R::MAV_MISSION_INVALID)
        );
        let mut mixed = good.clone();
        mixed.items[1].param1 = 5.0;
        assert_eq!(
            check_plan(MissionType::Fence, &mixed),
            Err(R::MAV_MISSION_INVALID)
        );
        let mut v = vertex(0, 2.0);
        assert_eq!(
            check_item(MissionType::Fence, &v, 2),
            Err(R::MAV_MISSION_INVALID_PARAM1)
        );
        v.command = cmd::NAV_FENCE_CIRCLE_EXCLUSION;
        v.param1 = 0.0;
        assert_eq!(
            check_item(MissionType::Fence, &v, 1),
            Err(R::MAV_MISSION_INVALID_PARAM1)
        );
    }
}
