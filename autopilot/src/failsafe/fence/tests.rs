//! The fence's geometry and breach bookkeeping, in a local frame at a
//! harbour (every position given as metres north, east of it).

use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{MissionItem, MissionType};
use nalgebra::Vector2;

use super::*;
use crate::autopilot::Severity;
use crate::failsafe::{FailsafeOutput, FailsafeSettings, Failsafes};
use crate::modes::Mode;
use crate::params::ParamStore;

const HARBOUR: Geo = Geo::new(57.05, 9.92, 0.0);

fn frame() -> LocalFrame {
    LocalFrame::new(HARBOUR)
}

fn geo(n: f64, e: f64) -> Geo {
    frame().to_geo(Ned {
        north: n,
        east: e,
        down: 0.0,
    })
}

fn v(n: f64, e: f64) -> Vector2<f64> {
    Vector2::new(n, e)
}

fn fence_item(command: u16, n: f64, e: f64, param1: f32) -> MissionItem {
    let mut it = MissionItem::waypoint(0, geo(n, e));
    it.command = command;
    it.param1 = param1;
    it.mission_type = MissionType::Fence;
    it
}

fn polygon(inclusion: bool, pts: &[(f64, f64)]) -> Vec<MissionItem> {
    let c = if inclusion {
        cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
    } else {
        cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    };
    pts.iter()
        .map(|&(n, e)| fence_item(c, n, e, pts.len() as f32))
        .collect()
}

fn circle(inclusion: bool, n: f64, e: f64, r: f32) -> MissionItem {
    let c = if inclusion {
        cmd::NAV_FENCE_CIRCLE_INCLUSION
    } else {
        cmd::NAV_FENCE_CIRCLE_EXCLUSION
    };
    fence_item(c, n, e, r)
}

fn plan(groups: Vec<Vec<MissionItem>>) -> MissionPlan {
    let mut p = MissionPlan::new(groups.into_iter().flatten().collect());
    p.renumber();
    p
}

fn params(types: f32) -> ParamStore {
    let mut p = ParamStore::new([
        crate::failsafe::PARAMS,
        crate::failsafe::battery::PARAMS,
        crate::failsafe::ekf::PARAMS,
        PARAMS,
    ]);
    p.set("FENCE_ENABLE", 1.0).unwrap();
    p.set("FENCE_TYPE", types).unwrap();
    p
}

fn settings(types: f32) -> FenceSettings {
    FenceSettings::from_params(&params(types))
}

/// The fence of `p` (polygon bit only unless `types` says more), home at
/// the harbour.
fn fence(p: &MissionPlan, types: f32) -> Fence {
    Fence::build(p, &frame(), Some(v(0.0, 0.0)), &settings(types))
}

/// A square 200 m a side around the harbour.
fn square() -> Vec<MissionItem> {
    polygon(
        true,
        &[
            (-100.0, -100.0),
            (-100.0, 100.0),
            (100.0, 100.0),
            (100.0, -100.0),
        ],
    )
}

/// A U open to the north: 0..100 m north, 0..90 m east, with a notch
/// 30..60 m east from 40 m north up.
fn u_shape() -> Vec<MissionItem> {
    polygon(
        true,
        &[
            (0.0, 0.0),
            (0.0, 90.0),
            (100.0, 90.0),
            (100.0, 60.0),
            (40.0, 60.0),
            (40.0, 30.0),
            (100.0, 30.0),
            (100.0, 0.0),
        ],
    )
}

/// A mission: home, then waypoints at `pts`.
fn mission(pts: &[(f64, f64)]) -> MissionPlan {
    let mut items = vec![MissionItem::waypoint(0, HARBOUR)];
    items[0].frame = mission::item::frame::GLOBAL;
    items.extend(
        pts.iter()
            .map(|&(n, e)| MissionItem::waypoint(0, geo(n, e))),
    );
    let mut p = MissionPlan::new(items);
    p.renumber();
    p
}

#[test]
fn a_polygon_is_inside_or_outside_and_its_edge_is_inside() {
    let f = fence(&plan(vec![square()]), 4.0);
    assert_eq!(f.present, TYPE_POLYGON);
    assert_eq!(f.breaches(v(0.0, 0.0)), 0);
    assert_eq!(f.breaches(v(99.0, -99.0)), 0);
    assert_eq!(f.breaches(v(101.0, 0.0)), TYPE_POLYGON);
    assert_eq!(f.breaches(v(0.0, -150.0)), TYPE_POLYGON);
    // The boundary line is no breach (to the centimetre of the geodesy).
    assert_eq!(f.breaches(v(99.999, 0.0)), 0);
    let d = f.breach_distance(v(130.0, 0.0), TYPE_POLYGON);
    assert!((d - 30.0).abs() < 0.01, "{d}");
    let d = f.breach_distance(v(90.0, 0.0), TYPE_POLYGON);
    assert!((d + 10.0).abs() < 0.01, "{d}");
}

#[test]
fn a_concave_polygon_has_its_notch_outside() {
    let f = fence(&plan(vec![u_shape()]), 4.0);
    assert_eq!(f.breaches(v(20.0, 45.0)), 0, "below the notch");
    assert_eq!(f.breaches(v(70.0, 15.0)), 0, "west arm");
    assert_eq!(f.breaches(v(70.0, 75.0)), 0, "east arm");
    assert_eq!(f.breaches(v(70.0, 45.0)), TYPE_POLYGON, "in the notch");
    // Arm to arm: both ends inside, the leg crosses the notch.
    let m = mission(&[(70.0, 15.0), (70.0, 75.0)]);
    assert_eq!(
        f.mission_leaves(&m, &frame(), 2.0),
        Some(Leaves::Leg {
            from: 1,
            to: 2,
            margin: false
        })
    );
    // Round the notch's foot it stays inside.
    let m = mission(&[(70.0, 15.0), (20.0, 15.0), (20.0, 75.0), (70.0, 75.0)]);
    assert_eq!(f.mission_leaves(&m, &frame(), 2.0), None);
}

#[test]
fn circles_include_and_exclude() {
    let f = fence(&plan(vec![vec![circle(true, 0.0, 0.0, 50.0)]]), 4.0);
    assert_eq!(f.breaches(v(30.0, 30.0)), 0);
    assert_eq!(f.breaches(v(40.0, 40.0)), TYPE_POLYGON);
    let f = fence(&plan(vec![vec![circle(false, 0.0, 0.0, 50.0)]]), 4.0);
    assert_eq!(f.breaches(v(30.0, 30.0)), TYPE_POLYGON);
    assert_eq!(f.breaches(v(40.0, 40.0)), 0);
}

#[test]
fn every_inclusion_must_hold_and_every_exclusion_is_outside() {
    // Two overlapping inclusion circles: only their intersection is allowed
    // (AC_PolyFence's default).
    let p = plan(vec![
        vec![circle(true, 0.0, 0.0, 50.0), circle(true, 0.0, 60.0, 50.0)],
        polygon(
            false,
            &[(-5.0, 25.0), (-5.0, 35.0), (5.0, 35.0), (5.0, 25.0)],
        ),
    ]);
    let f = fence(&p, 4.0);
    assert_eq!(f.breaches(v(0.0, 20.0)), 0, "in both");
    assert_eq!(f.breaches(v(0.0, -20.0)), TYPE_POLYGON, "in the first only");
    assert_eq!(f.breaches(v(0.0, 30.0)), TYPE_POLYGON, "in the exclusion");
}

#[test]
fn a_leg_through_an_exclusion_with_both_ends_outside_it_leaves_the_fence() {
    let p = plan(vec![
        square(),
        polygon(
            false,
            &[(-10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (10.0, -10.0)],
        ),
        vec![circle(false, 50.0, 50.0, 10.0)],
    ]);
    let f = fence(&p, 4.0);
    let through_polygon = mission(&[(0.0, -50.0), (0.0, 50.0)]);
    assert_eq!(
        f.mission_leaves(&through_polygon, &frame(), 2.0),
        Some(Leaves::Leg {
            from: 1,
            to: 2,
            margin: false
        })
    );
    let through_circle = mission(&[(30.0, 50.0), (70.0, 50.0)]);
    assert!(matches!(
        f.mission_leaves(&through_circle, &frame(), 2.0),
        Some(Leaves::Leg { margin: false, .. })
    ));
    let around = mission(&[(0.0, -50.0), (30.0, -50.0), (30.0, 30.0)]);
    assert_eq!(f.mission_leaves(&around, &frame(), 2.0), None);
    // An exclusion alone: the leg across it still leaves the fence.
    let only = plan(vec![vec![circle(false, 0.0, 0.0, 10.0)]]);
    let f = fence(&only, 4.0);
    let across = mission(&[(0.0, -50.0), (0.0, 50.0)]);
    assert!(f.mission_leaves(&across, &frame(), 2.0).is_some());
    assert_eq!(f.breaches(v(0.0, -50.0)), 0);
}

#[test]
fn fence_margin_keeps_plans_off_the_line() {
    let f = fence(&plan(vec![square()]), 4.0);
    let near = mission(&[(0.0, 0.0), (98.5, 0.0)]);
    assert_eq!(
        f.mission_leaves(&near, &frame(), 2.0),
        Some(Leaves::Item {
            seq: 2,
            margin: true
        })
    );
    assert_eq!(f.mission_leaves(&near, &frame(), 1.0), None);
    // Both ends clear of the line, the leg grazes a corner of an exclusion.
    let p = plan(vec![
        square(),
        polygon(
            false,
            &[(10.0, 10.0), (10.0, 20.0), (20.0, 20.0), (20.0, 10.0)],
        ),
    ]);
    let f = fence(&p, 4.0);
    let grazing = mission(&[(9.0, -50.0), (9.0, 50.0)]);
    assert_eq!(
        f.mission_leaves(&grazing, &frame(), 2.0),
        Some(Leaves::Leg {
            from: 1,
            to: 2,
            margin: true
        })
    );
    let outside = mission(&[(0.0, 0.0), (120.0, 0.0)]);
    assert_eq!(
        f.mission_leaves(&outside, &frame(), 2.0),
        Some(Leaves::Item {
            seq: 2,
            margin: false
        })
    );
    assert_eq!(
        Leaves::Item {
            seq: 2,
            margin: false
        }
        .to_string(),
        "item 2 outside fence"
    );
    assert_eq!(
        Leaves::Leg {
            from: 1,
            to: 2,
            margin: true
        }
        .to_string(),
        "leg 1-2 within fence margin"
    );
}

#[test]
fn the_home_circle_is_fence_radius_around_home_and_fence_type_picks_the_fences() {
    let p = plan(vec![square()]);
    let mut ps = params(2.0);
    ps.set("FENCE_RADIUS", 50.0).unwrap();
    let s = FenceSettings::from_params(&ps);
    let f = Fence::build(&p, &frame(), Some(v(10.0, 0.0)), &s);
    assert_eq!(f.present, TYPE_CIRCLE, "the polygon bit is off");
    assert_eq!(f.breaches(v(55.0, 0.0)), 0);
    assert_eq!(f.breaches(v(65.0, 0.0)), TYPE_CIRCLE);
    assert_eq!(f.breaches(v(150.0, 0.0)), TYPE_CIRCLE, "outside both");
    let f = fence(&p, 6.0);
    assert_eq!(f.present, TYPE_CIRCLE | TYPE_POLYGON);
    assert_eq!(
        f.breaches(v(350.0, 0.0)),
        TYPE_CIRCLE | TYPE_POLYGON,
        "FENCE_RADIUS 300"
    );
    assert_eq!(
        fence_names(TYPE_CIRCLE | TYPE_POLYGON),
        "Circle and Polygon fences"
    );
    assert_eq!(fence_names(TYPE_POLYGON), "Polygon fence");
    // FENCE_TYPE's altitude bits mean nothing on water: refused.
    assert!(ps.set("FENCE_TYPE", 1.0).is_err());
    assert!(ps.set("FENCE_TYPE", 7.0).is_err());
    assert_eq!(ps.get("FENCE_TYPE"), 2.0);
}

#[test]
fn a_breach_is_counted_once_cleared_inside_and_the_circle_has_a_backup_fence() {
    let mut ps = params(2.0);
    ps.set("FENCE_RADIUS", 50.0).unwrap();
    let s = FenceSettings::from_params(&ps);
    let f = Fence::build(&MissionPlan::default(), &frame(), Some(v(0.0, 0.0)), &s);
    let mut w = FenceWatch::default();
    assert_eq!(w.update(0.0, Some(&f), Some(v(40.0, 0.0)), true), None);
    let b = w.update(1.0, Some(&f), Some(v(51.0, 0.0)), true).unwrap();
    assert_eq!(b.types, TYPE_CIRCLE);
    assert!((b.distance_m - 1.0).abs() < 1e-9);
    assert_eq!(
        (w.breaches(), w.count(), w.breach_time()),
        (TYPE_CIRCLE, 1, Some(1.0))
    );
    // Further out, but short of the backup fence 20 m beyond the breach.
    assert_eq!(w.update(2.0, Some(&f), Some(v(70.0, 0.0)), true), None);
    // Past it: a new breach, and the backup moves out again.
    assert!(w.update(3.0, Some(&f), Some(v(71.5, 0.0)), true).is_some());
    assert_eq!(w.count(), 2);
    assert_eq!(w.breach_time(), Some(1.0), "the same breach goes on");
    assert_eq!(w.update(4.0, Some(&f), Some(v(80.0, 0.0)), true), None);
    // No position: the state is kept.
    assert_eq!(w.update(5.0, Some(&f), None, true), None);
    assert_eq!(w.breaches(), TYPE_CIRCLE);
    // Back inside: cleared, nothing to tell.
    assert_eq!(w.update(6.0, Some(&f), Some(v(10.0, 0.0)), true), None);
    assert_eq!((w.breaches(), w.count()), (0, 2));
    assert!(w.update(7.0, Some(&f), Some(v(60.0, 0.0)), false).is_some());
    assert_eq!(w.breach_time(), Some(7.0));
    // FENCE_ENABLE 0 clears it.
    assert_eq!(w.update(8.0, None, Some(v(60.0, 0.0)), false), None);
    assert_eq!(w.breaches(), 0);
}

fn failsafes(action: f32) -> Failsafes {
    let mut ps = params(4.0);
    ps.set("FENCE_ACTION", action).unwrap();
    let mut fs = Failsafes::new(FailsafeSettings::from_params(&ps));
    fs.set_fence_plan(plan(vec![square()]));
    fs
}

#[test]
fn an_armed_breach_is_told_and_takes_fence_action_and_far_out_holds() {
    let home = Some(v(0.0, 0.0));
    let fr = frame();
    // Rover's default, 1: RTL (or HOLD).
    let mut fs = failsafes(1.0);
    let o = fs.check_fence(0.0, Some(&fr), home, Some(v(0.0, 0.0)), true);
    assert_eq!(o, FailsafeOutput::default());
    let o = fs.check_fence(0.1, Some(&fr), home, Some(v(101.0, 0.0)), true);
    assert_eq!(o.actions, vec![FsAction::Rtl]);
    assert_eq!(
        o.texts,
        vec![(Severity::Notice, "Fence Breached".to_string())]
    );
    assert!(o.fence_status_now);
    // The breach goes on: nothing more.
    let o = fs.check_fence(0.2, Some(&fr), home, Some(v(150.0, 0.0)), true);
    assert_eq!(o, FailsafeOutput::default());
    // More than 100 m outside when breached: HOLD whatever FENCE_ACTION says.
    let mut fs = failsafes(1.0);
    let o = fs.check_fence(0.0, Some(&fr), home, Some(v(250.0, 0.0)), true);
    assert_eq!(o.actions, vec![FsAction::Hold]);
    // Report only: told, no action.
    let mut fs = failsafes(0.0);
    let o = fs.check_fence(0.0, Some(&fr), home, Some(v(101.0, 0.0)), true);
    assert!(o.actions.is_empty() && o.texts.len() == 1);
    // 6: LOITER or HOLD.
    let mut fs = failsafes(6.0);
    let o = fs.check_fence(0.0, Some(&fr), home, Some(v(101.0, 0.0)), true);
    assert_eq!(o.actions, vec![FsAction::LoiterOrHold]);
    assert_eq!(FsAction::LoiterOrHold.modes(), &[Mode::Loiter, Mode::Hold]);
    // Disarmed: counted and reported in FENCE_STATUS, neither told nor acted on.
    let mut fs = failsafes(1.0);
    let o = fs.check_fence(0.0, Some(&fr), home, Some(v(101.0, 0.0)), false);
    assert!(o.actions.is_empty() && o.texts.is_empty() && o.fence_status_now);
    assert_eq!(fs.fence_watch().count(), 1);
}

#[test]
fn walls_near_are_the_boundary_points_in_range_facing_the_water() {
    let basin = Zone::Polygon {
        inclusion: true,
        seq: 0,
        vertices: vec![v(0.0, 0.0), v(0.0, 100.0), v(50.0, 100.0), v(50.0, 0.0)],
    };
    let pier = Zone::Polygon {
        inclusion: false,
        seq: 4,
        vertices: vec![v(20.0, 40.0), v(20.0, 44.0), v(30.0, 44.0), v(30.0, 40.0)],
    };
    let fence = Fence {
        present: TYPE_POLYGON,
        plan: vec![basin, pier],
        ..Fence::default()
    };
    let mut out = Vec::new();
    // 3 m off the south shore, 10 m from the west one: one wall in 5 m.
    fence.walls_near(v(3.0, 10.0), 5.0, &mut out);
    assert_eq!(out.len(), 1, "{out:?}");
    assert!((out[0].clearance_m - 3.0).abs() < 1e-9);
    assert!(
        (out[0].inward - v(1.0, 0.0)).norm() < 1e-9,
        "into the basin"
    );
    // Beside the pier (an exclusion): the wall faces away from it.
    fence.walls_near(v(25.0, 38.0), 5.0, &mut out);
    assert_eq!(out.len(), 1, "{out:?}");
    assert!((out[0].clearance_m - 2.0).abs() < 1e-9);
    assert!(
        (out[0].inward - v(0.0, -1.0)).norm() < 1e-9,
        "away from the pier"
    );
    // In a corner: both walls.
    fence.walls_near(v(2.0, 1.0), 5.0, &mut out);
    assert_eq!(out.len(), 2);
    // Outside the basin (breached): the wall points back in, the clearance
    // is negative.
    fence.walls_near(v(-1.5, 10.0), 5.0, &mut out);
    assert_eq!(out.len(), 1);
    assert!((out[0].clearance_m + 1.5).abs() < 1e-9);
    assert!((out[0].inward - v(1.0, 0.0)).norm() < 1e-9);
    // A circle: its nearest point.
    let ring = Fence {
        present: TYPE_CIRCLE,
        circle: Some(Zone::Circle {
            inclusion: true,
            seq: None,
            center: v(0.0, 0.0),
            radius_m: 10.0,
        }),
        ..Fence::default()
    };
    ring.walls_near(v(0.0, 7.0), 5.0, &mut out);
    assert_eq!(out.len(), 1);
    assert!((out[0].clearance_m - 3.0).abs() < 1e-9);
    assert!((out[0].inward - v(0.0, -1.0)).norm() < 1e-9);
    ring.walls_near(v(0.0, 1.0), 5.0, &mut out);
    assert!(out.is_empty(), "cleared, nothing in range");
}
