//! The failsafes on injected time.

use super::*;

fn settings(enable: f32, action: f32) -> FailsafeSettings {
    let mut p = ParamStore::new([PARAMS]);
    p.set("FS_GCS_ENABLE", enable).unwrap();
    p.set("FS_ACTION", action).unwrap();
    FailsafeSettings::from_params(&p)
}

const AUTO_ARMED: BoatState = BoatState {
    armed: true,
    mode: Mode::Auto,
};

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
    let p = ParamStore::new([PARAMS]);
    let s = FailsafeSettings::from_params(&p);
    assert_eq!(s.action, FsAction::Hold);
    assert_eq!(s.timeout_s, 1.5);
    assert_eq!(s.gcs_enable, GcsEnable::Disabled);
    assert_eq!(s.gcs_timeout_s, 5.0);
    assert_eq!(s.my_gcs, 255);
}

#[test]
fn bad_values_are_refused_with_a_reason() {
    let mut p = ParamStore::new([PARAMS]);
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
    let steps = run(&mut fs, 10.0, 30.0, AUTO_ARMED);
    let (t, o) = &steps[0];
    // Condition at 15.0 s (FS_GCS_TIMEOUT 5), action after FS_TIMEOUT 1.5.
    assert!((*t - 16.55).abs() < 1e-6, "{t}");
    assert_eq!(o.action, Some(FsAction::Hold));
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
    assert!(run(&mut fs, 0.0, 30.0, AUTO_ARMED).is_empty());
    // No heartbeat from SYSID_MYGCS ever: only another system's.
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 7);
    assert!(run(&mut fs, 0.0, 30.0, AUTO_ARMED).is_empty());
    assert!(!fs.active());
    // Disarmed.
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 255);
    let disarmed = BoatState {
        armed: false,
        mode: Mode::Auto,
    };
    assert!(run(&mut fs, 0.0, 30.0, disarmed).is_empty());
}

#[test]
fn a_coordinator_counts_as_the_gcs_when_sysid_mygcs_names_it() {
    let mut p = ParamStore::new([PARAMS]);
    p.set("FS_GCS_ENABLE", 1.0).unwrap();
    p.set("SYSID_MYGCS", 200.0).unwrap();
    let mut fs = Failsafes::new(FailsafeSettings::from_params(&p));
    fs.heard_heartbeat(0.0, 255); // a GCS that is not "my" GCS
    for k in 0..40 {
        fs.heard_heartbeat(f64::from(k), 200);
        assert_eq!(fs.update(f64::from(k) + 0.5, AUTO_ARMED).action, None);
    }
    let steps = run(&mut fs, 39.5, 60.0, AUTO_ARMED);
    assert!((steps[0].0 - (39.0 + 5.0 + 1.5 + 0.05)).abs() < 0.051);
}

#[test]
fn continue_in_auto_keeps_the_mission_and_says_so_but_acts_in_other_modes() {
    let mut fs = Failsafes::new(settings(2.0, 1.0));
    fs.heard_heartbeat(0.0, 255);
    let steps = run(&mut fs, 0.0, 20.0, AUTO_ARMED);
    assert_eq!(steps.len(), 1);
    assert_eq!(steps[0].1.action, None);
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
    };
    let steps = run(&mut fs, 0.0, 20.0, guided);
    assert_eq!(steps[0].1.action, Some(FsAction::Rtl));
}

#[test]
fn no_action_in_rtl_or_hold_and_recovery_is_told_without_giving_the_mode_back() {
    for mode in [Mode::Rtl, Mode::Hold] {
        let mut fs = Failsafes::new(settings(1.0, 2.0));
        fs.heard_heartbeat(0.0, 255);
        let boat = BoatState { armed: true, mode };
        assert!(run(&mut fs, 0.0, 30.0, boat).is_empty(), "{mode}");
        assert!(fs.active(), "the condition is there, the action is not");
    }
    let mut fs = Failsafes::new(settings(1.0, 1.0));
    fs.heard_heartbeat(0.0, 255);
    let steps = run(&mut fs, 0.0, 10.0, AUTO_ARMED);
    assert_eq!(steps[0].1.action, Some(FsAction::Rtl));
    // The GCS comes back: cleared, told at INFO, no action.
    fs.heard_heartbeat(10.0, 255);
    let rtl = BoatState {
        armed: true,
        mode: Mode::Rtl,
    };
    let o = fs.update(10.05, rtl);
    assert_eq!(o.action, None);
    assert_eq!(
        o.texts,
        vec![(Severity::Info, "GCS Failsafe Cleared".to_string())]
    );
    assert!(!fs.active());
    // Lost again later: a new event, a new action.
    let steps = run(&mut fs, 10.1, 30.0, AUTO_ARMED);
    assert!((steps[0].0 - 16.55).abs() < 0.051, "{steps:?}");
}

#[test]
fn a_short_gap_shorter_than_fs_timeout_takes_no_action() {
    let mut fs = Failsafes::new(settings(1.0, 2.0));
    fs.heard_heartbeat(0.0, 255);
    // Silent for 6 s (condition from 5 s, one second short of FS_TIMEOUT).
    assert!(run(&mut fs, 0.0, 6.0, AUTO_ARMED).is_empty());
    fs.heard_heartbeat(6.0, 255);
    assert!(run(&mut fs, 6.05, 10.0, AUTO_ARMED).is_empty());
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
