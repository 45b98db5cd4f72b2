//! The vessel model as the autopilot knows it: the seed's 5-DOF linear model
//! `M_RB nu_dot + D nu + G eta = tau` (sec. 5.4, app. A), the thruster
//! geometry that builds the allocation matrix `T` (eq. 6.33-6.35) and the
//! bollard-pull map from PWM to force (app. B).
//!
//! Plain data: the simulator builds its plant from it, the estimator and the
//! controllers build their internal models from it. DOF order everywhere is
//! `[surge, sway, roll, pitch, yaw]`: velocities `nu = [u, v, p, q, r]` (m/s,
//! rad/s), positions `eta = [x, y, phi, theta, psi]` (m, rad), generalised
//! forces `tau = [X, Y, K, M, N]` (N, N m).
//!
//! Thrust limits. The bollard fits reach 43 N for both mains at PWM 255, but
//! the linear surge damping `X_u = 2.86 kg/s` would turn that into 15 m/s, far
//! outside the model's valid range `|u| < 2 m/s`. So each main propeller is
//! limited to [`MAIN_FORWARD_LIMIT_N`] forward (steady surge at full forward
//! command 1.84 m/s) and [`MAIN_BACKWARD_LIMIT_N`] backward (-1.04 m/s). The
//! map reaches these limits at PWM 117 forward and 90 backward; any larger
//! command gives the limit force.

use nalgebra::SMatrix;
use serde::{Deserialize, Serialize};

/// Number of degrees of freedom of the model.
pub const DOF: usize = 5;
/// Number of thrusters, in the order of [`crate::sensors::thruster`].
pub const THRUSTERS: usize = 4;

/// A 5x5 matrix in row-major plain arrays (`m[row][col]`).
pub type Mat5 = [[f64; DOF]; DOF];
/// A 5x5 nalgebra matrix.
pub type Matrix5 = SMatrix<f64, DOF, DOF>;

/// Per-propeller forward force limit of a main propeller, N.
pub const MAIN_FORWARD_LIMIT_N: f64 = 2.65;
/// Per-propeller backward force limit of a main propeller, N (magnitude).
pub const MAIN_BACKWARD_LIMIT_N: f64 = 1.5;
/// Bow thruster force limit either way, N. The seed measured no bow thruster;
/// it calls them too weak for path following, so a small value is assumed.
pub const BOW_LIMIT_N: f64 = 0.5;
/// Gravity used by the seed (sec. 6.2), m/s^2.
pub const GRAVITY: f64 = 9.82;

/// What a thruster is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrusterKind {
    /// A transverse tunnel thruster at the bow (F1, F2): pushes to starboard.
    Bow,
    /// A main propeller at the stern (F3, F4): pushes forward.
    Main,
}

/// One thruster: where it sits, which way it pushes, and how hard it may.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thruster {
    pub kind: ThrusterKind,
    /// Point of application `[x, y, z]` in the body frame (FRD), m, from the
    /// origin of the model (sec. 6.7).
    pub arm_m: [f64; 3],
    /// Unit vector in the body frame of the force a positive command makes.
    /// The mains are tilted down by `alpha = atan(0.05 / 0.48)` in pitch,
    /// which is where the seed's `T` gets its 0.9946 and its pitch moment.
    pub direction: [f64; 3],
    /// Largest force along `direction`, N.
    pub max_forward_n: f64,
    /// Largest force against `direction`, N (a positive magnitude).
    pub max_backward_n: f64,
}

impl Thruster {
    /// Clamps a signed force to this thruster's limits, N. NaN gives 0.
    pub fn clamp_force(&self, force_n: f64) -> f64 {
        if force_n.is_nan() {
            return 0.0;
        }
        force_n.clamp(-self.max_backward_n, self.max_forward_n)
    }

    /// The generalised force `[X, Y, K, M, N]` of one newton of thrust: the
    /// force's surge and sway components and the moment `arm x direction`.
    pub fn unit_tau(&self) -> [f64; DOF] {
        let r = self.arm_m;
        let f = self.direction;
        [
            f[0],
            f[1],
            r[1] * f[2] - r[2] * f[1],
            r[2] * f[0] - r[0] * f[2],
            r[0] * f[1] - r[1] * f[0],
        ]
    }
}

/// A first-order fit `force = slope * pwm + offset` of the bollard pull, with
/// `pwm` the magnitude of the command (0..255) and `force` in N.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BollardFit {
    /// N per PWM count.
    pub slope: f64,
    /// N (negative: the fit crosses zero at the end of the dead band).
    pub offset: f64,
}

impl BollardFit {
    /// PWM magnitude below which the fit gives no force (the dead band).
    pub fn dead_band_pwm(&self) -> f64 {
        (-self.offset / self.slope).max(0.0)
    }
}

/// The PWM-to-force map of the seed's bollard-pull tests (app. B, table B.2).
///
/// Interpretation: the seed measured BOTH main propellers pulling together
/// with the same command, so the fit is the force of `propellers_in_fit`
/// propellers; one propeller gives that force divided by `propellers_in_fit`.
/// Below the dead band (fit below zero) the propeller gives no force. The same
/// map is used for the bow thrusters (none was measured), before their limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BollardMap {
    /// Positive PWM (forward).
    pub forward: BollardFit,
    /// Negative PWM (backward), fitted on the PWM magnitude.
    pub backward: BollardFit,
    /// How many propellers pulled together in the fit (2 for the seed).
    pub propellers_in_fit: u32,
}

impl BollardMap {
    /// Signed force of one propeller, N, for a signed PWM command (before any
    /// thruster limit). NaN gives 0. The magnitude is capped at PWM 255.
    pub fn pwm_to_force(&self, pwm: f64) -> f64 {
        if pwm.is_nan() || pwm == 0.0 {
            return 0.0;
        }
        let x = pwm.abs().min(crate::sensors::ActuatorCommand::PWM_MAX);
        let n = f64::from(self.propellers_in_fit.max(1));
        if pwm > 0.0 {
            (self.forward.slope * x + self.forward.offset).max(0.0) / n
        } else {
            -(self.backward.slope * x + self.backward.offset).max(0.0) / n
        }
    }

    /// Signed PWM command that makes one propeller give `force_n` N: the
    /// inverse of [`Self::pwm_to_force`] outside the dead band. Zero force gives
    /// PWM 0; any non-zero force needs at least the dead-band PWM (the map
    /// jumps there). The result is clamped to +-255. NaN gives 0.
    pub fn force_to_pwm(&self, force_n: f64) -> f64 {
        if force_n.is_nan() || force_n == 0.0 {
            return 0.0;
        }
        let n = f64::from(self.propellers_in_fit.max(1));
        let max = crate::sensors::ActuatorCommand::PWM_MAX;
        if force_n > 0.0 {
            ((force_n * n - self.forward.offset) / self.forward.slope).clamp(0.0, max)
        } else {
            -((-force_n * n - self.backward.offset) / self.backward.slope).clamp(0.0, max)
        }
    }
}

/// The vessel's rigid-body, damping and restoring matrices, thrusters and
/// bollard map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselModel {
    /// Rigid-body mass matrix `M_RB` (eq. 5.21), kg and kg m^2 (kg m in the
    /// coupling terms). Added mass is neglected as in the seed.
    pub m: Mat5,
    /// Linear damping `D` (eq. 5.22): kg/s, kg m/s, kg m^2/s.
    pub d: Mat5,
    /// Restoring matrix `G` (table A.4): N m/rad on roll and pitch, zero on the
    /// free states x, y, psi.
    pub g: Mat5,
    /// Thrusters in the order of [`crate::sensors::thruster`]:
    /// bow fore, bow aft, main starboard, main port.
    pub thrusters: [Thruster; THRUSTERS],
    pub bollard: BollardMap,
    /// Largest surge speed at which the linear model holds, m/s (sec. 5.3: 2).
    pub valid_surge_mps: f64,
}

/// Why a model was refused: the field and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field `{field}`: {reason}")]
pub struct ModelError {
    /// Path of the bad field, e.g. `m[2][3]` or `thrusters[1].direction`.
    pub field: String,
    pub reason: String,
}

impl ModelError {
    fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl VesselModel {
    /// The seed's AAUSHIP, SPEC sections 2 and 3.
    pub fn aauship() -> Self {
        let alpha = (0.05f64 / 0.48).atan();
        let main_dir = [alpha.cos(), 0.0, alpha.sin()];
        let bow = |x: f64| Thruster {
            kind: ThrusterKind::Bow,
            arm_m: [x, 0.0, 0.05],
            direction: [0.0, 1.0, 0.0],
            max_forward_n: BOW_LIMIT_N,
            max_backward_n: BOW_LIMIT_N,
        };
        let main = |y: f64| Thruster {
            kind: ThrusterKind::Main,
            arm_m: [-0.48, y, 0.05],
            direction: main_dir,
            max_forward_n: MAIN_FORWARD_LIMIT_N,
            max_backward_n: MAIN_BACKWARD_LIMIT_N,
        };
        Self {
            m: [
                [13.0, 0.0, 0.0, -0.39, 0.0],
                [0.0, 13.0, 0.39, 0.0, -0.39],
                [0.0, 0.39, 0.06541, -0.01260, -0.05359],
                [-0.39, 0.0, -0.01260, 1.08921, -0.00108],
                [0.0, -0.39, -0.05359, -0.00108, 1.10675],
            ],
            d: [
                [2.86, 0.0, 0.0, 0.0, 0.0],
                [0.0, 32.5, -0.00503, 0.0, 0.09263],
                [0.0, -0.975, 0.1094, 0.0, 0.01273],
                [0.0, 0.0, 0.0, 7.2030, 0.0],
                [0.0, 0.975, -0.00069, 0.0, 0.26285],
            ],
            g: [
                [0.0; 5],
                [0.0; 5],
                [0.0, 0.0, 6.9736, 0.0, 0.0],
                [0.0, 0.0, 0.0, 131.8316, 0.0],
                [0.0; 5],
            ],
            thrusters: [bow(0.41), bow(-0.18), main(0.05), main(-0.05)],
            bollard: BollardMap {
                forward: BollardFit {
                    slope: 0.2746,
                    offset: -26.84,
                },
                backward: BollardFit {
                    slope: 0.1152,
                    offset: -7.318,
                },
                propellers_in_fit: 2,
            },
            valid_surge_mps: 2.0,
        }
    }

    /// `M_RB` as an nalgebra matrix. The caller inverts it once and keeps it.
    pub fn mass_matrix(&self) -> Matrix5 {
        mat5(&self.m)
    }

    /// `D` as an nalgebra matrix.
    pub fn damping_matrix(&self) -> Matrix5 {
        mat5(&self.d)
    }

    /// `G` as an nalgebra matrix.
    pub fn restoring_matrix(&self) -> Matrix5 {
        mat5(&self.g)
    }

    /// The allocation matrix for all four thrusters (eq. 6.33): `tau = T f`,
    /// rows `[X, Y, K, M, N]`, columns `[F1, F2, F3, F4]` in N.
    pub fn t_matrix_all(&self) -> [[f64; THRUSTERS]; DOF] {
        let mut t = [[0.0; THRUSTERS]; DOF];
        for (j, th) in self.thrusters.iter().enumerate() {
            for (i, v) in th.unit_tau().into_iter().enumerate() {
                t[i][j] = v;
            }
        }
        t
    }

    /// The allocation matrix of the two main propellers (eq. 6.35), columns
    /// `[F3 (starboard), F4 (port)]`.
    pub fn t_matrix_mains(&self) -> [[f64; 2]; DOF] {
        use crate::sensors::thruster::{MAIN_PORT, MAIN_STARBOARD};
        let all = self.t_matrix_all();
        let mut t = [[0.0; 2]; DOF];
        for (row, all_row) in t.iter_mut().zip(all.iter()) {
            *row = [all_row[MAIN_STARBOARD], all_row[MAIN_PORT]];
        }
        t
    }

    /// Generalised force `tau` (N, N m) of the four thruster forces (N).
    pub fn tau_from_forces(&self, forces_n: &[f64; THRUSTERS]) -> [f64; DOF] {
        let t = self.t_matrix_all();
        let mut tau = [0.0; DOF];
        for (ti, row) in tau.iter_mut().zip(t.iter()) {
            *ti = row.iter().zip(forces_n).map(|(a, f)| a * f).sum();
        }
        tau
    }

    /// Signed force of one propeller for a signed PWM, N, before its limit.
    pub fn pwm_to_force(&self, pwm: f64) -> f64 {
        self.bollard.pwm_to_force(pwm)
    }

    /// Signed PWM for a signed force of one propeller, N.
    pub fn force_to_pwm(&self, force_n: f64) -> f64 {
        self.bollard.force_to_pwm(force_n)
    }

    /// The force thruster `i` gives for a signed PWM: the bollard map, then
    /// the thruster's limits, N.
    pub fn thruster_force(&self, i: usize, pwm: f64) -> f64 {
        self.thrusters[i].clamp_force(self.bollard.pwm_to_force(pwm))
    }

    /// Steady surge speed, m/s, with both mains giving `force_n` each and the
    /// boat going straight: `X / D[0][0]` (the sway/yaw coupling vanishes for
    /// equal forces).
    pub fn steady_surge_mps(&self, force_n: f64) -> f64 {
        let t = self.t_matrix_mains();
        (t[0][0] + t[0][1]) * force_n / self.d[0][0]
    }

    /// Steady surge at full forward command on both mains, m/s.
    pub fn full_ahead_surge_mps(&self) -> f64 {
        use crate::sensors::thruster::{MAIN_PORT, MAIN_STARBOARD};
        let mut f = [0.0; THRUSTERS];
        f[MAIN_STARBOARD] = self.thruster_force(MAIN_STARBOARD, 255.0);
        f[MAIN_PORT] = self.thruster_force(MAIN_PORT, 255.0);
        self.tau_from_forces(&f)[0] / self.d[0][0]
    }

    /// Checks that the model is physically usable; the error names the field.
    ///
    /// Requires: every number finite; `M` symmetric (to 1e-9 relative) and
    /// positive definite; `D` with positive diagonal; `G` with non-negative
    /// diagonal and zero off-diagonal; unit thruster directions; positive
    /// limits; positive bollard slopes; at least one propeller in the fit.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (name, mat) in [("m", &self.m), ("d", &self.d), ("g", &self.g)] {
            for (i, row) in mat.iter().enumerate() {
                for (j, v) in row.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(ModelError::new(
                            format!("{name}[{i}][{j}]"),
                            "not a finite number",
                        ));
                    }
                }
            }
        }
        let scale = self.m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        for i in 0..DOF {
            for j in (i + 1)..DOF {
                if (self.m[i][j] - self.m[j][i]).abs() > 1e-9 * scale.max(1.0) {
                    return Err(ModelError::new(
                        format!("m[{i}][{j}]"),
                        format!(
                            "mass matrix must be symmetric: {} vs m[{j}][{i}] = {}",
                            self.m[i][j], self.m[j][i]
                        ),
                    ));
                }
            }
        }
        if self.mass_matrix().cholesky().is_none() {
            return Err(ModelError::new("m", "mass matrix is not positive definite"));
        }
        for i in 0..DOF {
            if self.d[i][i] <= 0.0 {
                return Err(ModelError::new(
                    format!("d[{i}][{i}]"),
                    format!("damping must be positive, got {}", self.d[i][i]),
                ));
            }
            for j in 0..DOF {
                let v = self.g[i][j];
                if i == j && v < 0.0 {
                    return Err(ModelError::new(
                        format!("g[{i}][{i}]"),
                        format!("restoring coefficient must be >= 0, got {v}"),
                    ));
                }
                if i != j && v != 0.0 {
                    return Err(ModelError::new(
                        format!("g[{i}][{j}]"),
                        "restoring matrix must be diagonal",
                    ));
                }
            }
        }
        for (k, th) in self.thrusters.iter().enumerate() {
            let f = |s: &str| format!("thrusters[{k}].{s}");
            if th.arm_m.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::new(f("arm_m"), "not finite"));
            }
            let n = th.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !n.is_finite() || (n - 1.0).abs() > 1e-6 {
                return Err(ModelError::new(
                    f("direction"),
                    format!("must be a unit vector, length is {n}"),
                ));
            }
            for (name, v) in [
                ("max_forward_n", th.max_forward_n),
                ("max_backward_n", th.max_backward_n),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ModelError::new(
                        f(name),
                        format!("must be a positive force in N, got {v}"),
                    ));
                }
            }
        }
        for (name, fit) in [
            ("bollard.forward", self.bollard.forward),
            ("bollard.backward", self.bollard.backward),
        ] {
            if !(fit.slope.is_finite() && fit.slope > 0.0) {
                return Err(ModelError::new(
                    format!("{name}.slope"),
                    format!("must be positive N per PWM, got {}", fit.slope),
                ));
            }
            if !fit.offset.is_finite() {
                return Err(ModelError::new(format!("{name}.offset"), "not finite"));
            }
        }
        if self.bollard.propellers_in_fit == 0 {
            return Err(ModelError::new(
                "bollard.propellers_in_fit",
                "must be at least 1",
            ));
        }
        if !(self.valid_surge_mps.is_finite() && self.valid_surge_mps > 0.0) {
            return Err(ModelError::new(
                "valid_surge_mps",
                format!("must be a positive speed, got {}", self.valid_surge_mps),
            ));
        }
        Ok(())
    }
}

/// Plain row-major array to nalgebra.
pub fn mat5(a: &Mat5) -> Matrix5 {
    Matrix5::from_fn(|i, j| a[i][j])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::thruster::*;

    #[test]
    fn seed_model_is_valid() {
        VesselModel::aauship().validate().unwrap();
    }

    #[test]
    fn allocation_matches_the_seed_t() {
        let t = VesselModel::aauship().t_matrix_mains();
        let seed = [
            [0.9946, 0.9946],
            [0.0, 0.0],
            [0.0052, -0.0052],
            [0.0995, 0.0995],
            [-0.0497, 0.0497],
        ];
        for i in 0..DOF {
            for j in 0..2 {
                assert!(
                    (t[i][j] - seed[i][j]).abs() < 5e-5,
                    "T[{i}][{j}] = {}",
                    t[i][j]
                );
            }
        }
        let all = VesselModel::aauship().t_matrix_all();
        let seed_bow = [
            [0.0, 0.0],
            [1.0, 1.0],
            [-0.05, -0.05],
            [0.0, 0.0],
            [0.41, -0.18],
        ];
        for i in 0..DOF {
            assert!((all[i][BOW_FORE] - seed_bow[i][0]).abs() < 1e-12);
            assert!((all[i][BOW_AFT] - seed_bow[i][1]).abs() < 1e-12);
        }
    }

    #[test]
    fn one_newton_each_gives_the_seeds_surge_speed() {
        let u = VesselModel::aauship().steady_surge_mps(1.0);
        assert!((u - 0.70).abs() < 0.01, "u = {u}");
    }

    #[test]
    fn full_command_stays_in_the_valid_range() {
        let m = VesselModel::aauship();
        let u = m.full_ahead_surge_mps();
        assert!(u > 1.8 && u < 1.9 && u < m.valid_surge_mps, "u = {u}");
    }

    #[test]
    fn bollard_map_is_per_propeller_with_a_dead_band() {
        let b = VesselModel::aauship().bollard;
        // Both propellers at PWM 200 pull 0.2746*200 - 26.84 = 28.08 N together.
        assert!((b.pwm_to_force(200.0) - 14.04).abs() < 1e-9);
        assert!((b.pwm_to_force(-100.0) + (11.52 - 7.318) / 2.0).abs() < 1e-9);
        assert_eq!(b.pwm_to_force(90.0), 0.0);
        assert_eq!(b.pwm_to_force(-60.0), 0.0);
        assert_eq!(b.pwm_to_force(f64::NAN), 0.0);
        assert!((b.forward.dead_band_pwm() - 97.742).abs() < 1e-3);
        for f in [0.3, 1.0, 2.65, -0.4, -1.5] {
            let pwm = b.force_to_pwm(f);
            assert!((b.pwm_to_force(pwm) - f).abs() < 1e-9, "f {f} pwm {pwm}");
        }
        assert_eq!(b.force_to_pwm(0.0), 0.0);
        assert_eq!(b.force_to_pwm(1e6), 255.0);
    }

    #[test]
    fn limits_clip_the_force() {
        let m = VesselModel::aauship();
        assert_eq!(m.thruster_force(MAIN_PORT, 255.0), MAIN_FORWARD_LIMIT_N);
        assert_eq!(m.thruster_force(MAIN_PORT, -255.0), -MAIN_BACKWARD_LIMIT_N);
        assert_eq!(m.thruster_force(BOW_FORE, 255.0), BOW_LIMIT_N);
    }

    #[test]
    fn validate_names_the_bad_field() {
        let mut m = VesselModel::aauship();
        m.m[1][2] = 0.5;
        assert_eq!(m.validate().unwrap_err().field, "m[1][2]");
        let mut m = VesselModel::aauship();
        m.d[3][3] = -1.0;
        assert_eq!(m.validate().unwrap_err().field, "d[3][3]");
        let mut m = VesselModel::aauship();
        m.thrusters[2].direction = [1.0, 1.0, 0.0];
        assert_eq!(m.validate().unwrap_err().field, "thrusters[2].direction");
        let mut m = VesselModel::aauship();
        m.g[0][0] = f64::NAN;
        assert_eq!(m.validate().unwrap_err().field, "g[0][0]");
        let mut m = VesselModel::aauship();
        m.m[0][0] = -13.0;
        assert_eq!(m.validate().unwrap_err().field, "m");
    }
}
