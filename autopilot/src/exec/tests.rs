//! Executor tests on synthetic positions: the boat is put where the test
//! wants it, so every answer is known.

use super::*;
use mission::geo::Geo;
use mission::item::{frame, MissionItem};

const ORIGIN: Geo = Geo::new(57.05, 9.92, 0.0);

fn defaults() -> ExecDefaults {
    ExecDefaults {
        wp_radius_m: 2.0,
        wp_speed_m_s: 1.0,
        loiter_radius_m: 3.0,
    }
}

fn geo(f: &LocalFrame, n: f64, e: f64) -> Geo {
    f.to_geo(Ned {
        north: n,
        east: e,
        down: 0.0,
    })
}

fn home_item(f: &LocalFrame) -> MissionItem {
    let mut it = MissionItem::waypoint(0, geo(f, 0.0, 0.0));
    it.frame = frame::GLOBAL;
    it
}

fn wp(f: &LocalFrame, n: f64, e: f64) -> MissionItem {
    MissionItem::waypoint(0, geo(f, n, e))
}

fn plan(items: Vec<MissionItem>) -> MissionPlan {
    let mut p = MissionPlan::new(items);
    p.renumber();
    p
}

struct Run {
    frame: LocalFrame,
    exec: MissionExecutor,
    now: f64,
    events: Vec<ExecEvent>,
}

impl Run {
    fn new(items: Vec<MissionItem>) -> Self {
        let exec = MissionExecutor::new(plan(items));
        Self {
            frame: LocalFrame::new(ORIGIN),
            exec,
            now: 0.0,
            events: vec![],
        }
    }

    fn step_at(&mut self, n: f64, e: f64) -> NavDemand {
        let ctx = ExecContext {
            now: self.now,
            frame: &self.frame,
            pos: Vector2::new(n, e),
            home: Some(ORIGIN),
            defaults: defaults(),
        };
        let d = self.exec.step(&ctx);
        while let Some(ev) = self.exec.poll_event() {
            self.events.push(ev);
        }
        d
    }

    fn reached(&self) -> Vec<u16> {
        self.events
            .iter()
            .filter_map(|e| match e {
                ExecEvent::Reached(s) => Some(*s),
                _ => None,
            })
            .collect()
    }
}

fn line_to(d: NavDemand) -> Vector2<f64> {
    match d {
        NavDemand::Line { to, .. } => to,
        other => panic!("expected a line, got {other:?}"),
    }
}

#[test]
fn sails_waypoints_in_order_and_finishes() {
    let f = LocalFrame::new(ORIGIN);
    let mut r = Run::new(vec![home_item(&f), wp(&f, 50.0, 0.0), wp(&f, 50.0, 20.0)]);
    r.exec.start().unwrap();
    let d = r.step_at(0.0, 0.0);
    match d {
        NavDemand::Line { from, to, .. } => {
            assert!(from.norm() < 1e-6, "first line starts at the boat");
            assert!((to - Vector2::new(50.0, 0.0)).norm() < 0.01);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(r.exec.current_seq(), 1, "item 0 is home");
    // At the first waypoint: the next line starts there.
    let d = r.step_at(49.0, 0.5);
    let NavDemand::Line { from, to, .. } = d else {
        panic!("{d:?}")
    };
    assert!((from - Vector2::new(50.0, 0.0)).norm() < 0.01);
    assert!((to - Vector2::new(50.0, 20.0)).norm() < 0.01);
    // Passing the last waypoint's normal far to the side still counts.
    assert_eq!(r.step_at(60.0, 21.0), NavDemand::Finished);
    assert_eq!(r.reached(), vec![1, 2]);
    assert!(r.events.contains(&ExecEvent::Finished));
    assert!(r.exec.is_finished());
}

#[test]
fn mavsdk_plan_sails_item_zero() {
    let f = LocalFrame::new(ORIGIN);
    let mut first = wp(&f, 30.0, 0.0);
    first.current = 1;
    let mut r = Run::new(vec![first, wp(&f, 30.0, 30.0)]);
    r.exec.start().unwrap();
    assert_eq!(r.exec.current_seq(), 0);
    let to = line_to(r.step_at(0.0, 0.0));
    assert!((to - Vector2::new(30.0, 0.0)).norm() < 0.01);
}

#[test]
fn do_jump_repeats_the_stated_number_of_times() {
    let f = LocalFrame::new(ORIGIN);
    // 1: wp A, 2: wp B, 3: DO_JUMP to 1, repeat 3, 4: wp C.
    let mut r = Run::new(vec![
        home_item(&f),
        wp(&f, 20.0, 0.0),
        wp(&f, 20.0, 20.0),
        MissionItem::command(0, cmd::DO_JUMP, [1.0, 3.0, 0.0, 0.0]),
        wp(&f, 0.0, 20.0),
    ]);
    r.exec.start().unwrap();
    for _ in 0..20 {
        let to = match r.step_at(0.0, 0.0) {
            NavDemand::Line { to, .. } => to,
            NavDemand::Finished => break,
            other => panic!("{other:?}"),
        };
        // Put the boat on the waypoint it was sent to.
        r.step_at(to.x, to.y);
    }
    // A, B once, then three repeats of A, B, then C: 1 + 3 = 4 passes.
    assert_eq!(r.reached(), vec![1, 2, 1, 2, 1, 2, 1, 2, 4]);
    assert!(r.exec.is_finished());
}

#[test]
fn unknown_items_are_skipped_with_a_warning() {
    let f = LocalFrame::new(ORIGIN);
    let mut r = Run::new(vec![
        home_item(&f),
        MissionItem::command(0, 31000, [0.0; 4]),
        wp(&f, 10.0, 0.0),
    ]);
    r.exec.start().unwrap();
    let to = line_to(r.step_at(0.0, 0.0));
    assert!((to - Vector2::new(10.0, 0.0)).norm() < 0.01);
    assert!(r
        .events
        .iter()
        .any(|e| matches!(e, ExecEvent::Warning(w) if w.contains("31000"))));
}

#[test]
fn hold_time_and_acceptance_radius_from_the_item() {
    let f = LocalFrame::new(ORIGIN);
    let mut w = wp(&f, 10.0, 0.0);
    w.param1 = 5.0; // hold 5 s
    w.param2 = 4.0; // 4 m radius
    let mut r = Run::new(vec![home_item(&f), w, wp(&f, 10.0, 30.0)]);
    r.exec.start().unwrap();
    match r.step_at(0.0, 0.0) {
        NavDemand::Line { radius_m, .. } => assert_eq!(radius_m, 4.0),
        d => panic!("{d:?}"),
    }
    // 3.5 m short is inside the item's 4 m radius.
    let d = r.step_at(6.5, 0.0);
    assert!(matches!(d, NavDemand::Loiter { radius_m, .. } if radius_m == 3.0));
    r.now = 4.9;
    assert!(matches!(r.step_at(10.0, 0.0), NavDemand::Loiter { .. }));
    r.now = 5.1;
    let to = line_to(r.step_at(10.0, 0.0));
    assert!((to - Vector2::new(10.0, 30.0)).norm() < 0.01);
}

#[test]
fn loiter_items_and_delay() {
    let f = LocalFrame::new(ORIGIN);
    let mut lt = MissionItem::waypoint(0, geo(&f, 10.0, 0.0));
    lt.command = cmd::NAV_LOITER_TIME;
    lt.param1 = 10.0;
    lt.param3 = 6.0;
    let mut lu = MissionItem::waypoint(0, geo(&f, 20.0, 0.0));
    lu.command = cmd::NAV_LOITER_UNLIM;
    let mut r = Run::new(vec![
        home_item(&f),
        lt,
        MissionItem::command(0, cmd::CONDITION_DELAY, [3.0, 0.0, 0.0, 0.0]),
        lu,
    ]);
    r.exec.start().unwrap();
    r.step_at(0.0, 0.0);
    let d = r.step_at(10.0, 0.0);
    assert!(matches!(d, NavDemand::Loiter { radius_m, .. } if radius_m == 6.0));
    r.now = 10.5;
    // Delay: keeps station at the loiter point for 3 s.
    let d = r.step_at(10.0, 0.0);
    let NavDemand::Loiter { center, .. } = d else {
        panic!("{d:?}")
    };
    assert!((center - Vector2::new(10.0, 0.0)).norm() < 0.01);
    assert_eq!(r.exec.current_seq(), 2);
    r.now = 13.6;
    line_to(r.step_at(10.0, 0.0));
    r.now = 100.0;
    let d = r.step_at(20.0, 0.0);
    assert!(matches!(d, NavDemand::Loiter { radius_m, .. } if radius_m == 3.0));
    r.now = 1e6;
    assert!(
        matches!(r.step_at(20.0, 0.0), NavDemand::Loiter { .. }),
        "unlimited"
    );
}

#[test]
fn change_speed_set_home_and_rtl() {
    let f = LocalFrame::new(ORIGIN);
    let new_home = geo(&f, 5.0, 5.0);
    let mut sh = MissionItem::waypoint(0, new_home);
    sh.command = cmd::DO_SET_HOME;
    let mut r = Run::new(vec![
        home_item(&f),
        MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, 0.6, -1.0, 0.0]),
        sh,
        wp(&f, 30.0, 0.0),
        MissionItem::command(0, cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4]),
    ]);
    r.exec.start().unwrap();
    match r.step_at(0.0, 0.0) {
        NavDemand::Line { speed, .. } => assert_eq!(speed, 0.6000000238418579),
        d => panic!("{d:?}"),
    }
    assert!(r.events.iter().any(
        |e| matches!(e, ExecEvent::HomeSet(g) if (g.lat_deg - new_home.lat_deg).abs() < 1e-7)
    ));
    // The RTL line goes to the home the context gives (the autopilot applies HomeSet).
    let to = line_to(r.step_at(30.0, 0.0));
    assert!(to.norm() < 0.01);
    assert_eq!(r.step_at(0.5, 0.0), NavDemand::Finished);
}

#[test]
fn refusals() {
    let f = LocalFrame::new(ORIGIN);
    let mut only_cmds = MissionExecutor::new(plan(vec![
        home_item(&f),
        MissionItem::command(0, cmd::DO_CHANGE_SPEED, [1.0, 0.6, -1.0, 0.0]),
    ]));
    assert_eq!(only_cmds.start(), Err(ExecError::NoNavItems));
    let mut e = MissionExecutor::new(plan(vec![home_item(&f), wp(&f, 1.0, 1.0)]));
    assert_eq!(
        e.set_current(5),
        Err(ExecError::NoSuchItem { seq: 5, len: 2 })
    );
    assert_eq!(e.set_current(0), Ok(()));
    assert_eq!(e.current_seq(), 1, "seq 0 is home: the first real item");
}

#[test]
fn a_jump_loop_without_nav_items_does_not_hang_a_step() {
    let f = LocalFrame::new(ORIGIN);
    let mut r = Run::new(vec![
        home_item(&f),
        wp(&f, 1.0, 0.0),
        MissionItem::command(0, cmd::DO_JUMP, [3.0, -1.0, 0.0, 0.0]),
        MissionItem::command(0, cmd::DO_JUMP, [2.0, -1.0, 0.0, 0.0]),
    ]);
    r.exec.start().unwrap();
    r.step_at(0.0, 0.0);
    let d = r.step_at(1.0, 0.0);
    assert!(matches!(d, NavDemand::Loiter { .. }));
}

#[test]
fn set_current_resumes_on_the_line_from_the_previous_waypoint() {
    let f = LocalFrame::new(ORIGIN);
    let mut r = Run::new(vec![home_item(&f), wp(&f, 0.0, 0.0), wp(&f, 300.0, 0.0)]);
    r.exec.start().unwrap();
    r.exec.set_current(2).unwrap();
    let d = r.step_at(0.0, -20.0);
    let NavDemand::Line { from, to, .. } = d else {
        panic!("{d:?}")
    };
    assert!(
        from.norm() < 0.01,
        "starts at item 1, not at the boat: {from:?}"
    );
    assert!((to - Vector2::new(300.0, 0.0)).norm() < 0.01);
    // Setting the first item: no previous waypoint, the line starts at the boat.
    r.exec.set_current(1).unwrap();
    let NavDemand::Line { from, .. } = r.step_at(5.0, 5.0) else {
        panic!()
    };
    assert!((from - Vector2::new(5.0, 5.0)).norm() < 1e-9);
}
