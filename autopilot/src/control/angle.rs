//! Wrap-safe angle arithmetic. Every heading error in the controllers goes
//! through [`diff`], so that 359 deg and 1 deg are 2 deg apart, not 358.

use std::f64::consts::{PI, TAU};

/// An angle wrapped to `(-pi, pi]`, rad. NaN stays NaN.
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

/// An angle wrapped to `[0, 2pi)`, rad (a compass course).
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    // rem_euclid can round up to exactly TAU for tiny negative inputs.
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// The shortest signed rotation from `from` to `to`, rad, in `(-pi, pi]`.
pub fn diff(to: f64, from: f64) -> f64 {
    wrap_pi(to - from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_across_north() {
        let d = diff(1f64.to_radians(), 359f64.to_radians());
        assert!((d - 2f64.to_radians()).abs() < 1e-12);
        let d = diff(359f64.to_radians(), 1f64.to_radians());
        assert!((d + 2f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn wrap_ranges() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_2pi(-0.5) - (TAU - 0.5)).abs() < 1e-12);
        assert_eq!(wrap_2pi(-1e-300), 0.0);
        assert!(wrap_pi(f64::NAN).is_nan());
    }
}
