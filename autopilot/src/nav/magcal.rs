//! Hard-iron calibration learnt while the boat sails.
//!
//! A constant magnetometer offset `b` (the boat's own steel and wiring)
//! moves the measured horizontal field off the circle of radius H it traces
//! as the boat turns, and turns into a heading error of up to `|b| / H`
//! that changes with heading: 0.003 G on the 0.165 G horizontal field of
//! Aalborg is a full degree. The horizontal field, levelled with the AHRS
//! roll and pitch, lies on a circle centred on the offset:
//! `|h - b|^2 = H^2`, linear in `(b, H^2 - |b|^2)`; an exponentially weighted
//! least-squares fit of it gives the offset once the boat has turned through
//! enough headings (most of a circle). The vertical offset is not observable
//! on a boat that stays level, and matters only through roll and pitch.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

/// The circle fit.
#[derive(Debug, Clone, PartialEq)]
pub struct MagCalibrator {
    /// Time constant of the forgetting, s: older samples fade out.
    time_constant: f64,
    /// Shortest spacing of samples taken into the fit, s.
    spacing: f64,
    ata: Matrix3<f64>,
    atb: Vector3<f64>,
    w: f64,
    s_h: Vector2<f64>,
    s_hh: Matrix2<f64>,
    t_last: Option<f64>,
    offset: Option<Vector2<f64>>,
    radius: f64,
}

/// Smallest spread of the samples, as a fraction of their mean squared
/// strength, before the fit is believed (0.5 is a full circle around a small
/// offset; 0.15 is about 210 deg of turn).
const MIN_SPREAD: f64 = 0.15;

impl MagCalibrator {
    pub fn new(time_constant: f64) -> Self {
        Self {
            time_constant: time_constant.max(1.0),
            spacing: 0.2,
            ata: Matrix3::zeros(),
            atb: Vector3::zeros(),
            w: 0.0,
            s_h: Vector2::zeros(),
            s_hh: Matrix2::zeros(),
            t_last: None,
            offset: None,
            radius: 0.0,
        }
    }

    /// Adds a levelled horizontal field sample (gauss) taken at time `t`.
    pub fn add(&mut self, t: f64, h: Vector2<f64>) {
        if !(t.is_finite() && h.x.is_finite() && h.y.is_finite()) {
            return;
        }
        if let Some(t0) = self.t_last {
            if t - t0 < self.spacing {
                return;
            }
            let fade = (-(t - t0) / self.time_constant).exp();
            self.ata *= fade;
            self.atb *= fade;
            self.w *= fade;
            self.s_h *= fade;
            self.s_hh *= fade;
        }
        self.t_last = Some(t);
        let a = Vector3::new(2.0 * h.x, 2.0 * h.y, 1.0);
        self.ata += a * a.transpose();
        self.atb += a * h.norm_squared();
        self.w += 1.0;
        self.s_h += h;
        self.s_hh += h * h.transpose();
        self.solve();
    }

    fn solve(&mut self) {
        if self.w < 20.0 {
            return;
        }
        let Some(theta) = self.ata.try_inverse().map(|inv| inv * self.atb) else {
            return;
        };
        let b = Vector2::new(theta.x, theta.y);
        let r2 = theta.z + b.norm_squared();
        if !(r2 > 0.0 && r2.is_finite()) {
            return;
        }
        let mean = self.s_h / self.w;
        let cov = self.s_hh / self.w - mean * mean.transpose();
        // Judge the spread against the field's own size, not the fitted
        // radius: samples from one heading fit a tiny circle through their noise.
        let scale = self.s_hh.trace() / self.w;
        let spread = cov.symmetric_eigenvalues().min();
        if spread >= MIN_SPREAD * scale && r2 >= 0.25 * scale {
            self.offset = Some(b);
            self.radius = r2.sqrt();
        }
    }

    /// The learnt horizontal offset (gauss, body x and y), once the boat has
    /// turned enough for it to be believed.
    pub fn offset(&self) -> Option<Vector2<f64>> {
        self.offset
    }

    /// Horizontal field strength of the fit, gauss (0 before one).
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn learns_the_offset_after_most_of_a_turn_and_not_before() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = Normal::new(0.0, 0.001).unwrap();
        let b = Vector2::new(0.004, -0.0025);
        let h = 0.165;
        let mut cal = MagCalibrator::new(600.0);
        // 10 s straight at heading 0.3 rad, then a turn at 0.2 rad/s.
        let mut t = 0.0;
        let mut psi: f64 = 0.3;
        let mut turned = 0.0;
        while t < 60.0 {
            t += 0.05;
            if t > 10.0 {
                psi += 0.2 * 0.05;
                turned += 0.2 * 0.05;
            }
            let field = Vector2::new(h * (-psi).cos(), h * (-psi).sin());
            cal.add(
                t,
                field + b + Vector2::new(n.sample(&mut rng), n.sample(&mut rng)),
            );
            if turned < 150f64.to_radians() {
                assert!(
                    cal.offset().is_none(),
                    "believed after {} deg",
                    turned.to_degrees()
                );
            }
        }
        let got = cal.offset().expect("no offset after 290 deg of turn");
        assert!((got - b).norm() < 2e-4, "{got:?}");
        assert!((cal.radius() - h).abs() < 1e-3);
    }

    #[test]
    fn non_finite_samples_are_ignored() {
        let mut cal = MagCalibrator::new(600.0);
        cal.add(f64::NAN, Vector2::new(0.1, 0.0));
        cal.add(1.0, Vector2::new(f64::INFINITY, 0.0));
        assert_eq!(cal, MagCalibrator::new(600.0));
    }
}
