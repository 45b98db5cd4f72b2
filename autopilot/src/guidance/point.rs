//! Guidance to a reference point that may move: constant-bearing guidance
//! (Fossen, Handbook of Marine Craft, 2nd ed., sec. 12.3.3)
//!
//! ```text
//! p~ = p - p_t,   v_d = v_t - U_a p~ / sqrt(|p~|^2 + Delta_p^2)
//! ```
//!
//! The boat matches the point's velocity `v_t` and closes the distance at up
//! to `U_a`, slowing smoothly inside `Delta_p`. A still point (GUIDED,
//! LOITER) is the case `v_t = 0`; a formation slot moving with the fleet
//! (FOLLOW) is the same law with the slot's velocity.

use nalgebra::Vector2;

/// The desired velocity over ground, NED m/s, towards the point `target` (m)
/// moving at `target_vel` (m/s), from the boat at `p`; `approach_m_s` is
/// the closing speed far away, `slow_dist_m` the distance scale of the
/// slowdown.
pub fn desired_velocity(
    p: Vector2<f64>,
    target: Vector2<f64>,
    target_vel: Vector2<f64>,
    approach_m_s: f64,
    slow_dist_m: f64,
) -> Vector2<f64> {
    let rel = p - target;
    let d2 = rel.norm_squared();
    let den = (d2 + slow_dist_m * slow_dist_m).sqrt();
    if den <= 0.0 {
        return target_vel;
    }
    target_vel - rel * (approach_m_s / den)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_away_closes_at_the_approach_speed() {
        let v = desired_velocity(
            Vector2::new(0.0, 0.0),
            Vector2::new(0.0, 1000.0),
            Vector2::zeros(),
            1.0,
            5.0,
        );
        assert!(v.x.abs() < 1e-12);
        assert!((v.y - 1.0).abs() < 1e-4);
    }

    #[test]
    fn slows_down_near_the_point_and_stops_on_it() {
        let at = |d: f64| {
            desired_velocity(
                Vector2::new(d, 0.0),
                Vector2::zeros(),
                Vector2::zeros(),
                1.0,
                5.0,
            )
        };
        // |v| = U d / sqrt(d^2 + 25): 5 m away gives 1/sqrt(2).
        assert!((at(5.0).norm() - 0.5f64.sqrt()).abs() < 1e-12);
        assert!(at(5.0).x < 0.0, "towards the point");
        assert_eq!(at(0.0).norm(), 0.0);
    }

    #[test]
    fn on_a_moving_point_matches_its_velocity() {
        let vt = Vector2::new(0.8, 0.2);
        let v = desired_velocity(Vector2::new(3.0, 3.0), Vector2::new(3.0, 3.0), vt, 1.0, 5.0);
        assert_eq!(v, vt);
    }
}
