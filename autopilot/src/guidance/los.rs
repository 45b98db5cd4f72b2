//! Line-of-sight path following between two waypoints (SPEC section 7, the
//! seed's sec. 4.1.1), and its integral form (ILOS, Borhaug, Pavlov and
//! Pettersen 2008; Fossen, Handbook of Marine Craft, 2nd ed., sec. 12.4) that
//! cancels the steady drift of a current.
//!
//! Path frame: the path angle `psi_p` points from `from` to `to`; the
//! along-track distance `s` and the cross-track error `e` (positive when the
//! boat is to starboard of the path) are
//! `[s, e] = R(psi_p)^T (p - from)`.
//!
//! Plain LOS: `psi_d = psi_p + atan(-e / Delta)`.
//! ILOS: `psi_d = psi_p - atan((e + sigma y_int) / Delta)` with
//! `y_int_dot = Delta e / (Delta^2 + (e + sigma y_int)^2)`. In steady state
//! `sigma y_int / Delta` is the tangent of the crab angle the current needs.
//!
//! With the current known (the navigator estimates it), the LOS angle is
//! taken as the desired course over ground and the heading crabs into the
//! current by [`current_crab`]: no integral to wind up, and the crab is right
//! from the first metre of a line and through the turns.

use nalgebra::Vector2;

/// Position of the boat relative to a straight path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathErrors {
    /// Path angle from north, rad.
    pub psi_p: f64,
    /// Along-track distance from `from`, m.
    pub along_m: f64,
    /// Cross-track error, m, positive to starboard of the path.
    pub xtrack_m: f64,
    /// Path length, m.
    pub length_m: f64,
}

/// The boat's position `p` (north, east m) against the path `from -> to`.
/// A path shorter than a millimetre has no direction: its angle is taken
/// as the bearing from `from` to the boat, so that `e` is zero.
pub fn path_errors(from: Vector2<f64>, to: Vector2<f64>, p: Vector2<f64>) -> PathErrors {
    let d = to - from;
    let length_m = d.norm();
    let rel = p - from;
    let psi_p = if length_m > 1e-3 {
        d.y.atan2(d.x)
    } else {
        rel.y.atan2(rel.x)
    };
    let (s, c) = psi_p.sin_cos();
    PathErrors {
        psi_p,
        along_m: c * rel.x + s * rel.y,
        xtrack_m: -s * rel.x + c * rel.y,
        length_m,
    }
}

/// The lookahead distance, m, shrinking from `max_m` towards `min_m` as the
/// cross-track error grows, `Delta = min + (max - min) exp(-gamma e^2)`:
/// far from the line the boat turns towards it more steeply, on the line it
/// steers gently and GPS noise moves the rudder less.
pub fn lookahead_m(xtrack_m: f64, max_m: f64, min_m: f64, gamma: f64) -> f64 {
    let min_m = min_m.min(max_m);
    min_m + (max_m - min_m) * (-gamma * xtrack_m * xtrack_m).exp()
}

/// Plain LOS desired course, rad (not wrapped).
pub fn los_course(psi_p: f64, xtrack_m: f64, lookahead_m: f64) -> f64 {
    psi_p + (-xtrack_m / lookahead_m).atan()
}

/// The crab angle, rad, that makes a hull sailing at `water_speed` m/s
/// through a `current` (north, east m/s) move over ground along `course`:
/// the heading is `course - crab`. With `n` the starboard normal of the
/// course, the current's cross-flow `c . n` must be cancelled by the hull's,
/// `U sin(psi - course) + c . n = 0`. Bounded by `crab_max` (rad), and 0
/// when the hull is (nearly) still.
pub fn current_crab(course: f64, current: Vector2<f64>, water_speed: f64, crab_max: f64) -> f64 {
    if water_speed < 0.05 {
        return 0.0;
    }
    let n = Vector2::new(-course.sin(), course.cos());
    let s = (current.dot(&n) / water_speed).clamp(-crab_max.sin(), crab_max.sin());
    s.asin()
}

/// The integral state of ILOS along one path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ilos {
    /// Integral state y_int, m.
    pub y_int: f64,
}

impl Ilos {
    /// One step: advances the integral by `dt` s and returns the desired
    /// course, rad. `sigma` is the integral gain (dimensionless);
    /// `crab_max` (rad) bounds the correction the integral may hold; the
    /// integral only runs when `integrate` is true (the caller's anti-windup
    /// condition: not while the boat is still closing in on the line).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        dt: f64,
        psi_p: f64,
        xtrack_m: f64,
        lookahead_m: f64,
        sigma: f64,
        crab_max: f64,
        integrate: bool,
    ) -> f64 {
        if sigma <= 0.0 {
            self.y_int = 0.0;
            return los_course(psi_p, xtrack_m, lookahead_m);
        }
        if integrate {
            let k = xtrack_m + sigma * self.y_int;
            let y_dot = lookahead_m * xtrack_m / (lookahead_m * lookahead_m + k * k);
            let lim = lookahead_m * crab_max.tan() / sigma;
            self.y_int = (self.y_int + y_dot * dt).clamp(-lim, lim);
        }
        psi_p - ((xtrack_m + sigma * self.y_int) / lookahead_m).atan()
    }

    /// The crab correction the integral holds, as the tangent of an angle
    /// (positive steers to port of the path).
    pub fn crab_tan(&self, lookahead_m: f64, sigma: f64) -> f64 {
        sigma * self.y_int / lookahead_m
    }

    /// Sets the integral so that it holds the crab tangent `tan_crab`.
    pub fn set_crab_tan(&mut self, tan_crab: f64, lookahead_m: f64, sigma: f64) {
        self.y_int = if sigma > 0.0 {
            tan_crab * lookahead_m / sigma
        } else {
            0.0
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn v(n: f64, e: f64) -> Vector2<f64> {
        Vector2::new(n, e)
    }

    #[test]
    fn errors_against_a_northward_line() {
        let pe = path_errors(v(0.0, 0.0), v(100.0, 0.0), v(30.0, 4.0));
        assert!(pe.psi_p.abs() < 1e-12);
        assert!((pe.along_m - 30.0).abs() < 1e-12);
        assert!(
            (pe.xtrack_m - 4.0).abs() < 1e-12,
            "east of a northward line is starboard"
        );
        assert!((pe.length_m - 100.0).abs() < 1e-12);
    }

    #[test]
    fn errors_against_an_eastward_line() {
        let pe = path_errors(v(0.0, 0.0), v(0.0, 10.0), v(-2.0, 3.0));
        assert!((pe.psi_p - FRAC_PI_2).abs() < 1e-12);
        assert!((pe.along_m - 3.0).abs() < 1e-12);
        assert!(
            (pe.xtrack_m - 2.0).abs() < 1e-12,
            "south of an eastward line is starboard"
        );
    }

    #[test]
    fn los_steers_back_at_45_deg_when_e_equals_lookahead() {
        // Boat 5 m to starboard of a northward line, lookahead 5 m: course -45 deg.
        let c = los_course(0.0, 5.0, 5.0);
        assert!((c + FRAC_PI_4).abs() < 1e-12);
        assert_eq!(los_course(0.3, 0.0, 5.0), 0.3);
    }

    #[test]
    fn lookahead_shrinks_with_cross_track_error() {
        assert_eq!(lookahead_m(0.0, 8.0, 3.0, 0.1), 8.0);
        let far = lookahead_m(20.0, 8.0, 3.0, 0.1);
        assert!((far - 3.0).abs() < 1e-6);
        assert_eq!(lookahead_m(5.0, 8.0, 3.0, 0.0), 8.0);
        assert_eq!(
            lookahead_m(0.0, 2.0, 3.0, 0.1),
            2.0,
            "min above max is capped"
        );
    }

    #[test]
    fn ilos_integral_grows_with_a_steady_offset_and_is_bounded() {
        let mut i = Ilos::default();
        let crab_max = 30f64.to_radians();
        let mut last = 0.0;
        for _ in 0..10_000 {
            last = i.step(0.05, 0.0, 1.0, 5.0, 0.5, crab_max, true);
        }
        // The correction saturates at the crab limit on top of the LOS term.
        assert!((i.crab_tan(5.0, 0.5) - crab_max.tan()).abs() < 1e-9);
        let expected = -((1.0 + 5.0 * crab_max.tan()) / 5.0).atan();
        assert!((last - expected).abs() < 1e-9);
    }

    #[test]
    fn ilos_without_gain_is_plain_los() {
        let mut i = Ilos { y_int: 3.0 };
        let c = i.step(0.05, 0.2, 1.0, 5.0, 0.0, 0.5, true);
        assert_eq!(c, los_course(0.2, 1.0, 5.0));
        assert_eq!(i.y_int, 0.0);
    }

    #[test]
    fn ilos_integrates_only_when_allowed() {
        let mut i = Ilos::default();
        for _ in 0..100 {
            i.step(0.05, 0.0, 10.0, 5.0, 0.5, 0.5, false);
        }
        assert_eq!(i.y_int, 0.0);
        i.step(0.05, 0.0, 1.5, 5.0, 0.5, 0.5, true);
        assert!(i.y_int > 0.0);
    }

    #[test]
    fn crab_tangent_round_trips() {
        let mut i = Ilos::default();
        i.set_crab_tan(0.3, 6.0, 0.4);
        assert!((i.crab_tan(6.0, 0.4) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn crab_cancels_the_cross_flow_of_a_current() {
        // Course north, current 0.3 m/s east at 1 m/s through the water:
        // head asin(0.3) to port of the course.
        let crab = current_crab(0.0, v(0.0, 0.3), 1.0, 1.0);
        assert!((crab - 0.3f64.asin()).abs() < 1e-12);
        // Over ground the hull then moves along the course.
        let psi = 0.0 - crab;
        let ground = v(psi.cos(), psi.sin()) + v(0.0, 0.3);
        assert!(ground.y.abs() < 1e-12 && ground.x > 0.9);
        // A current along the course needs no crab; one from starboard on a
        // southward course is to port of it and needs the other sign.
        assert!(current_crab(0.0, v(0.5, 0.0), 1.0, 1.0).abs() < 1e-12);
        let south = std::f64::consts::PI;
        assert!((current_crab(south, v(0.0, 0.3), 1.0, 1.0) + 0.3f64.asin()).abs() < 1e-12);
        // Bounded, and nothing for a hull that is not moving.
        assert!((current_crab(0.0, v(0.0, 2.0), 1.0, 0.5) - 0.5).abs() < 1e-12);
        assert_eq!(current_crab(0.0, v(0.0, 0.3), 0.0, 1.0), 0.0);
    }
}
