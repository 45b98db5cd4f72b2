//! The plant: the seed's 5-DOF dynamics `M_RB nu_dot + D nu + G eta = tau`
//! with the full nonlinear kinematics (SPEC section 1), integrated by RK4 with
//! the force held over the step, and the first-order motor lag in front.
//!
//! `nu` is the velocity relative to the water (what the seed's damping acts
//! on); a current moves the boat over ground on top of it. `M^-1`, the lag
//! factor and the force map are computed once in [`Vessel::new`]; a step
//! allocates nothing.

use autopilot::model::{Matrix5, VesselModel, DOF, THRUSTERS};
use nalgebra::{SMatrix, SVector};

use crate::hull::Hull;

type V5 = SVector<f64, DOF>;

/// Rotation body to NED, `R_b^n(phi, theta, psi)` (zyx convention), row-major.
pub fn rotation_b_to_n(phi: f64, theta: f64, psi: f64) -> [[f64; 3]; 3] {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (ss, cs) = psi.sin_cos();
    [
        [cs * ct, -ss * cf + cs * st * sf, ss * sf + cs * cf * st],
        [ss * ct, cs * cf + sf * st * ss, -cs * sf + st * ss * cf],
        [-st, ct * sf, ct * cf],
    ]
}

/// `v_n = R v_b`.
pub fn rotate(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    ]
}

/// `v_b = R^T v_n`.
pub fn rotate_t(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// The linearised state matrix of eq. 6.1, `A = [0 I; -M^-1 G, -M^-1 D]`,
/// state `[eta, nu]`.
pub fn state_matrix(model: &VesselModel) -> SMatrix<f64, 10, 10> {
    let minv = model
        .mass_matrix()
        .try_inverse()
        .expect("a validated mass matrix is invertible");
    let mg = -minv * model.restoring_matrix();
    let md = -minv * model.damping_matrix();
    let mut a = SMatrix::<f64, 10, 10>::zeros();
    for i in 0..DOF {
        a[(i, DOF + i)] = 1.0;
        for j in 0..DOF {
            a[(DOF + i, j)] = mg[(i, j)];
            a[(DOF + i, DOF + j)] = md[(i, j)];
        }
    }
    a
}

/// One boat's rigid body and motors.
#[derive(Debug, Clone)]
pub struct Vessel {
    model: VesselModel,
    minv: Matrix5,
    d: Matrix5,
    g: Matrix5,
    /// `T` for all four thrusters.
    t_all: SMatrix<f64, DOF, THRUSTERS>,
    motor_lag_s: f64,
    /// Exact discretisation of the lag, `1 - exp(-dt / T)`, for step `lag_dt`.
    lag_dt: f64,
    lag_k: f64,
    /// Generalised position `[x, y, phi, theta, psi]`, m and rad.
    pub eta: [f64; DOF],
    /// Velocity relative to the water `[u, v, p, q, r]`, m/s and rad/s.
    pub nu: [f64; DOF],
    /// `d nu / dt` at the current state and force, m/s^2 and rad/s^2.
    pub nu_dot: [f64; DOF],
    /// Delivered thrust per thruster after the lag, N.
    pub thrust_n: [f64; THRUSTERS],
    /// Generalised thrust force of `thrust_n`, N and N m.
    pub tau_thrust: [f64; DOF],
}

impl Vessel {
    /// A vessel at rest at the origin. The hull must be validated (it is, when
    /// it comes from [`Hull::aauship`] or [`Hull::load`]).
    pub fn new(hull: &Hull) -> Self {
        let model = hull.model;
        let minv = model
            .mass_matrix()
            .try_inverse()
            .expect("a validated mass matrix is invertible");
        let t = model.t_matrix_all();
        Self {
            model,
            minv,
            d: model.damping_matrix(),
            g: model.restoring_matrix(),
            t_all: SMatrix::from_fn(|i, j| t[i][j]),
            motor_lag_s: hull.motor_lag_s,
            lag_dt: f64::NAN,
            lag_k: 1.0,
            eta: [0.0; DOF],
            nu: [0.0; DOF],
            nu_dot: [0.0; DOF],
            thrust_n: [0.0; THRUSTERS],
            tau_thrust: [0.0; DOF],
        }
    }

    pub fn model(&self) -> &VesselModel {
        &self.model
    }

    /// Time derivative of `[eta, nu]` under generalised force `tau` and a
    /// current `current_ned` (m/s north, east).
    fn deriv(&self, eta: &V5, nu: &V5, tau: &V5, current_ned: [f64; 2]) -> (V5, V5) {
        let nu_dot = self.minv * (tau - self.d * nu - self.g * eta);
        let (phi, theta, psi) = (eta[2], eta[3], eta[4]);
        let r = rotation_b_to_n(phi, theta, psi);
        // Heave is not a state: the body velocity is [u, v, 0].
        let x_dot = r[0][0] * nu[0] + r[0][1] * nu[1] + current_ned[0];
        let y_dot = r[1][0] * nu[0] + r[1][1] * nu[1] + current_ned[1];
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let (p, q, rr) = (nu[2], nu[3], nu[4]);
        let phi_dot = p + (sf * q + cf * rr) * st / ct;
        let theta_dot = cf * q - sf * rr;
        let psi_dot = (sf * q + cf * rr) / ct;
        (V5::new(x_dot, y_dot, phi_dot, theta_dot, psi_dot), nu_dot)
    }

    /// Advances by `dt` seconds: thrust lags toward `thrust_cmd_n` (N per
    /// thruster, already limited), then RK4 on the rigid body with
    /// `tau_env` (wind, waves; N and N m) added and the current applied to
    /// the position.
    pub fn step(
        &mut self,
        dt: f64,
        thrust_cmd_n: &[f64; THRUSTERS],
        tau_env: &[f64; DOF],
        current_ned: [f64; 2],
    ) {
        if dt != self.lag_dt {
            self.lag_dt = dt;
            self.lag_k = if self.motor_lag_s > 0.0 {
                1.0 - (-dt / self.motor_lag_s).exp()
            } else {
                1.0
            };
        }
        let k = self.lag_k;
        for (f, c) in self.thrust_n.iter_mut().zip(thrust_cmd_n) {
            *f += k * (c - *f);
        }
        let tau_t = self.t_all * SVector::<f64, THRUSTERS>::from(self.thrust_n);
        self.tau_thrust = tau_t.into();
        let tau = tau_t + V5::from(*tau_env);

        let e0 = V5::from(self.eta);
        let n0 = V5::from(self.nu);
        let (ke1, kn1) = self.deriv(&e0, &n0, &tau, current_ned);
        let (ke2, kn2) = self.deriv(
            &(e0 + ke1 * (dt / 2.0)),
            &(n0 + kn1 * (dt / 2.0)),
            &tau,
            current_ned,
        );
        let (ke3, kn3) = self.deriv(
            &(e0 + ke2 * (dt / 2.0)),
            &(n0 + kn2 * (dt / 2.0)),
            &tau,
            current_ned,
        );
        let (ke4, kn4) = self.deriv(&(e0 + ke3 * dt), &(n0 + kn3 * dt), &tau, current_ned);
        let e1 = e0 + (ke1 + ke2 * 2.0 + ke3 * 2.0 + ke4) * (dt / 6.0);
        let n1 = n0 + (kn1 + kn2 * 2.0 + kn3 * 2.0 + kn4) * (dt / 6.0);
        self.eta = e1.into();
        self.nu = n1.into();
        self.nu_dot = (self.minv * (tau - self.d * n1 - self.g * e1)).into();
    }

    /// Heading wrapped to [0, 2 pi).
    pub fn heading(&self) -> f64 {
        self.eta[4].rem_euclid(std::f64::consts::TAU)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_orthonormal_and_yaw_turns_north_to_east() {
        let r = rotation_b_to_n(0.3, -0.2, 1.1);
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let r = rotation_b_to_n(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let v = rotate(&r, [1.0, 0.0, 0.0]);
        assert!((v[1] - 1.0).abs() < 1e-12 && v[0].abs() < 1e-12);
        let back = rotate_t(&r, v);
        assert!((back[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn heading_east_at_one_metre_per_second_moves_east() {
        let mut v = Vessel::new(&Hull::aauship());
        // Remove the damping effect by holding the steady force for 1 m/s.
        v.eta[4] = std::f64::consts::FRAC_PI_2;
        v.nu[0] = 1.0;
        let tau = [2.86, 0.0, 0.0, 0.0, 0.0];
        for _ in 0..100 {
            v.step(0.01, &[0.0; 4], &tau, [0.0, 0.0]);
        }
        assert!(v.eta[0].abs() < 1e-6, "x {}", v.eta[0]);
        assert!((v.eta[1] - 1.0).abs() < 1e-3, "y {}", v.eta[1]);
    }

    #[test]
    fn current_carries_a_boat_at_rest() {
        let mut v = Vessel::new(&Hull::aauship());
        for _ in 0..1000 {
            v.step(0.01, &[0.0; 4], &[0.0; 5], [0.2, -0.1]);
        }
        assert!((v.eta[0] - 2.0).abs() < 1e-9 && (v.eta[1] + 1.0).abs() < 1e-9);
        assert!(v.nu.iter().all(|x| x.abs() < 1e-12));
    }

    #[test]
    fn motor_lag_is_first_order() {
        let hull = Hull::aauship();
        let mut v = Vessel::new(&hull);
        let steps = (hull.motor_lag_s / 0.01).round() as usize;
        for _ in 0..steps {
            v.step(0.01, &[0.0, 0.0, 1.0, 1.0], &[0.0; 5], [0.0, 0.0]);
        }
        let want = 1.0 - (-1.0f64).exp();
        assert!((v.thrust_n[2] - want).abs() < 1e-9, "{}", v.thrust_n[2]);
    }
}
