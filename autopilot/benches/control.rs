//! One full control step: guidance (ILOS on a line), heading and speed
//! control, allocation; and one `Autopilot::step` in AUTO with the navigator,
//! mode and mission executor around them.

use autopilot::autopilot::{Autopilot, Mode};
use autopilot::control::plant::Plant;
use autopilot::control::Controller;
use autopilot::guidance::{Guidance, GuidanceConfig, NavState, Target};
use autopilot::sensors::{FixType, GpsFix, ImuSample, Measurement};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mission::geo::{Geo, LocalFrame, Ned};
use mission::item::{MissionItem, MissionPlan};
use nalgebra::{Vector2, Vector3};

const HOME: Geo = Geo::new(57.0480, 9.9187, 0.0);

fn guidance_and_control(c: &mut Criterion) {
    let params = Autopilot::default_params();
    let mut g = Guidance::new(GuidanceConfig::from_params(&params));
    let mut ctl = Controller::new(Plant::aauship(), &params);
    let target = Target::Line {
        from: Vector2::new(0.0, 0.0),
        to: Vector2::new(200.0, 0.0),
        speed: 1.0,
    };
    let mut nav = NavState {
        pos: Vector2::new(30.0, 1.5),
        psi: 0.1,
        u: 0.9,
        v: 0.02,
        r: 0.01,
        ..Default::default()
    };
    ctl.reset(&nav);
    c.bench_function("guidance + control + allocation step", |b| {
        b.iter(|| {
            nav.pos.x += 0.05;
            let o = g.step(0.05, black_box(&nav), black_box(&target));
            black_box(ctl.step(0.05, &nav, o.heading, o.speed))
        })
    });
}

/// A level boat at rest facing north at Aalborg: IMU at 20 Hz, GPS at 5 Hz.
fn still_measurements(t: f64) -> Vec<Measurement> {
    let (inc, dec, b) = (70.883f64.to_radians(), 2.167f64.to_radians(), 0.50432);
    let mag = Vector3::new(
        b * inc.cos() * dec.cos(),
        b * inc.cos() * dec.sin(),
        b * inc.sin(),
    );
    let mut out = vec![Measurement::Imu(ImuSample {
        t,
        accel: Vector3::new(0.0, 0.0, -9.82),
        gyro: Vector3::zeros(),
        mag,
    })];
    if ((t * 20.0).round() as i64) % 4 == 0 {
        out.push(Measurement::Gps(GpsFix {
            t,
            fix: FixType::Fix3d,
            lat_deg: HOME.lat_deg,
            lon_deg: HOME.lon_deg,
            alt_m: 0.0,
            sog: 0.0,
            cog: 0.0,
            satellites: 10,
            hdop: 0.8,
            h_acc: 1.5,
            v_acc: 2.0,
            speed_acc: 0.2,
        }));
    }
    out
}

fn autopilot_step(c: &mut Criterion) {
    let mut ap = Autopilot::new(Autopilot::default_params());
    let mut t = 0.0;
    for _ in 0..200 {
        for m in still_measurements(t) {
            ap.handle_measurement(&m);
        }
        ap.step(t);
        t += 0.05;
    }
    let frame = LocalFrame::new(HOME);
    let wp = |n: f64, e: f64| {
        frame.to_geo(Ned {
            north: n,
            east: e,
            down: 0.0,
        })
    };
    let mut plan = MissionPlan::new(vec![
        MissionItem::waypoint(0, HOME),
        MissionItem::waypoint(1, wp(200.0, 0.0)),
        MissionItem::waypoint(2, wp(200.0, 10.0)),
    ]);
    plan.items[0].frame = mission::item::frame::GLOBAL;
    ap.set_mission(plan);
    ap.arm(t, true).expect("forced arm");
    ap.set_mode(t, Mode::Auto)
        .expect("position after 10 s of fixes");
    assert_eq!(ap.mode(), Mode::Auto);
    // One 20 Hz cycle: the IMU sample (and every fourth cycle a GPS fix)
    // through the navigator, then the control step.
    c.bench_function("Autopilot cycle in AUTO: measurements + step", |b| {
        b.iter(|| {
            t += 0.05;
            for m in still_measurements(t) {
                ap.handle_measurement(black_box(&m));
            }
            black_box(ap.step(black_box(t)))
        })
    });
    assert_eq!(ap.mode(), Mode::Auto, "the position stayed usable");
}

criterion_group!(benches, guidance_and_control, autopilot_step);
criterion_main!(benches);
