//! From a desired surge force X and yaw moment N to the two main propellers,
//! through the main-propeller columns of T (SPEC section 3):
//!
//! ```text
//! X = a (F_s + F_p)        a = T(0,2) = 0.9946
//! N = b (F_p - F_s)        b = T(4,3) = 0.0497 m
//! (the remaining rows of tau follow from the full T)
//! ```
//!
//! so `F = c -+ d` with the common part `c = X / 2a` and the differential part
//! `d = N / 2b`. When a propeller would saturate the common part is given up
//! first: steering matters more than speed for staying on a line. Only when
//! even `c` at mid-range cannot fit `d` is the yaw moment itself reduced.

use super::plant::Plant;
use crate::sensors::ActuatorCommand;

/// What the allocation could not deliver; the controllers freeze their
/// integrators in the direction of a saturation (anti-windup).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Saturation {
    /// Sign of the surge force that was cut (+1 wanted more forward force
    /// than it got, -1 more backward, 0 none).
    pub surge: i8,
    /// Sign of the yaw moment that was cut, as for `surge`.
    pub yaw: i8,
}

/// The result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Starboard and port propeller forces, N.
    pub force_starboard_n: f64,
    pub force_port_n: f64,
    /// The generalised force actually commanded, `[X, Y, K, M, N]` (for the
    /// estimator's input `tau`).
    pub tau: [f64; 5],
    pub command: ActuatorCommand,
    pub saturation: Saturation,
}

fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// Allocates `x_n` (N) and `n_nm` (N m) to the main propellers of `plant`.
/// Non-finite demands are treated as zero.
pub fn allocate(plant: &Plant, x_n: f64, n_nm: f64) -> Allocation {
    let x_n = if x_n.is_finite() { x_n } else { 0.0 };
    let n_nm = if n_nm.is_finite() { n_nm } else { 0.0 };
    let f_max = plant.f_max_n;
    let f_min = plant.f_min_n;
    let a = plant.x_per_n();
    let b = plant.n_per_n();

    let c_want = x_n / (2.0 * a);
    let d_want = n_nm / (2.0 * b);
    let d_max = 0.5 * (f_max - f_min);
    let d = d_want.clamp(-d_max, d_max);
    // The common part must keep both c - |d| and c + |d| inside [f_min, f_max].
    let c_lo = f_min + d.abs();
    let c_hi = f_max - d.abs();
    let c = c_want.clamp(c_lo, c_hi.max(c_lo));

    let f_s = c - d;
    let f_p = c + d;
    let t = &plant.t_mains;
    let tau = std::array::from_fn(|row| t[row][0] * f_s + t[row][1] * f_p);
    let command = ActuatorCommand::mains(
        plant.bollard.force_to_pwm(f_s),
        plant.bollard.force_to_pwm(f_p),
    );
    Allocation {
        force_starboard_n: f_s,
        force_port_n: f_p,
        tau,
        command,
        saturation: Saturation {
            surge: sign(c_want - c),
            yaw: sign(d_want - d),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> Plant {
        Plant::aauship()
    }

    #[test]
    fn unsaturated_demand_is_met_exactly() {
        let a = allocate(&plant(), 2.86, 0.05);
        assert!((a.tau[0] - 2.86).abs() < 1e-12);
        assert!((a.tau[4] - 0.05).abs() < 1e-12);
        assert_eq!(a.saturation, Saturation::default());
        // Positive N (turn to starboard) pushes the port propeller harder.
        assert!(a.force_port_n > a.force_starboard_n);
    }

    #[test]
    fn full_surge_keeps_the_yaw_moment() {
        // 8 N of surge is more than both propellers give; the yaw moment
        // must still be delivered in full by lowering the common part.
        let p = plant();
        let a = allocate(&p, 8.0, 0.1);
        assert!((a.tau[4] - 0.1).abs() < 1e-12);
        assert!(a.tau[0] < 8.0);
        assert_eq!(a.saturation.surge, 1);
        assert_eq!(a.saturation.yaw, 0);
        let f_max = p.f_max_n;
        assert!((a.force_port_n - f_max).abs() < 1e-9);
    }

    #[test]
    fn yaw_beyond_authority_is_cut_and_flagged() {
        let p = plant();
        let a = allocate(&p, 0.0, -100.0);
        assert_eq!(a.saturation.yaw, -1);
        assert!((a.tau[4] + p.yaw_authority_nm()).abs() < 1e-9);
        assert!(a.force_starboard_n <= p.f_max_n + 1e-12);
        assert!(a.force_port_n >= p.f_min_n - 1e-12);
    }

    #[test]
    fn zero_and_nan_demands_stop_the_propellers() {
        for (x, n) in [(0.0, 0.0), (f64::NAN, f64::INFINITY)] {
            let a = allocate(&plant(), x, n);
            assert_eq!(a.command.pwm, [0.0; 4]);
        }
    }
}
