//! The seed's 15-state extended Kalman filter (SPEC section 6, sec. 6.9),
//! with the water current as two more states.
//!
//! State `x = [x, y, phi, theta, psi, u, v, p, q, r, u_dot, v_dot, p_dot,
//! q_dot, r_dot, c_n, c_e]`; input `tau = [X, Y, 0, 0, N]`; measurements,
//! each group fused on its own when it arrives: GPS position `[x, y]`,
//! heading `psi` (from the AHRS), velocity over ground (from SOG/COG) and
//! body acceleration `[a_x, a_y]` (the accelerometer with gravity removed).
//!
//! The transition is the vessel model `M nu_dot + D nu + G eta = tau` with the
//! full kinematics `eta_dot = J(eta) nu`, linearised about the estimate at
//! every step. The model moves the hull through the water; the boat moves
//! over ground with the current added, `[x, y]_dot = J nu + c`. One step of
//! length `h`:
//! ```text
//! nu'  = nu + h * nu_dot                   (the acceleration states, corrected by the accelerometer)
//! eta' = eta + h * (J(eta) nu' + c)        (semi-implicit: stable for the 11 rad/s roll mode at 20 Hz)
//! nu_dot' = M^-1 (tau - D nu' - G eta')    (the model's acceleration at the new state)
//! c'   = c                                 (a random walk)
//! ```
//! Why the current: the seed's filter (no current) drives its velocity by
//! the model through the water, so in a current its position trails the
//! boat by the drift the GPS has to pull back every fix: about 1.6 m in a
//! 0.3 m/s current with the seed's noise. Guidance then holds the estimate
//! on the line and the boat sails that far off it. With `c` the drift is
//! explained and the position is unbiased. [`EkfConfig::seed`] gives the
//! current no process noise and no initial variance, which is the seed's
//! 15-state filter exactly.
//! Long intervals are split into steps of at most `max_step`.
//!
//! Updates use the Joseph form, so `P` stays symmetric positive definite;
//! only the measurements that arrived are fused (no huge-variance rows). Each
//! group has a normalised-innovation gate; a group that keeps failing its gate
//! for `reset_timeout` is taken as a real offset and the state is reset to it.

use nalgebra::{Matrix5, SMatrix, SVector, Vector2, Vector5};

use super::ahrs::wrap_pi;

/// Number of states.
pub const N: usize = 17;
pub type StateVec = SVector<f64, N>;
pub type StateMat = SMatrix<f64, N, N>;

/// Index of each state in [`StateVec`].
pub mod st {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const PHI: usize = 2;
    pub const THETA: usize = 3;
    pub const PSI: usize = 4;
    pub const U: usize = 5;
    pub const V: usize = 6;
    pub const P: usize = 7;
    pub const Q: usize = 8;
    pub const R: usize = 9;
    pub const U_DOT: usize = 10;
    pub const V_DOT: usize = 11;
    pub const P_DOT: usize = 12;
    pub const Q_DOT: usize = 13;
    pub const R_DOT: usize = 14;
    /// Water current over ground, north and east, m/s.
    pub const C_N: usize = 15;
    pub const C_E: usize = 16;
    /// First index of the generalised position eta (5 entries).
    pub const ETA: usize = 0;
    /// First index of the velocity nu (5 entries).
    pub const NU: usize = 5;
    /// First index of the acceleration nu_dot (5 entries).
    pub const NU_DOT: usize = 10;
}

/// The sample time at which the seed's Q values are per-step variances, s
/// (the 20 Hz loop of SPEC section 5). Q is scaled by `h / Q_REF_DT` for a
/// step of length `h`, so tuning does not depend on the IMU rate.
pub const Q_REF_DT: f64 = 0.05;

/// The vessel model the filter predicts with: `M^-1`, `D`, `G` of SPEC section 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VesselMatrices {
    pub m_inv: Matrix5<f64>,
    pub d: Matrix5<f64>,
    pub g: Matrix5<f64>,
}

impl VesselMatrices {
    /// From a mass, damping and restoring matrix.
    ///
    /// # Panics
    /// If `m` is singular: a mass matrix must be positive definite.
    pub fn new(m: Matrix5<f64>, d: Matrix5<f64>, g: Matrix5<f64>) -> Self {
        let m_inv = m.try_inverse().expect("vessel mass matrix is singular");
        Self { m_inv, d, g }
    }

    /// The matrices of a vessel model.
    ///
    /// # Panics
    /// If the model's mass matrix is singular ([`VesselModel::validate`]
    /// refuses such a model).
    ///
    /// [`VesselModel::validate`]: crate::model::VesselModel::validate
    pub fn from_model(v: &crate::model::VesselModel) -> Self {
        Self::new(v.mass_matrix(), v.damping_matrix(), v.restoring_matrix())
    }

    /// The seed's AAUSHIP (SPEC section 2).
    pub fn aauship() -> Self {
        Self::from_model(&crate::model::VesselModel::aauship())
    }
}

/// Noise, gates and timeouts. [`EkfConfig::seed`] is SPEC section 6
/// exactly; the default differs in the velocity process noise only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    /// Per-state process noise variances per [`Q_REF_DT`] step (SPEC: x, y
    /// 0.001; phi, theta 0.01; psi 1e-6; u, v 0.01 (tuned: 1e-4); p, q, r
    /// 0.001; accelerations 0.01; the current, not in the seed, 0).
    pub q: [f64; N],
    /// Variance of the current when the filter starts, (m/s)^2 per axis
    /// (0: the current stays at zero, as in the seed).
    pub current_var0: f64,
    /// GPS position variance per axis, m^2 (SPEC: 3).
    pub r_pos: f64,
    /// Heading variance, rad^2 (SPEC: 13.6e-6).
    pub r_hdg: f64,
    /// Body velocity variance per axis, (m/s)^2 (SPEC: 0.2).
    pub r_vel: f64,
    /// Body acceleration variance per axis, (m/s^2)^2 (SPEC: 0.00033).
    pub r_acc: f64,
    /// Gates in standard deviations of the innovation (EKF3: 5 for position and velocity).
    pub pos_gate: f64,
    pub vel_gate: f64,
    pub hdg_gate: f64,
    pub acc_gate: f64,
    /// Time a group may fail its gate before the state is reset to it, s.
    pub reset_timeout: f64,
    /// Largest position correction of one GPS fix, m: after an outage the
    /// estimate converges onto the GPS over a few fixes instead of jumping
    /// (the fix's variance is inflated just enough). 0 disables it.
    pub max_pos_step: f64,
    /// Below this speed over ground, m/s, the course is taken as noise: the
    /// velocity is fused as zero with the speed as its uncertainty.
    pub cog_min_speed: f64,
    /// Longest prediction step, s.
    pub max_step: f64,
}

/// Process noise of u and v per [`Q_REF_DT`] step, (m/s)^2, as tuned here.
/// The seed's 0.01 lets every GPS velocity (0.45 m/s noise) through: in the
/// standard cruise it gives 0.13 m/s speed RMS, against 0.02 m/s with this
/// value, which still lets the velocity follow a 0.15 s motor lag.
pub const Q_VEL_TUNED: f64 = 1e-4;

/// Process noise of the current per [`Q_REF_DT`] step, (m/s)^2: a current
/// that may change by about 0.02 m/s a minute.
pub const Q_CURRENT: f64 = 3e-7;

/// Initial variance of the current, (m/s)^2: a standard deviation of 0.5 m/s,
/// a strong harbour current.
pub const CURRENT_VAR0: f64 = 0.25;

impl EkfConfig {
    /// Exactly the seed's values (SPEC section 6).
    pub fn seed() -> Self {
        let mut q = [0.0; N];
        q[st::X] = 0.001;
        q[st::Y] = 0.001;
        q[st::PHI] = 0.01;
        q[st::THETA] = 0.01;
        q[st::PSI] = 1e-6;
        q[st::U] = 0.01;
        q[st::V] = 0.01;
        q[st::P] = 0.001;
        q[st::Q] = 0.001;
        q[st::R] = 0.001;
        for qi in &mut q[st::NU_DOT..st::NU_DOT + 5] {
            *qi = 0.01;
        }
        Self {
            q,
            current_var0: 0.0,
            r_pos: 3.0,
            r_hdg: 13.6e-6,
            r_vel: 0.2,
            r_acc: 0.00033,
            pos_gate: 5.0,
            vel_gate: 5.0,
            hdg_gate: 5.0,
            acc_gate: 5.0,
            reset_timeout: 5.0,
            max_pos_step: 0.5,
            cog_min_speed: 0.3,
            max_step: Q_REF_DT,
        }
    }
}

impl Default for EkfConfig {
    /// The seed's values with the velocity process noise of [`Q_VEL_TUNED`],
    /// and the current estimated ([`Q_CURRENT`], [`CURRENT_VAR0`]).
    fn default() -> Self {
        let mut c = Self::seed();
        c.q[st::U] = Q_VEL_TUNED;
        c.q[st::V] = Q_VEL_TUNED;
        c.q[st::C_N] = Q_CURRENT;
        c.q[st::C_E] = Q_CURRENT;
        c.current_var0 = CURRENT_VAR0;
        c
    }
}

/// The measurement groups, each gated and reset on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    Position,
    Heading,
    Velocity,
    Accel,
}

/// What became of one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fusion {
    /// Fused normally.
    Fused,
    /// Fused with its variance inflated to limit the step (after an outage).
    Blended,
    /// Failed its gate and was not used.
    Rejected,
    /// Failed its gate for longer than the reset timeout: the state was reset to it.
    Reset,
    /// The innovation covariance was singular or the update not finite; nothing changed.
    Numerical,
}

impl Fusion {
    /// True when the measurement changed the estimate.
    pub fn used(self) -> bool {
        matches!(self, Fusion::Fused | Fusion::Blended | Fusion::Reset)
    }
}

/// Innovation statistics of one group, for the health report.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroupStats {
    /// Normalised innovation of the last measurement: sum of squared
    /// innovations over gate^2 times the sum of their variances (EKF3's test
    /// ratio); above 1 means rejected.
    pub test_ratio: f64,
    /// Last innovation (measurement minus prediction), per axis.
    pub innovation: [f64; 2],
    /// Its predicted variance, per axis.
    pub innovation_var: [f64; 2],
    /// Time the group last changed the estimate, s.
    pub last_fused: Option<f64>,
    /// Start of the current run of rejections, s.
    pub rejecting_since: Option<f64>,
    pub fused: u64,
    pub rejected: u64,
    pub resets: u64,
}

/// The filter.
#[derive(Debug, Clone)]
pub struct Ekf {
    cfg: EkfConfig,
    model: VesselMatrices,
    x: StateVec,
    p: StateMat,
    t: f64,
    /// `[X, Y, 0, 0, N]`, N and N m.
    tau: Vector5<f64>,
    stats: [GroupStats; 4],
    numerical_faults: u64,
}

fn group_index(g: Group) -> usize {
    match g {
        Group::Position => 0,
        Group::Heading => 1,
        Group::Velocity => 2,
        Group::Accel => 3,
    }
}

impl Ekf {
    /// A filter at time `t`, at `pos` (NED, m) with heading `psi` (rad) and
    /// body velocity `[u, v]`; the initial variances are those of the
    /// measurements that gave them (`pos_var`, `psi_var`, `vel_var`).
    pub fn new(
        cfg: EkfConfig,
        model: VesselMatrices,
        t: f64,
        pos: [f64; 2],
        psi: f64,
        vel: [f64; 2],
        (pos_var, psi_var, vel_var): (f64, f64, f64),
    ) -> Self {
        let mut x = StateVec::zeros();
        x[st::X] = pos[0];
        x[st::Y] = pos[1];
        x[st::PSI] = wrap_pi(psi);
        x[st::U] = vel[0];
        x[st::V] = vel[1];
        let mut p = StateMat::zeros();
        let var = |i: usize| match i {
            st::X | st::Y => pos_var,
            st::PSI => psi_var,
            st::U | st::V => vel_var,
            st::PHI | st::THETA => 0.01,
            st::C_N | st::C_E => cfg.current_var0,
            _ => 0.01,
        };
        for i in 0..N {
            p[(i, i)] = var(i);
        }
        let mut ekf = Self {
            cfg,
            model,
            x,
            p,
            t,
            tau: Vector5::zeros(),
            stats: [GroupStats::default(); 4],
            numerical_faults: 0,
        };
        // Start the accelerations at the model's value for this state.
        let acc = ekf.model_accel(&ekf.x);
        ekf.x.fixed_rows_mut::<5>(st::NU_DOT).copy_from(&acc);
        ekf
    }

    pub fn config(&self) -> &EkfConfig {
        &self.cfg
    }

    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn state(&self) -> &StateVec {
        &self.x
    }

    pub fn covariance(&self) -> &StateMat {
        &self.p
    }

    pub fn stats(&self, g: Group) -> &GroupStats {
        &self.stats[group_index(g)]
    }

    /// Velocity over ground, north and east (m/s): through the water with
    /// the full rotation, plus the current.
    pub fn ned_velocity(&self) -> [f64; 2] {
        let (eta_dot, _, _) = kinematics(&self.x);
        [eta_dot[0] + self.x[st::C_N], eta_dot[1] + self.x[st::C_E]]
    }

    /// Sets the current (north, east, m/s) with variance `var` per axis,
    /// forgetting its correlations.
    pub fn set_current(&mut self, c: [f64; 2], var: f64) {
        self.reset_pair([st::C_N, st::C_E], c, var.max(0.0));
    }

    /// Sets two states to `value` with variance `var` each, forgetting their
    /// correlations.
    fn reset_pair(&mut self, idx: [usize; 2], value: [f64; 2], var: f64) {
        for (k, &i) in idx.iter().enumerate() {
            self.x[i] = value[k];
            self.p.row_mut(i).fill(0.0);
            self.p.column_mut(i).fill(0.0);
            self.p[(i, i)] = var;
        }
    }

    /// The estimated current, north and east, m/s.
    pub fn current(&self) -> [f64; 2] {
        [self.x[st::C_N], self.x[st::C_E]]
    }

    /// Acceleration over ground, north and east (m/s^2), in the horizontal
    /// plane: `R(psi) [u_dot - r v, v_dot + r u]` (the current is steady).
    pub fn ned_acceleration(&self) -> [f64; 2] {
        let [ax, ay] = kinematic_acceleration(&self.x);
        let (s, c) = self.x[st::PSI].sin_cos();
        [c * ax - s * ay, s * ax + c * ay]
    }

    /// Updates that were refused for numerical reasons (should stay 0).
    pub fn numerical_faults(&self) -> u64 {
        self.numerical_faults
    }

    /// Sets the thrust input `[X, Y, K, M, N]`; as in the seed (eq. 6.54)
    /// only X, Y and N drive the filter, roll and pitch moments are left to
    /// the process noise. Non-finite entries count as 0.
    pub fn set_thrust(&mut self, tau: [f64; 5]) {
        let f = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.tau = Vector5::new(f(tau[0]), f(tau[1]), 0.0, 0.0, f(tau[4]));
    }

    /// The vessel model's acceleration `[u_dot, v_dot, p_dot, q_dot, r_dot]`
    /// at the current estimate, before any accelerometer correction: what
    /// the thrust and the hydrodynamics explain.
    pub fn model_acceleration(&self) -> Vector5<f64> {
        self.model_accel(&self.x)
    }

    /// The model's acceleration `M^-1 (tau - D nu - G eta)` at state `x`.
    fn model_accel(&self, x: &StateVec) -> Vector5<f64> {
        let eta: Vector5<f64> = x.fixed_rows::<5>(st::ETA).into();
        let nu: Vector5<f64> = x.fixed_rows::<5>(st::NU).into();
        self.model.m_inv * (self.tau - self.model.d * nu - self.model.g * eta)
    }

    /// Predicts to time `t`. A `t` at or before the filter's time does nothing.
    pub fn predict(&mut self, t: f64) {
        let span = t - self.t;
        if span.is_nan() || span <= 0.0 {
            return;
        }
        let n = (span / self.cfg.max_step).ceil().max(1.0);
        let h = span / n;
        let q = StateMat::from_diagonal(&StateVec::from_column_slice(&self.cfg.q)) * (h / Q_REF_DT);
        for _ in 0..n as usize {
            let (x, f) = self.transition(&self.x, h);
            self.x = x;
            self.p = f * self.p * f.transpose() + q;
            symmetrise(&mut self.p);
        }
        self.t = t;
    }

    /// One step of the discrete model and its Jacobian at `x`.
    pub fn transition(&self, x: &StateVec, h: f64) -> (StateVec, StateMat) {
        // 1. nu' = nu + h nu_dot
        let mut x1 = *x;
        let mut f1 = StateMat::identity();
        for i in 0..5 {
            x1[st::NU + i] += h * x[st::NU_DOT + i];
            f1[(st::NU + i, st::NU_DOT + i)] = h;
        }
        // 2. eta' = eta + h (J(eta) nu' + c)
        let (eta_dot, j, dj) = kinematics(&x1);
        let mut x2 = x1;
        let mut f2 = StateMat::identity();
        for i in 0..5 {
            x2[st::ETA + i] += h * eta_dot[i];
        }
        x2[st::X] += h * x1[st::C_N];
        x2[st::Y] += h * x1[st::C_E];
        f2[(st::X, st::C_N)] = h;
        f2[(st::Y, st::C_E)] = h;
        x2[st::PSI] = wrap_pi(x2[st::PSI]);
        let mut eta_block = f2.fixed_view_mut::<5, 5>(st::ETA, st::ETA);
        eta_block += dj * h;
        f2.fixed_view_mut::<5, 5>(st::ETA, st::NU)
            .copy_from(&(j * h));
        // 3. nu_dot' = M^-1 (tau - D nu' - G eta')
        let mut x3 = x2;
        x3.fixed_rows_mut::<5>(st::NU_DOT)
            .copy_from(&self.model_accel(&x2));
        let mut f3 = StateMat::identity();
        f3.fixed_view_mut::<5, 5>(st::NU_DOT, st::NU_DOT).fill(0.0);
        f3.fixed_view_mut::<5, 5>(st::NU_DOT, st::ETA)
            .copy_from(&(-self.model.m_inv * self.model.g));
        f3.fixed_view_mut::<5, 5>(st::NU_DOT, st::NU)
            .copy_from(&(-self.model.m_inv * self.model.d));
        (x3, f3 * f2 * f1)
    }

    /// Fuses a GPS position (NED north, east, m) with variance `var` per axis.
    pub fn fuse_position(&mut self, z: [f64; 2], var: f64) -> Fusion {
        let mut h = SMatrix::<f64, 2, N>::zeros();
        h[(0, st::X)] = 1.0;
        h[(1, st::Y)] = 1.0;
        let innov = Vector2::new(z[0] - self.x[st::X], z[1] - self.x[st::Y]);
        let gate = self.cfg.pos_gate;
        let mut r = var;
        let ratio = self.test(Group::Position, &innov, &h, var, gate);
        if ratio > 1.0 {
            return self.reject_or_reset(Group::Position, |ekf| ekf.reset_position(z, var));
        }
        // Inflate the variance just enough that the correction stays below
        // max_pos_step: P (P + r)^-1 |innov| <= s.
        let mut outcome = Fusion::Fused;
        let step = self.cfg.max_pos_step;
        let p = self.p[(st::X, st::X)].max(self.p[(st::Y, st::Y)]);
        let dist = innov.norm();
        if step > 0.0 && dist * p / (p + r) > step {
            r = r.max(p * (dist / step - 1.0));
            outcome = Fusion::Blended;
        }
        match self.update(&innov, &h, r) {
            true => self.accept(Group::Position, outcome),
            false => Fusion::Numerical,
        }
    }

    /// Moves the position to `z` and forgets its correlations.
    pub fn reset_position(&mut self, z: [f64; 2], var: f64) {
        self.x[st::X] = z[0];
        self.x[st::Y] = z[1];
        for &i in &[st::X, st::Y] {
            self.p.row_mut(i).fill(0.0);
            self.p.column_mut(i).fill(0.0);
            self.p[(i, i)] = var;
        }
    }

    /// Fuses a heading (rad) with variance `var`.
    pub fn fuse_heading(&mut self, psi: f64, var: f64) -> Fusion {
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, st::PSI)] = 1.0;
        let innov = SVector::<f64, 1>::new(wrap_pi(psi - self.x[st::PSI]));
        let ratio = self.test(Group::Heading, &innov, &h, var, self.cfg.hdg_gate);
        if ratio > 1.0 {
            return self.reject_or_reset(Group::Heading, |ekf| {
                ekf.x[st::PSI] = wrap_pi(psi);
                ekf.p.row_mut(st::PSI).fill(0.0);
                ekf.p.column_mut(st::PSI).fill(0.0);
                ekf.p[(st::PSI, st::PSI)] = var;
            });
        }
        match self.update(&innov, &h, var) {
            true => {
                self.x[st::PSI] = wrap_pi(self.x[st::PSI]);
                self.accept(Group::Heading, Fusion::Fused)
            }
            false => Fusion::Numerical,
        }
    }

    /// Fuses speed over ground (m/s) and course over ground (rad) as the
    /// velocity over ground `U [cos chi, sin chi]` (SPEC section 4 turns it
    /// into body velocity with `beta = chi - psi`; over ground the current
    /// is part of it, so it is fused as `J nu + c`). `var` is the per-axis
    /// variance. The fix is `age` s old: the velocity is carried forward by
    /// the estimated acceleration over ground (in a turn at 0.3 rad/s a
    /// 0.1 s old velocity points 1.7 deg off, 0.03 m/s across at 1 m/s).
    /// Below `cog_min_speed` the course is taken as noise: the velocity is
    /// fused as `[0, 0]` with the speed spread over both axes as extra
    /// variance (`var + U^2 / 2`, the variance of a vector of length U in an
    /// unknown direction).
    pub fn fuse_sog_cog(&mut self, sog: f64, cog: f64, var: f64, age: f64) -> Fusion {
        let min = self.cfg.cog_min_speed;
        if sog < min {
            let r = var + 0.5 * sog * sog + 0.5 * min * min;
            return self.fuse_ground_velocity(Vector2::zeros(), r);
        }
        let [an, ae] = self.ned_acceleration();
        let z = Vector2::new(sog * cog.cos() + an * age, sog * cog.sin() + ae * age);
        self.fuse_ground_velocity(z, var)
    }

    /// Fuses a velocity over ground `[v_n, v_e]` (m/s) with variance `var`
    /// per axis: `h(x) = J(eta) nu + c`. A group that keeps failing its gate
    /// resets the velocity through the water to it less the current.
    pub fn fuse_ground_velocity(&mut self, z: Vector2<f64>, var: f64) -> Fusion {
        let (eta_dot, j, dj) = kinematics(&self.x);
        let mut h = SMatrix::<f64, 2, N>::zeros();
        for row in 0..2 {
            for col in 0..5 {
                h[(row, st::ETA + col)] = dj[(row, col)];
                h[(row, st::NU + col)] = j[(row, col)];
            }
        }
        h[(0, st::C_N)] = 1.0;
        h[(1, st::C_E)] = 1.0;
        let pred = Vector2::new(eta_dot[0] + self.x[st::C_N], eta_dot[1] + self.x[st::C_E]);
        let innov = z - pred;
        let ratio = self.test(Group::Velocity, &innov, &h, var, self.cfg.vel_gate);
        if ratio > 1.0 {
            return self.reject_or_reset(Group::Velocity, |ekf| {
                let water = [z[0] - ekf.x[st::C_N], z[1] - ekf.x[st::C_E]];
                let body = ned_to_body(ekf.x[st::PSI], water);
                ekf.reset_pair([st::U, st::V], body, var);
            });
        }
        match self.update(&innov, &h, var) {
            true => self.accept(Group::Velocity, Fusion::Fused),
            false => Fusion::Numerical,
        }
    }

    /// Fuses the body acceleration `[a_x, a_y]` (m/s^2: the accelerometer
    /// with gravity removed) with variance `var` per axis. The accelerometer
    /// sees the kinematic acceleration `nu_dot + omega x v`, so the
    /// prediction is `[u_dot - r v, v_dot + r u]`. Never reset: an
    /// accelerometer that disagrees for long is a sensor problem.
    pub fn fuse_accel(&mut self, z: [f64; 2], var: f64) -> Fusion {
        let x = &self.x;
        let pred = Vector2::from(kinematic_acceleration(x));
        let mut h = SMatrix::<f64, 2, N>::zeros();
        h[(0, st::U_DOT)] = 1.0;
        h[(0, st::R)] = -x[st::V];
        h[(0, st::V)] = -x[st::R];
        h[(1, st::V_DOT)] = 1.0;
        h[(1, st::R)] = x[st::U];
        h[(1, st::U)] = x[st::R];
        let innov = Vector2::new(z[0], z[1]) - pred;
        let ratio = self.test(Group::Accel, &innov, &h, var, self.cfg.acc_gate);
        if ratio > 1.0 {
            let s = &mut self.stats[group_index(Group::Accel)];
            s.rejected += 1;
            return Fusion::Rejected;
        }
        match self.update(&innov, &h, var) {
            true => self.accept(Group::Accel, Fusion::Fused),
            false => Fusion::Numerical,
        }
    }

    /// Records the innovation statistics of a group and returns its test ratio.
    fn test<const M: usize>(
        &mut self,
        g: Group,
        innov: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        var: f64,
        gate: f64,
    ) -> f64 {
        let hph = h * self.p * h.transpose();
        let s = &mut self.stats[group_index(g)];
        let mut num = 0.0;
        let mut den = 0.0;
        for i in 0..M {
            let si = hph[(i, i)] + var;
            num += innov[i] * innov[i];
            den += si;
            if i < 2 {
                s.innovation[i] = innov[i];
                s.innovation_var[i] = si;
            }
        }
        s.test_ratio = num / (gate * gate * den);
        s.test_ratio
    }

    fn accept(&mut self, g: Group, outcome: Fusion) -> Fusion {
        let t = self.t;
        let s = &mut self.stats[group_index(g)];
        s.fused += 1;
        s.last_fused = Some(t);
        s.rejecting_since = None;
        outcome
    }

    fn reject_or_reset(&mut self, g: Group, reset: impl FnOnce(&mut Self)) -> Fusion {
        let t = self.t;
        let timeout = self.cfg.reset_timeout;
        let s = &mut self.stats[group_index(g)];
        let since = *s.rejecting_since.get_or_insert(t);
        if t - since >= timeout {
            reset(self);
            let s = &mut self.stats[group_index(g)];
            s.resets += 1;
            s.fused += 1;
            s.last_fused = Some(t);
            s.rejecting_since = None;
            Fusion::Reset
        } else {
            s.rejected += 1;
            Fusion::Rejected
        }
    }

    /// Joseph-form update with diagonal measurement noise `var`. Returns
    /// false (and changes nothing) when S is singular or the result is not finite.
    fn update<const M: usize>(
        &mut self,
        innov: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        var: f64,
    ) -> bool {
        let r = SMatrix::<f64, M, M>::identity() * var;
        let pht = self.p * h.transpose();
        let s = h * pht + r;
        let Some(s_inv) = s.try_inverse() else {
            self.numerical_faults += 1;
            return false;
        };
        let k = pht * s_inv;
        let x = self.x + k * innov;
        let ikh = StateMat::identity() - k * h;
        let mut p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        symmetrise(&mut p);
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            self.numerical_faults += 1;
            return false;
        }
        self.x = x;
        self.p = p;
        true
    }
}

/// The body acceleration an accelerometer sees with gravity removed, in
/// the horizontal plane: `nu_dot + omega x v = [u_dot - r v, v_dot + r u]`.
fn kinematic_acceleration(x: &StateVec) -> [f64; 2] {
    [
        x[st::U_DOT] - x[st::R] * x[st::V],
        x[st::V_DOT] + x[st::R] * x[st::U],
    ]
}

/// A horizontal vector `[north, east]` in the body frame of heading `psi`
/// (rad): `[forward, starboard]`.
pub fn ned_to_body(psi: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = psi.sin_cos();
    [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
}

fn symmetrise(p: &mut StateMat) {
    let t = p.transpose();
    *p = (*p + t) * 0.5;
}

/// `eta_dot = J(eta) nu` for the 5-DOF vessel (SPEC section 1, full
/// rotation with zero heave), the matrix `J` and `d(J nu)/d eta`.
fn kinematics(x: &StateVec) -> (Vector5<f64>, Matrix5<f64>, Matrix5<f64>) {
    let (sf, cf) = x[st::PHI].sin_cos();
    let (st_, ct) = x[st::THETA].sin_cos();
    // Keep away from the pitch singularity (a boat never gets there).
    let ct = if ct.abs() < 0.1 {
        0.1f64.copysign(ct)
    } else {
        ct
    };
    let tt = st_ / ct;
    let (sp, cp) = x[st::PSI].sin_cos();
    let (u, v) = (x[st::U], x[st::V]);
    let (q, r) = (x[st::Q], x[st::R]);
    let mut j = Matrix5::zeros();
    j[(0, 0)] = cp * ct;
    j[(0, 1)] = cp * st_ * sf - sp * cf;
    j[(1, 0)] = sp * ct;
    j[(1, 1)] = sp * st_ * sf + cp * cf;
    j[(2, 2)] = 1.0;
    j[(2, 3)] = sf * tt;
    j[(2, 4)] = cf * tt;
    j[(3, 3)] = cf;
    j[(3, 4)] = -sf;
    j[(4, 3)] = sf / ct;
    j[(4, 4)] = cf / ct;
    let nu: Vector5<f64> = x.fixed_rows::<5>(st::NU).into();
    let eta_dot = j * nu;
    let (phi_c, theta_c, psi_c) = (2, 3, 4);
    let mut dj = Matrix5::zeros();
    dj[(0, phi_c)] = (cp * st_ * cf + sp * sf) * v;
    dj[(0, theta_c)] = -cp * st_ * u + cp * ct * sf * v;
    dj[(0, psi_c)] = -eta_dot[1];
    dj[(1, phi_c)] = (sp * st_ * cf - cp * sf) * v;
    dj[(1, theta_c)] = -sp * st_ * u + sp * ct * sf * v;
    dj[(1, psi_c)] = eta_dot[0];
    dj[(2, phi_c)] = cf * tt * q - sf * tt * r;
    dj[(2, theta_c)] = (sf * q + cf * r) / (ct * ct);
    dj[(3, phi_c)] = -sf * q - cf * r;
    dj[(4, phi_c)] = (cf * q - sf * r) / ct;
    dj[(4, theta_c)] = (sf * q + cf * r) * st_ / (ct * ct);
    (eta_dot, j, dj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn ekf_at_rest() -> Ekf {
        at_rest_with(EkfConfig::default(), 0.2)
    }

    /// At the origin, heading 0.3 rad, still; `vel_var` is the initial
    /// variance of the body velocity.
    fn at_rest_with(cfg: EkfConfig, vel_var: f64) -> Ekf {
        Ekf::new(
            cfg,
            VesselMatrices::aauship(),
            0.0,
            [0.0, 0.0],
            0.3,
            [0.0, 0.0],
            (3.0, 0.01, vel_var),
        )
    }

    fn is_positive_definite(p: &StateMat) -> bool {
        p.cholesky().is_some()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut ekf = ekf_at_rest();
        ekf.set_thrust([1.5, 0.1, 0.0, 0.0, 0.05]);
        let mut x = StateVec::from_fn(|i, _| 0.05 * (i as f64 + 1.0).sin());
        x[st::PSI] = 1.2;
        x[st::U] = 0.9;
        x[st::V] = -0.1;
        let h = 0.05;
        let (_, f) = ekf.transition(&x, h);
        for j in 0..N {
            let eps = 1e-6;
            let (mut xp, mut xm) = (x, x);
            xp[j] += eps;
            xm[j] -= eps;
            let (fp, _) = ekf.transition(&xp, h);
            let (fm, _) = ekf.transition(&xm, h);
            for i in 0..N {
                let num = (fp[i] - fm[i]) / (2.0 * eps);
                assert!(
                    (num - f[(i, j)]).abs() < 1e-6,
                    "F[{i},{j}] = {} vs {num}",
                    f[(i, j)]
                );
            }
        }
    }

    #[test]
    fn model_reaches_the_seed_steady_surge() {
        // 1 N on each main propeller: X = 2 * 0.9946 N, u = X / 2.86 = 0.6955 m/s.
        let mut ekf = ekf_at_rest();
        ekf.set_thrust([2.0 * 0.9946, 0.0, 0.0, 0.0, 0.0]);
        ekf.predict(60.0);
        let u = ekf.state()[st::U];
        assert!((u - 2.0 * 0.9946 / 2.86).abs() < 1e-3, "u = {u}");
        // It moved along its heading of 0.3 rad.
        let x = ekf.state();
        assert!((x[st::Y].atan2(x[st::X]) - 0.3).abs() < 1e-6);
        assert!(ekf.time() == 60.0);
    }

    #[test]
    fn roll_mode_is_stable_at_the_imu_rate() {
        let mut ekf = ekf_at_rest();
        ekf.x[st::PHI] = 0.2;
        ekf.x[st::THETA] = -0.1;
        for k in 1..=200 {
            ekf.predict(k as f64 * 0.05);
        }
        assert!(ekf.state()[st::PHI].abs() < 1e-3 && ekf.state()[st::THETA].abs() < 1e-3);
    }

    #[test]
    fn static_target_converges_with_a_consistent_covariance() {
        let mut nees_sum = 0.0;
        let runs = 20;
        for seed in 0..runs {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let pos_n = Normal::new(0.0, 3f64.sqrt()).unwrap();
            let hdg_n = Normal::new(0.0, 13.6e-6f64.sqrt()).unwrap();
            let truth = [12.0, -7.0];
            let mut ekf = Ekf::new(
                EkfConfig::default(),
                VesselMatrices::aauship(),
                0.0,
                [truth[0] + 2.0, truth[1] - 2.0],
                0.3,
                [0.0, 0.0],
                (3.0, 0.01, 0.2),
            );
            for k in 1..=1200 {
                let t = k as f64 * 0.05;
                ekf.predict(t);
                ekf.fuse_heading(0.3 + hdg_n.sample(&mut rng), 13.6e-6);
                ekf.fuse_accel([0.0, 0.0], 0.00033);
                if k % 4 == 0 {
                    let z = [
                        truth[0] + pos_n.sample(&mut rng),
                        truth[1] + pos_n.sample(&mut rng),
                    ];
                    assert!(ekf.fuse_position(z, 3.0).used());
                    ekf.fuse_sog_cog(0.0, 0.0, 0.2, 0.0);
                }
            }
            let e = Vector2::new(ekf.state()[st::X] - truth[0], ekf.state()[st::Y] - truth[1]);
            let p = ekf
                .covariance()
                .fixed_view::<2, 2>(st::X, st::X)
                .into_owned();
            nees_sum += (e.transpose() * p.try_inverse().unwrap() * e)[0];
            assert!(e.norm() < 1.5, "seed {seed}: error {}", e.norm());
            let psi_sd = ekf.covariance()[(st::PSI, st::PSI)].sqrt();
            let psi_err = ekf.state()[st::PSI] - 0.3;
            assert!(
                psi_err.abs() < 4.0 * psi_sd,
                "psi error {psi_err}, sd {psi_sd}"
            );
        }
        // Mean NEES of a 2-D error is 2 for a consistent filter; the seed's Q
        // makes it conservative (smaller), never overconfident.
        let nees = nees_sum / runs as f64;
        assert!(nees < 3.0, "mean NEES {nees}");
    }

    #[test]
    fn covariance_stays_symmetric_positive_definite_over_a_long_run() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 1.0).unwrap();
        let mut ekf = ekf_at_rest();
        for k in 1..=12_000 {
            let t = k as f64 * 0.05;
            if k % 200 == 0 {
                ekf.set_thrust([
                    1.0 + n.sample(&mut rng),
                    0.0,
                    0.0,
                    0.0,
                    0.1 * n.sample(&mut rng),
                ]);
            }
            ekf.predict(t);
            ekf.fuse_heading(ekf.state()[st::PSI] + 0.003 * n.sample(&mut rng), 13.6e-6);
            ekf.fuse_accel(
                [0.02 * n.sample(&mut rng), 0.02 * n.sample(&mut rng)],
                0.00033,
            );
            // GPS comes and goes: 40 s on, 20 s off.
            if k % 4 == 0 && (k / 400) % 3 != 2 {
                let x = *ekf.state();
                ekf.fuse_position(
                    [x[st::X] + n.sample(&mut rng), x[st::Y] + n.sample(&mut rng)],
                    3.0,
                );
                ekf.fuse_sog_cog(x[st::U].abs(), x[st::PSI], 0.2, 0.0);
            }
            if k % 1000 == 0 {
                let p = ekf.covariance();
                assert_eq!(*p, p.transpose(), "asymmetric at step {k}");
                assert!(is_positive_definite(p), "not PD at step {k}");
            }
        }
        assert_eq!(ekf.numerical_faults(), 0);
    }

    #[test]
    fn dead_reckoning_covariance_grows() {
        let mut ekf = ekf_at_rest();
        let mut last = ekf.covariance()[(st::X, st::X)];
        for k in 1..=100 {
            ekf.predict(k as f64 * 0.1);
            let now = ekf.covariance()[(st::X, st::X)];
            assert!(now > last);
            last = now;
        }
    }

    fn converged() -> Ekf {
        let mut ekf = ekf_at_rest();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = Normal::new(0.0, 3f64.sqrt()).unwrap();
        for k in 1..=600 {
            ekf.predict(k as f64 * 0.05);
            ekf.fuse_heading(0.3, 13.6e-6);
            if k % 4 == 0 {
                ekf.fuse_position([n.sample(&mut rng), n.sample(&mut rng)], 3.0);
                ekf.fuse_sog_cog(0.0, 0.0, 0.2, 0.0);
            }
        }
        ekf
    }

    #[test]
    fn gate_rejects_an_outlier_and_a_persistent_offset_is_accepted_by_reset() {
        let mut ekf = converged();
        let before = *ekf.state();
        assert_eq!(ekf.fuse_position([50.0, 0.0], 3.0), Fusion::Rejected);
        assert_eq!(*ekf.state(), before);
        assert!(ekf.stats(Group::Position).test_ratio > 1.0);
        // The offset persists: rejected until the reset timeout, then accepted.
        let t0 = ekf.time();
        let mut reset_at = None;
        for k in 1..=40 {
            let t = t0 + k as f64 * 0.2;
            ekf.predict(t);
            if ekf.fuse_position([50.0, 0.0], 3.0) == Fusion::Reset {
                reset_at = Some(t);
                break;
            }
        }
        let reset_at = reset_at.expect("offset never accepted");
        assert!(
            reset_at - t0 >= 5.0 && reset_at - t0 <= 5.2 + 1e-9,
            "reset after {}",
            reset_at - t0
        );
        assert_eq!(ekf.state()[st::X], 50.0);
        assert_eq!(ekf.stats(Group::Position).resets, 1);
        assert!(is_positive_definite(ekf.covariance()));
        // The next fix at the new place is fused normally.
        ekf.predict(reset_at + 0.2);
        assert_eq!(ekf.fuse_position([50.0, 0.0], 3.0), Fusion::Fused);
    }

    #[test]
    fn heading_gate_wraps_around_pi() {
        let mut ekf = ekf_at_rest();
        ekf.x[st::PSI] = std::f64::consts::PI - 0.001;
        // A measurement just across the wrap is 2 mrad away, not 2 pi.
        assert_eq!(
            ekf.fuse_heading(-std::f64::consts::PI + 0.001, 13.6e-6),
            Fusion::Fused
        );
        let psi = ekf.state()[st::PSI];
        // Still next to +-pi, not pulled through zero.
        assert!(psi.abs() > std::f64::consts::PI - 0.002, "{psi}");
    }

    #[test]
    fn sog_cog_is_velocity_over_ground_and_slow_course_is_ignored() {
        // Without the current (the seed's filter) SOG/COG becomes body
        // velocity through beta = chi - psi.
        let mut ekf = at_rest_with(EkfConfig::seed(), 0.2);
        let psi = ekf.state()[st::PSI];
        for _ in 0..20 {
            ekf.fuse_sog_cog(1.0, psi + 0.1, 0.01, 0.0);
        }
        let x = ekf.state();
        assert!((x[st::U] - 0.1f64.cos()).abs() < 0.02, "{}", x[st::U]);
        assert!((x[st::V] - 0.1f64.sin()).abs() < 0.02, "{}", x[st::V]);
        assert_eq!(ekf.current(), [0.0, 0.0]);
        // With it, the same measurements are shared between the hull's
        // velocity and the current, and together they explain them.
        let mut ekf = ekf_at_rest();
        for _ in 0..20 {
            ekf.fuse_sog_cog(1.0, psi + 0.1, 0.01, 0.0);
        }
        let [vn, ve] = ekf.ned_velocity();
        assert!((vn - (psi + 0.1).cos()).abs() < 0.02, "{vn}");
        assert!((ve - (psi + 0.1).sin()).abs() < 0.02, "{ve}");
        assert!(ekf.current()[0].abs() > 0.05, "{:?}", ekf.current());
        // At 0.1 m/s a course at right angles says nothing about the direction.
        let mut ekf = converged();
        ekf.fuse_sog_cog(0.1, psi + 1.5, 0.01, 0.0);
        assert!(ekf.state()[st::V].abs() < 0.01);
        assert!(ekf.current()[1].abs() < 0.01, "{:?}", ekf.current());
    }

    #[test]
    fn an_old_velocity_fix_is_carried_forward_through_the_turn() {
        let mut ekf = ekf_at_rest();
        ekf.x[st::U] = 1.0;
        ekf.x[st::R] = 0.3;
        ekf.x[st::U_DOT] = 0.0;
        ekf.x[st::V_DOT] = 0.0;
        let now = ekf.ned_velocity();
        let a = ekf.ned_acceleration();
        // Turning at 0.3 rad/s at 1 m/s: 0.3 m/s^2 to starboard.
        assert!((a[0].hypot(a[1]) - 0.3).abs() < 1e-12);
        // What the GPS measured 0.1 s ago, delivered now.
        let then = [now[0] - 0.1 * a[0], now[1] - 0.1 * a[1]];
        let (sog, cog) = (then[0].hypot(then[1]), then[1].atan2(then[0]));
        let mut carried = ekf.clone();
        carried.fuse_sog_cog(sog, cog, 0.2, 0.1);
        let innov = carried.stats(Group::Velocity).innovation;
        assert!(innov[0].hypot(innov[1]) < 1e-12, "{innov:?}");
        // Taken as current, it would be 0.03 m/s off.
        let mut fresh = ekf.clone();
        fresh.fuse_sog_cog(sog, cog, 0.2, 0.0);
        let innov = fresh.stats(Group::Velocity).innovation;
        assert!((innov[0].hypot(innov[1]) - 0.03).abs() < 1e-9, "{innov:?}");
    }

    /// A hull at rest in the water drifting with `current` for `seconds`:
    /// GPS at 5 Hz with the seed's noise, heading and accelerometer at 20 Hz.
    /// Returns the filter and the true position at the end.
    fn drift(cfg: EkfConfig, current: [f64; 2], seconds: f64, seed: u64) -> (Ekf, [f64; 2]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pos_n = Normal::new(0.0, 3f64.sqrt()).unwrap();
        let vel_n = Normal::new(0.0, 0.2f64.sqrt()).unwrap();
        // A still hull: its velocity through the water is known to be small.
        let mut ekf = at_rest_with(cfg, 0.01);
        let steps = (seconds / 0.05) as usize;
        let mut truth = [0.0, 0.0];
        for k in 1..=steps {
            let t = k as f64 * 0.05;
            truth = [current[0] * t, current[1] * t];
            ekf.predict(t);
            ekf.fuse_heading(0.3, 13.6e-6);
            ekf.fuse_accel([0.0, 0.0], 0.00033);
            if k % 4 == 0 {
                let z = [
                    truth[0] + pos_n.sample(&mut rng),
                    truth[1] + pos_n.sample(&mut rng),
                ];
                ekf.fuse_position(z, 3.0);
                let (vn, ve) = (
                    current[0] + vel_n.sample(&mut rng),
                    current[1] + vel_n.sample(&mut rng),
                );
                ekf.fuse_sog_cog(vn.hypot(ve), ve.atan2(vn), 0.2, 0.0);
            }
        }
        (ekf, truth)
    }

    #[test]
    fn a_steady_current_is_learned_and_the_position_does_not_trail() {
        let current = [0.1, 0.3];
        let (mut lag_seed, mut lag_now) = (0.0, 0.0);
        for seed in 0..5 {
            let (ekf, truth) = drift(EkfConfig::default(), current, 120.0, seed);
            let c = ekf.current();
            assert!(
                (c[0] - current[0]).abs() < 0.05 && (c[1] - current[1]).abs() < 0.05,
                "seed {seed}: current {c:?}"
            );
            let x = ekf.state();
            lag_now += (x[st::Y] - truth[1]) / 5.0;
            assert!(is_positive_definite(ekf.covariance()));
            // The seed's filter has no current: its position trails the drift.
            let (old, truth) = drift(EkfConfig::seed(), current, 120.0, seed);
            assert_eq!(old.current(), [0.0, 0.0]);
            lag_seed += (old.state()[st::Y] - truth[1]) / 5.0;
        }
        assert!(lag_now.abs() < 0.3, "mean lag {lag_now:.3} m");
        assert!(
            lag_seed < -0.5,
            "the seed's filter trails by {lag_seed:.3} m"
        );
    }

    #[test]
    fn current_states_leave_the_rest_of_the_filter_alone_in_still_water() {
        let (ekf, _) = drift(EkfConfig::default(), [0.0, 0.0], 120.0, 7);
        let c = ekf.current();
        assert!(c[0].hypot(c[1]) < 0.05, "{c:?}");
        assert!(ekf.state()[st::U].abs() < 0.05);
    }

    #[test]
    fn correction_after_an_outage_is_limited_per_fix() {
        let mut ekf = converged();
        let t0 = ekf.time();
        ekf.predict(t0 + 30.0);
        let x0 = ekf.state()[st::X];
        assert_eq!(ekf.fuse_position([x0 + 3.0, 0.0], 3.0), Fusion::Blended);
        let step = ekf.state()[st::X] - x0;
        assert!(step > 0.3 && step <= 0.5 + 1e-6, "step {step}");
        // Repeated fixes converge onto the GPS.
        for k in 1..=50 {
            ekf.predict(t0 + 30.0 + k as f64 * 0.2);
            ekf.fuse_position([x0 + 3.0, 0.0], 3.0);
        }
        assert!((ekf.state()[st::X] - x0 - 3.0).abs() < 1.0);
    }
}
