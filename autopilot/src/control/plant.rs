//! What the controllers know about the boat, taken from [`VesselModel`]: the
//! surge and yaw rows of the seed's model (SPEC section 2), the
//! main-propeller columns of its thrust matrix T, the propellers' force
//! limits and the bollard-pull map from force to PWM (SPEC section 3).
//!
//! The controllers use these numbers for feed-forward and allocation only;
//! the feedback terms make up for what the decoupled rows leave out (the
//! sway-yaw coupling, the neglected added mass).

use crate::model::{BollardMap, VesselModel};
use crate::sensors::thruster::{MAIN_PORT, MAIN_STARBOARD};

/// The surge-yaw model the controllers are built on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Mass m = M_RB(0,0), kg.
    pub mass_kg: f64,
    /// Linear surge damping X_u = D(0,0), N s/m.
    pub surge_damping: f64,
    /// Yaw inertia I_z = M_RB(4,4), kg m^2.
    pub yaw_inertia: f64,
    /// Linear yaw damping N_r = D(4,4), N m s/rad.
    pub yaw_damping: f64,
    /// The main-propeller columns of T, `[starboard, port]` per row of
    /// `[X, Y, K, M, N]`.
    pub t_mains: [[f64; 2]; 5],
    /// Largest forward force of one main propeller, N.
    pub f_max_n: f64,
    /// Largest backward force of one main propeller, N, as a negative number.
    pub f_min_n: f64,
    pub bollard: BollardMap,
}

impl Plant {
    pub fn from_model(m: &VesselModel) -> Self {
        let s = &m.thrusters[MAIN_STARBOARD];
        let p = &m.thrusters[MAIN_PORT];
        Self {
            mass_kg: m.m[0][0],
            surge_damping: m.d[0][0],
            yaw_inertia: m.m[4][4],
            yaw_damping: m.d[4][4],
            t_mains: m.t_matrix_mains(),
            f_max_n: s.max_forward_n.min(p.max_forward_n),
            f_min_n: -s.max_backward_n.min(p.max_backward_n),
            bollard: m.bollard,
        }
    }

    /// The seed's AAUSHIP.
    pub fn aauship() -> Self {
        Self::from_model(&VesselModel::aauship())
    }

    /// Surge force per newton of common thrust on both propellers (a in
    /// `X = a (F_s + F_p)`).
    pub fn x_per_n(&self) -> f64 {
        0.5 * (self.t_mains[0][0] + self.t_mains[0][1])
    }

    /// Yaw moment per newton of differential thrust (b in
    /// `N = b (F_p - F_s)`), m.
    pub fn n_per_n(&self) -> f64 {
        0.5 * (self.t_mains[4][1] - self.t_mains[4][0])
    }

    /// The largest yaw moment the mains can give with no surge force, N m.
    pub fn yaw_authority_nm(&self) -> f64 {
        self.n_per_n() * (self.f_max_n - self.f_min_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_numbers() {
        let p = Plant::aauship();
        assert!((p.x_per_n() - 0.9946).abs() < 1e-4);
        assert!((p.n_per_n() - 0.0497).abs() < 1e-4);
        assert_eq!(p.mass_kg, 13.0);
        // SPEC: 1 N on each propeller gives 0.70 m/s steady surge.
        let u = 2.0 * p.x_per_n() / p.surge_damping;
        assert!((u - 0.70).abs() < 0.01);
    }
}
