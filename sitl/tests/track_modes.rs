//! Modes in closed loop: the simulated boat, its sensors, the navigator and
//! the autopilot, on injected time. Distances are measured on the TRUE
//! position of the simulated boat.

use autopilot::autopilot::{AutopilotEvent, Mode};
use autopilot::sensors::ActuatorCommand;
use mission::item::{cmd, MissionItem, MissionPlan};
use nalgebra::Vector2;
use sitl::boat::{InitialState, SimConfig};
use sitl::track_report::{plan_through, ClosedLoop, HOME};

fn closed_loop(seed: u64) -> ClosedLoop {
    closed_loop_with(SimConfig::aauship(HOME, seed))
}

fn closed_loop_with(cfg: SimConfig) -> ClosedLoop {
    ClosedLoop::new(cfg, autopilot::autopilot::Autopilot::default_params()).expect("valid config")
}

/// The autopilot's home in the simulator's frame, m.
fn home_in_sim(cl: &ClosedLoop) -> Vector2<f64> {
    let h = cl.ap.home().expect("home set");
    let n = cl.sim.frame().to_ned(h);
    Vector2::new(n.north, n.east)
}

#[test]
fn position_modes_are_refused_until_the_estimate_is_usable() {
    let mut cl = closed_loop(11);
    // One second in: the AHRS runs but no GPS fix has been fused yet.
    cl.run_for(0.15, |_| {});
    for m in [Mode::Loiter, Mode::Auto, Mode::Rtl, Mode::Guided] {
        let r = cl.ap.set_mode(cl.t(), m).unwrap_err();
        assert!(
            r.reason.contains("position estimate not usable"),
            "{m}: {}",
            r.reason
        );
    }
    cl.settle_and_arm().expect("arms once settled");
    // AUTO with no mission: refused with its own reason.
    let r = cl.ap.set_mode(cl.t(), Mode::Auto).unwrap_err();
    assert_eq!(r.reason, "AUTO: mission has no navigation items");
    // A plan of command items only is refused too.
    let mut plan = plan_through(cl.sim.frame(), HOME, &[]);
    plan.items.push(MissionItem::command(
        1,
        cmd::DO_CHANGE_SPEED,
        [1.0, 0.5, -1.0, 0.0],
    ));
    cl.ap.set_mission(plan);
    assert!(cl.ap.start_mission(cl.t()).is_err());
    for m in [
        Mode::Loiter,
        Mode::Rtl,
        Mode::Guided,
        Mode::Hold,
        Mode::Manual,
    ] {
        cl.ap.set_mode(cl.t(), m).unwrap();
    }
}

#[test]
fn losing_the_gps_in_auto_falls_back_to_hold_and_stops() {
    let mut cfg = SimConfig::aauship(HOME, 12);
    cfg.sensors.gps.outages = vec![(40.0, 1000.0)];
    let mut cl = closed_loop_with(cfg);
    let plan = plan_through(cl.sim.frame(), HOME, &[Vector2::new(200.0, 0.0)]);
    cl.ap.set_mission(plan);
    cl.settle_and_arm().unwrap();
    cl.ap.start_mission(cl.t()).unwrap();
    let ok = cl.run_until(60.0, |c| c.ap.mode() == Mode::Hold);
    assert!(ok, "fell back to HOLD");
    assert!(cl.events.iter().any(
        |e| matches!(e, AutopilotEvent::Text { text, .. } if text.contains("Position estimate lost"))
    ));
    cl.run_for(1.0, |c| {
        assert_eq!(c.ap.last_command(), ActuatorCommand::default())
    });
}

#[test]
fn guided_reaches_a_point_and_keeps_it() {
    let mut cl = closed_loop(13);
    cl.settle_and_arm().unwrap();
    let target = Vector2::new(30.0, 25.0);
    cl.ap
        .guided_goto(cl.t(), cl.geo_of(target.x, target.y))
        .unwrap();
    assert_eq!(cl.ap.mode(), Mode::Guided);
    let reached = cl.run_until(150.0, |c| {
        c.events.iter().any(
            |e| matches!(e, AutopilotEvent::Text { text, .. } if text == "Reached destination"),
        )
    });
    assert!(reached, "reached within 150 s");
    let d = (cl.true_pos() - target).norm();
    assert!(
        d < 3.0,
        "true distance at arrival {d:.2} m (WP_RADIUS 2 m plus estimate error)"
    );
    // Keeps it: a minute later still within LOIT_RADIUS (3 m) plus its
    // stopping distance.
    let mut worst: f64 = 0.0;
    cl.run_for(60.0, |c| worst = worst.max((c.true_pos() - target).norm()));
    assert!(worst < 4.5, "kept within {worst:.2} m");
}

#[test]
fn rtl_returns_home_and_loiters_within_its_radius_in_a_current() {
    let mut cfg = SimConfig::aauship(HOME, 14);
    cfg.initial = InitialState {
        x: 40.0,
        y: -30.0,
        psi: 1.0,
        ..Default::default()
    };
    cfg.environment.current.east_mps = 0.1;
    let mut cl = closed_loop_with(cfg);
    cl.settle_and_arm().unwrap();
    // Home is where the boat armed; move it to the origin of the sim frame.
    cl.ap.set_home(HOME);
    let home = home_in_sim(&cl);
    cl.ap.set_mode(cl.t(), Mode::Rtl).unwrap();
    let reached = cl.run_until(200.0, |c| {
        c.events
            .iter()
            .any(|e| matches!(e, AutopilotEvent::Text { text, .. } if text == "Reached home"))
    });
    assert!(reached, "reached home within 200 s");
    let mut worst: f64 = 0.0;
    let mut worst_est: f64 = 0.0;
    let mut sail_backs = 0;
    let mut was_stopped = false;
    let frame = *cl.sim.frame();
    // The arrival: the boat coasts past home and turns back.
    let mut arrival: f64 = 0.0;
    cl.run_for(30.0, |c| {
        arrival = arrival.max((c.true_pos() - home).norm())
    });
    cl.run_for(180.0, |c| {
        worst = worst.max((c.true_pos() - home).norm());
        let g = c.ap.nav().estimate().geo.expect("estimate");
        let n = frame.to_ned(g);
        worst_est = worst_est.max((Vector2::new(n.north, n.east) - home).norm());
        let stopped = c.ap.last_command() == ActuatorCommand::default();
        if was_stopped && !stopped {
            sail_backs += 1;
        }
        was_stopped = stopped;
    });
    assert_eq!(cl.ap.mode(), Mode::Rtl);
    // LOIT_RADIUS is 3 m, on the boat's own estimate; the true position
    // adds the estimate's error (GPS 3 m^2 per axis).
    eprintln!(
        "loiter: arrival {arrival:.2} m true; then worst {worst:.2} m true, {worst_est:.2} m on the estimate"
    );
    assert!(
        worst_est <= 3.0,
        "loitered within {worst_est:.2} m of home (estimate)"
    );
    assert!(worst < 4.5, "loitered within {worst:.2} m of home (true)");
    assert!(
        sail_backs >= 1,
        "the current made it sail back at least once"
    );
}

#[test]
fn hold_stops_the_propellers_underway() {
    let mut cl = closed_loop(15);
    let plan = plan_through(cl.sim.frame(), HOME, &[Vector2::new(300.0, 0.0)]);
    cl.ap.set_mission(plan);
    cl.settle_and_arm().unwrap();
    cl.ap.start_mission(cl.t()).unwrap();
    cl.run_for(30.0, |_| {});
    assert!(cl.sim.truth().nu[0] > 0.5, "underway");
    cl.ap.set_mode(cl.t(), Mode::Hold).unwrap();
    cl.run_for(20.0, |c| {
        assert_eq!(c.ap.last_command(), ActuatorCommand::default())
    });
    assert!(
        cl.sim.truth().nu[0] < 0.1,
        "coasted to a stop: {}",
        cl.sim.truth().nu[0]
    );
}

#[test]
fn do_jump_repeats_the_stated_number_of_times_in_closed_loop() {
    let mut cl = closed_loop(16);
    let pts = [Vector2::new(20.0, 0.0), Vector2::new(20.0, 15.0)];
    let mut plan: MissionPlan = plan_through(cl.sim.frame(), HOME, &pts);
    // 3: jump to item 1 twice more, 4: a last waypoint.
    plan.items
        .push(MissionItem::command(3, cmd::DO_JUMP, [1.0, 2.0, 0.0, 0.0]));
    let last = cl.geo_of(0.0, 15.0);
    plan.items.push(MissionItem::waypoint(4, last));
    cl.ap.set_mission(plan);
    cl.settle_and_arm().unwrap();
    cl.ap.start_mission(cl.t()).unwrap();
    let done = cl.run_until(600.0, |c| c.mission_finished());
    assert!(done, "mission finished; reached {:?}", cl.reached());
    assert_eq!(cl.reached(), vec![1, 2, 1, 2, 1, 2, 4]);
}

#[test]
fn a_mavsdk_upload_sails_its_first_waypoint() {
    let mut cl = closed_loop(17);
    // No home item: seq 0 is the first waypoint, current = 1, frame 6.
    let mut plan = plan_through(
        cl.sim.frame(),
        HOME,
        &[Vector2::new(25.0, 0.0), Vector2::new(25.0, 20.0)],
    );
    plan.items.remove(0);
    plan.renumber();
    plan.items[0].current = 1;
    for it in &mut plan.items {
        it.frame = mission::item::frame::GLOBAL_RELATIVE_ALT_INT;
    }
    cl.ap.set_mission(plan);
    cl.settle_and_arm().unwrap();
    cl.ap.start_mission(cl.t()).unwrap();
    assert!(cl.run_until(300.0, |c| c.mission_finished()));
    assert_eq!(cl.reached(), vec![0, 1]);
}
