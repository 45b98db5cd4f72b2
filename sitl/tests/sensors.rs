//! Each sensor against its configuration: noise variance (statistical bounds,
//! seeded), the magnetic field, GPS outages, offsets and latency, battery
//! discharge and recovery, echosounder depth.

use autopilot::sensors::{ActuatorCommand, GpsFix, ImuSample, Measurement};
use mission::geo::{Geo, LocalFrame};
use sitl::boat::{SimBoat, SimConfig};
use sitl::sensors::ImuConfig;

const HOME: Geo = Geo::new(57.0488, 9.9217, 0.0);

fn run(cfg: SimConfig, seconds: f64, cmd: ActuatorCommand) -> (SimBoat, Vec<(f64, Measurement)>) {
    let mut boat = SimBoat::new(cfg).unwrap();
    let mut all = Vec::new();
    let mut out = Vec::new();
    let steps = (seconds / boat.config().dt).round() as usize;
    for _ in 0..steps {
        out.clear();
        boat.step(&cmd, &mut out);
        all.extend(out.iter().map(|m| (boat.time(), *m)));
    }
    (boat, all)
}

fn gps(all: &[(f64, Measurement)]) -> Vec<(f64, GpsFix)> {
    all.iter()
        .filter_map(|(t, m)| match m {
            Measurement::Gps(f) => Some((*t, *f)),
            _ => None,
        })
        .collect()
}

fn imu(all: &[(f64, Measurement)]) -> Vec<ImuSample> {
    all.iter()
        .filter_map(|(_, m)| match m {
            Measurement::Imu(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn mean_var(x: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = x.clone().count() as f64;
    let mean = x.clone().sum::<f64>() / n;
    let var = x.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var)
}

/// Sample variance of `n` normal draws is within `k` standard errors.
fn var_ok(var: f64, want: f64, n: usize) -> bool {
    let se = want * (2.0 / n as f64).sqrt();
    (var - want).abs() < 5.0 * se
}

#[test]
fn gps_noise_matches_the_configured_variances() {
    let mut cfg = SimConfig::aauship(HOME, 11);
    cfg.sensors.gps = sitl::sensors::GpsConfig::seed_measured();
    let (_, all) = run(cfg, 2000.0, ActuatorCommand::default());
    let fixes = gps(&all);
    assert_eq!(
        fixes.len(),
        10_000 - 1,
        "5 Hz for 2000 s, the last still in flight"
    );
    let frame = LocalFrame::new(HOME);
    let ned: Vec<_> = fixes
        .iter()
        .map(|(_, f)| frame.to_ned(Geo::new(f.lat_deg, f.lon_deg, f.alt_m)))
        .collect();
    let (mn, vn) = mean_var(ned.iter().map(|p| p.north));
    let (me, ve) = mean_var(ned.iter().map(|p| p.east));
    assert!(mn.abs() < 0.1 && me.abs() < 0.05, "{mn} {me}");
    assert!(var_ok(vn, 5.3135, ned.len()), "north var {vn}");
    assert!(var_ok(ve, 0.5938, ned.len()), "east var {ve}");
    // At rest the velocity noise is all there is: E[sog^2] = 2 * 0.2.
    let s2 = fixes.iter().map(|(_, f)| f.sog * f.sog).sum::<f64>() / fixes.len() as f64;
    assert!(
        (s2 - 0.4).abs() < 0.4 * 5.0 * (1.0 / fixes.len() as f64).sqrt(),
        "sog^2 {s2}"
    );
    assert!(fixes
        .iter()
        .all(|(_, f)| (0.0..std::f64::consts::TAU).contains(&f.cog)));
}

#[test]
fn gps_fixes_arrive_after_their_latency() {
    let mut boat = SimBoat::new(SimConfig::aauship(HOME, 3)).unwrap();
    let mut out = Vec::new();
    let mut fixes = 0;
    for _ in 0..1000 {
        out.clear();
        boat.step(&ActuatorCommand::mains(110.0, 110.0), &mut out);
        // Each step's batch is in time order of validity.
        assert!(out.windows(2).all(|w| w[0].t() <= w[1].t()), "{out:?}");
        for m in &out {
            match m {
                Measurement::Gps(f) => {
                    fixes += 1;
                    assert!(
                        (boat.time() - f.t - 0.1).abs() < 1e-6,
                        "{} {}",
                        boat.time(),
                        f.t
                    );
                }
                other => assert!((other.t() - boat.time()).abs() < 1e-12),
            }
        }
    }
    assert_eq!(fixes, 49);
}

#[test]
fn a_gps_outage_produces_no_fixes() {
    let mut cfg = SimConfig::aauship(HOME, 5);
    cfg.sensors.gps.outages.push((10.0, 20.0));
    let (mut boat, all) = run(cfg, 30.0, ActuatorCommand::default());
    let fixes = gps(&all);
    assert!(fixes
        .iter()
        .all(|(_, f)| f.t < 10.0 - 1e-9 || f.t >= 20.0 - 1e-9));
    assert!(fixes.iter().any(|(_, f)| f.t < 10.0));
    assert!(fixes.iter().any(|(_, f)| f.t > 20.0));
    // Other sensors carry on through it.
    assert!(imu(&all).iter().any(|s| s.t > 12.0 && s.t < 18.0));
    // Scheduled mid-run, too.
    boat.sensors_mut().add_gps_outage(30.0, f64::INFINITY);
    let mut out = Vec::new();
    for _ in 0..500 {
        boat.step(&ActuatorCommand::default(), &mut out);
    }
    assert!(gps(&out.iter().map(|m| (0.0, *m)).collect::<Vec<_>>())
        .iter()
        .all(|(_, f)| f.t <= 30.0 + 1e-9));
}

#[test]
fn gps_offsets_shift_the_position() {
    let mut cfg = SimConfig::aauship(HOME, 9);
    cfg.sensors.gps.position_var_m2 = [0.0, 0.0];
    cfg.sensors.gps.offsets.push((5.0, 8.0, 40.0, -10.0));
    let (_, all) = run(cfg, 10.0, ActuatorCommand::default());
    let frame = LocalFrame::new(HOME);
    for (_, f) in gps(&all) {
        let p = frame.to_ned(Geo::new(f.lat_deg, f.lon_deg, f.alt_m));
        let glitch = f.t >= 5.0 - 1e-9 && f.t < 8.0 - 1e-9;
        let want = if glitch { (40.0, -10.0) } else { (0.0, 0.0) };
        assert!(
            (p.north - want.0).abs() < 1e-3 && (p.east - want.1).abs() < 1e-3,
            "{f:?}"
        );
    }
}

#[test]
fn imu_noise_matches_the_seeds_variances() {
    let cfg = SimConfig::aauship(HOME, 21);
    let want = ImuConfig::default();
    let (_, all) = run(cfg, 1000.0, ActuatorCommand::default());
    let s = imu(&all);
    assert_eq!(s.len(), 20_000);
    for axis in 0..3 {
        let (_, va) = mean_var(s.iter().map(|x| x.accel[axis]));
        assert!(
            var_ok(va, want.accel_var[axis], s.len()),
            "accel {axis}: {va}"
        );
        let (_, vg) = mean_var(s.iter().map(|x| x.gyro[axis].to_degrees()));
        assert!(
            var_ok(vg, want.gyro_var_dps2[axis], s.len()),
            "gyro {axis}: {vg}"
        );
        let (_, vm) = mean_var(s.iter().map(|x| x.mag[axis]));
        assert!(
            var_ok(vm, want.mag_var_g2[axis], s.len()),
            "mag {axis}: {vm}"
        );
    }
    // A level boat at rest reads [0, 0, -g] plus its small bias.
    let (az, _) = mean_var(s.iter().map(|x| x.accel.z));
    assert!((az + 9.82).abs() < 0.1, "{az}");
}

fn field_angles(s: &[ImuSample]) -> (f64, f64) {
    let n = s.len() as f64;
    let m = s.iter().fold([0.0; 3], |a, x| {
        [a[0] + x.mag.x / n, a[1] + x.mag.y / n, a[2] + x.mag.z / n]
    });
    let dec = m[1].atan2(m[0]).to_degrees();
    let inc = m[2].atan2(m[0].hypot(m[1])).to_degrees();
    (dec, inc)
}

#[test]
fn a_level_boat_heading_north_sees_the_configured_field() {
    let mut cfg = SimConfig::aauship(HOME, 2);
    cfg.sensors.imu = ImuConfig::default().without_bias();
    let (_, all) = run(cfg.clone(), 100.0, ActuatorCommand::default());
    let s = imu(&all);
    let (dec, inc) = field_angles(&s);
    assert!((dec - 2.167).abs() < 0.05, "declination {dec}");
    assert!((inc - 70.883).abs() < 0.05, "inclination {inc}");
    let total = s.iter().map(|x| x.mag.norm()).sum::<f64>() / s.len() as f64;
    assert!((total - 0.50432).abs() < 0.001, "{total}");
    let (ax, ay) = (
        s.iter().map(|x| x.accel.x).sum::<f64>() / s.len() as f64,
        s.iter().map(|x| x.accel.y).sum::<f64>() / s.len() as f64,
    );
    assert!(ax.abs() < 0.002 && ay.abs() < 0.002);

    // Heading east, the field turns by -90 deg in the body frame.
    cfg.initial.psi = 90f64.to_radians();
    let (_, all) = run(cfg.clone(), 50.0, ActuatorCommand::default());
    let (dec, inc) = field_angles(&imu(&all));
    assert!((dec - (2.167 - 90.0)).abs() < 0.1, "{dec}");
    assert!((inc - 70.883).abs() < 0.1, "{inc}");

    // A magnetic disturbance rotates the field about the vertical.
    cfg.initial.psi = 0.0;
    cfg.sensors
        .imu
        .mag_disturbances
        .push((0.0, f64::INFINITY, 30.0));
    let (_, all) = run(cfg, 50.0, ActuatorCommand::default());
    let (dec, _) = field_angles(&imu(&all));
    assert!((dec - 32.167).abs() < 0.1, "{dec}");
}

#[test]
fn accelerometer_sees_the_centripetal_acceleration_in_a_turn() {
    let mut cfg = SimConfig::aauship(HOME, 4);
    cfg.sensors.imu = ImuConfig::default().without_bias();
    cfg.sensors.imu.rate_hz = 100.0;
    let (boat, all) = run(cfg, 60.0, ActuatorCommand::mains(100.0, 115.0));
    let tr = boat.truth();
    let late: Vec<_> = imu(&all).into_iter().filter(|s| s.t > 50.0).collect();
    let ay = late.iter().map(|s| s.accel.y).sum::<f64>() / late.len() as f64;
    // Centripetal acceleration, plus the gravity component of the steady heel.
    let g_y = 9.82 * tr.eta[2].sin() * tr.eta[3].cos();
    let want = tr.nu[4] * tr.nu[0] + tr.nu_dot[1] - g_y;
    assert!(want.abs() > 0.01, "not turning: {want}");
    assert!(
        (ay - want).abs() < 0.05 * want.abs() + 0.002,
        "{ay} vs {want}"
    );
}

#[test]
fn echosounder_reads_the_seabed_with_its_noise() {
    let cfg = SimConfig::aauship(HOME, 8);
    let noise = cfg.sensors.echosounder.clone();
    let (boat, all) = run(cfg, 1000.0, ActuatorCommand::default());
    let d: Vec<f64> = all
        .iter()
        .filter_map(|(_, m)| match m {
            Measurement::Depth(s) => s.depth_m,
            _ => None,
        })
        .collect();
    assert_eq!(d.len(), 5000);
    let range = boat.truth().water_depth_m - noise.transducer_depth_m;
    let (mean, var) = mean_var(d.iter().copied());
    let want = noise.noise_std_m.powi(2) + (noise.noise_fraction * range).powi(2);
    assert!((mean - range).abs() < 0.005, "{mean} vs {range}");
    assert!(var_ok(var, want, d.len()), "{var} vs {want}");
}

fn cells(all: &[(f64, Measurement)], from: f64, to: f64) -> [[f64; 4]; 2] {
    let mut sum = [[0.0; 4]; 2];
    let mut n = 0.0;
    for (_, m) in all {
        if let Measurement::Battery(b) = m {
            if b.t >= from && b.t < to {
                n += 1.0;
                for (s, bank) in sum.iter_mut().zip(&b.banks) {
                    for (c, v) in s.iter_mut().zip(&bank.cells_v) {
                        *c += v;
                    }
                }
            }
        }
    }
    sum.map(|b| b.map(|c| c / n))
}

#[test]
fn cells_discharge_under_load_and_recover_a_little_at_rest() {
    let mut boat = SimBoat::new(SimConfig::aauship(HOME, 13)).unwrap();
    let mut all = Vec::new();
    let mut out = Vec::new();
    let mut go = |boat: &mut SimBoat, cmd: ActuatorCommand, seconds: f64, all: &mut Vec<_>| {
        for _ in 0..(seconds / 0.01).round() as usize {
            out.clear();
            boat.step(&cmd, &mut out);
            all.extend(out.iter().map(|m| (boat.time(), *m)));
        }
    };
    go(&mut boat, ActuatorCommand::default(), 10.0, &mut all);
    let start = cells(&all, 0.0, 10.0);
    let soc0 = boat.truth().battery.map(|b| b.soc());
    go(
        &mut boat,
        ActuatorCommand::mains(255.0, 255.0),
        600.0,
        &mut all,
    );
    let loaded = cells(&all, 600.0, 610.0);
    let soc1 = boat.truth().battery.map(|b| b.soc());
    go(&mut boat, ActuatorCommand::default(), 300.0, &mut all);
    let rested = cells(&all, 900.0, 910.0);
    for b in 0..2 {
        assert!(
            soc1[b] < soc0[b] - 0.01,
            "bank {b}: soc {} -> {}",
            soc0[b],
            soc1[b]
        );
        for c in 0..4 {
            let (s, l, r) = (start[b][c], loaded[b][c], rested[b][c]);
            assert!(l < s - 0.02, "bank {b} cell {c}: {s} -> {l} under load");
            assert!(
                r > l + 0.005 && r < s - 0.005,
                "bank {b} cell {c}: {l} -> {r} at rest"
            );
            assert!((3.6..=4.2).contains(&r));
        }
    }
    // Cells are not identical.
    assert!(rested[0].iter().any(|v| (v - rested[0][0]).abs() > 1e-3));
    let last = all.iter().rev().find_map(|(_, m)| match m {
        Measurement::Battery(b) => Some(*b),
        _ => None,
    });
    let last = last.unwrap();
    assert!(last.banks[0].consumed_mah > 100.0 && last.banks[0].capacity_mah == 10_800.0);
}

#[test]
fn battery_monitor_noise_matches_its_configuration() {
    let cfg = SimConfig::aauship(HOME, 17);
    let want = cfg.sensors.battery.clone();
    let mut boat = SimBoat::new(cfg).unwrap();
    let mut out = Vec::new();
    let (mut dv, mut di) = (Vec::new(), Vec::new());
    for _ in 0..200_000 {
        out.clear();
        boat.step(&ActuatorCommand::mains(110.0, 105.0), &mut out);
        let truth = boat.truth().battery;
        for m in &out {
            if let Measurement::Battery(b) = m {
                for (bank, tb) in b.banks.iter().zip(&truth) {
                    di.push(bank.current_a - tb.current_a);
                    dv.extend(bank.cells_v.iter().zip(&tb.cells_v).map(|(a, b)| a - b));
                }
            }
        }
    }
    let (mv, vv) = mean_var(dv.iter().copied());
    let (mi, vi) = mean_var(di.iter().copied());
    assert!(mv.abs() < 1e-4 && mi.abs() < 1e-3, "{mv} {mi}");
    assert!(var_ok(vv, want.cell_noise_v.powi(2), dv.len()), "{vv}");
    assert!(var_ok(vi, want.current_noise_a.powi(2), di.len()), "{vi}");
}

#[test]
fn echosounder_has_no_echo_when_too_shallow_or_in_a_dropout() {
    let mut cfg = SimConfig::aauship(HOME, 6);
    cfg.initial.x = -300.0; // on the harbour's beach line: 0.5 m of water
    cfg.sensors.echosounder.dropouts.push((0.0, f64::INFINITY));
    let (_, all) = run(cfg.clone(), 5.0, ActuatorCommand::default());
    let pings: Vec<_> = all
        .iter()
        .filter_map(|(_, m)| match m {
            Measurement::Depth(d) => Some(d.depth_m),
            _ => None,
        })
        .collect();
    assert_eq!(pings.len(), 25);
    assert!(pings.iter().all(Option::is_none));
    cfg.sensors.echosounder.dropouts.clear();
    cfg.sensors.echosounder.min_range_m = 0.5; // 0.4 m below the transducer
    let (_, all) = run(cfg, 5.0, ActuatorCommand::default());
    assert!(all
        .iter()
        .all(|(_, m)| !matches!(m, Measurement::Depth(d) if d.depth_m.is_some())));
}
