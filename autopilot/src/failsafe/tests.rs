//! The failsafes on injected time.

use super::*;
use crate::nav::NavHealth;

fn settings(enable: f32, action: f32) -> FailsafeSettings {
    let mut p = ParamStore::new([PARAMS, battery::PARAMS, ekf::PARAMS, fence::PARAMS]);
    p.set("FS_GCS_ENABLE", enable).unwrap();
    p.set("FS_ACTION", action).unwrap();
    FailsafeSettings::from_params(&p)
}

fn auto_armed() -> BoatState {
    BoatState {
        armed: true,
        mode: Mode::Auto,
        battery: None,
        nav: NavHealth::default(),
    }
}

/// Steps `fs` at 20 Hz from `t0` to `t1` in `boat`; returns the first
/// step with an action and its time.
fn run(fs: &mut Failsafes, t0: f64, t1: f64, boat: BoatState) -> Vec<(f64, FailsafeOutput)> {
    let mut out = Vec::new();
    let mut k = 0;
    loop {
        let t = t0 + 0.05 * f64::from(k);
        if t > t1 + 1e-9 {
            return out;
        }
        let o = fs.update(t, boat);
        if o != FailsafeOutput::default() {
            out.push((t, o));
        }
        k += 1;
    }
}

#[test]
fn defaults_are_rovers() {
    let p = ParamStore::new([PARAMS, battery::PARAMS, ekf::PARAMS, fence::PARAMS]);
    let s = FailsafeSettings::from_params(&p);
    assert_eq!(s.action, FsAction::Hold);
    assert_eq!(s.timeout_s, 1.5);
    assert_eq!(s.gcs_enable, GcsEnable::Disabled);
    assert_eq!(s.gcs_timeout_s, 5.0);
    assert_eq!(s.my_gcs, 255);
}

#[test]
fn bad_values_are_refused_with_a_reason() {
    let mut p = ParamStore::new([PARAMS, battery::PARAMS, ekf::PARAMS, fence::PARAMS]);
    for (name, v) in [
        ("FS_ACTION", 6.0),
        ("FS_ACTION", 1.5),
        ("FS_GCS_ENABLE", 3.0),
        ("FS_TIMEOUT", 0.5),
        ("FS_GCS_TIMEOUT", 1.0),
        ("SYSID_MYGCS", 0.0),
    ] {
        let e = p.set(name, v).unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
}

#[test]
fn gcs_loss_in_auto_holds_after_the_gcs_timeout_and_fs_timeout() {
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(10.0, 255);
    let steps = run(&mut fs, 10.0, 30.0, auto_armed());
    let (t, o) = &steps[0];
    // Condition at 15.0 s (FS_GCS_TIMEOUT 5), action after FS_TIMEOUT 1.5.
    assert!((*t - 16.55).abs() < 1e-6, "{t}");
    assert_eq!(o.actions.first().copied(), Some(FsAction::Hold));
    assert_eq!(
        o.texts,
        vec![(Severity::Warning, "GCS Failsafe".to_string())]
    );
    assert_eq!(steps.len(), 1, "triggered once: {steps:?}");
    assert!(fs.active() && fs.gcs_triggered());
}

#[test]
fn disabled_never_heard_disarmed_or_another_system_does_nothing() {
    // FS_GCS_ENABLE 0.
    let mut fs = Failsafes::new(settings(0.0, 2.0));
    fs.heard_heartbeat(0.0, 255);
    assert!(run(&mut fs, 0.0, 30.0, auto_armed()).is_empty());
    // No heartbeat from SYSID_MYGCS ever: only another system's.
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 7);
    assert!(run(&mut fs, 0.0, 30.0, auto_armed()).is_empty());
    assert!(!fs.active());
    // Disarmed.
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 255);
    let disarmed = BoatState {
        armed: false,
        mode: Mode::Auto,
        battery: None,
        nav: NavHealth::default(),
    };
    assert!(run(&mut fs, 0.0, 30.0, disarmed).is_empty());
}

#[test]
fn a_coordinator_counts_as_the_gcs_when_sysid_mygcs_names_it() {
    let mut p = ParamStore::new([PARAMS, battery::PARAMS, ekf::PARAMS, fence::PARAMS]);
    p.set("FS_GCS_ENABLE", 1.0).unwrap();
    p.set("SYSID_MYGCS", 200.0).unwrap();
    let mut fs = Failsafes::new(FailsafeSettings::from_params(&p));
    fs.heard_heartbeat(0.0, 255); // a GCS that is not "my" GCS
    for k in 0..40 {
        fs.heard_heartbeat(f64::from(k), 200);
        assert_eq!(
            fs.update(f64::from(k) + 0.5, auto_armed())
                .actions
                .first()
                .copied(),
            None
        );
    }
    let steps = run(&mut fs, 39.5, 60.0, auto_armed());
    assert!((steps[0].0 - (39.0 + 5.0 + 1.5 + 0.05)).abs() < 0.051);
}

#[test]
fn continue_in_auto_keeps_the_mission_and_says_so_but_acts_in_other_modes() {
    let mut fs = Failsafes::new(settings(2.0, 1.0));
    fs.heard_heartbeat(0.0, 255);
    let steps = run(&mut fs, 0.0, 20.0, auto_armed());
    assert_eq!(steps.len(), 1);
    assert_eq!(steps[0].1.actions.first().copied(), None);
    assert!(steps[0]
        .1
        .texts
        .iter()
        .any(|(_, t)| t == "Failsafe - Continuing Auto Mode"));
    let mut fs = Failsafes::new(settings(2.0, 1.0));
    fs.heard_heartbeat(0.0, 255);
    let guided = BoatState {
        armed: true,
        mode: Mode::Guided,
        battery: None,
        nav: NavHealth::default(),
    };
    let steps = run(&mut fs, 0.0, 20.0, guided);
    assert_eq!(steps[0].1.actions.first().copied(), Some(FsAction::Rtl));
}

#[test]
fn no_action_in_rtl_or_hold_and_recovery_is_told_without_giving_the_mode_back() {
    for mode in [Mode::Rtl, Mode::Hold] {
        let mut fs = Failsafes::new(settings(1.0, 2.0));
        fs.heard_heartbeat(0.0, 255);
        let boat = BoatState {
            armed: true,
            mode,
            battery: None,
            nav: NavHealth::default(),
        };
        assert!(run(&mut fs, 0.0, 30.0, boat).is_empty(), "{mode}");
        assert!(fs.active(), "the condition is there, the action is not");
    }
    let mut fs = Failsafes::new(settings(1.0, 1.0));
    fs.heard_heartbeat(0.0, 255);
    let steps = run(&mut fs, 0.0, 10.0, auto_armed());
    assert_eq!(steps[0].1.actions.first().copied(), Some(FsAction::Rtl));
    // The GCS comes back: cleared, told at INFO, no action.
    fs.heard_heartbeat(10.0, 255);
    let rtl = BoatState {
        armed: true,
        mode: Mode::Rtl,
        battery: None,
        nav: NavHealth::default(),
    };
    let o = fs.update(10.05, rtl);
    assert_eq!(o.actions.first().copied(), None);
    assert_eq!(
        o.texts,
        vec![(Severity::Info, "GCS Failsafe Cleared".to_string())]
    );
    assert!(!fs.active());
    // Lost again later: a new event, a new action.
    let steps = run(&mut fs, 10.1, 30.0, auto_armed());
    assert!((steps[0].0 - 16.55).abs() < 0.051, "{steps:?}");
}

#[test]
fn a_short_gap_shorter_than_fs_timeout_takes_no_action() {
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 255);
    // Silent for 6 s (condition from 5 s, one second short of FS_TIMEOUT).
    assert!(run(&mut fs, 0.0, 6.0, auto_armed()).is_empty());
    fs.heard_heartbeat(6.0, 255);
    assert!(run(&mut fs, 6.05, 10.0, auto_armed()).is_empty());
    assert!(!fs.active());
}

#[test]
fn every_action_number_is_rovers() {
    let expect = [
        (0.0, FsAction::Nothing, &[][..]),
        (1.0, FsAction::Rtl, &[Mode::Rtl, Mode::Hold][..]),
        (2.0, FsAction::Hold, &[Mode::Hold][..]),
        (3.0, FsAction::SmartRtlOrRtl, &[Mode::Rtl, Mode::Hold][..]),
        (4.0, FsAction::SmartRtlOrHold, &[Mode::Hold][..]),
        (5.0, FsAction::Terminate, &[][..]),
    ];
    for (n, a, modes) in expect {
        assert_eq!(FsAction::from_number(n), Some(a));
        assert_eq!(a.modes(), modes);
    }
    assert_eq!(FsAction::from_number(6.0), None);
}

fn bank(cells: [f64; 4], mah: f64) -> crate::sensors::BatteryBank {
    crate::sensors::BatteryBank {
        cells_v: cells,
        current_a: 2.0,
        consumed_mah: mah,
        capacity_mah: 10_800.0,
    }
}

fn sample(t: f64, a: [f64; 4], b: [f64; 4]) -> BatterySample {
    BatterySample {
        t,
        banks: [bank(a, 1200.0), bank(b, 1100.0)],
    }
}

fn battery_fs(params: &[(&str, f32)]) -> Failsafes {
    let mut p = ParamStore::new([PARAMS, battery::PARAMS, ekf::PARAMS, fence::PARAMS]);
    for (name, v) in params {
        p.set(name, *v).unwrap();
    }
    Failsafes::new(FailsafeSettings::from_params(&p))
}

fn auto_with(battery: BatterySample) -> BoatState {
    BoatState {
        armed: true,
        mode: Mode::Auto,
        battery: Some(battery),
        nav: NavHealth::default(),
    }
}

#[test]
fn battery_defaults_are_ardupilots_with_this_boats_low_voltage() {
    let p = ParamStore::new([battery::PARAMS]);
    let s = BatterySettings::from_params(&p);
    assert_eq!(s.low_v, 14.0);
    assert_eq!(s.critical_v, 0.0);
    assert_eq!(s.timer_s, 10.0);
    assert_eq!(s.low_action, FsAction::Nothing);
    assert_eq!(s.critical_action, FsAction::Nothing);
    let mut p = p;
    assert!(p.set("BATT_FS_LOW_ACT", 6.0).is_err());
    assert!(p.set("BATT_LOW_TIMER", -1.0).is_err());
    assert!(p.set("BATT_CRT_VOLT", f32::NAN).is_err());
}

#[test]
fn a_weak_cell_in_a_sound_pack_makes_its_bank_low_after_batt_low_timer() {
    let mut fs = battery_fs(&[("BATT_FS_LOW_ACT", 2.0)]);
    // Bank 2's cell 3 reads 3.30 V: the pack (15.90 V) is above 14 V, the
    // cell below 14 / 4 = 3.5 V.
    let weak = sample(0.0, [4.0; 4], [4.2, 4.2, 3.3, 4.2]);
    let mut fired = None;
    for k in 0..400 {
        let t = 0.05 * f64::from(k);
        let o = fs.update(t, auto_with(weak));
        if !o.texts.is_empty() {
            fired = Some((t, o));
            break;
        }
    }
    let (t, o) = fired.expect("no battery failsafe");
    assert!(t > 10.0 && t <= 10.051, "{t}");
    assert_eq!(
        o.texts,
        vec![(
            Severity::Warning,
            "Battery 2 is low 15.90V used 1100 mAh".to_string()
        )]
    );
    assert_eq!(o.actions, vec![FsAction::Hold]);
    assert_eq!(fs.battery_levels(), [BatteryLevel::Ok, BatteryLevel::Low]);
    assert!(fs.active());
    // Told once; the level stays when the cell recovers (as ArduPilot:
    // until restart).
    let good = sample(20.0, [4.0; 4], [4.0; 4]);
    for k in 0..100 {
        let o = fs.update(11.0 + 0.05 * f64::from(k), auto_with(good));
        assert!(o.texts.is_empty() && o.actions.is_empty());
    }
    assert_eq!(fs.battery_levels()[1], BatteryLevel::Low);
}

#[test]
fn critical_follows_low_per_bank_with_its_own_action() {
    let mut fs = battery_fs(&[
        ("BATT_CRT_VOLT", 13.2),
        ("BATT_FS_LOW_ACT", 2.0),
        ("BATT_FS_CRT_ACT", 1.0),
        ("BATT_LOW_TIMER", 2.0),
    ]);
    let low = sample(0.0, [3.45; 4], [4.0; 4]); // 13.8 V: low
    let mut texts = Vec::new();
    let mut actions = Vec::new();
    for k in 0..100 {
        let o = fs.update(0.05 * f64::from(k), auto_with(low));
        texts.extend(o.texts);
        actions.extend(o.actions);
    }
    let crit = sample(5.0, [3.2; 4], [4.0; 4]); // 12.8 V: critical
    for k in 100..200 {
        let o = fs.update(0.05 * f64::from(k), auto_with(crit));
        texts.extend(o.texts);
        actions.extend(o.actions);
    }
    assert_eq!(
        texts,
        vec![
            (
                Severity::Warning,
                "Battery 1 is low 13.80V used 1200 mAh".to_string()
            ),
            (
                Severity::Critical,
                "Battery 1 is critical 12.80V used 1200 mAh".to_string()
            ),
        ]
    );
    assert_eq!(actions, vec![FsAction::Hold, FsAction::Rtl]);
    assert_eq!(
        fs.battery_levels(),
        [BatteryLevel::Critical, BatteryLevel::Ok]
    );
}

#[test]
fn the_battery_is_checked_only_while_armed_and_a_short_dip_is_forgiven() {
    let mut fs = battery_fs(&[]);
    let weak = sample(0.0, [3.3; 4], [3.3; 4]);
    let disarmed = BoatState {
        armed: false,
        mode: Mode::Hold,
        battery: Some(weak),
        nav: NavHealth::default(),
    };
    for k in 0..400 {
        assert!(fs.update(0.05 * f64::from(k), disarmed).texts.is_empty());
    }
    // Armed: 9 s low, 1 s good, 9 s low: never 10 s in a row.
    let good = sample(0.0, [4.0; 4], [4.0; 4]);
    for k in 0..380 {
        let t = 20.0 + 0.05 * f64::from(k);
        let b = if (29.0..30.0).contains(&t) {
            good
        } else {
            weak
        };
        assert!(fs.update(t, auto_with(b)).texts.is_empty(), "{t}");
    }
    assert_eq!(fs.battery_levels(), [BatteryLevel::Ok; 2]);
}

fn nav(position_usable: bool, ratios: [f64; 3]) -> NavHealth {
    NavHealth {
        initialised: true,
        attitude_ok: true,
        position_usable,
        hdg_test_ratio: ratios[0],
        vel_test_ratio: ratios[1],
        pos_test_ratio: ratios[2],
        ..NavHealth::default()
    }
}

fn ekf_run(fs: &mut Failsafes, t0: f64, t1: f64, boat: BoatState) -> Vec<(f64, FailsafeOutput)> {
    let mut out = Vec::new();
    let mut t = t0;
    while t < t1 - 1e-9 {
        let o = fs.update(t, boat);
        if o != FailsafeOutput::default() {
            out.push((t, o));
        }
        t += 0.05;
    }
    out
}

#[test]
fn a_lost_position_is_an_ekf_failsafe_after_one_second_and_holds() {
    let mut fs = battery_fs(&[]);
    let mut boat = BoatState {
        armed: true,
        mode: Mode::Auto,
        battery: None,
        nav: nav(true, [0.3, 0.2, 0.4]),
    };
    assert!(ekf_run(&mut fs, 0.0, 5.0, boat).is_empty());
    boat.nav = nav(false, [0.3, 0.2, 0.4]);
    let steps = ekf_run(&mut fs, 5.0, 10.0, boat);
    let (t, o) = &steps[0];
    assert!((t - 6.0).abs() < 0.051, "{t}");
    assert_eq!(
        o.texts,
        vec![
            (Severity::Critical, "EKF variance".to_string()),
            (Severity::Critical, "EKF failsafe!".to_string())
        ]
    );
    assert_eq!(o.actions, vec![FsAction::Hold]);
    assert_eq!(steps.len(), 1);
    assert!(fs.ekf_failsafe() && fs.active());
    // Back: cleared after as long under the threshold.
    boat.nav = nav(true, [0.3, 0.2, 0.4]);
    boat.mode = Mode::Hold;
    let steps = ekf_run(&mut fs, 10.0, 15.0, boat);
    assert_eq!(steps.len(), 1);
    assert!((steps[0].0 - 11.0).abs() < 0.051, "{steps:?}");
    assert_eq!(
        steps[0].1.texts,
        vec![(Severity::Critical, "EKF failsafe cleared".to_string())]
    );
    assert!(!fs.ekf_failsafe());
}

#[test]
fn two_ratios_over_fs_ekf_thresh_fail_one_does_not() {
    let boat = |ratios| BoatState {
        armed: true,
        mode: Mode::Guided,
        battery: None,
        nav: nav(true, ratios),
    };
    let mut fs = battery_fs(&[]);
    assert!(ekf_run(&mut fs, 0.0, 5.0, boat([0.9, 0.1, 0.1])).is_empty());
    let steps = ekf_run(&mut fs, 5.0, 10.0, boat([0.9, 0.85, 0.1]));
    assert_eq!(steps[0].1.actions, vec![FsAction::Hold]);
    // Relaxed: 1.0 lets the same figures pass; report only takes no action.
    let mut fs = battery_fs(&[("FS_EKF_THRESH", 1.0)]);
    assert!(ekf_run(&mut fs, 0.0, 5.0, boat([0.9, 0.85, 0.1])).is_empty());
    let mut fs = battery_fs(&[("FS_EKF_ACTION", 2.0)]);
    let steps = ekf_run(&mut fs, 0.0, 5.0, boat([0.9, 0.85, 0.1]));
    assert!(steps[0].1.actions.is_empty());
    assert!(steps[0].1.texts.iter().any(|(_, t)| t == "EKF failsafe!"));
    // Disabled, or disarmed: nothing.
    let mut fs = battery_fs(&[("FS_EKF_ACTION", 0.0)]);
    assert!(ekf_run(&mut fs, 0.0, 5.0, boat([0.9, 0.85, 0.1])).is_empty());
    let mut fs = battery_fs(&[]);
    let mut b = boat([0.9, 0.85, 0.1]);
    b.armed = false;
    assert!(ekf_run(&mut fs, 0.0, 5.0, b).is_empty());
    // In a mode that needs no position: told, no action (as Rover).
    let mut fs = battery_fs(&[]);
    let mut b = boat([0.9, 0.85, 0.1]);
    b.mode = Mode::Manual;
    let steps = ekf_run(&mut fs, 0.0, 5.0, b);
    assert!(steps[0].1.actions.is_empty());
}
