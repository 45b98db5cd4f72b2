//! The formation figures of `sitl formation-report`, as tests: every boat
//! in closed loop with its MAVLink vehicle, the seed's GPS noise, errors
//! on the TRUE positions.

use sitl::flotilla::NetConfig;
use sitl::formation_report::*;

#[test]
fn probe_follow() {
    let r = plain_follow(1, NetConfig::default()).unwrap();
    eprintln!("{r:?}");
}

#[test]
fn probe_minimum() {
    for c in [false, true] {
        let r = local_minimum(1, c).unwrap();
        eprintln!("{r:?}");
    }
}

#[test]
fn probe_lawn() {
    let lm = harbour_lawnmower().unwrap();
    eprintln!(
        "{} wps {:.0} m R {:.1} v {:.2} lateral {:?}",
        lm.waypoints.len(),
        lm.length_m,
        lm.leader_radius_m,
        lm.turn_speed_m_s,
        lm.lateral_m
    );
    let mut spec = LawnmowerSpec::new(Layout::PotentialField, 1);
    spec.length_m = Some(900.0);
    let r = lawnmower(&spec, &lm).unwrap();
    eprintln!("straight {:.3} ({}) turn p95 {:.3} ({}) max {:.2} minsep {:.2} at {:.0} fin {} dur {:.0} {:?}", r.all.straight_rms(), r.all.straight.len(), r.all.turn_p95(), r.all.turn.len(), r.all.max(), r.min_separation_m, r.min_separation_t, r.finished, r.duration_s, r.net);
    for b in &r.per_boat {
        eprintln!(
            "  {:.3} {:.3} {:.2}",
            b.straight_rms(),
            b.turn_p95(),
            b.max()
        );
    }
}

#[test]
fn probe_debug_min() {
    use autopilot::formation::*;
    use mission::geo::LocalFrame;
    use nalgebra::Vector2;
    use sitl::flotilla::*;
    let home = sitl::track_report::HOME;
    let frame = LocalFrame::new(home);
    let mut boats = vec![BoatSpec::at(0.0, 0.0, 0.0)];
    boats[0].params = formation_params();
    boats[0].params.push(("FORM_CLUSTER", 0.0));
    for (n, e) in MOORED {
        boats.push(BoatSpec::at(n, e, 0.0));
    }
    let mut f = Flotilla::new(&FlotillaConfig {
        home,
        seed: 1,
        net: NetConfig::default(),
        boats,
    })
    .unwrap();
    let slot = Vector2::new(SLOT.0, SLOT.1);
    let vl = VirtualLeader::new(
        VlConfig::new(1, 0.5, vec![Offset::ZERO]),
        frame,
        vec![slot, slot + Vector2::new(1.0, 0.0)],
        0.0,
    )
    .unwrap();
    let a = SlotAssignment {
        target_system: 1,
        formation_id: 1,
        strategy: Strategy::PotentialField,
        slot: 0,
        offset_x: 0.0,
        offset_y: 0.0,
        offset_frame: OffsetFrame::Ned,
        leader_system: 250,
    };
    f.set_coordinator(vl, vec![a]);
    f.run_for(15.0, |_| {});
    arm_and_follow(&mut f, 0).unwrap();
    for _ in 0..160 {
        f.run_for(0.5, |_| {});
        if f.boats[0].true_pos().x < 28.0 {
            continue;
        }
        let b = &f.boats[0];
        let ap = b.autopilot();
        let s = ap.formation().last_step();
        let d: Vec<f64> = f.boats[1..]
            .iter()
            .map(|m| (m.true_pos() - b.true_pos()).norm())
            .collect();
        let n = ap.nav_state().unwrap();
        eprintln!("t {:.1} true ({:.2},{:.2}) d {:.2} {:.2} est ({:.2},{:.2}) u {:.2} psi {:.0} vdem {:?}", f.t(), b.true_pos().x, b.true_pos().y, d[0], d[1], n.pos.x, n.pos.y, n.u, n.psi.to_degrees(), s.map(|s| (s.output.velocity.x * 100.0).round() / 100.0));
    }
}
