//! One AHRS step, and one EKF prediction with the updates of one IMU sample
//! (heading, acceleration) and of one GPS fix (position, velocity).

use autopilot::nav::ahrs::{Ahrs, AhrsConfig, BodyMotion};
use autopilot::nav::ekf::{Ekf, EkfConfig, VesselMatrices};
use autopilot::sensors::ImuSample;
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};

fn imu(t: f64) -> ImuSample {
    let q = UnitQuaternion::from_euler_angles(0.01, 0.002, 0.7 + 0.1 * t);
    let (dec, inc, b) = (2.167f64.to_radians(), 70.883f64.to_radians(), 0.50432);
    let m_n = Vector3::new(
        b * inc.cos() * dec.cos(),
        b * inc.cos() * dec.sin(),
        b * inc.sin(),
    );
    ImuSample {
        t,
        accel: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -9.82))
            + Vector3::new(0.0, 0.1, 0.0),
        gyro: Vector3::new(0.0, 0.0, 0.1),
        mag: q.inverse_transform_vector(&m_n),
    }
}

fn bench_ahrs(c: &mut Criterion) {
    let mut ahrs = Ahrs::new(AhrsConfig::default());
    let mut t = 0.0;
    ahrs.update(&imu(t), None).unwrap();
    let motion = Some(BodyMotion {
        u: 1.0,
        ..Default::default()
    });
    c.bench_function("ahrs step", |b| {
        b.iter(|| {
            t += 0.05;
            ahrs.update(black_box(&imu(t)), motion).unwrap();
        })
    });
}

fn new_ekf() -> Ekf {
    let mut ekf = Ekf::new(
        EkfConfig::default(),
        VesselMatrices::aauship(),
        0.0,
        [0.0, 0.0],
        0.7,
        [1.0, 0.0],
        (3.0, 0.01, 0.2),
    );
    ekf.set_thrust([2.86, 0.0, 0.0, 0.0, 0.03]);
    ekf
}

fn bench_ekf(c: &mut Criterion) {
    let mut ekf = new_ekf();
    let mut t = 0.0;
    c.bench_function("ekf predict 0.05 s + heading + accel update", |b| {
        b.iter(|| {
            t += 0.05;
            ekf.predict(black_box(t));
            let psi = ekf.state()[4];
            ekf.fuse_heading(black_box(psi + 0.001), 13.6e-6);
            ekf.fuse_accel(black_box([0.0, 0.1]), 0.00033);
        })
    });
    let mut ekf = new_ekf();
    let mut t = 0.0;
    c.bench_function("ekf predict 0.05 s + GPS position + velocity update", |b| {
        b.iter(|| {
            t += 0.05;
            ekf.predict(black_box(t));
            let x = *ekf.state();
            ekf.fuse_position(black_box([x[0] + 0.5, x[1] - 0.5]), 3.0);
            ekf.fuse_sog_cog(black_box(1.0), x[4], 0.2, 0.1);
        })
    });
}

criterion_group!(benches, bench_ahrs, bench_ekf);
criterion_main!(benches);
