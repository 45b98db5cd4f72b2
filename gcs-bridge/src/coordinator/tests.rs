//! The coordinator on virtual time, sans-IO: scripted boats (HEARTBEAT,
//! GLOBAL_POSITION_INT stamped with their own time) and what the fleet
//! sends back.

use fleet_link::dialect::*;
use mission::item::MissionItem;

use super::*;

const HOME: Geo = Geo::new(57.05, 9.92, 0.0);

fn at(north: f64, east: f64) -> Geo {
    LocalFrame::new(HOME).to_geo(Ned {
        north,
        east,
        down: 0.0,
    })
}

fn heartbeat(armed: bool, mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: if armed {
            MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
        } else {
            MavModeFlag::empty()
        },
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

fn position(t_s: f64, g: Geo) -> MavMessage {
    let (lat, lon) = g.to_e7();
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: (t_s * 1000.0) as u32,
        lat,
        lon,
        hdg: 0,
        ..GLOBAL_POSITION_INT_DATA::DEFAULT
    })
}

/// Boat `id` says it is at `g` at its time `t_s`.
fn hear(f: &mut Fleet, id: u8, t_s: f64, g: Geo, armed: bool, mode: u32) {
    let from = Addr::new(id, 1);
    f.heard_message(0.0, from, false, &heartbeat(armed, mode));
    let p = position(t_s, g);
    if let Some(r) = autopilot::vehicle::systems::peer_report(from, &p) {
        f.heard_peer(0.0, &r);
    }
    f.heard_message(0.0, from, false, &p);
}

fn sent(f: &mut Fleet) -> Vec<MavMessage> {
    std::iter::from_fn(|| f.poll_event())
        .filter_map(|e| match e {
            BackendEvent::Send(m) => Some(*m),
            _ => None,
        })
        .collect()
}

fn plan() -> MissionPlan {
    let mut items = vec![
        MissionItem::waypoint(0, HOME),
        MissionItem::command(
            1,
            mission::item::cmd::DO_CHANGE_SPEED,
            [1.0, 1.4, -1.0, 0.0],
        ),
    ];
    items.push(MissionItem::waypoint(1, at(30.0, 7.5)));
    items.push(MissionItem::waypoint(2, at(130.0, 7.5)));
    let mut p = MissionPlan::new(items);
    p.renumber();
    p
}

#[test]
fn auto_forms_the_fleet_heard_arms_it_and_puts_it_in_follow_on_the_boats_clock() {
    let mut f = Fleet::new(250);
    for id in 1..=4u8 {
        hear(
            &mut f,
            id,
            100.0,
            at(0.0, 5.0 * f64::from(id - 1)),
            false,
            modes::HOLD,
        );
    }
    assert_eq!(f.fleet_time(), 100.0);
    f.set_mission(plan());
    assert!(VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).is_ok());
    f.arm(0.0, false).unwrap();
    // The host's clock does not move the fleet; the boats' does.
    let before = f.leader().unwrap().motion().t;
    assert!(sent(&mut f).is_empty());
    hear(&mut f, 1, 100.2, at(0.0, 0.0), false, modes::HOLD);
    let out = sent(&mut f);
    let slots: Vec<_> = out
        .iter()
        .filter_map(|m| match m {
            MavMessage::FLEET_FORMATION_SLOT(s) => Some((s.target_system, s.offset_y)),
            _ => None,
        })
        .collect();
    assert_eq!(slots, vec![(1, -12.0), (2, -4.0), (3, 4.0), (4, 12.0)]);
    let arms = out
        .iter()
        .filter(|m| {
            matches!(m, MavMessage::COMMAND_LONG(c)
            if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0)
        })
        .count();
    let follows = out
        .iter()
        .filter(|m| {
            matches!(m, MavMessage::COMMAND_LONG(c)
            if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == modes::FOLLOW as f32)
        })
        .count();
    assert_eq!((arms, follows), (4, 4));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::FLEET_VIRTUAL_LEADER(l) if l.time_usec.abs_diff(100_200_000) <= 1)));
    assert!(f.leader().unwrap().motion().t > before);
    // The plan's DO_CHANGE_SPEED is the leader's cruise.
    assert_eq!(f.leader().unwrap().cfg.cruise_m_s, f64::from(1.4f32));
    // Waiting at the fleet's centre until the boats report in place.
    assert_eq!(f.leader().unwrap().phase(), LeaderPhase::Waiting);
    assert_eq!(f.mission_run_state(), MissionRunState::Active);
}

#[test]
fn a_silent_boat_loses_its_slot_with_its_swath_told_and_gets_it_back() {
    let mut f = Fleet::new(250);
    for id in 1..=4u8 {
        hear(
            &mut f,
            id,
            10.0,
            at(0.0, 5.0 * f64::from(id - 1)),
            true,
            modes::FOLLOW,
        );
    }
    f.set_mission(plan());
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    let mut t = 10.0;
    while t < 17.0 {
        t += 0.25;
        for id in [1u8, 2, 4] {
            hear(
                &mut f,
                id,
                t,
                at(0.0, 5.0 * f64::from(id - 1)),
                true,
                modes::FOLLOW,
            );
        }
    }
    let texts: Vec<String> = std::iter::from_fn(|| f.poll_event())
        .filter_map(|e| match e {
            BackendEvent::StatusText { text, .. } => Some(text),
            _ => None,
        })
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t == "Boat 3 silent: slot 2 lost, +4.0 m unsounded"),
        "{texts:?}"
    );
    assert_eq!(f.slots().len(), 3);
    assert!(f.slots().iter().all(|a| a.target_system != 3));
    hear(&mut f, 3, t, at(0.0, 10.0), true, modes::FOLLOW);
    hear(&mut f, 1, t + 1.5, at(0.0, 0.0), true, modes::FOLLOW);
    assert_eq!(f.slots().len(), 4);
}

#[test]
fn guided_sends_the_formation_to_a_point_and_auto_then_sails_the_plan() {
    let mut f = Fleet::new(250);
    for id in 1..=2u8 {
        hear(
            &mut f,
            id,
            5.0,
            at(0.0, 8.0 * f64::from(id - 1)),
            true,
            modes::HOLD,
        );
    }
    f.set_mission(plan());
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(&mut f, 0.0, modes::GUIDED).unwrap();
    f.guided_goto(0.0, at(50.0, 4.0), None).unwrap();
    assert_eq!(f.snapshot(0.0).custom_mode, modes::GUIDED);
    hear(&mut f, 1, 5.5, at(0.0, 0.0), true, modes::HOLD);
    let follows = sent(&mut f)
        .iter()
        .filter(|m| {
            matches!(m, MavMessage::COMMAND_LONG(c)
            if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == modes::FOLLOW as f32)
        })
        .count();
    assert_eq!(follows, 2);
    let wps = f.leader().unwrap().waypoints().to_vec();
    assert!((wps[1] - Vector2::new(50.0, 0.0)).norm() < 0.1, "{wps:?}");
    // No mission progress is told for a go-to.
    assert_eq!(f.mission_current(), 0);
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    assert_eq!(f.leader().unwrap().waypoints().len(), 3);
    assert_eq!(f.mission_run_state(), MissionRunState::Active);
}

#[test]
fn form_fleet_picks_the_boats_and_form_respace_closes_the_gap_of_a_lost_one() {
    let mut f = Fleet::new(250);
    for id in 1..=4u8 {
        hear(
            &mut f,
            id,
            10.0,
            at(0.0, 5.0 * f64::from(id - 1)),
            true,
            modes::FOLLOW,
        );
    }
    f.set_param(0.0, "FORM_FLEET", 11.0).unwrap(); // bits 0, 1, 3: boats 1, 2, 4
    f.set_param(0.0, "FORM_RESPACE", 1.0).unwrap();
    f.set_mission(plan());
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    let ids: Vec<u8> = f.slots().iter().map(|a| a.target_system).collect();
    assert_eq!(ids, vec![1, 2, 4]);
    let id0 = f.slots()[0].formation_id;
    // Boat 2 falls silent: with FORM_RESPACE 1 the other two close up,
    // in a formation of their own.
    let mut t = 10.0;
    while t < 17.0 {
        t += 0.25;
        for id in [1u8, 4] {
            hear(
                &mut f,
                id,
                t,
                at(0.0, 5.0 * f64::from(id - 1)),
                true,
                modes::FOLLOW,
            );
        }
    }
    let ys: Vec<(u8, f32)> = f
        .slots()
        .iter()
        .map(|a| (a.target_system, a.offset_y))
        .collect();
    assert_eq!(ys, vec![(1, -4.0), (4, 4.0)]);
    assert_ne!(f.slots()[0].formation_id, id0);
    assert_eq!(
        f.leader().unwrap().cfg.formation_id,
        f.slots()[0].formation_id
    );
}

#[test]
fn every_parameter_the_coordinator_declares_is_read_by_some_code() {
    let mut v = coordinator_vehicle(250, ParamStore::new(param_defs()), Vec::new(), 0.0);
    let f = v.backend_mut();
    for id in 1..=2u8 {
        hear(
            f,
            id,
            10.0,
            at(0.0, 5.0 * f64::from(id - 1)),
            true,
            modes::FOLLOW,
        );
    }
    // A plan without DO_CHANGE_SPEED: the leader sails at WP_SPEED.
    let mut p = plan();
    p.items
        .retain(|i| i.command != mission::item::cmd::DO_CHANGE_SPEED);
    p.renumber();
    f.set_mission(p);
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(f, 0.0, modes::AUTO).unwrap();
    assert_eq!(f.leader().unwrap().cfg.cruise_m_s, 1.0);
    hear(f, 1, 12.0, at(0.0, 0.0), true, modes::FOLLOW);
    let mut t = 0.0;
    while t < 3.0 {
        t += 0.05;
        while v.poll_transmit(t).is_some() {}
    }
    let unread = v.backend().params().unread();
    assert!(unread.is_empty(), "declared, read by nobody: {unread:?}");
}

#[test]
fn a_plan_whose_waypoints_all_lie_where_the_fleet_is_is_refused_not_a_panic() {
    let mut f = Fleet::new(250);
    hear(&mut f, 1, 1.0, at(0.0, 0.0), false, modes::HOLD);
    let here = at(0.0, 0.0);
    let mut p = MissionPlan::new(vec![
        MissionItem::waypoint(0, HOME),
        MissionItem::waypoint(1, here),
        MissionItem::waypoint(2, here),
    ]);
    p.renumber();
    f.set_mission(p);
    let e = VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap_err();
    assert!(e.reason.starts_with("AUTO:"), "{e:?}");
    assert!(f.leader().is_none());
}

#[test]
fn after_the_end_of_the_plan_a_boat_seen_in_hold_is_left_to_sail_on_its_own() {
    let mut f = Fleet::new(250);
    for id in 1..=2u8 {
        hear(
            &mut f,
            id,
            10.0,
            at(0.0, 5.0 * f64::from(id)),
            false,
            modes::HOLD,
        );
    }
    f.set_mission(plan());
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    f.arm(0.0, false).unwrap();
    // The leader at the end of the plan (as `step_leader` leaves it).
    f.finished = true;
    f.mode = modes::HOLD;
    let holds = |out: &[MavMessage], boat: u8| {
        out.iter()
            .filter(|m| {
                matches!(m, MavMessage::COMMAND_LONG(c)
                if c.target_system == boat && c.command == MavCmd::MAV_CMD_DO_SET_MODE
                    && c.param2 == modes::HOLD as f32)
            })
            .count()
    };
    // Boat 1 still in FOLLOW is put in HOLD; boat 2 is in HOLD already.
    hear(&mut f, 1, 12.0, at(0.0, 5.0), true, modes::FOLLOW);
    hear(&mut f, 2, 12.0, at(0.0, 10.0), true, modes::HOLD);
    let out = sent(&mut f);
    assert_eq!((holds(&out, 1), holds(&out, 2)), (1, 0));
    // Both then sail plans of their own in AUTO: nobody pulls them back.
    let mut t = 12.0;
    hear(&mut f, 1, t, at(0.0, 5.0), true, modes::HOLD);
    for _ in 0..10 {
        t += 1.0;
        hear(&mut f, 1, t, at(0.0, 5.0), true, modes::AUTO);
        hear(&mut f, 2, t, at(0.0, 10.0), true, modes::AUTO);
        let out = sent(&mut f);
        assert_eq!((holds(&out, 1), holds(&out, 2)), (0, 0), "at {t} s");
    }
    // RTL of the coordinator takes them all again.
    VehicleBackend::set_mode(&mut f, 0.0, modes::RTL).unwrap();
    t += 2.5;
    hear(&mut f, 1, t, at(0.0, 5.0), true, modes::AUTO);
    hear(&mut f, 2, t, at(0.0, 10.0), true, modes::AUTO);
    let rtl = sent(&mut f)
        .iter()
        .filter(|m| {
            matches!(m, MavMessage::COMMAND_LONG(c)
            if c.command == MavCmd::MAV_CMD_DO_SET_MODE && c.param2 == modes::RTL as f32)
        })
        .count();
    assert_eq!(rtl, 2);
}

/// Boat `id` pings at `g` (a healthy sounding).
fn ping(f: &mut Fleet, id: u8, g: Geo) {
    let (lat, lng) = g.to_e7();
    let m = MavMessage::WATER_DEPTH(WATER_DEPTH_DATA {
        lat,
        lng,
        distance: 4.0,
        healthy: 1,
        ..WATER_DEPTH_DATA::DEFAULT
    });
    f.heard_message(0.0, Addr::new(id, 1), false, &m);
}

/// What the fleet sent and said.
fn drain(f: &mut Fleet) -> (Vec<MavMessage>, Vec<String>) {
    let (mut sent, mut said) = (Vec::new(), Vec::new());
    while let Some(e) = f.poll_event() {
        match e {
            BackendEvent::Send(m) => sent.push(*m),
            BackendEvent::StatusText { text, .. } => said.push(text),
            _ => {}
        }
    }
    (sent, said)
}

/// Two boats that sailed a plan over a fence of `h` by `w` m: the
/// coordinator at the end of its plan, in HOLD.
fn finished_fleet(h: f64, w: f64, boats: [Geo; 2]) -> Fleet {
    let mut f = Fleet::new(250);
    for (k, g) in boats.iter().enumerate() {
        hear(&mut f, k as u8 + 1, 10.0, *g, true, modes::FOLLOW);
    }
    f.set_fence(super::coverage::tests::fence(h, w, None));
    f.set_mission(plan());
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    f.finished = true;
    f.mode = modes::HOLD;
    f
}

#[test]
fn gaps_wait_for_idle_boats_then_the_nearest_free_boat_gets_a_plan_over_the_wire() {
    let boats = [at(0.0, 2.0), at(38.0, 14.0)];
    let mut f = finished_fleet(40.0, 16.0, boats);
    // Two lines sound the 40 x 16 m area; boat 2's sonar missed 20-32 m.
    for n in 0..=80 {
        let n = f64::from(n) * 0.5;
        ping(&mut f, 1, at(n, 4.0));
        if !(20.0..=32.0).contains(&n) {
            ping(&mut f, 2, at(n, 12.0));
        }
    }
    let cov = f.coverage_percent().unwrap();
    assert!(cov < 99.0, "{cov}");
    // The boats still busy in FOLLOW: nothing is re-sailed.
    let mut t = 10.0;
    let mut said = Vec::new();
    while t < 30.0 {
        t += 0.5;
        for (k, g) in boats.iter().enumerate() {
            hear(&mut f, k as u8 + 1, t, *g, true, modes::FOLLOW);
        }
        said.extend(drain(&mut f).1);
    }
    assert!(!said.iter().any(|s| s.contains("gap")), "{said:?}");
    assert!(f.resail.busy_boats().is_empty());
    assert_eq!(f.mission_run_state(), MissionRunState::Active);
    // Idle in HOLD: after IDLE_S, boat 2 (the nearer) is sent.
    let mut sent = Vec::new();
    let idle_from = t;
    while t < idle_from + resail::IDLE_S + 2.0 {
        t += 0.5;
        for (k, g) in boats.iter().enumerate() {
            hear(&mut f, k as u8 + 1, t, *g, true, modes::HOLD);
        }
        let (s, x) = drain(&mut f);
        if x.iter().any(|x| x.contains("gap")) {
            assert!(t >= idle_from + resail::IDLE_S, "sent at {t} s");
        }
        sent.extend(s);
        said.extend(x);
    }
    let text = format!("Coverage {cov:.2} %: 1 gaps, boat 2 to gap at 57.05");
    assert!(said.iter().any(|s| s.starts_with(&text)), "{said:?}");
    assert_eq!(f.resail.busy_boats(), vec![2]);
    let count = sent.iter().find_map(|m| match m {
        MavMessage::MISSION_COUNT(c) if c.target_system == 2 => Some(c.count),
        _ => None,
    });
    // Home and two lines through the gap (8 m wide: more than 3/4 swath).
    assert_eq!(count, Some(5));
    assert!(!f.survey_complete());
    // The boats' answers are re-sailing's, not the coordinator's server's.
    let req = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 0,
        target_system: 250,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    assert!(f.resail.owns(Addr::new(250, 1), Addr::new(2, 1), &req));
    assert!(!f.resail.owns(Addr::new(250, 1), Addr::new(255, 190), &req));
}

#[test]
fn a_gap_outside_the_shrunk_area_is_reported_unreachable_and_the_survey_completes() {
    // A channel 2.5 m wide: nothing is 1.5 m (SURV_MARGIN) from both walls.
    let boats = [at(1.0, 1.0), at(5.0, 1.0)];
    let mut f = finished_fleet(40.0, 2.5, boats);
    let mut said = Vec::new();
    let mut t = 10.0;
    while t < 20.0 {
        t += 0.5;
        for (k, g) in boats.iter().enumerate() {
            hear(&mut f, k as u8 + 1, t, *g, true, modes::HOLD);
        }
        said.extend(drain(&mut f).1);
    }
    assert!(
        said.iter()
            .any(|s| s.starts_with("Gap at 57.05") && s.contains("unreachable")),
        "{said:?}"
    );
    assert!(
        said.iter()
            .any(|s| s == "Coverage 0.00 %: survey complete, 1 gaps unreachable"),
        "{said:?}"
    );
    assert!(f.survey_complete());
    assert_eq!(f.mission_run_state(), MissionRunState::Complete);
}

#[test]
fn a_sounded_area_completes_the_survey_and_surv_resail_0_ends_it_with_the_plan() {
    let boats = [at(0.0, 2.0), at(0.0, 14.0)];
    let mut f = finished_fleet(20.0, 16.0, boats);
    for n in 0..=40 {
        let n = f64::from(n) * 0.5;
        ping(&mut f, 1, at(n, 4.0));
        ping(&mut f, 2, at(n, 12.0));
    }
    assert_eq!(f.coverage_percent(), Some(100.0));
    let mut said = Vec::new();
    let mut t = 10.0;
    while !f.survey_complete() && t < 30.0 {
        t += 0.5;
        for (k, g) in boats.iter().enumerate() {
            hear(&mut f, k as u8 + 1, t, *g, true, modes::HOLD);
        }
        said.extend(drain(&mut f).1);
    }
    assert!(
        said.contains(&"Coverage 100.00 %: survey complete".to_string()),
        "{said:?}"
    );
    // Re-sailing off: complete at the next round, gaps or not.
    let mut f = finished_fleet(20.0, 16.0, boats);
    f.set_param(0.0, "SURV_RESAIL", 0.0).unwrap();
    hear(&mut f, 1, 12.0, boats[0], true, modes::FOLLOW);
    hear(&mut f, 1, 13.5, boats[0], true, modes::FOLLOW);
    assert!(f.survey_complete());
    let said = drain(&mut f).1;
    assert!(
        said.contains(&"Coverage 0.00 %: survey complete (re-sailing off)".to_string()),
        "{said:?}"
    );
}

#[test]
fn a_fence_restored_at_start_is_the_area_of_the_coverage_grid() {
    let fence = super::coverage::tests::fence(20.0, 16.0, None);
    let v = coordinator_vehicle(
        250,
        ParamStore::new(param_defs()),
        vec![(MissionType::Fence, fence)],
        0.0,
    );
    assert_eq!(v.backend().coverage_percent(), Some(0.0));
    let bare = coordinator_vehicle(250, ParamStore::new(param_defs()), Vec::new(), 0.0);
    assert_eq!(bare.backend().coverage_percent(), None);
}

#[test]
fn with_no_plan_of_its_own_auto_re_sails_the_gaps_with_every_armed_boat_it_hears() {
    // A split: every boat sailed its own part; the coordinator has the
    // area as its fence and no plan. Boat 2 was never in a formation.
    let boats = [at(0.0, 2.0), at(38.0, 14.0)];
    let mut f = Fleet::new(250);
    for (k, g) in boats.iter().enumerate() {
        hear(&mut f, k as u8 + 1, 10.0, *g, true, modes::AUTO);
    }
    f.set_fence(super::coverage::tests::fence(40.0, 16.0, None));
    for n in 0..=80 {
        let n = f64::from(n) * 0.5;
        ping(&mut f, 1, at(n, 4.0));
        if !(20.0..=32.0).contains(&n) {
            ping(&mut f, 2, at(n, 12.0));
        }
    }
    f.arm(0.0, false).unwrap();
    VehicleBackend::set_mode(&mut f, 0.0, modes::AUTO).unwrap();
    let said = drain(&mut f).1;
    assert!(
        said.iter()
            .any(|s| s == "AUTO: no plan of its own: re-sails the fence's gaps"),
        "{said:?}"
    );
    assert!(f.plan_finished() && f.mode == modes::HOLD);
    // The boats idle in HOLD: the nearer one, boat 2, outside any roster,
    // gets the gap.
    let mut said = Vec::new();
    let mut t = 10.0;
    while t < 10.0 + resail::IDLE_S + 2.0 {
        t += 0.5;
        for (k, g) in boats.iter().enumerate() {
            hear(&mut f, k as u8 + 1, t, *g, true, modes::HOLD);
        }
        said.extend(drain(&mut f).1);
    }
    assert!(
        said.iter()
            .any(|s| s.contains("gaps, boat 2 to gap at 57.05")),
        "{said:?}"
    );
    assert_eq!(f.resail.busy_boats(), vec![2]);
    // Without a fence there is nothing to re-sail: AUTO needs a plan.
    let mut bare = Fleet::new(250);
    hear(&mut bare, 1, 10.0, boats[0], true, modes::HOLD);
    bare.arm(0.0, false).unwrap();
    assert!(VehicleBackend::set_mode(&mut bare, 0.0, modes::AUTO).is_err());
}

#[test]
fn the_way_to_a_gap_bends_round_a_hole_instead_of_crossing_it() {
    // 100 x 100 m with a 40 m hole in the middle; the boat west of it, the
    // gap east of it.
    let fence = super::coverage::tests::fence(100.0, 100.0, Some(40.0));
    let area = super::coverage::FenceArea::from_fence(&fence).unwrap();
    let water = area
        .water()
        .expect("polygons make a planner's area")
        .clone();
    let grid = super::coverage::CoverageGrid::new(area, 8.0).unwrap();
    let a = grid.area();
    let local = |g: Geo| a.to_local(g);
    let boat = at(50.0, 10.0);
    let line = [local(at(40.0, 88.0)), local(at(60.0, 88.0))];
    let transits = mission::survey::transit::Transits::new(water, 2.0, 5.5);
    let crosses = |plan: &MissionPlan| {
        let mut pts = vec![local(boat)];
        pts.extend(
            plan.items
                .iter()
                .skip(1)
                .filter_map(|i| i.global_position())
                .map(local),
        );
        pts.windows(2).any(|w| {
            (0..=100).any(|k| a.clearance(w[0] + (w[1] - w[0]) * (f64::from(k) / 100.0)) < 0.0)
        })
    };
    let straight = resail::boat_plan(&grid, boat, boat, &[line], None, 2.0).unwrap();
    assert!(crosses(&straight), "the straight way crosses the hole");
    let routed = resail::boat_plan(&grid, boat, boat, &[line], Some(&transits), 2.0).unwrap();
    assert!(routed.items.len() > straight.items.len(), "{routed:?}");
    assert!(!crosses(&routed), "{routed:?}");
}
